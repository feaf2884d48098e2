"""Held-out learning curves: every checkpoint of a ``cobot train`` run scored by ``cobot evaluate``.

``python -m baselines.analysis.heldout RUN [RUN ...] --row navigation --episodes 100 --seed 20000
[--env finish_at_goal=true] [--steps 200000 400000]`` exports each SB3 checkpoint of each
run (``checkpoints/model_<steps>_steps.zip`` and its normaliser, read without unpickling:
:mod:`baselines.train.checkpoints`) as a run directory ``RUN/heldout/<steps>/`` holding
``policy.safetensors`` + ``policy.json`` (the run's config, ``timesteps`` = ``robot_steps`` =
the checkpoint, and its ``env_steps``),
scores it with ``cobot evaluate --weights`` on the given seeds (greedy actions, the row's
success rule: for navigation, no robot-robot collision) and appends a row to
``RUN/heldout.csv``: ``timesteps, success, ci95_low, ci95_high, collision_episodes,
time_to_goal, energy, episodes, seed`` (each row added by an atomic rewrite of the file:
:func:`cobot_envs.atomic.append_csv_row`). A checkpoint already in the CSV with the same
``--episodes``, ``--seed`` and ``--env`` is skipped. ``python -m baselines.analysis.curves --source
heldout`` draws the mean over seeds of these curves with a Student-t interval.

Training-episode curves (``progress.csv``) show stochastic actions on the training seeds;
this is the curve a MARL benchmark reports: the greedy policy on seeds it never saw.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from baselines.common.args import positive_int, seed_int
from baselines.common.seeds import HELDOUT_SEED
from cobot_envs import atomic

#: The per-checkpoint figures of ``heldout.csv`` that a curve can plot.
HELDOUT_METRICS: tuple[str, ...] = ("success", "collision_episodes", "time_to_goal", "energy")
#: Columns of ``heldout.csv``.
HELDOUT_COLUMNS: tuple[str, ...] = ("timesteps", "success", "ci95_low", "ci95_high",
                                    *HELDOUT_METRICS[1:], "episodes", "seed", "env")


def checkpoint_steps(run: Path) -> list[int]:
    """The step counts of ``run``'s SB3 checkpoints, ascending (ValueError if none)."""
    steps = sorted({int(m.group(1)) for p in (run / "checkpoints").glob("model_*_steps.zip")
                    if (m := re.fullmatch(r"model_(\d+)_steps", p.stem))})
    if not steps:
        raise ValueError(f"{run}: no checkpoints/model_<steps>_steps.zip (an SB3 `cobot train` run)")
    return steps


