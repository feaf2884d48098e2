"""Learning curves over seeds with 95 % confidence intervals, the way MARL benchmarks report them.

``python -m baselines.analysis.curves --group "PPO=runs/s0,runs/s1,runs/s2" --group "MAPPO=runs/m0,..."
--metric success --out docs/curve.png`` reads each run's ``progress.csv`` (the columns of every
``cobot train`` backend, and earlier runs' files: :func:`baselines.train.records.read_progress`),
smooths each run against robot steps (``--x-axis env_steps``: env steps) by a moving average
over ``--window`` steps (the training episodes that ended in it), puts the runs of a group on
one step grid (up to the shortest run) and draws their mean with a Student-t 95 % interval over the seeds
(``mean +- t(0.975, k - 1) s / sqrt(k)``; one run: its line, no interval). It also prints the
last grid point of each group: steps, mean, interval, seeds.

``--source heldout`` reads each run's ``heldout.csv`` instead (:mod:`baselines.analysis.heldout`: every
checkpoint scored greedily on held-out seeds; metrics ``success``, ``collision_episodes``,
``time_to_goal``, ``energy``). A checkpoint scored on several seed sets counts as their
episode-weighted mean; the grid is the checkpoints every run of the group has, unsmoothed.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines.analysis.heldout import HELDOUT_METRICS
from baselines.analysis.marl_curve import save_figure
from baselines.train.records import EPISODE_COLUMNS, STEP_COLUMNS, read_progress

#: ``--metric`` of ``--source progress``: a column of every backend's ``progress.csv``.
METRICS: tuple[str, ...] = (*EPISODE_COLUMNS, "step_reward")
#: Default smoothing window of ``--source progress`` curves (steps of the x axis).
DEFAULT_WINDOW = 50_000.0


@dataclass(frozen=True)
class Curve:
    """One group's curve on its grid.

    Attributes:
        label: The group's name.
        steps: Grid (env or robot steps, as the runs count them).
        mean: Mean over the seeds at each grid point.
        low, high: The 95 % interval (equal to ``mean`` for one seed).
        seeds: Number of runs.
    """

    label: str
    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: int


def run_series(run: Path, metric: str, x: str = STEP_COLUMNS[0]) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)`` of ``metric`` in ``run``'s ``progress.csv`` against ``x`` (robot or
    env steps), rows without a value (no episode ended there) dropped."""
    if metric not in METRICS:
        raise ValueError(f"--metric must be one of {sorted(METRICS)}, got {metric!r}")
    if x not in STEP_COLUMNS:
        raise ValueError(f"--x-axis must be one of {STEP_COLUMNS}, got {x!r}")
    cols = read_progress(run)
    if np.isnan(cols[x]).all() and len(cols[x]):
        raise ValueError(f"{run}/progress.csv: {x} unknown (a file of an earlier run without a "
                         f"manifest naming n_robots beside it)")
    keep = ~np.isnan(cols[metric])
    if not keep.any():
        raise ValueError(f"{run}/progress.csv: no row with a {metric!r} value yet")
    return cols[x][keep], cols[metric][keep]


