"""``cobot analyse rl-table``: the RL benchmark table of ``docs/rl_results.md``, regenerated from the
run directories by one command (issue 25).

    cobot analyse rl-table              # docs/rl_runs.json -> docs/rl_results.md, docs/rl_table/*.png
    cobot analyse rl-table --evaluate   # first score on held-out seeds every run that lacks it

The spec (default ``docs/rl_runs.json``) lists the groups, one per table row: ``{"groups":
[{"label": "navigation, 4 robots", "row": "navigation", "algorithm": "mappo", "runs":
["runs/X_s0", "runs/X_s1", "runs/X_s2"]}, ...]}``; run paths are relative to the current folder
(run it from the repository root). Optional per group: ``episodes`` (held-out episodes of each
run; default and minimum 200 for navigation rows, 100 for the others), ``seed`` (the first
held-out seed, default 20000) and ``env`` (``["FIELD=VALUE", ...]``, ``cobot evaluate --env``
changes of the scored task); :mod:`baselines.analysis.rl_runs` reads it and the runs.

Held-out score of a run: ``cobot evaluate --weights RUN --tasks ROW --policy learned --episodes
N --seed S`` (greedy actor, seeds S .. S+N-1), kept in ``RUN/heldout_eval/`` with the SHA-256 of
the weights it scored. ``--evaluate`` runs it for each run that has none, or whose weights
changed since (a run trained on); without ``--evaluate`` such a run is listed as not scored,
with why.

The table goes between ``<!-- rl-table:begin -->`` and ``<!-- rl-table:end -->`` of ``--doc``
(rewritten atomically, the rest of the file kept as it is): per group the task, the algorithm,
the seeds scored (of those listed), the held-out success as the mean over the seeds with its
Student-t 95 % interval (:func:`baselines.analysis.paired.mean_interval`; one seed: its Wilson
interval over the episodes, and the cell says so), every seed's success (a failed seed counts in
the mean and is listed; a run that could not be scored is listed with its reason below the
table), the share of episodes with a robot collision (mean and per seed), each run's frames
(env steps) and robot steps, its training wall time (the manifest's ``wall_time_s``: every leg,
no evaluation), the held-out episodes, and links to the group's learning curves in
``--figures`` (training-episode success and collision episodes against env steps, the mean over
the runs with its Student-t 95 % interval: :mod:`baselines.analysis.curves`).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from baselines.analysis.curves import DEFAULT_WINDOW, group_curve, plot, run_series
from baselines.analysis.paired import mean_interval
from baselines.analysis.rl_runs import Group, SeedResult, load_spec, read_run
from baselines.common.args import positive_int
from cobot_envs import atomic

#: The lines between which the table is written.
BEGIN, END = "<!-- rl-table:begin -->", "<!-- rl-table:end -->"
#: Training-episode metrics drawn per group (``progress.csv`` columns), against env steps.
CURVE_METRICS: tuple[str, ...] = ("success", "collision_episodes")
CURVE_X = "env_steps"


def headline(seeds: list[SeedResult], key: str) -> tuple[float, float, float, str] | None:
    """``(mean, low, high, how)`` of summary ``key`` (a rate) over the scored seeds: Student t
    over the seeds, clipped to [0, 1] (a rate's mean cannot leave it); one seed: its own
    (Wilson) interval for the success rate, none for the rest."""
    values = [s.summary[key] for s in seeds if s.summary is not None]
    if not values:
        return None
    if len(values) > 1:
        m, lo, hi = mean_interval(values)
        return m, max(0.0, lo), min(1.0, hi), "t"
    only = next(s.summary for s in seeds if s.summary is not None)
    if key == "success_rate":
        return values[0], only["ci95_low"], only["ci95_high"], "Wilson"
    return values[0], values[0], values[0], ""


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _count(n: int | None) -> str:
    if n is None:
        return "-"
    return f"{n / 1e6:.2f}M" if n >= 1e6 else f"{n / 1e3:.0f}k" if n >= 1e3 else str(n)


def _duration(s: float | None) -> str:
    if s is None:
        return "-"
    return f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"


def _tag(i: int, s: SeedResult) -> str:
    return f"s{s.seed}" if s.seed is not None else f"run {i + 1}"


def _per_seed(seeds: list[SeedResult], show: Any, keep: Any = lambda s: True) -> str:
    """``s0 X, s1 Y, ...`` of the seeds ``keep`` takes ("-" when none)."""
    return ", ".join(f"{_tag(i, s)} {show(s)}" for i, s in enumerate(seeds) if keep(s)) or "-"


def _summary_pct(key: str) -> Any:
    return lambda s: _pct(s.summary[key]) if s.summary is not None else "not scored"


def _trained(s: SeedResult) -> bool:
    return s.manifest


def _scored(s: SeedResult) -> bool:
    return s.summary is not None


#: Column headers of the table.
HEADER: tuple[str, ...] = (
    "task (row)", "algorithm", "seeds scored", "held-out success, mean [95 % CI]",
    "success per seed", "collision episodes, mean (per seed)", "frames (env steps) per seed",
    "robot steps per seed", "training wall time per seed", "held-out episodes (each seed)",
    "learning curves")


def table_line(group: Group, seeds: list[SeedResult], curves: list[str]) -> str:
    """The table's line of one group (``curves``: Markdown links to its figures)."""
    scored = sum(s.summary is not None for s in seeds)
    success = headline(seeds, "success_rate")
    if success is None:
        head = "no seed scored"
    else:
        m, lo, hi, how = success
        head = (f"**{_pct(m)}** [{100 * lo:.1f}, {100 * hi:.1f}] "
                f"({'Student t' if how == 't' else 'Wilson over episodes, 1 seed'})")
    coll = headline(seeds, "collision_episode_rate")
    cells = [f"{group.label} (`{group.row}`)", group.algorithm.upper(),
             f"{scored}" if scored == len(seeds) else f"{scored} of {len(seeds)}", head,
             _per_seed(seeds, _summary_pct("success_rate")),
             "-" if coll is None else
             f"{_pct(coll[0])} ({_per_seed(seeds, _summary_pct('collision_episode_rate'), _scored)})",
             _per_seed(seeds, lambda s: _count(s.env_steps), _trained),
             _per_seed(seeds, lambda s: _count(s.robot_steps), _trained),
             _per_seed(seeds, lambda s: _duration(s.wall_time_s), _trained),
             f"{group.episodes} (seeds {group.seed}-{group.seed + group.episodes - 1})",
             ", ".join(curves) or "-"]
    return "| " + " | ".join(cells) + " |"


def notes(results: list[tuple[Group, list[SeedResult]]], spec: Path, window: float) -> list[str]:
    """The lines under the table: how it was made, and every run left out or not finished."""
    out = [f"Generated by `cobot analyse rl-table {spec}` from the run directories it lists. "
           "Held-out: `cobot evaluate --weights RUN --tasks ROW --policy learned --episodes N "
           "--seed S` (greedy actor, seeds S..S+N-1, kept in `RUN/heldout_eval/`). 95 % CI: "
           "Student t over the seeds scored (mean +- t(0.975, n - 1) s / sqrt(n), clipped to "
           "[0, 100] %); with one seed "
           "the Wilson interval over its episodes. Every scored seed counts in the mean, a failed "
           "one too. Collision episodes: share of held-out episodes with a robot-robot or "
           "robot-wall collision. Frames: env steps (one step moves every robot); robot steps: "
           "frames x robots. Wall time: training only (the manifest's `wall_time_s`, every leg), "
           "on a shared machine. Learning curves: training episodes (stochastic actor) against "
           f"env steps, smoothed over {window:,.0f} env steps, the mean over the runs with its "
           "Student-t 95 % interval, up to the shortest run.", ""]
    for g, seeds in results:
        if g.env:
            out.append(f"- {g.name}: scored with `--env {' --env '.join(g.env)}`")
        why: dict[str, list[str]] = {}
        for i, s in enumerate(seeds):
            named = f"{_tag(i, s)} (`{s.run}`)"
            if s.problem:
                why.setdefault(f"not scored: {s.problem}", []).append(named)
            if s.training not in (None, "finished"):
                why.setdefault(f"last training leg {s.training} (history.json)", []).append(named)
            if len(s.stages) > 1:
                out.append(f"- {g.name}, {named}: curriculum stages "
                           f"{' -> '.join(f'`{x}`' for x in s.stages)} (`--marl init_from`); its "
                           "frames, robot steps and wall time are the stages' sums, its curve "
                           "the last stage's")
        out += [f"- {g.name}, {', '.join(runs)}: {reason}" for reason, runs in why.items()]
    return out


def draw_curves(group: Group, seeds: list[SeedResult], figures: Path, doc: Path,
                window: float) -> list[str]:
    """The group's learning-curve figures (runs with training episodes of each metric) in
    ``figures``; returns their Markdown links relative to ``doc``."""
    links = []
    for metric in CURVE_METRICS:
        runs = []
        for s in seeds:
            try:
                run_series(s.run, metric, CURVE_X)
            except (OSError, ValueError):
                continue
            runs.append(s.run)
        if not runs:
            continue
        curve = group_curve(f"{group.label} {group.algorithm.upper()}", runs, metric, window,
                            x=CURVE_X)
        path = plot([curve], metric, figures / f"{group.slug}_{metric}.png")
        text = "success" if metric == "success" else "collisions"
        suffix = "" if len(runs) == len(seeds) else f" ({len(runs)} of {len(seeds)} runs)"
        links.append(f"[{text}]({Path(os.path.relpath(path, doc.parent)).as_posix()}){suffix}")
    return links


def replace_block(text: str, block: str, where: str) -> str:
    """``text`` with the lines between :data:`BEGIN` and :data:`END` replaced by ``block``."""
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"{where}: expected one {BEGIN} line and, after it, one {END} line")
    head, rest = text.split(BEGIN)
    tail = rest.split(END)[1]
    return f"{head}{BEGIN}\n{block.strip(chr(10))}\n{END}{tail}"