def export_checkpoint(run: Path, steps: int) -> Path:
    """``run``'s checkpoint at ``steps`` as the run directory ``run/heldout/<steps>`` (weights +
    manifest that ``cobot evaluate --weights`` reads); returns that directory."""
    from agents.policies.learned import export_sb3
    from baselines.train.checkpoints import load_normaliser, load_parameters
    from baselines.train.config import TrainConfig
    from baselines.train.records import step_counts
    from baselines.train.sb3 import build_model, make_vec_env

    config = json.loads((run / "config.json").read_text())
    cfg = TrainConfig(**{**config, "n_envs": 1})
    out = run / "heldout" / str(steps)
    venv = load_normaliser(make_vec_env(cfg, n_envs=1), run / "checkpoints" / f"vecnormalize_{steps}_steps")
    try:
        model = build_model(cfg, venv, out)
        load_parameters(model, run / "checkpoints" / f"model_{steps}_steps.zip", steps)
        manifest: dict[str, Any] = {"task": cfg.task, "algo": cfg.algo, "backend": "sb3",
                                    "config": config, "seed": cfg.seed,
                                    **step_counts(steps, steps // cfg.n_robots),
                                    "checkpoint_of": str(run), **checkpoint_record(run, steps)}
        export_sb3(model, out / "policy.safetensors", manifest, vec_normalize=venv)
    finally:
        venv.close()
    return out


def checkpoint_record(run: Path, steps: int) -> dict[str, Any]:
    """What ``run`` says of its checkpoint at ``steps``: ``wall_time_s``, the training wall
    time of the last ``progress.csv`` row at or before ``steps``, and ``command``, the
    ``history.json`` leg that reached ``steps`` (a finished leg; absent while it runs), so
    that a run warm-started from the export (``--init-from``) records where it came from."""
    from baselines.train.records import read_progress

    out: dict[str, Any] = {}
    if (run / "progress.csv").is_file():
        cols = read_progress(run)
        walls = cols["wall_seconds"][(cols["robot_steps"] <= steps) & ~np.isnan(cols["wall_seconds"])]
        if len(walls):
            out["wall_time_s"] = float(walls[-1])
    history = run / "history.json"
    if history.is_file():
        legs = [leg for leg in json.loads(history.read_text())
                if leg["from_timesteps"] < steps <= leg["to_timesteps"]]
        if legs:
            out["command"] = legs[0]["command"]
    return out


def _done(path: Path) -> set[tuple[int, int, int, str]]:
    if not path.exists():
        return set()
    with open(path, newline="") as f:
        return {(int(r["timesteps"]), int(r["episodes"]), int(r["seed"]), r["env"])
                for r in csv.DictReader(f)}


def learned_cell(evaluation: Path, row: str) -> dict[str, Any] | None:
    """The learned cell (``{"summary", "episodes", "config"}``) of ``row`` in a ``cobot
    evaluate`` output file ``evaluation`` (None when it has none)."""
    cells = [c for c in json.loads(Path(evaluation).read_text())["results"]
             if c["summary"].get("row") == row and c["summary"].get("policy") == "learned"]
    return cells[0] if cells else None


def evaluate_learned(weights: Path, row: str, episodes: int, seed: int, env: list[str],
                     workers: int, out: Path) -> dict[str, Any]:
    """``cobot evaluate --weights WEIGHTS --tasks ROW --policy learned`` on the seeds ``seed ..
    seed + episodes - 1`` (greedy actions; ``env``: ``--env`` items) into ``out`` (no videos or
    figures); returns the learned cell of ``row`` (RuntimeError when the evaluation failed)."""
    from baselines.cli import main as cobot

    argv = ["evaluate", "--weights", str(weights), "--tasks", row, "--policy", "learned",
            "--episodes", str(episodes), "--seed", str(seed), "--workers", str(workers),
            "--no-videos", "--no-figures", "--no-progress", "--out", str(out)]
    for item in env:
        argv += ["--env", item]
    if cobot(argv) != 0:
        raise RuntimeError(f"cobot {' '.join(argv)} failed")
    cell = learned_cell(out / "evaluation.json", row)
    if cell is None:
        raise RuntimeError(f"cobot {' '.join(argv)}: {out}/evaluation.json has no learned {row!r} cell")
    return cell


def score(run: Path, row: str, episodes: int, seed: int, env: list[str],
          steps: list[int] | None = None, workers: int = 1) -> list[dict[str, Any]]:
    """Score ``run``'s checkpoints (all, or ``steps``) on ``row``; returns the new CSV rows."""
    from baselines.evaluate.plan import eval_rows

    rows_known = [r[0] for r in eval_rows()]
    if row not in rows_known:
        raise ValueError(f"--row {row!r} is not an evaluator row; rows are {rows_known}")
    available = checkpoint_steps(run)
    missing = sorted(set(steps or []) - set(available))
    if missing:
        raise ValueError(f"{run}: no checkpoint at {missing}; it has {available}")
    path = run / "heldout.csv"
    env_key = " ".join(env)
    done = _done(path)
    rows = []
    for s in steps or available:
        if (s, episodes, seed, env_key) in done:
            continue
        weights = export_checkpoint(run, s)
        summary = evaluate_learned(weights, row, episodes, seed, env, workers,
                                   weights / f"eval_{seed}_{episodes}")["summary"]
        rows.append({"timesteps": s, "success": summary["success_rate"],
                     "ci95_low": summary["ci95_low"], "ci95_high": summary["ci95_high"],
                     "collision_episodes": summary.get("collision_episode_rate", ""),
                     "time_to_goal": summary.get("time_to_goal_mean", ""),
                     "energy": summary.get("energy_mean", ""), "episodes": episodes,
                     "seed": seed, "env": env_key})
        atomic.append_csv_row(path, [rows[-1][c] for c in HELDOUT_COLUMNS], header=HELDOUT_COLUMNS)
    return rows


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Command-line entry."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--row", required=True, help="the evaluator row to score, e.g. navigation")
    p.add_argument("--episodes", type=positive_int, default=100)
    p.add_argument("--seed", type=seed_int, default=HELDOUT_SEED, help="first held-out seed")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=VALUE",
                   help="task change for every scored episode (as cobot evaluate --env)")
    p.add_argument("--steps", type=positive_int, nargs="*", help="only these checkpoints")
    p.add_argument("--workers", type=positive_int, default=1)
    args = p.parse_args(argv)
    for run in args.runs:
        try:
            new = score(run, args.row, args.episodes, args.seed, args.env, args.steps, args.workers)
        except ValueError as exc:
            p.error(str(exc))
        for r in new:
            print(f"{run} {r['timesteps']}: success {r['success']:.1%} "
                  f"[{r['ci95_low']:.1%}, {r['ci95_high']:.1%}], collision episodes "
                  f"{r['collision_episodes']}")


if __name__ == "__main__":
    main()