def heldout_series(run: Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``(checkpoint steps, metric)`` from ``run``'s ``heldout.csv``; rows of one checkpoint
    (several held-out seed sets) merged as their episode-weighted mean."""
    import csv

    if metric not in HELDOUT_METRICS:
        raise ValueError(f"--source heldout: --metric must be one of {list(HELDOUT_METRICS)}, "
                         f"got {metric!r}")
    path = Path(run) / "heldout.csv"
    if not path.exists():
        raise ValueError(f"{path} does not exist: score the run with python -m baselines.analysis.heldout")
    sums: dict[int, list[float]] = {}
    with path.open(newline="") as f:
        for r in csv.DictReader(f):
            if r[metric] == "":
                continue
            acc = sums.setdefault(int(r["timesteps"]), [0.0, 0.0])
            acc[0] += float(r[metric]) * int(r["episodes"])
            acc[1] += int(r["episodes"])
    if not sums:
        raise ValueError(f"{path}: no row with a {metric!r} value")
    steps = sorted(sums)
    return np.array(steps, float), np.array([sums[k][0] / sums[k][1] for k in steps])


def smoothed(x: np.ndarray, y: np.ndarray, grid: np.ndarray, window: float) -> np.ndarray:
    """The mean of the ``y`` recorded in ``(g - window, g]`` at each grid point ``g`` (the
    last value before it where that window is empty)."""
    out = np.empty(len(grid))
    for i, g in enumerate(grid):
        sel = (x > g - window) & (x <= g)
        if sel.any():
            out[i] = y[sel].mean()
        else:
            before = y[x <= g]
            out[i] = before[-1] if len(before) else np.nan
    return out


def t_quantile_975(dof: int) -> float:
    """Student-t 0.975 quantile with ``dof`` degrees of freedom (scipy)."""
    from scipy import stats

    return float(stats.t.ppf(0.975, dof))


def group_curve(label: str, runs: list[Path], metric: str, window: float, points: int = 60,
                source: str = "progress", x: str = STEP_COLUMNS[0]) -> Curve:
    """The mean and 95 % interval of ``runs`` (seeds of one configuration); ``x``: the step
    column of ``progress.csv`` to plot against (``heldout.csv``: its checkpoint steps)."""
    if source == "heldout":
        series = [heldout_series(r, metric) for r in runs]
        common = set.intersection(*({float(v) for v in x} for x, _ in series))
        if not common:
            raise ValueError(f"group {label!r}: its runs share no scored checkpoint")
        grid = np.array(sorted(common))
        values = np.array([[y[list(x).index(g)] for g in grid] for x, y in series])
    else:
        series = [run_series(r, metric, x) for r in runs]
        end = min(float(x[-1]) for x, _ in series)
        start = max(float(x[0]) for x, _ in series)
        grid = np.linspace(start, end, points) if end > start else np.array([end])
        values = np.array([smoothed(x, y, grid, window) for x, y in series])
    mean = np.nanmean(values, axis=0)
    k = len(runs)
    if k == 1:
        return Curve(label, grid, mean, mean.copy(), mean.copy(), 1)
    half = t_quantile_975(k - 1) * np.nanstd(values, axis=0, ddof=1) / math.sqrt(k)
    return Curve(label, grid, mean, mean - half, mean + half, k)


def parse_group(text: str) -> tuple[str, list[Path]]:
    """``LABEL=RUN[,RUN...]`` -> ``(label, runs)``; ValueError naming the item when malformed."""
    label, sep, rest = text.partition("=")
    runs = [Path(r) for r in rest.split(",") if r]
    if not sep or not label or not runs:
        raise ValueError(f"--group {text!r}: expected LABEL=RUN[,RUN...]")
    return label, runs


def plot(curves: list[Curve], metric: str, out: Path, source: str = "progress") -> Path:
    """Write the figure of ``curves`` to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for c in curves:
        label = f"{c.label} ({c.seeds} seed{'s' * (c.seeds > 1)})"
        line, = ax.plot(c.steps, c.mean, marker="o" if source == "heldout" else None, label=label)
        if c.seeds > 1:
            ax.fill_between(c.steps, c.low, c.high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("steps")
    ax.set_ylabel(metric + (" (held-out seeds, greedy)" if source == "heldout"
                            else " (training episodes)"))
    if metric in ("success", "collision_episodes"):
        ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out)


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Command-line entry."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--group", action="append", required=True, metavar="LABEL=RUN[,RUN...]")
    p.add_argument("--metric", default="success",
                   choices=sorted(set(METRICS) | set(HELDOUT_METRICS)))
    p.add_argument("--source", default="progress", choices=("progress", "heldout"),
                   help="progress.csv (training episodes) or heldout.csv (baselines.analysis.heldout)")
    p.add_argument("--x-axis", default=STEP_COLUMNS[0], choices=STEP_COLUMNS,
                   help="progress.csv: plot against robot steps (every backend's --timesteps) "
                        "or env steps")
    p.add_argument("--window", type=float, default=DEFAULT_WINDOW,
                   help="smoothing window (steps of --x-axis)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        curves = [group_curve(*parse_group(g), args.metric, args.window, source=args.source,
                              x=args.x_axis) for g in args.group]
    except ValueError as exc:
        p.error(str(exc))
    print(f"| group | seeds | steps | {args.metric} (last point) | 95 % CI |")
    print("|---|---:|---:|---:|---|")
    for c in curves:
        ci = f"[{c.low[-1]:.3f}, {c.high[-1]:.3f}]" if c.seeds > 1 else "-"
        print(f"| {c.label} | {c.seeds} | {c.steps[-1]:.0f} | {c.mean[-1]:.3f} | {ci} |")
    print(plot(curves, args.metric, args.out, args.source))


if __name__ == "__main__":
    main()
