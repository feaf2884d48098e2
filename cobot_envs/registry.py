"""One table of tasks -> Gymnasium IDs, PettingZoo constructors and versioned modules.

Nothing heavy is imported here: task modules (and pybullet) load on first use.

* ``cobot_envs.parallel_env("navigation", n_robots=4)``: a PettingZoo ParallelEnv.
* ``cobot_envs.aec_env("navigation")``: the AEC version (``parallel_to_aec``).
* ``gymnasium.make("cobot/Navigation-v0")``: the single-robot Gymnasium env.
* ``from cobot_envs import navigation_v0``: ``navigation_v0.parallel_env(...)``,
  ``navigation_v0.env(...)`` (AEC), ``navigation_v0.raw_env`` (the class).

Everything else that lists tasks derives from :data:`TASKS`: the conformance tests
(``tests/envs/test_conformance.py``, over each spec's ``small_config``) and the rows of
``cobot evaluate`` (each spec's ``eval_rows`` x its scripted variants). A task defined
outside the package joins all of them through :func:`register_task`.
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

Config = tuple[tuple[str, Any], ...]

VERSION = 0


@dataclass(frozen=True)
class TaskSpec:
    """A registered task.

    Attributes:
        name: Short name (``parallel_env(name)``).
        entry_point: ``module:Class`` of the :class:`cobot_envs.tasks.base.Task`.
        gym_id: Gymnasium ID of the single-robot version.
        single_defaults: Config overrides of the single-robot version.
        small_config: The smallest complete scene (conformance tests).
        eval_rows: Rows of ``cobot evaluate``: ``(suffix, config)``; a row is named
            ``<name><suffix>`` (plus ``-<variant>`` for tasks with several scripted variants).
    """

    name: str
    entry_point: str
    gym_id: str
    single_defaults: Config = (("n_robots", 1),)
    small_config: Config = ()
    eval_rows: tuple[tuple[str, Config], ...] = (("", ()),)

    @property
    def class_name(self) -> str:
        """Name of the task's parallel env class, e.g. ``NavigationParallelEnv``."""
        return self.name.capitalize() + "ParallelEnv"


def _spec(name: str, **fields: Any) -> TaskSpec:
    return TaskSpec(name, f"cobot_envs.tasks.{name}:{name.capitalize()}Task",
                    f"cobot/{name.capitalize()}-v{VERSION}", **fields)


#: Every task of the suite, in mission order (then those added by :func:`register_task`).
TASKS: dict[str, TaskSpec] = {s.name: s for s in (
    _spec("navigation", eval_rows=(("-1", (("n_robots", 1),)), ("", (("n_robots", 4),)))),
    _spec("approach"),
    _spec("grasp"),
    _spec("transport", eval_rows=(("", (("n_robots", 2),)),)),
    _spec("placement"),
    _spec("unload", single_defaults=(("n_robots", 1), ("n_loads", 1)),
          small_config=(("n_loads", 1),), eval_rows=(("", (("n_robots", 4), ("n_loads", 3))),)),
)}


def register_task(name: str, entry_point: str, *, gym_id: str | None = None,
                  single_defaults: Config = (("n_robots", 1),), small_config: Config = (),
                  eval_rows: tuple[tuple[str, Config], ...] = (("", ()),)) -> TaskSpec:
    """Add a task to :data:`TASKS`, with its Gymnasium ID and ``cobot_envs.<name>_v0`` module.

    Args:
        name: Short name, lower-case letters, digits and ``_`` (``parallel_env(name)``).
        entry_point: ``module:Class`` of a :class:`cobot_envs.tasks.base.Task` subclass
            (imported on first use).
        gym_id: Gymnasium ID (default ``cobot/<Name>-v0``).
        single_defaults, small_config, eval_rows: See :class:`TaskSpec`.

    Raises:
        ValueError: On a malformed name or entry point, or a name already registered.
    """
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise ValueError(f"task name must be lower-case letters, digits and '_', got {name!r}")
    if name in TASKS:
        raise ValueError(f"task {name!r} is already registered; tasks: {list(TASKS)}")
    if not re.fullmatch(r"[\w.]+:\w+", entry_point):
        raise ValueError(f"entry_point must be 'module:Class', got {entry_point!r}")
    spec = TaskSpec(name, entry_point, gym_id or f"cobot/{name.capitalize()}-v{VERSION}",
                    tuple(single_defaults), tuple(small_config), tuple(eval_rows))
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
    ``cobot_envs.envs.single:CobotEnv``, which builds the task's env through this table."""
    from gymnasium.envs.registration import register, registry

    for spec in TASKS.values():
        if spec.gym_id not in registry:
            register(id=spec.gym_id, entry_point="cobot_envs.envs.single:CobotEnv",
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
