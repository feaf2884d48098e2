"""What a ``cobot train`` run records: the platform, the learning curve, the run's legs.

* :func:`platform_info`: CPU model, core count, OS, Python and package versions, the
  thread settings (in every manifest, instead of a fixed machine name).
* ``progress.csv``, one schema for every backend (:data:`PROGRESS_COLUMNS`), written by
  :class:`ProgressLog` and read by :func:`read_progress` (which also reads earlier runs'
  files); :func:`progress_callback` is SB3's writer: a tqdm bar, a row per PPO update /
  logging interval (also when no episode ended in it: episodes are 2,400 steps at 60 Hz)
  and periodic checkpoints.
* :func:`step_counts`: the robot- and env-step keys of every manifest.

Every file is written atomically (:mod:`cobot_envs.atomic`: a kill leaves it whole, with or
without the last row); the run's legs (``history.json``) are :mod:`baselines.train.legs`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from cobot_envs import atomic

#: Packages whose versions go into manifests (those that change a rollout or a fit).
PACKAGES: tuple[str, ...] = ("numpy", "scipy", "numba", "pybullet", "gymnasium", "pettingzoo",
                             "torch", "stable-baselines3", "safetensors", "casadi")

#: The step columns of ``progress.csv``: robot steps (a step of each robot counts; the unit of
#: ``--timesteps``) and env steps (a step of one env moves all its robots).
STEP_COLUMNS: tuple[str, ...] = ("robot_steps", "env_steps")
#: Training-episode columns: means over the robot episodes that ended since the previous row
#: (empty when none did): return, length (steps), the team's ``success``, ``arrived`` (the
#: robot reached its goal; under per-robot termination the team's success is False for a robot
#: that finished while another was still flying) and ``collision_episodes`` (share with a
#: robot collision).
EPISODE_COLUMNS: tuple[str, ...] = ("return", "length", "success", "arrived", "collision_episodes")
#: Columns of ``progress.csv``, the same for every backend: one row per PPO update (SB3),
#: collected batch (BenchMARL) or training iteration (RLlib); ``episodes``: robot episodes
#: ended since the previous row; ``step_reward``: mean raw reward per robot step since then.
#: A backend leaves empty what it does not measure.
PROGRESS_COLUMNS: tuple[str, ...] = (*STEP_COLUMNS, "wall_seconds", "episodes", *EPISODE_COLUMNS,
                                     "step_reward")
#: Column names of earlier runs' files -> today's (SB3 wrote ``timesteps``; BenchMARL
#: ``frames``, env episodes, ``success_rate`` ...).
LEGACY_COLUMNS: dict[str, str] = {"timesteps": "robot_steps", "frames": "env_steps",
                                  "success_rate": "success", "mean_step_reward": "step_reward",
                                  "collision_episode_rate": "collision_episodes"}
#: The columns, by position, of the first SB3 progress files (no header row).
HEADERLESS_COLUMNS: tuple[str, ...] = ("robot_steps", "return", "length", "success")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "processor\t: arm")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def platform_info() -> dict[str, Any]:
    """The machine and software a run used (JSON-ready)."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    threads = {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                          "MKL_NUM_THREADS", "OPENBLAS_CORETYPE") if k in os.environ}
    return {"cpu": _cpu_model(), "cpu_count": os.cpu_count(), "usable_cores": affinity,
            "machine": platform.machine(), "os": platform.platform(),
            "python": platform.python_version(), "packages": versions, "thread_env": threads}


def step_counts(robot_steps: int, env_steps: int) -> dict[str, int]:
    """The step keys of every ``cobot train`` manifest (``timesteps``: robot steps, the key the
    shipped manifests have)."""
    return {"timesteps": int(robot_steps), "robot_steps": int(robot_steps),
            "env_steps": int(env_steps)}


