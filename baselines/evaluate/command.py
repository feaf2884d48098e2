"""``cobot evaluate``: every row x {scripted, learned, random} on fixed seeds.

    cobot evaluate                                   # full size, out/evaluate (~15 min, 2 cores)
    cobot evaluate --quick --out /tmp/eval           # CI size: 3 episodes a row, tiny videos
    cobot evaluate --policy scripted --tasks transport --episodes 20 --out DIR
    cobot evaluate --policy learned random --tasks navigation-1 --no-videos
    cobot evaluate --quick --record mcap rerun       # also the traced episodes as bags / .rrd

Prints one table and writes to ``--out`` (default ``out/evaluate``):
``evaluation.json`` (summaries and every episode), ``evaluation.md``,
``evaluation.csv``, bar charts per metric, learning curves of the shipped
weights, one trajectory plot and one GIF per task (``videos/``: the overview of one seeded
scripted episode, the whole episode as a time lapse; ``--record`` adds that episode, and
the learned one, as ROS 2 bags / Rerun files in ``recordings/``), and ``cells/``:
every finished chunk of episodes and traced episode, stored as it finishes
(:mod:`baselines.evaluate.store`), so that ``cobot evaluate --resume OUT`` after a kill
runs only what is missing and prints the same tables. Columns:
success rate with its Wilson 95 % interval (for ``unload`` the rate of loads
stowed, over all loads), time to success, minimum robot separation,
collisions (contact onsets: robot-robot, robot-wall, load-wall ...) per
episode, share of episodes with a robot collision (robot-robot or
robot-wall), peak contact impulse, energy (rotor power proxy). Success for
``navigation`` also needs zero robot collisions. Learned policies are the
shipped weights (:mod:`baselines.evaluate.plan`: lookup per row, env interface
from the manifest); the random policy and the scripted one act in the
default (wrench) interface. Any object with SB3's ``predict`` can be scored
through :func:`evaluate_policy`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from baselines.common.args import (
    Parser,
    field_values,
    non_negative_int,
    positive_int,
    seed_int,
)
from baselines.common.args import command_line as args_command_line
from baselines.evaluate.episode import EpisodeResult, RandomPolicy, run_episode
from baselines.evaluate.plan import (
    POLICIES,
    build_plan,
    episodes_per_row,
    eval_rows,
    rows_for,
)
from baselines.evaluate.report import (
    COLUMNS,
    collect_cells,
    markdown,
    summarise,
    wilson_interval,
    write_outputs,
)
from baselines.evaluate.runner import VideoSpec, episode_jobs, execute, trace_jobs
from baselines.evaluate.store import CellStore
from baselines.train.records import platform_info

#: Output folder of ``cobot evaluate`` when ``--out`` is not given.
DEFAULT_OUT = "out/evaluate"

__all__ = ["COLUMNS", "EpisodeResult", "RandomPolicy", "eval_rows",
           "evaluate_policy", "markdown", "rows_for", "run_episode", "scripted_factory",
           "summarise", "wilson_interval", "write_outputs"]


def _episodes(task: str, make_policy: Callable[[Any], Any], seeds: list[int],
              config: dict[str, Any], name: str, progress: bool) -> list[EpisodeResult]:
    from cobot_envs import registry

    env = registry.parallel_env(task, **config)
    policy = make_policy(env)
    results = []
    for seed in seeds:
        results.append(run_episode(env, policy, seed, task))
        if progress:
            r = results[-1]
            print(f"  {name} seed {seed}: "
                  f"{'ok' if r.success else 'FAIL ' + (r.failure or r.truncation)} "
                  f"t={r.time:.1f}s", flush=True)
    env.close()
    return results


def _worker(args: tuple[Any, ...]) -> list[EpisodeResult]:
    task, variant, seeds, config, name, progress = args
    return _episodes(task, scripted_factory(task, variant) if variant != "<random>"
                     else (lambda env: RandomPolicy(0)), seeds, config, name, progress)


def evaluate_policy(task: str, make_policy: Callable[[Any], Any], episodes: int = 100,
                    seed: int = 0, config: dict[str, Any] | None = None,
                    name: str | None = None, progress: bool = False, workers: int = 1,
                    variant: str | None = None) -> dict[str, Any]:
    """Score ``make_policy(env)`` on ``task`` over seeds ``seed .. seed + episodes - 1``.

    Every episode is seeded on its own (``env.reset(seed=s)``, policy reset), so the
    result does not depend on ``workers``; with ``workers > 1`` the seeds are split
    over processes, each rebuilding the scripted policy ``variant`` (``make_policy``
    is then not used: it may not pickle).

    Returns:
        ``{"summary": row dict, "episodes": [EpisodeResult dicts], "config": config}``.
    """
    config = dict(config or {})
    name = name or task
    seeds = list(range(seed, seed + episodes))
    t0 = time.perf_counter()
    if workers <= 1:
        results = _episodes(task, make_policy, seeds, config, name, progress)
    else:
        import multiprocessing as mp

        chunks = [seeds[k::workers] for k in range(workers) if seeds[k::workers]]
        with mp.get_context("spawn").Pool(len(chunks)) as pool:
            parts = pool.map(_worker, [(task, variant, c, config, name, progress)
                                       for c in chunks])
        results = sorted((r for p in parts for r in p), key=lambda r: r.seed)
    summary = summarise(name, task, results)
    summary["wall_seconds"] = time.perf_counter() - t0
    return {"summary": summary, "episodes": [r.__dict__ for r in results], "config": config}


def scripted_factory(task: str, variant: str | None) -> Callable[[Any], Any]:
    """``env -> scripted policy`` of a task."""
    from agents.policies.registry import make_scripted

    return lambda env: make_scripted(task, env, variant)


def command_line(args: argparse.Namespace) -> str:
    """The ``cobot evaluate`` command that reproduces ``args`` (defaults left out: the parser's,
    :func:`baselines.common.args.command_line`; the output-only ``--verbose`` and
    ``--no-progress`` too, and ``--resume``: a resumed run records the command of the
    uninterrupted one)."""
    parser = Parser(prog="cobot evaluate")
    add_arguments(parser)
    return args_command_line(parser, args, parser.prog, leave_out=("verbose", "no_progress", "resume"))


def record_spec(formats: list[str] | None, out: Path) -> dict[str, Any] | None:
    """What ``--record [FORMAT ...]`` asks of the traced episodes (None: not given; no
    format: ``mcap``), the formats' packages checked now."""
    if formats is None:
        return None
    from baselines.record.formats import require_formats

    chosen = list(dict.fromkeys(formats or ["mcap"]))
    require_formats("cobot evaluate --record", chosen)
    return {"formats": chosen, "dir": str(out / "recordings")}


