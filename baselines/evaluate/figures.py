"""Figures of ``cobot evaluate`` (matplotlib, Agg backend, PNG).

* ``bars_<metric>.png``: one bar per policy, grouped by row (success rate with
  its Wilson 95 % interval as error bars; time to goal; collisions per episode
  and share of episodes with a robot collision; energy on a log axis). Cells
  without a result are labelled (``no weights`` ...).
* ``learning_curves.png``: success and episode return against training steps
  from the shipped ``<name>_progress.csv`` files (any ``cobot train`` backend's columns:
  :func:`learning_points`), rolling means against robot steps, and
  the success rate of the manifest's final evaluation as a marker.
* ``trajectory_<task>.png``: top (x-y) and side (x-z) views of the station with
  the robot paths (one colour per robot; scripted solid, learned dashed), the
  load paths (black / grey) and the goals of one seeded episode.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from cobot_envs import atomic

#: Bar charts: (file stem, summary key, axis label, log scale, title).
METRICS: tuple[tuple[str, str, str, bool, str], ...] = (
    ("success_rate", "success_rate", "success rate (Wilson 95 % CI)", False,
     "Success rate per row and policy"),
    ("time_to_goal", "time_to_goal_mean", "time to goal (s, successful episodes)", False,
     "Time to goal (successful episodes)"),
    ("collisions", "collisions_mean", "collision onsets per episode", False,
     "Collisions per episode"),
    ("collision_episodes", "collision_episode_rate", "episodes with a robot collision", False,
     "Share of episodes with a robot collision"),
    ("energy", "energy_mean", "energy per episode (J, rotor power proxy)", True,
     "Energy per episode"),
)
COLOURS = {"scripted": "tab:blue", "learned": "tab:orange", "random": "tab:grey"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _value(s: dict[str, Any], key: str) -> float:
    v = s.get(key)
    return math.nan if v is None or s.get("status", "ok") != "ok" else float(v)


def bar_figure(summaries: list[dict[str, Any]], stem: str) -> Any:
    """The grouped bar chart of metric ``stem`` (a :data:`METRICS` stem) as a matplotlib
    figure: a title, both axis labels, one bar per policy and row; a zero bar is drawn
    as a thick base line in its policy's colour and marked ``0``, a cell without a
    result is marked with its status (``no weights`` ...)."""
    plt = _plt()
    spec = {m[0]: m for m in METRICS}
    if stem not in spec:
        raise ValueError(f"stem must be one of {sorted(spec)}, got {stem!r}")
    _, key, label, log, title = spec[stem]
    rows = list(dict.fromkeys(s["row"] for s in summaries))
    policies = [p for p in COLOURS if any(s.get("policy") == p for s in summaries)]
    cell = {(s["row"], s.get("policy")): s for s in summaries}
    width = 0.8 / max(1, len(policies))
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(rows) + 2), 4.0))
    for k, pol in enumerate(policies):
        pos = x + (k - (len(policies) - 1) / 2) * width
        vals = np.array([_value(cell.get((r, pol), {}), key) for r in rows])
        err = None
        if key == "success_rate":
            lo = np.array([_value(cell.get((r, pol), {}), "ci95_low") for r in rows])
            hi = np.array([_value(cell.get((r, pol), {}), "ci95_high") for r in rows])
            err = np.clip(np.nan_to_num(np.vstack([vals - lo, hi - vals])), 0.0, None)
        shown = np.nan_to_num(vals, nan=0.0)
        if log:
            shown = np.where(shown > 0, shown, np.nan)
        ax.bar(pos, shown, width, yerr=err, capsize=3, color=COLOURS[pol], label=pol)
        for p, r, v in zip(pos, rows, vals):
            s = cell.get((r, pol))
            note = None
            if s is not None and s.get("status", "ok") != "ok":
                note = s["status"].split(" (")[0].split(":")[0]
            elif s is not None and math.isnan(v):
                note = "n/a"
            elif s is not None and v == 0.0 and not log:
                # a zero bar has no height: a thick base line in the policy's colour
                ax.plot([p - width / 2, p + width / 2], [0.0, 0.0], color=COLOURS[pol], lw=4,
                        solid_capstyle="butt", clip_on=False, zorder=3)
                note = "0"
            if note:  # axes-fraction height: works on log axes too
                ax.text(p, 0.02, note, rotation=90, ha="center", va="bottom", fontsize=7,
                        transform=ax.get_xaxis_transform())
    if log:
        ax.set_yscale("log")
    if key in ("success_rate", "collision_episode_rate"):
        ax.set_ylim(0.0, 1.05)
    ax.set_xticks(x, rows, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel(label)
    ax.set_xlabel("evaluation row")
    ax.set_title(f"cobot evaluate: {title}", fontsize=10)
    ax.legend(fontsize=8, title="policy", title_fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def bar_charts(summaries: list[dict[str, Any]], out: Path) -> list[Path]:
    """One grouped bar chart (:func:`bar_figure`) per metric in :data:`METRICS`; returns
    the files written."""
    plt = _plt()
    paths = []
    for stem, *_ in METRICS:
        fig = bar_figure(summaries, stem)
        path = out / f"bars_{stem}.png"
        atomic.save_figure(fig, path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def learning_points(path: Path, robots: int | None = None) -> np.ndarray:
    """``(robot steps, return, success)`` rows of a shipped progress CSV (any backend's, or an
    earlier run's: :func:`baselines.train.records.read_progress`, ``robots`` per env); rows in
    which no training episode ended are skipped (a return not recorded: NaN)."""
    from baselines.train.records import read_progress

    cols = read_progress(path, robots)
    keep = ~np.isnan(cols["success"]) & ~np.isnan(cols["robot_steps"])
    return np.column_stack([cols["robot_steps"], cols["return"], cols["success"]])[keep]


def _rolling(v: np.ndarray, window: int) -> np.ndarray:
    c = np.cumsum(np.insert(v, 0, 0.0))
    return np.array([(c[i + 1] - c[max(0, i + 1 - window)]) / (i + 1 - max(0, i + 1 - window))
                     for i in range(len(v))])


def learning_curves(weights: list[Path], out: Path) -> Path | None:
    """Learning curves of the given weights files that have a progress CSV (None if none)."""
    plt = _plt()
    curves = []
    for w in weights:
        csv_path = w.with_name(w.stem + "_progress.csv")
        if csv_path.is_file():
            try:
                manifest = json.loads(w.with_suffix(".json").read_text())
            except (OSError, ValueError):
                manifest = {}
            data = learning_points(csv_path)
            if len(data):
                curves.append((w, data, manifest))
    if not curves:
        return None
    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(10, 3.8))
    for w, data, manifest in curves:
        window = max(20, len(data) // 20)
        line = ax_s.plot(data[:, 0], _rolling(data[:, 2], window), label=w.stem)[0]
        if not np.isnan(data[:, 1]).all():  # BenchMARL runs log no episode return
            ax_r.plot(data[:, 0], _rolling(data[:, 1], window), color=line.get_color(),
                      label=w.stem)
        try:
            ax_s.plot([manifest["timesteps"]], [manifest["success_rate"]], "*", ms=12,
                      color=line.get_color())
        except (KeyError, ValueError, TypeError):
            pass
    ax_s.set(xlabel="training steps (robot steps)", ylabel="success (rolling mean; * final evaluation)",
             ylim=(0, 1.05), title="Success while training")
    ax_r.set(xlabel="training steps", ylabel="episode return (rolling mean)",
             title="Episode return while training")
    for ax in (ax_s, ax_r):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "learning_curves.png"
    atomic.save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


def _station(ax: Any, view: str) -> None:
    from cobot_envs.world.station import Station

    st = Station()
    c = st.config
    hw = c.half_width
    half_open = (c.hatch_width if view == "xy" else c.hatch_height) / 2
    ax.plot([0, c.length, c.length, 0, 0], [-hw, -hw, hw, hw, -hw], color="k", lw=1)
    ax.plot([c.hatch_x] * 2, [-hw, -half_open], color="k", lw=2)
    ax.plot([c.hatch_x] * 2, [half_open, hw], color="k", lw=2)
    slots = np.array([s.position for s in st.slots])
    j = 1 if view == "xy" else 2
    ax.scatter(slots[:, 0], slots[:, j], marker="s", s=12, color="0.85", zorder=0)


def trajectory_plot(traces: list[Any], out: Path) -> Path:
    """Top and side views of the traced episodes of one task (scripted, learned)."""
    plt = _plt()
    task, row, seed = traces[0].task, traces[0].row, traces[0].seed
    fig, axes = plt.subplots(2, 1, figsize=(10, 4.4), sharex=True, layout="constrained")
    cmap = plt.get_cmap("tab10")
    for ax, (view, j) in zip(axes, (("xy", 1), ("xz", 2))):
        _station(ax, view)
        for tr in traces:
            style = "-" if tr.policy == "scripted" else "--"
            robots = np.array(tr.robots)  # (T, n, 3)
            for i in range(robots.shape[1]):
                ax.plot(robots[:, i, 0], robots[:, i, j], style, color=cmap(i % 10), lw=1.2,
                        label=f"robot {i} ({tr.policy})" if view == "xy" else None)
                ax.plot(robots[0, i, 0], robots[0, i, j], "o", color=cmap(i % 10), ms=4)
            loads = np.array(tr.loads)
            for m in range(loads.shape[1] if loads.ndim == 3 else 0):
                ax.plot(loads[:, m, 0], loads[:, m, j], style,
                        color="k" if tr.policy == "scripted" else "0.5", lw=1.0,
                        label=(f"load ({tr.policy})" if m == 0 and view == "xy" else None))
        goals = traces[0].goals if traces[0].goals is not None else np.zeros((0, 3))
        for g, p in enumerate(goals):
            colour = cmap(g % 10) if traces[0].goal_label == "robot goals" else "k"
            ax.plot(p[0], p[j], "x", color=colour, ms=8, mew=2,
                    label=traces[0].goal_label if g == 0 and view == "xy" else None)
        ax.set_aspect("equal")
        ax.set_ylabel(f"{view[1]} (m)")
    xs = np.concatenate([np.array(t.robots)[..., 0].ravel() for t in traces]
                        + [np.array(t.loads)[..., 0].ravel() for t in traces] + [goals[:, 0]])
    # zoom on the motion (short tasks): at least 6 m wide, never past the station
    span = min(12.4, max(6.0, float(xs.max() - xs.min()) + 2.0))
    lo = min(max(-0.2, float(xs.max() + xs.min()) / 2 - span / 2), 12.2 - span)
    axes[1].set_xlim(lo, lo + span)
    axes[1].set_xlabel("x (m)")
    outcome = ", ".join(f"{t.policy}: {'success' if t.success else 'fail'} {t.sim_seconds:.0f} s"
                        for t in traces)
    axes[0].set_title(f"{task} ({row}), seed {seed}: {outcome}", fontsize=9)
    fig.legend(loc="outside lower center", ncol=6, fontsize=7)
    path = out / f"trajectory_{task}.png"
    atomic.save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def write_media(out: Path, cells: list[dict[str, Any]], traces: list[Any], weights: list[Path],
                figures_on: bool, video_fps: float | None) -> tuple[list[str], dict[str, Any]]:
    """Bar charts, learning curves (of ``weights``), trajectory plots and GIFs in ``out``.

    Returns the figure paths (relative to ``out``) and one video record per task.
    """
    from baselines.paper import demo

    figures: list[Path] = []
    videos: dict[str, Any] = {}
    if figures_on:
        figures += bar_charts([c["summary"] for c in cells], out)
        curve = learning_curves(weights, out)
        if curve is not None:
            figures.append(curve)
    by_task: dict[str, list[Any]] = {}
    for tr in traces:
        by_task.setdefault(tr.task, []).append(tr)
    for task, trs in by_task.items():
        trs.sort(key=lambda t: t.policy != "scripted")
        if figures_on:
            figures.append(trajectory_plot(trs, out))
        for tr in trs:
            if tr.frames and video_fps:
                path = demo.write_video(tr.frames, out / "videos" / f"{task}.gif", video_fps)
                h, w = tr.frames[0].shape[:2]
                videos[task] = {"path": str(path.relative_to(out)), "row": tr.row,
                                "policy": tr.policy, "seed": tr.seed, "frames": len(tr.frames),
                                "fps": video_fps, "size": [w, h], "success": tr.success,
                                "simulated_seconds": tr.sim_seconds,
                                "speedup": round(tr.sim_seconds * video_fps / len(tr.frames), 1)}
    return [str(f.relative_to(out)) for f in figures], videos
