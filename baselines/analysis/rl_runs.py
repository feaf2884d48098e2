"""The runs of ``cobot analyse rl-table`` (:mod:`baselines.analysis.rl_table`): its spec, and what
each run directory holds (training facts, held-out evaluation), scored on demand.

The spec (default ``docs/rl_runs.json``) lists the groups, one per table row: ``{"groups":
[{"label": "navigation, 4 robots", "row": "navigation", "algorithm": "mappo", "runs":
["runs/X_s0", "runs/X_s1", "runs/X_s2"]}, ...]}`` (run paths relative to the current folder: run
it from the repository root; an ``"about"`` string may say what the file is). Optional per group:
``episodes`` (held-out episodes of each run; default and minimum :func:`min_episodes`: 200 for
navigation rows, 100 for the others), ``seed`` (the first held-out seed, default 20000; the
seeds stay in the held-out band, below 50000: :mod:`baselines.common.seeds`) and ``env``
(``["FIELD=VALUE", ...]``, ``cobot evaluate --env`` changes of the scored task). Every run's
manifest must name the row's task and the group's algorithm (a ValueError names the group).

Held-out score of a run: ``cobot evaluate --weights RUN --tasks ROW --policy learned --episodes
N --seed S [--env ...]`` (:func:`baselines.analysis.heldout.evaluate_learned`: greedy actor,
seeds S .. S+N-1), its output kept in ``RUN/heldout_eval/<row>_seed<S>_<N>ep/`` beside
``scored_weights.json`` (the SHA-256 of the ``policy.safetensors`` scored, its steps, the
``--env`` items). :func:`read_run` with ``evaluate`` runs it for a run that has none, or whose
weights changed since (a run trained on); without, such a run is returned unscored, with why.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.analysis.heldout import evaluate_learned, learned_cell
from baselines.common.args import field_values
from baselines.common.seeds import DEMONSTRATION_SEED, HELDOUT_SEED
from cobot_envs import atomic

#: Fields of the spec and of each of its groups (the required ones first).
SPEC_FIELDS: tuple[str, ...] = ("groups", "about")
GROUP_FIELDS: tuple[str, ...] = ("label", "row", "algorithm", "runs", "episodes", "seed", "env")
#: Held-out episodes of each run, default and minimum, by task (:data:`OTHER_EPISODES` for the rest).
MIN_EPISODES: dict[str, int] = {"navigation": 200}
OTHER_EPISODES = 100
#: Folder of a run's held-out evaluations, and the file that says which weights one scored.
EVAL_DIR, SCORED = "heldout_eval", "scored_weights.json"


def min_episodes(task: str) -> int:
    """The fewest held-out episodes (and the default) of a run of ``task``."""
    return MIN_EPISODES.get(task, OTHER_EPISODES)


@dataclass(frozen=True)
class Group:
    """One table row: the runs (seeds) of one algorithm on one evaluator row."""

    label: str
    row: str
    task: str
    algorithm: str
    runs: tuple[Path, ...]
    episodes: int
    seed: int
    env: tuple[str, ...]

    @property
    def name(self) -> str:
        """``label / ALGORITHM``, as the table and messages name the group."""
        return f"{self.label} / {self.algorithm.upper()}"

    @property
    def slug(self) -> str:
        """The group's file-name stem (its figures)."""
        return re.sub(r"[^a-z0-9]+", "_", f"{self.label} {self.algorithm}".lower()).strip("_")


@dataclass(frozen=True)
class SeedResult:
    """One run of a group: its training facts and, when scored, its held-out summary.

    Attributes:
        run: The run directory.
        manifest: Whether its ``manifest.json`` was read (the facts below come from it).
        seed: The manifest's training seed (None without a manifest).
        env_steps, robot_steps, wall_time_s: The manifest's (None without one), with those of
            every curriculum stage it started from (:func:`stage_chain`) added.
        stages: The runs it took, first stage first (itself alone when it started from
            scratch).
        training: Status of the run's last leg (``history.json``; None without one).
        summary: The learned cell's summary of the held-out evaluation (None: not scored).
        problem: Why the run was not scored ("" when it was).
    """

    run: Path
    manifest: bool = False
    seed: int | None = None
    env_steps: int | None = None
    robot_steps: int | None = None
    wall_time_s: float | None = None
    training: str | None = None
    summary: dict[str, Any] | None = None
    problem: str = ""
    stages: tuple[str, ...] = ()


