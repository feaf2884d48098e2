"""One table of tasks -> Gymnasium IDs, PettingZoo constructors and versioned modules.

Nothing heavy is imported here: task modules (and pybullet) load on first use.

* ``cobot_envs.parallel_env("navigation", n_robots=4)``: a PettingZoo ParallelEnv.
* ``cobot_envs.aec_env("navigation")``: the AEC version (``parallel_to_aec``).
* ``gymnasium.make("cobot/Navigation-v0")``: the single-robot Gymnasium env.
* ``from cobot_envs import navigation_v0``: ``navigation_v0.parallel_env(...)``,
  ``navigation_v0.env(...)`` (AEC), ``navigation_v0.raw_env`` (the class).
"""

from __future__ import annotations

import importlib
import sys
import types
from dataclasses import dataclass
from typing import Any

VERSION = 0


@dataclass(frozen=True)
class TaskSpec:
    """A registered task.

    Attributes:
        name: Short name (``parallel_env(name)``).
        entry_point: ``module:Class`` of the :class:`cobot_envs.tasks.base.Task`.
        gym_id: Gymnasium ID of the single-robot version.
        single_defaults: Config overrides of the single-robot version.
    """

    name: str
    entry_point: str
    gym_id: str
    single_defaults: tuple[tuple[str, Any], ...] = (("n_robots", 1),)

    @property
    def class_name(self) -> str:
        """Name of the task's parallel env class, e.g. ``NavigationParallelEnv``."""
        return self.name.capitalize() + "ParallelEnv"


def _spec(name: str, single: tuple[tuple[str, Any], ...] = (("n_robots", 1),)) -> TaskSpec:
    return TaskSpec(name, f"cobot_envs.tasks.{name}:{name.capitalize()}Task",
                    f"cobot/{name.capitalize()}-v{VERSION}", single)


#: Every task of the suite, in mission order.
TASKS: dict[str, TaskSpec] = {s.name: s for s in (
    _spec("navigation"),
    _spec("approach"),
    _spec("grasp"),
    _spec("transport"),
    _spec("placement"),
    _spec("unload", (("n_robots", 1), ("n_loads", 1))),
)}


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
    """The one-level subclass of CobotParallelEnv carrying the task's docstring."""
    spec = _lookup(task)
    if task not in _ENV_CLASSES:
        from cobot_envs.envs.parallel import CobotParallelEnv

        doc = task_class(task).__doc__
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


def single_env(task: str, render_mode: str | None = None, **config: Any) -> Any:
    """The single-robot Gymnasium env (same as ``gymnasium.make(TASKS[task].gym_id)``)."""
    from cobot_envs.envs.single import CobotEnv

    return CobotEnv(task, render_mode=render_mode, **config)


def register_gymnasium() -> None:
    """Register every single-robot ID (idempotent)."""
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
