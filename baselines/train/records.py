"""What a ``cobot train`` run records: the platform, the learning curve, the run's legs.

* :func:`platform_info`: CPU model, core count, OS, Python and package versions, the
  thread settings (in every manifest, instead of a fixed machine name).
* :func:`progress_callback`: a tqdm bar, ``progress.csv`` (header
  :data:`PROGRESS_COLUMNS`, one row per PPO update / logging interval, also when no
  episode ended in it: episodes are 2,400 steps at 60 Hz; each row added by an atomic
  rewrite, :func:`cobot_envs.atomic.append_csv_row`) and periodic checkpoints.

The run's legs (``history.json``) are :mod:`baselines.train.legs`.
"""

from __future__ import annotations

import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from cobot_envs import atomic

#: Packages whose versions go into manifests (those that change a rollout or a fit).
PACKAGES: tuple[str, ...] = ("numpy", "scipy", "numba", "pybullet", "gymnasium", "pettingzoo",
                             "torch", "stable-baselines3", "safetensors", "casadi")

#: Columns of ``progress.csv``. The first four are what :mod:`baselines.evaluate.figures` plots
#: (mean return, length and success of the episodes that ended since the previous row:
#: empty when none did); ``step_reward`` is the mean raw reward per env step since then;
#: ``arrived``: the share of those robot episodes whose robot reached its goal (under
#: per-robot termination ``success``, the team's, is False for a robot that finished first
#: while another was still flying; single robot: ``success``).
PROGRESS_COLUMNS: tuple[str, ...] = ("timesteps", "return", "length", "success", "episodes",
                                     "step_reward", "wall_seconds", "arrived")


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


def progress_callback(task: str, run: Path, total: int, start: int, checkpoint_every: int,
                      log_every: int, save: Any) -> Any:
    """SB3 callback: tqdm bar, ``progress.csv`` rows and checkpoints every ``checkpoint_every``.

    Args:
        task: Shown on the bar.
        run: Run directory (``progress.csv`` gets one row per interval, atomically; the header
            written once).
        total: Steps of the whole run (the bar's total); ``start``: steps already done.
        checkpoint_every: Steps between ``save(model, run)`` calls.
        log_every: Least steps between two rows (PPO: one rollout; SAC: the same count).
        save: ``save(model, run)`` writes a checkpoint.
    """
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        """tqdm bar, learning curve CSV and periodic checkpoints."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=start, desc=f"train {task}", unit="step")
            self.last = self.logged = self.num_timesteps
            self.next_ckpt = (self.num_timesteps // checkpoint_every + 1) * checkpoint_every
            self.episodes: list[tuple[float, float, int, int]] = []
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
                    self.episodes.append((float(ep["r"]), float(ep["l"]), int(success),
                                          int(bool(info.get("arrived", success)))))
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += checkpoint_every
                save(self.model, run)
            return True

        def _row(self) -> None:
            n = len(self.episodes)
            # return, length, success, arrived: means over the episodes ended since the last row
            means = [f"{sum(e[k] for e in self.episodes) / n:.6g}" if n else "" for k in range(4)]
            step_reward = f"{self.reward_sum / self.reward_n:.6g}" if self.reward_n else ""
            atomic.append_csv_row(run / "progress.csv",
                                  [self.num_timesteps, *means[:3], n, step_reward,
                                   f"{time.perf_counter() - self.t0:.1f}", means[3]],
                                  header=PROGRESS_COLUMNS)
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