def _group(i: int, raw: Any, rows: dict[str, str], where: str) -> Group:
    at = f"{where} groups[{i}]"
    if not isinstance(raw, dict):
        raise ValueError(f"{at}: expected an object with the fields {list(GROUP_FIELDS[:4])}")
    label = raw.get("label")
    if isinstance(label, str) and label:
        at += f" ({label!r})"
    unknown = sorted(set(raw) - set(GROUP_FIELDS))
    if unknown:
        raise ValueError(f"{at}: unknown field(s) {unknown}; the fields are {list(GROUP_FIELDS)}")
    for key in ("label", "row", "algorithm"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise ValueError(f"{at}.{key}: expected a non-empty string, got {raw.get(key)!r}")
    if raw["row"] not in rows:
        raise ValueError(f"{at}.row: {raw['row']!r} is not an evaluator row; rows are {list(rows)}")
    runs = raw.get("runs")
    if not isinstance(runs, list) or not runs or not all(isinstance(r, str) and r for r in runs):
        raise ValueError(f"{at}.runs: expected a non-empty list of run directories, got {runs!r}")
    if len(set(runs)) != len(runs):
        raise ValueError(f"{at}.runs: a run is listed twice: {runs}")
    task = rows[raw["row"]]
    episodes, seed = raw.get("episodes", min_episodes(task)), raw.get("seed", HELDOUT_SEED)
    for key, value in (("episodes", episodes), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"{at}.{key}: expected an integer, got {value!r}")
    if episodes < min_episodes(task):
        raise ValueError(f"{at}.episodes: {episodes} is too few for a {task} row; at least "
                         f"{min_episodes(task)}")
    if not HELDOUT_SEED <= seed or seed + episodes > DEMONSTRATION_SEED:
        raise ValueError(f"{at}.seed: seeds {seed}..{seed + episodes - 1} leave the held-out band "
                         f"{HELDOUT_SEED}..{DEMONSTRATION_SEED - 1}")
    env = raw.get("env", [])
    if not isinstance(env, list) or not all(isinstance(e, str) for e in env):
        raise ValueError(f"{at}.env: expected a list of FIELD=VALUE strings, got {env!r}")
    if "n_robots" in field_values(env, flag=f"{at}.env"):
        raise ValueError(f"{at}.env: n_robots is fixed by the row; pick another row")
    return Group(raw["label"], raw["row"], task, raw["algorithm"].lower(),
                 tuple(Path(r) for r in runs), episodes, seed, tuple(env))


def load_spec(path: Path) -> list[Group]:
    """The groups of the spec file ``path`` (ValueError naming the group and field at fault)."""
    from baselines.evaluate.plan import eval_rows

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable spec ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("groups"), list) or not data["groups"]:
        raise ValueError(f'{path}: expected {{"groups": [GROUP, ...]}} with at least one group')
    unknown = sorted(set(data) - set(SPEC_FIELDS))
    if unknown:
        raise ValueError(f"{path}: unknown field(s) {unknown}; the fields are {list(SPEC_FIELDS)}")
    rows = {r[0]: r[1] for r in eval_rows()}
    groups = [_group(i, g, rows, str(path)) for i, g in enumerate(data["groups"])]
    seen: dict[str, str] = {}
    for g in groups:
        if g.slug in seen:
            raise ValueError(f"{path}: groups {seen[g.slug]!r} and {g.name!r} have the same label "
                             f"and algorithm")
        seen[g.slug] = g.name
    return groups


def eval_folder(run: Path, group: Group) -> Path:
    """Where ``run``'s held-out evaluation for ``group`` is kept."""
    return run / EVAL_DIR / f"{group.row}_seed{group.seed}_{group.episodes}ep"


def cached_cell(run: Path, group: Group, digest: str) -> tuple[dict[str, Any] | None, str]:
    """``(learned cell, "")`` of the kept evaluation of ``run`` when it scored the weights of
    SHA-256 ``digest`` on ``group``'s seeds and task; else ``(None, why not)``."""
    folder = eval_folder(run, group)
    if not (folder / "evaluation.json").is_file():
        return None, "not evaluated (cobot analyse rl-table --evaluate)"
    try:
        scored = json.loads((folder / SCORED).read_text())
    except (OSError, json.JSONDecodeError):
        return None, f"{folder / SCORED} missing or unreadable (rerun with --evaluate)"
    if scored.get("weights_sha256") != digest:
        return None, (f"the evaluation scored the weights of {scored.get('env_steps')} env steps; "
                      f"policy.safetensors changed since (rerun with --evaluate)")
    if scored.get("env") != list(group.env):
        return None, f"evaluated with --env {scored.get('env')}, the spec says {list(group.env)}"
    cell = learned_cell(folder / "evaluation.json", group.row)
    if cell is None or cell["summary"].get("status") != "ok":
        return None, f"{folder}/evaluation.json holds no scored learned {group.row!r} cell"
    seeds = sorted(int(e["seed"]) for e in cell["episodes"])
    if seeds != list(range(group.seed, group.seed + group.episodes)):
        return None, (f"{folder}/evaluation.json holds {len(seeds)} episodes, not seeds "
                      f"{group.seed}..{group.seed + group.episodes - 1}")
    return cell, ""