def _cell(name: str, value: Any) -> str:
    """A ``progress.csv`` cell: counts as integers, wall seconds to 0.1 s, the rest to 6 digits."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if name in (*STEP_COLUMNS, "episodes"):
        return str(int(round(value)))
    return f"{float(value):.1f}" if name == "wall_seconds" else f"{float(value):.6g}"


class ProgressLog:
    """``RUN/progress.csv`` of any backend: the header :data:`PROGRESS_COLUMNS` once, then one
    row per :meth:`append`. A file of an earlier run in the old columns (a ``--resume``) is
    rewritten in today's first (:func:`read_progress`, ``robots`` per env)."""

    def __init__(self, run: Path, robots: int) -> None:
        self.path = Path(run) / "progress.csv"
        if self.path.is_file() and self.path.stat().st_size:
            with self.path.open(newline="") as fh:
                header = next(csv.reader(fh), [])
            if tuple(header) != PROGRESS_COLUMNS:
                cols = read_progress(self.path, robots)
                rows = [{k: cols[k][i] for k in PROGRESS_COLUMNS}
                        for i in range(len(cols["robot_steps"]))]
                self._write("w", rows)
        else:
            self._write("w", [])

    def _write(self, mode: str, rows: list[dict[str, Any]]) -> None:
        """``w``: the header and ``rows``; ``a``: ``rows`` added. Both rewrite the file
        atomically, so a kill leaves it with or without the new rows, never torn."""
        cells = [[_cell(k, r.get(k)) for k in PROGRESS_COLUMNS] for r in rows]
        if mode == "w":
            buf = io.StringIO()
            csv.writer(buf).writerows([list(PROGRESS_COLUMNS), *cells])
            atomic.write_text(self.path, buf.getvalue())
        else:
            for row in cells:
                atomic.append_csv_row(self.path, row, header=PROGRESS_COLUMNS)

    def append(self, row: dict[str, Any]) -> None:
        """One row; keys outside :data:`PROGRESS_COLUMNS` raise, missing ones stay empty."""
        unknown = set(row) - set(PROGRESS_COLUMNS)
        if unknown:
            raise ValueError(f"progress.csv has no column(s) {sorted(unknown)}; columns: "
                             f"{PROGRESS_COLUMNS}")
        self._write("a", [row])


