"""Optional dependencies: checked before a command does any work, named by their extra.

``cobot demo --out x.mp4`` without imageio, ``cobot train`` without torch or
stable-baselines3, ``--backend rllib`` without ray, ``--tracking nmpc`` without
casadi: each stops at once with :class:`MissingExtra`, whose message says what to
install (the ``pyproject.toml`` extra), instead of failing after minutes of work.
"""

from __future__ import annotations

import importlib.util

#: Import name -> (pip install command) of the extra that provides it.
INSTALL: dict[str, str] = {
    "torch": "pip install torch==2.13.0 && pip install -e '.[train]'",
    "stable_baselines3": "pip install torch==2.13.0 && pip install -e '.[train]'",
    "ray": "pip install -e '.[rllib]' (a separate environment: ray pins gymnasium 1.2)",
    "casadi": "pip install -e '.[mpc]'",
    "benchmarl": "pip install torch==2.13.0 -e '.[marl]' (torch pinned in the same command)",
    "torchrl": "pip install torch==2.13.0 -e '.[marl]' (torch pinned in the same command)",
    "imageio": "pip install -e '.[dev]'",
    "imageio_ffmpeg": "pip install imageio-ffmpeg",
    "mcap": "pip install -e '.[ros]'",
    "mcap_ros2": "pip install -e '.[ros]'",
    "rerun": "pip install -e '.[rerun]'",
}


class MissingExtra(ImportError):
    """An optional dependency a command needs is not installed."""


def require(purpose: str, *modules: str) -> None:
    """Raise :class:`MissingExtra` naming the first of ``modules`` that is not importable.

    Args:
        purpose: What needs it, e.g. ``"cobot train"`` (starts the message).
        modules: Import names (keys of :data:`INSTALL` name their extra).
    """
    for name in modules:
        if importlib.util.find_spec(name) is None:
            how = INSTALL.get(name, f"pip install {name}")
            raise MissingExtra(f"{purpose} needs the optional package {name!r}, which is not "
                               f"installed: {how}", name=name)
