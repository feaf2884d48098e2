"""Random draws of the task scenes: attitudes and well-separated points in a box."""

from __future__ import annotations

import numpy as np

from cobot_envs.geometry import quat_from_rotvec
from cobot_envs.geometry.linalg import vec_norm


def random_quaternion(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    """A rotation of uniform random axis and angle in [0, max_angle]."""
    axis = rng.normal(size=3)
    axis /= vec_norm(axis)
    return quat_from_rotvec(axis * rng.uniform(0.0, max_angle))[0]


def sample_separated(rng: np.random.Generator, n: int, low: np.ndarray, high: np.ndarray,
                     spacing: float, tries: int = 400) -> np.ndarray:
    """``n`` random points in the box [low, high], pairwise at least ``spacing`` apart.

    Uniform rejection sampling first; when the box is crowded (it gives up
    after ``tries`` rejections) the points are drawn instead from the cubic
    lattice of pitch ``spacing`` (the one :func:`grid_capacity` counts),
    shuffled, with a random offset. Raises if the lattice cannot hold them.
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    pts: list[np.ndarray] = []
    misses = 0
    while len(pts) < n and misses < tries:
        c = rng.uniform(low, high)
        if all(vec_norm(c - q) >= spacing for q in pts):
            pts.append(c)
        else:
            misses += 1
    if len(pts) == n:
        return np.array(pts)
    span = np.maximum(high - low, 0.0)
    counts = np.floor(span / spacing + 1e-9).astype(int) + 1
    if int(np.prod(counts)) < n:
        raise ValueError(f"could not place {n} points {spacing} m apart in the box "
                         f"{np.round(low, 2).tolist()}..{np.round(high, 2).tolist()}")
    slack = span - (counts - 1) * spacing
    origin = low + rng.uniform(0.0, 1.0, 3) * slack
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in counts], indexing="ij"), axis=-1)
    lattice = origin + grid.reshape(-1, 3) * spacing
    return lattice[rng.permutation(len(lattice))[:n]]


def grid_capacity(low: np.ndarray, high: np.ndarray, spacing: float) -> int:
    """Points of a cubic grid of pitch ``spacing`` that fit the box (a packing bound)."""
    span = np.maximum(np.asarray(high) - np.asarray(low), 0.0)
    return int(np.prod(np.floor(span / spacing + 1e-9) + 1))