def _robots_beside(file: Path) -> int | None:
    """``n_robots`` of the manifest next to a progress file (``X_progress.csv``: ``X.json``; a
    run's ``progress.csv``: its ``manifest.json`` or ``policy.json``), None without one."""
    stem = file.name.removesuffix("_progress.csv")
    names = [f"{stem}.json"] if stem != file.name else ["manifest.json", "policy.json"]
    for name in names:
        try:
            manifest = json.loads((file.parent / name).read_text())
            return int(manifest["config"]["env_config"]["n_robots"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return None


def read_progress(path: Path | str, robots: int | None = None) -> dict[str, np.ndarray]:
    """Every column of :data:`PROGRESS_COLUMNS` of a run directory's (or a file's) progress
    CSV, as float arrays (NaN where a row has no value).

    Earlier runs' files are read too: SB3 (``timesteps, return, length, success, episodes,
    step_reward, wall_seconds[, arrived]``), BenchMARL (``frames, wall_seconds, episodes,
    success_rate, collision_episode_rate, mean_step_reward``: env steps and env episodes) and
    the first SB3 files without a header (:data:`HEADERLESS_COLUMNS`). Their missing step
    column, and BenchMARL's robot episodes, come from ``robots`` per env (default: the
    ``n_robots`` of the manifest beside the file; without one they stay NaN).
    """
    file = Path(path) / "progress.csv" if Path(path).is_dir() else Path(path)
    with file.open(newline="") as fh:
        lines = [line for line in csv.reader(fh) if line]
    try:
        float(lines[0][0])
    except (IndexError, ValueError):  # a header row (or an empty file)
        header = [LEGACY_COLUMNS.get(k, k) for k in lines[0]] if lines else list(PROGRESS_COLUMNS)
        body = lines[1:]
    else:
        header, body = list(HEADERLESS_COLUMNS), lines
    unknown = [k for k in header if k not in PROGRESS_COLUMNS]
    if unknown:
        raise ValueError(f"{file}: column(s) {unknown} are not progress columns "
                         f"{PROGRESS_COLUMNS}")
    cols = {k: np.full(len(body), np.nan) for k in PROGRESS_COLUMNS}
    for i, line in enumerate(body):
        for k, cell in zip(header, line, strict=True):
            cols[k][i] = float(cell) if cell != "" else np.nan
    if not set(STEP_COLUMNS) <= set(header):
        robots = robots or _robots_beside(file)
        if robots:
            if "robot_steps" in header:
                cols["env_steps"] = cols["robot_steps"] / robots
            else:  # an earlier BenchMARL file: env steps, env episodes
                cols["robot_steps"] = cols["env_steps"] * robots
                cols["episodes"] = cols["episodes"] * robots
    return cols


def progress_callback(task: str, run: Path, total: int, start: int, checkpoint_every: int,
                      log_every: int, save: Any, robots: int = 1) -> Any:
    """SB3 callback: tqdm bar, ``progress.csv`` rows and checkpoints every ``checkpoint_every``.

    Args:
        task: Shown on the bar.
        run: Run directory (``progress.csv``: :class:`ProgressLog`).
        total: Robot steps of the whole run (the bar's total); ``start``: steps already done.
        checkpoint_every: Robot steps between ``save(model, run)`` calls.
        log_every: Least robot steps between two rows (PPO: one rollout; SAC: the same count).
        save: ``save(model, run)`` writes a checkpoint.
        robots: Robots per env (SB3 counts robot steps; env steps are those / robots).
    """
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        """tqdm bar, learning curve CSV and periodic checkpoints."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=start, desc=f"train {task}", unit="step")
            self.last = self.logged = self.num_timesteps
            self.next_ckpt = (self.num_timesteps // checkpoint_every + 1) * checkpoint_every
            self.log = ProgressLog(run, robots)
            # per ended robot episode: the values of EPISODE_COLUMNS
            self.episodes: list[tuple[float, ...]] = []
            self.reward_sum, self.reward_n = 0.0, 0
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.last)
            self.last = self.num_timesteps
            env = self.model.get_env()
            raw = env.get_original_reward() if hasattr(env, "get_original_reward") else \
                self.locals.get("rewards")
            if raw is not None:
                self.reward_sum += float(sum(raw))
                self.reward_n += len(raw)
            for info in self.locals.get("infos", []):
                ep = info.get("episode")
                if ep is not None and not info.get("standby"):  # stand-by: no robot episode
                    success = bool(info.get("success", False))
                    hits = info.get("robot_collisions")
                    self.episodes.append((float(ep["r"]), float(ep["l"]), float(success),
                                          float(bool(info.get("arrived", success))),
                                          float(hits > 0) if hits is not None else math.nan))
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += checkpoint_every
                save(self.model, run)
            return True

        def _row(self) -> None:
            n = len(self.episodes)
            means = np.mean(self.episodes, axis=0) if n else [None] * len(EPISODE_COLUMNS)
            self.log.append({"robot_steps": self.num_timesteps,
                             "env_steps": self.num_timesteps // robots,
                             "wall_seconds": time.perf_counter() - self.t0, "episodes": n,
                             **dict(zip(EPISODE_COLUMNS, means, strict=True)),
                             "step_reward": self.reward_sum / self.reward_n if self.reward_n
                             else None})
            self.episodes, self.reward_sum, self.reward_n = [], 0.0, 0
            self.logged = self.num_timesteps

        def _on_rollout_end(self) -> None:
            if self.num_timesteps - self.logged >= log_every:
                self._row()

        def _on_training_end(self) -> None:
            if self.num_timesteps > self.logged:
                self._row()
            self.bar.close()

    return Progress()
