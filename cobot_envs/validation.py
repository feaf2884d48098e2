"""Small validators that raise ``ValueError`` naming the offending field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def check_positive(name: str, value: Any) -> None:
    """Raise unless ``value`` is a finite number > 0."""
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(float(value)) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def check_range(name: str, value: Any, lo: float, hi: float, *, hi_open: bool = False) -> None:
    """Raise unless ``lo <= value <= hi`` (``< hi`` when ``hi_open``)."""
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and lo <= v and (v < hi if hi_open else v <= hi)
    if not ok:
        bracket = ")" if hi_open else "]"
        raise ValueError(f"{name} must be in [{lo}, {hi}{bracket}, got {value!r}")


def check_finite(name: str, array: Any) -> np.ndarray:
    """Return ``array`` as float ndarray; raise naming the first non-finite index."""
    arr = np.asarray(array, dtype=float)
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        idx = tuple(int(i) for i in bad) if arr.ndim > 1 else int(bad[0])
        raise ValueError(f"{name} has a non-finite value at index {idx}: {arr[tuple(bad)]}")
    return arr


def check_vector(name: str, array: Any, size: int) -> np.ndarray:
    """Return a finite float vector of length ``size`` or raise naming the problem."""
    try:
        arr = np.asarray(array, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric vector of length {size}: {exc}") from None
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return check_finite(name, arr)


def check_seed(name: str, seed: Any) -> int:
    """Return ``seed`` as an int; raise unless it is an integer >= 0 (numpy's seed range)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= 0 or None, got {seed!r}")
    if seed < 0:
        raise ValueError(f"{name} must be an integer >= 0 or None, got {seed}")
    return int(seed)


def check_action(agent: str, action: Any, size: int) -> np.ndarray:
    """An agent's action as a finite float vector of ``size`` numbers, or a ``ValueError``
    naming the agent: strings and objects are refused (numpy would turn
    ``'1.5'`` into 1.5), as are wrong shapes and nan/inf."""
    arr = np.asarray(action)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"action for agent {agent!r} must be {size} numbers (bool, int or float), "
                         f"got {action!r} (dtype {arr.dtype})")
    if arr.shape != (size,):
        raise ValueError(f"action for agent {agent!r} has shape {arr.shape}, expected ({size},)")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        bad = int(np.argmax(~np.isfinite(arr)))
        raise ValueError(f"action for agent {agent!r} is not finite at index {bad}: {arr[bad]}")
    return arr
