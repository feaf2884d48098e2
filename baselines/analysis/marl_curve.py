"""Learning curve of a ``cobot train`` run (made for BenchMARL runs) from its ``progress.csv``
(:func:`baselines.train.records.read_progress`).

``python -m baselines.analysis.marl_curve RUN [RUN ...] --out docs/marl/curve.png`` plots, against
env steps, the mean step reward per robot and the success and collision-episode rates of
the training episodes that ended in each collected batch (exploring, stochastic actor;
``cobot evaluate --weights RUN`` gives the deterministic actor's figures).

``--windows FRAMES`` prints instead (or beside ``--out``) a table per run: the training
episodes that ended in each window of ``FRAMES`` env steps, their number and their success,
arrival and collision-episode rates (each batch's rate weighted by its episodes,
:func:`windowed`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from baselines.train.records import read_progress
from cobot_envs import atomic


def plot(runs: list[Path], out: Path) -> Path:
    """Write the figure of ``runs`` to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for run in runs:
        p = read_progress(run)
        if not len(p["env_steps"]):
            raise ValueError(f"{run}/progress.csv has no rows yet")
        label = f"{Path(run).name} ({p['wall_seconds'][-1] / 60:.0f} min)"
        axes[0].plot(p["env_steps"], p["step_reward"], label=label)
        for ax, key in ((axes[1], "success"), (axes[2], "collision_episodes")):
            keep = ~np.isnan(p[key])
            ax.plot(p["env_steps"][keep], p[key][keep], marker=".", label=label)
    for ax, title in zip(axes, ("mean step reward per robot", "success (training episodes)",
                                "collision episodes (training)")):
        ax.set_title(title)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-0.05, 1.05)
    axes[2].set_ylim(-0.05, 1.05)
    axes[0].legend(fontsize=7)
    return save_figure(fig, out)


#: The rates :func:`windowed` averages (``progress.csv`` columns).
WINDOW_RATES = ("success", "arrived", "collision_episodes")


def windowed(progress: dict[str, np.ndarray], width: float) -> list[dict[str, float]]:
    """Per window ``[k width, (k + 1) width)`` of env steps (a batch belongs to the window of
    its last env step): ``start``, ``stop``, ``episodes`` and each of :data:`WINDOW_RATES` as
    the mean over the window's episodes (a batch's rate weighted by the episodes that ended
    in it; NaN where none did or the column is empty). Windows without a batch are left out."""
    if not width > 0:
        raise ValueError(f"windowed: the window must be > 0 env steps, got {width}")
    steps, episodes = progress["env_steps"], np.nan_to_num(progress["episodes"])
    index = np.floor((steps - 1) / width).astype(int)
    rows = []
    for k in np.unique(index):
        sel = index == k
        n = float(episodes[sel].sum())
        row = {"start": k * width, "stop": (k + 1) * width, "episodes": n}
        for key in WINDOW_RATES:
            rate, w = progress[key][sel], episodes[sel]
            keep = ~np.isnan(rate) & (w > 0)
            row[key] = float((rate[keep] * w[keep]).sum() / w[keep].sum()) if keep.any() \
                else float("nan")
        rows.append(row)
    return rows


def save_figure(fig: Any, out: Path) -> Path:
    """Lay out ``fig``, write it to ``out`` (folders made) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    atomic.save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Command-line entry."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, help="write the figure here")
    p.add_argument("--windows", type=float, metavar="FRAMES",
                   help="print the training episodes' rates per window of FRAMES env steps")
    args = p.parse_args(argv)
    if args.out is None and args.windows is None:
        p.error("give --out (a figure), --windows FRAMES (a table) or both")
    if args.windows is not None:
        for run in args.runs:
            print(f"{run}: training episodes per {args.windows:,.0f} env steps")
            print("| env steps | episodes | " + " | ".join(WINDOW_RATES) + " |")
            print("|---|---|" + "---|" * len(WINDOW_RATES))
            for r in windowed(read_progress(run), args.windows):
                print(f"| {r['start'] / 1e6:.2f}-{r['stop'] / 1e6:.2f}M | {r['episodes']:.0f} | "
                      + " | ".join("-" if np.isnan(r[k]) else f"{r[k]:.1%}"
                                   for k in WINDOW_RATES) + " |")
    if args.out is not None:
        print(plot(args.runs, args.out))


if __name__ == "__main__":
    main()