def env_overrides(items: list[str] | None) -> dict[str, Any]:
    """``--env FIELD=VALUE`` items; ``n_robots`` is refused (rows fix it: ``--tasks``)."""
    out = field_values(items)
    if "n_robots" in out:
        raise ValueError("--env n_robots: the rows fix the robot count; pick rows with --tasks")
    return out


def resume_folder(args: argparse.Namespace) -> None:
    """``--resume OUT`` names the output folder (``--out``, if also given, must agree)."""
    if args.resume:
        if args.out != DEFAULT_OUT and Path(args.out) != Path(args.resume):
            raise ValueError(f"--resume {args.resume} and --out {args.out} name different folders")
        args.out = args.resume


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the table, write the files and figures; 0 unless a cell failed."""
    from agents.policies.learned import WEIGHTS_DIR
    from baselines.evaluate.figures import write_media

    t0 = time.perf_counter()
    resume_folder(args)
    rows = rows_for(args.tasks)
    weights = None
    if args.weights:
        from baselines.evaluate.weights import resolve_weights, rows_for_weights

        weights = resolve_weights(args.weights)
        rows = rows_for_weights(weights, rows, eval_rows())
    policies = list(dict.fromkeys(args.policy or POLICIES))
    episodes = episodes_per_row(rows, args.quick, args.episodes)
    entries = build_plan(rows, policies, episodes, args.seed, weights)
    overrides = env_overrides(args.env)
    if overrides:
        from cobot_envs import registry

        for e in entries:  # --env: the same task change in every cell (interface fields kept)
            e.config.update(overrides)
            registry.make_task(e.task, **e.config)  # a bad field: ValueError naming it, now
    workers = args.workers if args.workers and args.workers > 0 else (os.cpu_count() or 1)
    video = None if args.no_videos else (VideoSpec(480, 270, 5.0, 15) if args.quick
                                         else VideoSpec(640, 360, 5.0, 60))
    out = Path(args.out)
    record = record_spec(args.record, out)
    jobs = episode_jobs(entries, workers)
    if not (args.no_figures and video is None and record is None):
        traced = trace_jobs(entries, args.seed, video)
        for job in traced if record else ():
            job["record"] = record
        jobs += traced
    out.mkdir(parents=True, exist_ok=True)
    # every finished job is stored at once; --resume takes the stored ones (store.py)
    store = CellStore(out, args.resume is not None)
    jobs, reused = store.split(jobs)
    outputs = reused + execute(jobs, workers, progress=not args.no_progress, verbose=args.verbose,
                               on_done=store.record)
    cells, traces, trace_errors = collect_cells(entries, outputs)
    notes = [("videos skipped (--no-videos)" if video is None else
              f"videos: scripted policy, one seeded episode per task, the station from outside, "
              f"{video.width}x{video.height} GIF at {video.fps:g} fps, at most {video.max_frames} "
              "frames evenly spaced over the whole episode (its speed-up, simulated seconds per "
              "second of video, in evaluation.json)"),
             "random and scripted act in the default interface; learned in its manifest's",
             *([f"learned: {weights} (--weights)"] if weights else []),
             *([f"every cell's env config changed by --env {overrides}"] if overrides else []),
             "episodes with collision: share of episodes with a robot-robot or robot-wall "
             "collision onset"] + [f"trace failed: {e}" for e in trace_errors]
    if args.resume is not None:
        print(f"--resume: {store.reused_episodes} stored episodes and {store.reused_traces} traces "
              f"reused from {store.dir}", file=sys.stderr)
    recordings = sorted(str(Path(p).relative_to(out)) for t in traces for p in t.recordings)
    if record is not None:
        notes.append(f"recordings ({', '.join(record['formats'])}, --record): the traced "
                     f"episodes, {len(recordings)} files in recordings/")
    payload = {"command": command_line(args), "seed": args.seed, "quick": bool(args.quick),
               "policies": policies, "episodes": episodes, "workers": workers, "results": cells,
               "figures": [], "videos": {}, "recordings": recordings, "notes": notes,
               "wall_seconds": time.perf_counter() - t0, "cpu_count": os.cpu_count(),
               "platform": platform_info()}
    write_outputs(out, payload)  # the tables first: a figure failure must not lose them
    weights = sorted({Path(e.weights) for e in entries if e.weights}) or \
        sorted(WEIGHTS_DIR.glob("*.safetensors"))
    media_ok = True
    try:
        payload["figures"], payload["videos"] = write_media(
            out, cells, traces, weights, not args.no_figures, video.fps if video else None)
    except Exception as exc:  # noqa: BLE001 - reported in the outputs and the exit status
        media_ok = False
        notes.append(f"figures/videos failed: {type(exc).__name__}: {exc}")
    figures, videos = payload["figures"], payload["videos"]
    payload["wall_seconds"] = time.perf_counter() - t0
    write_outputs(out, payload)
    print(markdown([c["summary"] for c in cells]))
    for n in notes:
        print(f"- {n}")
    print(f"wrote {out}/evaluation.{{md,csv,json}}, {len(figures)} figures, {len(videos)} videos "
          f"in {payload['wall_seconds']:.0f} s ({workers} workers)")
    failed = any(c["summary"]["status"].startswith("error") for c in cells)
    return 1 if failed or not media_ok else 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``cobot evaluate``'s arguments (in the order :func:`command_line` writes them)."""
    p.add_argument("--quick", action="store_true",
                   help="CI size: 3 episodes a row (unload 1), tiny videos")
    p.add_argument("--weights", default=None, metavar="PATH",
                   help="score these learned weights instead of the shipped ones: a .safetensors "
                        "file (its .json manifest beside it) or a `cobot train` run directory")
    p.add_argument("--policy", nargs="+", choices=list(POLICIES), default=None,
                   help="policies to score (default: all three)")
    p.add_argument("--tasks", nargs="*", default=None, help="rows or tasks (default: all)")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="episodes per row and policy (default: 50 a row, unload 20; "
                        "random at most 20)")
    p.add_argument("--seed", type=seed_int, default=0, help="first episode seed")
    p.add_argument("--workers", type=non_negative_int, default=0,
                   help="worker processes (0: one per CPU core)")
    p.add_argument("--out", default=DEFAULT_OUT, help="output folder")
    p.add_argument("--env", action="append", metavar="FIELD=VALUE",
                   help="task config change applied to every scored cell (not n_robots), e.g. "
                        "finish_at_goal=true; recorded in the report")
    p.add_argument("--no-videos", action="store_true", help="skip the GIFs")
    p.add_argument("--record", nargs="*", default=None, choices=["mcap", "rerun"], metavar="FORMAT",
                   help="also record the traced episodes (one per task and policy, the GIFs' "
                        "seed) into OUT/recordings/: mcap (ROS 2 bag, default) and/or rerun")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--verbose", action="store_true", help="print every episode")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--resume", nargs="?", const="", default=None, metavar="OUT",
                   help="reuse the episodes that an earlier (killed) run into OUT (default: "
                        "--out) stored in OUT/cells (same row, policy, weights digest, env "
                        "config and seed) and run only the rest; the tables equal an "
                        "uninterrupted run's")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot evaluate``."""
    p = sub.add_parser("evaluate", help="score scripted, learned and random policies on every task")
    add_arguments(p)
    p.set_defaults(func=run)
