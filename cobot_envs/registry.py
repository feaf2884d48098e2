"""One table of tasks -> Gymnasium IDs, PettingZoo constructors and versioned modules.

Nothing heavy is imported here: task modules (and pybullet) load on first use.

* ``cobot_envs.parallel_env("navigation", n_robots=4)``: a PettingZoo ParallelEnv.
* ``cobot_envs.aec_env("navigation")``: the AEC version (``parallel_to_aec``).
* ``gymnasium.make("cobot/Navigation-v0")``: the single-robot Gymnasium env;
  ``gymnasium.make_vec("cobot/Navigation-v0", num_envs=8)``: K of them as one batched
  ``VectorEnv`` (:class:`cobot_envs.envs.vector.CobotVectorEnv`).
* ``from cobot_envs import navigation_v0``: ``navigation_v0.parallel_env(...)``,
  ``navigation_v0.env(...)`` (AEC), ``navigation_v0.raw_env`` (the class).

Everything else that lists tasks derives from :data:`TASKS`: the conformance tests
(``tests/envs/test_conformance.py``, over each spec's ``small_config``) and the rows of
``cobot evaluate`` (each spec's ``eval_rows``: :class:`EvalRow`, with the row's targets,
episode counts and cost hint, x its scripted variants; the spec's ``interface``). A task
defined outside the package joins all of them through :func:`register_task`.
The single-robot Gymnasium class is :class:`cobot_envs.envs.single.CobotEnv` (it reads
this table; this module names it only as a Gymnasium entry-point string).
"""

from __future__ import annotations

import importlib
import re
import sys
import types
from dataclasses import dataclass
from typing import Any

from cobot_envs.validation import check_positive, check_range

Config = tuple[tuple[str, Any], ...]

VERSION = 0

#: Env config fields (of :class:`cobot_envs.tasks.base.TaskConfig`) that make a policy's I/O
#: interface: rates, action mode and scales. A learned policy brings them from its manifest
#: into the env it is scored in (never the robot count, reward weights or difficulty).
INTERFACE_FIELDS: tuple[str, ...] = ("action_mode", "control_hz", "physics_hz", "tracker_hz",
                                     "setpoint_position_scale", "setpoint_angle_scale",
                                     "velocity_scale", "rate_scale", "k_neighbors")

#: The interface fields every task's ``interface`` holds (the action mode and its rates).
REQUIRED_INTERFACE: tuple[str, ...] = INTERFACE_FIELDS[:4]


