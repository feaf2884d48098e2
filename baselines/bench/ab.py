"""A/B of two checkouts in one run: env-steps/s of the same rows, interleaved.

``python -m baselines.bench.ab --old PATH --new PATH [--rounds 5] [--steps 2400] [--clock cpu]
[--rows transport-1,unload-4]``, or ``--pool FILE [FILE ...]``: the rows of earlier runs' outputs pooled,
each with the 95 % bootstrap interval of its median paired ratio.

Each checkout gets one long-lived worker process (its own ``cobot_envs`` on
``sys.path``, one thread); the driver asks both for the same row in turn
(order alternating by round), so machine load hits both sides alike. A row
is a whole-episode loop through the public API only (``parallel_env``,
``reset``, random actions, ``step``; resets included), so any two versions
of the package can be compared. Reports the median rate of each side and the
median of the paired new/old ratios. ``--clock cpu`` times each measurement by
the worker's own CPU time (``time.process_time``) instead of the wall clock: on a
shared machine the wall clock also counts the time the worker waited for a core,
which other tenants' load decides, while the CPU time is the work the code did.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROWS: tuple[tuple[str, int], ...] = (
    ("navigation", 1), ("navigation", 4), ("navigation", 16), ("approach", 1), ("grasp", 1),
    ("transport", 1), ("transport", 4), ("placement", 1), ("unload", 1), ("unload", 4))


def rate(task: str, n_robots: int, steps: int, seed: int, clock: str = "wall") -> float:
    """Env-steps/s of ``steps`` random-action steps (resets included) of one env, by the
    ``wall`` clock or the process's ``cpu`` time."""
    import numpy as np

    import cobot_envs

    extra: dict[str, Any] = {"n_loads": 1} if task == "unload" else {}
    env = cobot_envs.parallel_env(task, n_robots=n_robots, **extra)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    timer = time.process_time if clock == "cpu" else time.perf_counter
    t0 = timer()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
    dt = timer() - t0
    env.close()
    return steps / dt


def pool(paths: list[Path], resamples: int = 4000, seed: int = 0) -> str:
    """A markdown table of the paired new/old ratios of the runs whose printed outputs are at
    ``paths`` (their JSON line of raw rates), pooled by row: count, median and the 95 %
    percentile-bootstrap interval of the median (``resamples``, seeded)."""
    import random

    ratios: dict[str, list[float]] = {}
    for path in paths:
        lines = [ln for ln in path.read_text().splitlines() if ln.startswith("{")]
        if not lines:
            raise ValueError(f"--pool {path}: no JSON line of raw rates (an ab run's output?)")
        for row, sides in json.loads(lines[-1]).items():
            ratios.setdefault(row, []).extend(b / a for a, b in zip(sides["old"], sides["new"]))
    rng = random.Random(seed)
    out = ["| row | paired ratios | median new/old | 95 % CI |", "|---|---:|---:|---|"]
    for row, rs in [*ratios.items(), ("all rows", [r for v in ratios.values() for r in v])]:
        boots = sorted(statistics.median(rng.choices(rs, k=len(rs))) for _ in range(resamples))
        lo, hi = boots[int(0.025 * resamples)], boots[int(0.975 * resamples) - 1]
        out.append(f"| {row} | {len(rs)} | {statistics.median(rs):.3f} | [{lo:.3f}, {hi:.3f}] |")
    return "\n".join(out)


def _worker() -> None:
    for line in sys.stdin:
        task, n, steps, seed, clock = json.loads(line)
        print(json.dumps(rate(task, n, steps, seed, clock)), flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the A/B and print a markdown table and the raw rates (JSON)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--old", type=Path, help="checkout A (e.g. a git worktree)")
    p.add_argument("--new", type=Path, help="checkout B")
    p.add_argument("--pool", type=Path, nargs="+",
                   help="pool the outputs of earlier runs instead of measuring")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=2400, help="env steps per measurement")
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="time each measurement by the wall clock or the worker's CPU time")
    p.add_argument("--rows", default="",
                   help="comma-separated TASK-N rows to measure (default: all of ROWS)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        _worker()
        return 0
    if args.pool:
        print(pool(args.pool))
        return 0
    if args.old is None or args.new is None:
        p.error("--old and --new are required (or --pool FILE ...)")
    rows = ROWS
    if args.rows:
        known = {f"{t}-{n}": (t, n) for t, n in ROWS}
        bad = [r for r in args.rows.split(",") if r not in known]
        if bad:
            p.error(f"--rows: unknown {bad}; choose from {sorted(known)}")
        rows = tuple(known[r] for r in args.rows.split(","))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": ""}
    me = Path(__file__).resolve()
    procs = {}
    for side, tree in (("old", args.old), ("new", args.new)):
        code = (f"import sys; sys.path.insert(0, {str(tree.resolve())!r}); import runpy; "
                f"sys.argv = ['ab', '--old', '.', '--new', '.', '--worker']; "
                f"runpy.run_path({str(me)!r}, run_name='__main__')")
        procs[side] = subprocess.Popen([sys.executable, "-c", code], cwd=tree, stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                       env=env)

    def ask(side: str, *job: Any) -> float:
        proc = procs[side]
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(json.dumps(job) + "\n")
        proc.stdin.flush()
        return float(json.loads(proc.stdout.readline()))

    res: dict[tuple[str, int], dict[str, list[float]]] = {r: {"old": [], "new": []} for r in rows}
    for r in rows:  # warm-up: imports and compiled caches
        ask("old", *r, 300, 0, args.clock)
        ask("new", *r, 300, 0, args.clock)
    for k in range(args.rounds):
        for r in rows:
            for side in (("old", "new") if k % 2 == 0 else ("new", "old")):
                res[r][side].append(ask(side, *r, args.steps, 100 + k, args.clock))
    for proc in procs.values():
        proc.kill()
    print(f"clock: {args.clock}; {args.rounds} rounds of {args.steps} steps per row and side")
    print("| row | old env-steps/s (median) | new (median) | new/old (median of paired ratios) |")
    print("|---|---:|---:|---:|")
    for r in rows:
        old, new = res[r]["old"], res[r]["new"]
        ratio = statistics.median(b / a for a, b in zip(old, new))
        print(f"| {r[0]}, {r[1]} | {statistics.median(old):,.0f} | {statistics.median(new):,.0f} "
              f"| {ratio:.3f} |")
    print(json.dumps({f"{t}-{n}": v for (t, n), v in res.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
