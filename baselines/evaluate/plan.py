"""What ``cobot evaluate`` runs: rows x policies, the learned-weights lookup, episode counts.

A :class:`Entry` is one (row, policy) cell of the table: the env config it
is scored in, a picklable :class:`PolicySpec` that rebuilds the policy in a
worker process, its seeds, and a status (``ok``, ``no weights``,
``weights mismatch: ...``). Learned weights are looked up per row
(``agents/policies/weights/<row>.safetensors``; rows that only differ by
the scripted variant, e.g. ``transport-centralised``, fall back to
``<task>.safetensors``). A learned row's env is the row's config updated by
the manifest's *interface* fields only (the task spec's ``interface``,
:data:`cobot_envs.registry.INTERFACE_FIELDS` by default): rates, action mode and
scales the policy was trained for, never the number of robots, reward weights or
task difficulty, so success means the same for every policy. Cells whose env and
policy are identical to an earlier cell (random on both transport rows, one learned
transport policy) are run once and marked ``same_as``.

Everything per row (config, scripted variant, targets, episode counts, cost hint) is
the task's declaration in its registry entry (:class:`cobot_envs.registry.EvalRow`),
so a task added with :func:`cobot_envs.registry.register_task` brings its own.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from agents.policies.registry import SCRIPTED, SCRIPTED_MODE, make_scripted
from baselines.evaluate.episode import RandomPolicy
from cobot_envs import registry

#: One evaluation row: (row name, task, env config, scripted variant).
Row = tuple[str, str, dict[str, Any], str | None]


def declared_rows() -> dict[str, tuple[Row, registry.EvalRow]]:
    """Every evaluation row by name, with the :class:`cobot_envs.registry.EvalRow` behind it:
    every registered task (:data:`cobot_envs.registry.TASKS`) that has a scripted policy
    (:data:`agents.policies.registry.SCRIPTED`), one row per entry of its spec's
    ``eval_rows`` (named ``<task><suffix>``) and, for a task with several scripted variants,
    per variant (``<task><suffix>-<variant>``; an entry naming a ``variant`` gives that
    one only).

    Raises:
        ValueError: On an entry naming a variant the task's scripted policy lacks, or two
            rows of one name.
    """
    out: dict[str, tuple[Row, registry.EvalRow]] = {}
    for spec in registry.TASKS.values():
        variants = list(SCRIPTED.get(spec.name, ()))
        if not variants:
            continue
        for i, declared in enumerate(spec.eval_rows):
            if declared.variant is not None and declared.variant not in variants:
                raise ValueError(f"task {spec.name!r}: eval_rows[{i}].variant={declared.variant!r} "
                                 f"is no scripted variant of it; variants: {variants}")
            chosen = variants if declared.variant is None else [declared.variant]
            for v in (chosen if len(variants) > 1 else [None]):
                name = spec.name + declared.suffix + (f"-{v}" if v else "")
                if name in out:
                    raise ValueError(f"evaluation row {name!r} is declared twice")
                out[name] = ((name, spec.name, dict(declared.config), v), declared)
    return out


def eval_rows() -> list[Row]:
    """The evaluation rows, in registry order (see :func:`declared_rows`)."""
    return [row for row, _ in declared_rows().values()]


def declaration(row: str) -> registry.EvalRow:
    """The registry's declaration of ``row`` (the defaults of
    :class:`cobot_envs.registry.EvalRow`, no targets, for a name that is no row)."""
    found = declared_rows().get(row)
    return found[1] if found else registry.EvalRow()


def targets(row: str, policy: str) -> tuple[float | None, float | None]:
    """``(success target, largest share of episodes with a robot collision)`` of ``policy``
    on ``row``; None where the row declares none (random never has one)."""
    d = declaration(row)
    if policy == "scripted":
        return d.target, None
    if policy == "learned":
        return d.learned_target, d.learned_collision_episodes
    return None, None


#: The policies of the table, in column order.
POLICIES: tuple[str, ...] = ("scripted", "learned", "random")

#: Default-size episodes of the random policy per row (at most the row's count): its
#: floor is far below the others, 20 episodes bound it well enough (0/20: CI up to 16 %).
RANDOM_EPISODES = 20


@dataclass(frozen=True)
class PolicySpec:
    """A policy that a worker process can rebuild (plain data, picklable).

    Attributes:
        kind: ``scripted``, ``learned`` or ``random``.
        task: The task (scripted policies are per task).
        variant: Scripted variant (``decentralised`` ...), None for the default.
        weights: Path of the ``.safetensors`` file (learned).
        seed: Base seed of the random policy (each episode reseeds from it).
    """

    kind: str
    task: str
    variant: str | None = None
    weights: str | None = None
    seed: int = 0

    def build(self, env: Any) -> Any:
        """The policy object for ``env``."""
        if self.kind == "scripted":
            return make_scripted(self.task, env, self.variant)
        if self.kind == "learned":
            from agents.policies.learned import LearnedPolicy

            agent = env.possible_agents[0]
            return LearnedPolicy(str(self.weights), env.observation_space(agent).shape[0],
                                 env.action_space(agent).shape[0])
        if self.kind == "random":
            return RandomPolicy(self.seed)
        raise ValueError(f"PolicySpec.kind must be one of {POLICIES}, got {self.kind!r}")


@dataclass
class Entry:
    """One (row, policy) cell of the evaluation table."""

    row: str
    task: str
    policy: str
    config: dict[str, Any]
    spec: PolicySpec | None
    seeds: list[int]
    status: str = "ok"
    weights: str | None = None
    same_as: str | None = None
    interface: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        """``row/policy``."""
        return f"{self.row}/{self.policy}"

    @property
    def runnable(self) -> bool:
        """Whether this cell runs its own episodes."""
        return self.status == "ok" and self.same_as is None

    def run_key(self) -> str:
        """Identity of (env config, policy, seeds): equal keys give equal episodes."""
        spec = asdict(self.spec) if self.spec else None
        return json.dumps([self.task, self.config, spec, self.seeds], sort_keys=True)


def interface_of(task: str, config: dict[str, Any]) -> dict[str, Any]:
    """The resolved interface fields of ``task`` under ``config`` (defaults filled in)."""
    resolved = registry.make_task(task, **config).config
    return {k: getattr(resolved, k) for k in registry.TASKS[task].interface}


def interface_label(interface: dict[str, Any]) -> str:
    """Short text of an interface, e.g. ``wrench 60 Hz`` or ``setpoint 10 Hz/tracker 60 Hz``
    (``-`` for none: a cell without usable weights)."""
    if not interface:
        return "-"
    text = f"{interface['action_mode']} {interface['control_hz']} Hz"
    from cobot_envs.envs.actions import ACTION_MODE_CLASSES

    if ACTION_MODE_CLASSES[interface["action_mode"]].tracked:
        tracker = interface["tracker_hz"] or interface["physics_hz"]
        text += f"/tracker {tracker} Hz"
    return text


def weights_candidates(row: str, task: str, variant: str | None) -> list[Path]:
    """Where the learned weights of a row may be, in lookup order."""
    from agents.policies.learned import shipped_weights

    names = [row] + ([task] if variant is not None and task != row else [])
    return [shipped_weights(n) for n in names]


def learned_entry(row: str, task: str, config: dict[str, Any], variant: str | None,
                  seeds: list[int], weights: str | Path | None = None) -> Entry:
    """The learned cell of a row: weights found (the shipped ones, or ``weights`` when given:
    ``cobot evaluate --weights``) and checked, env config with their interface."""
    from agents.policies.learned import LearnedPolicy, WeightsError

    found = [Path(weights)] if weights is not None else \
        [p for p in weights_candidates(row, task, variant) if p.is_file()]
    if not found:
        names = ", ".join(p.name for p in weights_candidates(row, task, variant))
        return Entry(row, task, "learned", dict(config), None, seeds,
                     status=f"no weights ({names})")
    path = found[0]
    entry = Entry(row, task, "learned", dict(config), None, seeds, weights=str(path))
    try:
        manifest = json.loads(path.with_suffix(".json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        entry.status = f"weights mismatch: manifest of {path.name} unreadable ({exc})"
        return entry
    trained = manifest.get("config", {}).get("env_config", {})
    want_n = registry.make_task(task, **config).config.n_robots
    got_n = int(trained.get("n_robots", 1))
    if manifest.get("task") != task or got_n != want_n:
        entry.status = (f"weights mismatch: {path.name} is {manifest.get('task')} with "
                        f"n_robots={got_n}, the row needs {task} with n_robots={want_n}")
        return entry
    interface = registry.TASKS[task].interface
    entry.config = {**config, **{k: trained[k] for k in interface if k in trained}}
    try:
        env = registry.parallel_env(task, **entry.config)
        agent = env.possible_agents[0]
        LearnedPolicy(path, env.observation_space(agent).shape[0], env.action_space(agent).shape[0])
        env.close()
    except (WeightsError, ValueError) as exc:
        entry.status = f"weights mismatch: {exc}"
        return entry
    entry.spec = PolicySpec("learned", task, weights=str(path))
    return entry


def build_plan(rows: list[Row], policies: list[str],
               episodes: dict[str, dict[str, int]], seed: int,
               weights: str | Path | None = None) -> list[Entry]:
    """Every (row, policy) cell, with identical cells marked ``same_as``.

    ``episodes[row][policy]`` is the number of seeds (``seed, seed + 1, ...``); ``weights``
    replaces the shipped learned weights of every row.
    """
    entries: list[Entry] = []
    for name, task, config, variant in rows:
        default = {**config, "action_mode": SCRIPTED_MODE[task]}
        for policy in [p for p in POLICIES if p in policies]:
            seeds = list(range(seed, seed + episodes[name][policy]))
            if policy == "scripted":
                e = Entry(name, task, policy, default, PolicySpec("scripted", task, variant), seeds)
            elif policy == "random":
                e = Entry(name, task, policy, default, PolicySpec("random", task, seed=seed), seeds)
            else:
                e = learned_entry(name, task, config, variant, seeds, weights)
            if e.status == "ok":
                e.interface = interface_of(task, e.config)
            entries.append(e)
    first: dict[str, str] = {}
    for e in entries:
        if e.status != "ok":
            continue
        k = e.run_key()
        if k in first:
            e.same_as = first[k]
        else:
            first[k] = e.row
    return entries


def episodes_per_row(rows: list[Row], quick: bool,
                     episodes: int | None) -> dict[str, dict[str, int]]:
    """Episodes per row and policy: ``--episodes`` for all, else each row's declared
    ``quick_episodes`` or ``episodes`` (random at most :data:`RANDOM_EPISODES`)."""
    if episodes is not None and episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    out = {}
    for r in rows:
        d = declaration(r[0])
        if episodes is not None:
            n = dict.fromkeys(POLICIES, episodes)
        elif quick:
            n = dict.fromkeys(POLICIES, d.quick_episodes)
        else:
            n = {**dict.fromkeys(POLICIES, d.episodes), "random": min(d.episodes, RANDOM_EPISODES)}
        out[r[0]] = n
    return out


def rows_for(tasks: list[str] | None) -> list[Row]:
    """The rows selected by task or row names (all by default)."""
    every = eval_rows()
    if not tasks:
        return every
    out = [r for r in every if r[0] in tasks or r[1] in tasks]
    unknown = set(tasks) - {r[0] for r in every} - {r[1] for r in every}
    if unknown:
        raise ValueError(f"unknown task/row {sorted(unknown)}; rows: {[r[0] for r in every]}")
    return out