@dataclass(frozen=True)
class EvalRow:
    """One row of ``cobot evaluate`` that a task declares (plain data; scored by ``baselines``).

    Attributes:
        suffix: Appended to the task name: ``""`` or ``-<word>`` (``navigation-1``).
        config: The row's env config, ``((field, value), ...)``.
        variant: The scripted variant the row scores; None: each variant of the task's
            scripted policy (the row is named ``<name><suffix>-<variant>`` when there are
            several).
        target: Acceptance target of the scripted policy (success fraction); None: none.
        learned_target: Target of the learned policy (success fraction); None: none.
        learned_collision_episodes: Largest share of the learned policy's episodes with a
            robot collision that meets its target (None: not judged; needs ``learned_target``).
        episodes: Default-size episodes per policy (``--episodes`` overrides every row).
        quick_episodes: ``--quick`` episodes per policy.
        cost_hint: Rough seconds per scripted episode on a 2-core machine (only the order in
            which the evaluator schedules its jobs: longest first).
    """

    suffix: str = ""
    config: Config = ()
    variant: str | None = None
    target: float | None = None
    learned_target: float | None = None
    learned_collision_episodes: float | None = None
    episodes: int = 50
    quick_episodes: int = 3
    cost_hint: float = 1.0

    def check(self, where: str) -> None:
        """Raise a ``ValueError`` naming ``<where>.<field>`` on a malformed field."""
        if not isinstance(self.suffix, str) or not re.fullmatch(r"(-[a-z0-9_]+)*", self.suffix):
            raise ValueError(f"{where}.suffix must be '' or '-<lower-case word>', got {self.suffix!r}")
        pairs = self.config if isinstance(self.config, tuple) else None
        if pairs is None or not all(isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str)
                                    for p in pairs):
            raise ValueError(f"{where}.config must be a tuple of (field, value) pairs, "
                             f"got {self.config!r}")
        if len({k for k, _ in pairs}) != len(pairs):
            raise ValueError(f"{where}.config names a field twice: {self.config!r}")
        if self.variant is not None and not (isinstance(self.variant, str)
                                             and re.fullmatch(r"[a-z][a-z0-9_]*", self.variant)):
            raise ValueError(f"{where}.variant must be None or a lower-case name, got {self.variant!r}")
        for f in ("target", "learned_target", "learned_collision_episodes"):
            if getattr(self, f) is not None:
                check_range(f"{where}.{f}", getattr(self, f), 0.0, 1.0)
        if self.learned_collision_episodes is not None and self.learned_target is None:
            raise ValueError(f"{where}.learned_collision_episodes needs a learned_target, got "
                             f"learned_collision_episodes={self.learned_collision_episodes!r} "
                             "and learned_target=None")
        for f in ("episodes", "quick_episodes"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{where}.{f} must be an integer >= 1, got {v!r}")
        check_positive(f"{where}.cost_hint", self.cost_hint)


@dataclass(frozen=True)
class TaskSpec:
    """A registered task.

    Attributes:
        name: Short name (``parallel_env(name)``).
        entry_point: ``module:Class`` of the :class:`cobot_envs.tasks.base.Task`.
        gym_id: Gymnasium ID of the single-robot version.
        single_defaults: Config overrides of the single-robot version.
        small_config: The smallest complete scene (conformance tests).
        eval_rows: Rows of ``cobot evaluate`` (:class:`EvalRow`); a row is named
            ``<name><suffix>`` (plus ``-<variant>`` for tasks with several scripted variants).
        interface: The config fields a learned policy brings from its manifest
            (:data:`INTERFACE_FIELDS` by default; always :data:`REQUIRED_INTERFACE`).

    Raises:
        ValueError: On a malformed row or interface, naming the task and the field.
    """

    name: str
    entry_point: str
    gym_id: str
    single_defaults: Config = (("n_robots", 1),)
    small_config: Config = ()
    eval_rows: tuple[EvalRow, ...] = (EvalRow(),)
    interface: tuple[str, ...] = INTERFACE_FIELDS

    def __post_init__(self) -> None:
        where = f"task {self.name!r}"
        if not isinstance(self.eval_rows, tuple):
            raise ValueError(f"{where}: eval_rows must be a tuple of EvalRow, got {self.eval_rows!r}")
        for i, row in enumerate(self.eval_rows):
            if not isinstance(row, EvalRow):
                raise ValueError(f"{where}: eval_rows[{i}] must be a cobot_envs.registry.EvalRow, "
                                 f"got {row!r}")
            row.check(f"{where}: eval_rows[{i}]")
        keys = [(r.suffix, r.variant) for r in self.eval_rows]
        if len(set(keys)) != len(keys):
            raise ValueError(f"{where}: eval_rows repeat a (suffix, variant): {keys}")
        if not (isinstance(self.interface, tuple) and all(
                isinstance(f, str) and f.isidentifier() for f in self.interface)):
            raise ValueError(f"{where}: interface must be a tuple of config field names, "
                             f"got {self.interface!r}")
        missing = [f for f in REQUIRED_INTERFACE if f not in self.interface]
        if missing or len(set(self.interface)) != len(self.interface):
            raise ValueError(f"{where}: interface must name each field once and hold "
                             f"{REQUIRED_INTERFACE}, got {self.interface!r}")

    @property
    def class_name(self) -> str:
        """Name of the task's parallel env class, e.g. ``NavigationParallelEnv``."""
        return self.name.capitalize() + "ParallelEnv"


def _spec(name: str, **fields: Any) -> TaskSpec:
    return TaskSpec(name, f"cobot_envs.tasks.{name}:{name.capitalize()}Task",
                    f"cobot/{name.capitalize()}-v{VERSION}", **fields)


#: Every task of the suite, in mission order (then those added by :func:`register_task`),
#: with its rows of ``cobot evaluate``: the scripted targets (95 % a row, unload 90 %), the
#: learned targets where a learned policy is expected to meet one, and the cost hints.
TASKS: dict[str, TaskSpec] = {s.name: s for s in (
    _spec("navigation", eval_rows=(
        EvalRow("-1", (("n_robots", 1),), target=0.95, learned_target=0.95, cost_hint=0.2),
        EvalRow("", (("n_robots", 4),), target=0.95, learned_target=0.80,
                learned_collision_episodes=0.05, cost_hint=1.3)),
          # the opt-in observation block is part of a navigation policy's inputs
          interface=INTERFACE_FIELDS + ("course_features", "course_horizon")),
    _spec("approach", eval_rows=(EvalRow(target=0.95, learned_target=0.80, cost_hint=1.5),)),
    _spec("grasp", eval_rows=(EvalRow(target=0.95, cost_hint=0.6),)),
    _spec("transport", eval_rows=(
        EvalRow(config=(("n_robots", 2),), variant="centralised", target=0.95, cost_hint=3.5),
        EvalRow(config=(("n_robots", 2),), variant="decentralised", target=0.95, cost_hint=5.0))),
    _spec("placement", eval_rows=(EvalRow(target=0.95, cost_hint=1.6),)),
    _spec("unload", single_defaults=(("n_robots", 1), ("n_loads", 1)),
          small_config=(("n_loads", 1),),
          eval_rows=(EvalRow(config=(("n_robots", 4), ("n_loads", 3)), target=0.90, episodes=20,
                             quick_episodes=1, cost_hint=18.0),)),
)}


def register_task(name: str, entry_point: str, *, gym_id: str | None = None,
                  single_defaults: Config = (("n_robots", 1),), small_config: Config = (),
                  eval_rows: tuple[EvalRow, ...] = (EvalRow(),),
                  interface: tuple[str, ...] = INTERFACE_FIELDS) -> TaskSpec:
    """Add a task to :data:`TASKS`, with its Gymnasium ID and ``cobot_envs.<name>_v0`` module.

    Args:
        name: Short name, lower-case letters, digits and ``_`` (``parallel_env(name)``).
        entry_point: ``module:Class`` of a :class:`cobot_envs.tasks.base.Task` subclass
            (imported on first use).
        gym_id: Gymnasium ID (default ``cobot/<Name>-v0``).
        single_defaults, small_config, eval_rows, interface: See :class:`TaskSpec` and
            :class:`EvalRow`.

    Raises:
        ValueError: On a malformed name, entry point, evaluation row or interface (naming
            the field), or a name already registered.
    """
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise ValueError(f"task name must be lower-case letters, digits and '_', got {name!r}")
    if name in TASKS:
        raise ValueError(f"task {name!r} is already registered; tasks: {list(TASKS)}")
    if not re.fullmatch(r"[\w.]+:\w+", entry_point):
        raise ValueError(f"entry_point must be 'module:Class', got {entry_point!r}")
    spec = TaskSpec(name, entry_point, gym_id or f"cobot/{name.capitalize()}-v{VERSION}",
                    tuple(single_defaults), tuple(small_config), tuple(eval_rows), tuple(interface))
    TASKS[name] = spec
    register_gymnasium()
    versioned_module(name)
    return spec


def _lookup(task: str) -> TaskSpec:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; registered tasks: {list(TASKS)}")
    return TASKS[task]


def task_class(task: str) -> type:
    """The Task class of a registered task (imports its module)."""
    module, cls = _lookup(task).entry_point.split(":")
    return getattr(importlib.import_module(module), cls)  # type: ignore[no-any-return]


def make_task(task: str, **config: Any) -> Any:
    """A task instance with a validated config (unknown fields raise naming the valid ones)."""
    cls = task_class(task)
    return cls(cls.config_class.from_kwargs(**config))


_ENV_CLASSES: dict[str, type] = {}


def env_class(task: str) -> type:
    """The one-level subclass of CobotParallelEnv carrying the task's docstring, its space
    sections generated (:func:`cobot_envs.envs.docs.env_docstring`)."""
    spec = _lookup(task)
    if task not in _ENV_CLASSES:
        from cobot_envs.envs.docs import env_docstring
        from cobot_envs.envs.parallel import CobotParallelEnv

        doc = env_docstring(task_class(task))
        cls = type(spec.class_name, (CobotParallelEnv,),
                   {"__doc__": doc, "__module__": __name__, "task_name": task})
        _ENV_CLASSES[task] = cls
    return _ENV_CLASSES[task]


def __getattr__(name: str) -> type:  # pickling finds the per-task classes here
    for spec in TASKS.values():
        if spec.class_name == name:
            return env_class(spec.name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def parallel_env(task: str, render_mode: str | None = None, **config: Any) -> Any:
    """A PettingZoo ParallelEnv of ``task`` with the given config fields."""
    return env_class(task)(make_task(task, **config), render_mode=render_mode)


def aec_env(task: str, render_mode: str | None = None, **config: Any) -> Any:
    """The AEC version of :func:`parallel_env` (``pettingzoo.utils.parallel_to_aec``)."""
    from pettingzoo.utils import parallel_to_aec

    return parallel_to_aec(parallel_env(task, render_mode=render_mode, **config))


def register_gymnasium() -> None:
    """Register every single-robot ID (idempotent): entry point
    ``cobot_envs.envs.single:CobotEnv`` and vector entry point
    ``cobot_envs.envs.vector:CobotVectorEnv`` (``gymnasium.make_vec``), which build the task's
    envs through this table."""
    from gymnasium.envs.registration import register, registry

    for spec in TASKS.values():
        if spec.gym_id not in registry:
            register(id=spec.gym_id, entry_point="cobot_envs.envs.single:CobotEnv",
                     vector_entry_point="cobot_envs.envs.vector:CobotVectorEnv",
                     kwargs={"task": spec.name})


def versioned_module(task: str) -> types.ModuleType:
    """``cobot_envs.<task>_v0``: ``parallel_env``, ``env`` and ``raw_env`` (PettingZoo style)."""
    _lookup(task)
    name = f"cobot_envs.{task}_v{VERSION}"
    if name in sys.modules:
        return sys.modules[name]
    mod = types.ModuleType(name, f"PettingZoo-style module of the {task!r} task.")

    def parallel(render_mode: str | None = None, **config: Any) -> Any:
        return parallel_env(task, render_mode=render_mode, **config)

    def aec(render_mode: str | None = None, **config: Any) -> Any:
        return aec_env(task, render_mode=render_mode, **config)

    parallel.__doc__ = f"ParallelEnv of the {task!r} task; see ``raw_env.__doc__``."
    aec.__doc__ = f"AEC env of the {task!r} task (parallel_to_aec)."
    mod.parallel_env = parallel  # type: ignore[attr-defined]
    mod.env = aec  # type: ignore[attr-defined]
    mod.__getattr__ = lambda attr: (env_class(task) if attr == "raw_env"  # type: ignore[attr-defined]
                                    else _missing(name, attr))
    sys.modules[name] = mod
    return mod


def _missing(module: str, attr: str) -> Any:
    raise AttributeError(f"module {module!r} has no attribute {attr!r}")