def build(spec: Path, doc: Path, figures: Path, evaluate: bool = False, workers: int = 1,
          window: float = DEFAULT_WINDOW) -> str:
    """Read (``evaluate``: score first) every run of ``spec``, draw the curves, write the table
    into ``doc``; returns the table block."""
    groups = load_spec(spec)
    text = doc.read_text()
    replace_block(text, "", str(doc))  # the markers checked before any work
    results = [(g, [read_run(r, g, evaluate, workers) for r in g.runs]) for g in groups]
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += [table_line(g, seeds, draw_curves(g, seeds, figures, doc, window))
              for g, seeds in results]
    block = "\n".join([*lines, "", *notes(results, spec, window)]).strip("\n")
    atomic.write_text(doc, replace_block(text, block, str(doc)))
    return block


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Command-line entry."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", nargs="?", type=Path, default=Path("docs/rl_runs.json"),
                   help="the groups (JSON; see above)")
    p.add_argument("--evaluate", action="store_true",
                   help="score on held-out seeds every run without a current evaluation first")
    p.add_argument("--workers", type=positive_int, default=1, help="cobot evaluate --workers")
    p.add_argument("--doc", type=Path, default=Path("docs/rl_results.md"),
                   help=f"the file whose {BEGIN} ... {END} block is rewritten")
    p.add_argument("--figures", type=Path, default=Path("docs/rl_table"),
                   help="folder of the learning-curve figures")
    p.add_argument("--window", type=float, default=DEFAULT_WINDOW,
                   help="smoothing window of the curves (env steps)")
    args = p.parse_args(argv)
    try:
        print(build(args.spec, args.doc, args.figures, args.evaluate, args.workers, args.window))
    except ValueError as exc:
        p.error(str(exc))
    print(f"wrote {args.doc}")


if __name__ == "__main__":
    main()
