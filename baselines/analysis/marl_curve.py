"""Learning curve of a ``cobot train`` run (made for BenchMARL runs) from its ``progress.csv``
(:func:`baselines.train.records.read_progress`).

``python -m baselines.analysis.marl_curve RUN [RUN ...] --out docs/marl/curve.png`` plots, against
env steps, the mean step reward per robot and the success and collision-episode rates of
the training episodes that ended in each collected batch (exploring, stochastic actor;
``cobot evaluate --weights RUN`` gives the deterministic actor's figures).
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
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    print(plot(args.runs, args.out))


if __name__ == "__main__":
    main()