def score_run(run: Path, group: Group, digest: str, workers: int) -> None:
    """Evaluate ``run`` on ``group``'s held-out seeds and keep the result in the run."""
    folder = eval_folder(run, group)
    policy = json.loads((run / "policy.json").read_text())
    evaluate_learned(run, group.row, group.episodes, group.seed, list(group.env), workers, folder)
    atomic.write_json(folder / SCORED, {"weights_sha256": digest, "env": list(group.env),
                                        "env_steps": policy.get("env_steps"),
                                        "robot_steps": policy.get("robot_steps")}, indent=1)


def stage_chain(manifest: dict[str, Any]) -> list[tuple[str, int, int, float]]:
    """The curriculum stages a run started from (``cobot train --marl init_from=RUN``: the
    manifest's ``init_from``), first stage first: each source's path, and its env steps,
    robot steps and training wall time up to the checkpoint the next stage started from
    (its ``history.json`` legs that began before that checkpoint). ValueError naming the
    source when it is missing or does not reach that checkpoint."""
    from baselines.train.legs import read_legs

    chain: list[tuple[str, int, int, float]] = []
    seen: set[str] = set()
    init = manifest.get("init_from")
    while init:
        source, frames = str(init["run"]), int(init["frames"])
        if source in seen:
            raise ValueError(f"curriculum stages loop through {source}")
        seen.add(source)
        try:
            mine = json.loads((Path(source) / "manifest.json").read_text())
        except (OSError, json.JSONDecodeError):
            raise ValueError(f"stage source {source}: no readable manifest.json") from None
        robots = int(mine["robot_steps"]) // max(int(mine["env_steps"]), 1)
        legs = [leg for leg in read_legs(Path(source)) if leg["from_timesteps"] < frames * robots]
        if not legs or legs[-1]["to_timesteps"] < frames * robots:
            raise ValueError(f"stage source {source}: its legs do not reach the checkpoint at "
                             f"{frames} env steps that the next stage started from")
        chain.insert(0, (source, frames, frames * robots, sum(leg["wall_time_s"] for leg in legs)))
        init = mine.get("init_from")
    return chain


def read_run(run: Path, group: Group, evaluate: bool = False, workers: int = 1) -> SeedResult:
    """``run``'s facts and held-out summary (``evaluate``: scored first when it has none)."""
    from baselines.evaluate.store import weights_digest
    from baselines.train.legs import read_legs

    if not run.is_dir():
        return SeedResult(run, problem="no run directory")
    try:
        manifest = json.loads((run / "manifest.json").read_text())
    except (OSError, json.JSONDecodeError):
        return SeedResult(run, problem="no readable manifest.json (no checkpoint written)")
    task, algo = manifest.get("task"), str(manifest.get("algo", "")).lower()
    if (task, algo) != (group.task, group.algorithm):
        raise ValueError(f"group {group.name!r}: {run}/manifest.json is a {task} {algo} run, the "
                         f"group wants {group.task} {group.algorithm}")
    legs = read_legs(run)
    facts = {"manifest": True, "seed": manifest.get("seed"), "env_steps": manifest.get("env_steps"),
             "robot_steps": manifest.get("robot_steps"), "wall_time_s": manifest.get("wall_time_s"),
             "training": legs[-1].get("status") if legs else None, "stages": (str(run),)}
    try:
        chain = stage_chain(manifest)
    except ValueError as e:
        return SeedResult(run, **facts, problem=str(e))
    if chain and None not in (facts["env_steps"], facts["robot_steps"], facts["wall_time_s"]):
        facts["env_steps"] += sum(c[1] for c in chain)
        facts["robot_steps"] += sum(c[2] for c in chain)
        facts["wall_time_s"] = round(facts["wall_time_s"] + sum(c[3] for c in chain), 1)
        facts["stages"] = (*(c[0] for c in chain), str(run))
    missing = [f for f in ("policy.safetensors", "policy.json") if not (run / f).is_file()]
    if missing:
        return SeedResult(run, **facts, problem=f"no {' or '.join(missing)}")
    digest = weights_digest(run / "policy.safetensors")
    cell, problem = cached_cell(run, group, digest)
    if cell is None and evaluate:
        score_run(run, group, digest, workers)
        cell, problem = cached_cell(run, group, digest)
    return SeedResult(run, **facts, summary=cell["summary"] if cell else None, problem=problem)
