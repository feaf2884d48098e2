"""Cargo loads: Cargo Transfer Bag (CTB) boxes with chosen mass properties.

A :class:`LoadSpec` describes a box by its geometric frame (centre of the box):
its size, its mass, the offset of its centre of mass from the box centre and
its inertia tensor about that centre of mass, all in the box frame. The world
turns this into pybullet's inertial frame (principal axes), so any symmetric
positive definite, triangle-consistent tensor is supported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cobot_envs.geometry.linalg import dot
from cobot_envs.robots.cobot import check_inertia
from cobot_envs.validation import check_positive, check_vector

#: CTB sizes (m) and nominal masses (kg): docs/architecture.md#physical-defaults-and-their-sources.
CTB_PRESETS: dict[str, tuple[tuple[float, float, float], float]] = {
    "ctb_0.5": ((0.425, 0.248, 0.235), 7.3),
    "ctb_1.0": ((0.502, 0.425, 0.248), 15.4),
    "ctb_2.0": ((0.502, 0.425, 0.502), 31.0),
}


def box_inertia(size: tuple[float, float, float] | np.ndarray, mass: float) -> np.ndarray:
    """Inertia tensor (about the centre) of a uniform solid box."""
    lx, ly, lz = size
    return mass / 12.0 * np.diag([ly**2 + lz**2, lx**2 + lz**2, lx**2 + ly**2])


@dataclass(frozen=True)
class LoadSpec:
    """A cargo box.

    Attributes:
        size: Box edge lengths (x, y, z) in m.
        mass: Mass in kg.
        com_offset: Centre of mass relative to the box centre, box frame (m).
        inertia: Inertia tensor about the CoM, box frame, 3x3 kg m^2 (tuple of rows).
        name: Label for logs.
    """

    size: tuple[float, float, float]
    mass: float
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, float, float], ...] | None = None
    name: str = "load"

    def __post_init__(self) -> None:
        size = check_vector("LoadSpec.size", self.size, 3)
        if np.any(size <= 0):
            raise ValueError(f"LoadSpec.size entries must be > 0, got {size.tolist()}")
        check_positive("LoadSpec.mass", self.mass)
        off = check_vector("LoadSpec.com_offset", self.com_offset, 3)
        if np.any(np.abs(off) > size / 2):
            raise ValueError(f"LoadSpec.com_offset {off.tolist()} lies outside the box "
                             f"(half size {(size / 2).tolist()})")
        object.__setattr__(self, "size", tuple(float(x) for x in size))
        object.__setattr__(self, "com_offset", tuple(float(x) for x in off))
        if self.inertia is None:
            tensor = box_inertia(size, float(self.mass))
        else:
            tensor = np.asarray(self.inertia, dtype=float)
        check_inertia("LoadSpec.inertia", tensor)
        object.__setattr__(self, "inertia", tuple(tuple(float(x) for x in r) for r in tensor))

    @property
    def inertia_matrix(self) -> np.ndarray:
        """Inertia about the CoM in the box frame (3x3)."""
        return np.array(self.inertia, dtype=float)

    @staticmethod
    def ctb(kind: str = "ctb_1.0", mass: float | None = None,
            com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> LoadSpec:
        """A CTB preset with uniform density (or a different mass / CoM offset)."""
        if kind not in CTB_PRESETS:
            raise ValueError(f"unknown CTB kind {kind!r}; expected one of {sorted(CTB_PRESETS)}")
        size, nominal = CTB_PRESETS[kind]
        m = nominal if mass is None else mass
        return LoadSpec(size=size, mass=m, com_offset=com_offset,
                        inertia=tuple(map(tuple, box_inertia(size, m))), name=kind)


def random_ctb(rng: np.random.Generator, kind: str | None = None) -> LoadSpec:
    """A CTB of random packing: mass 60-110 % of nominal, CoM within the middle
    half of the box, inertia of a uniform box plus a random point-mass lump.

    The lump model (70 % uniform + 30 % concentrated at the CoM offset's mirror)
    keeps every draw physical by construction.
    """
    kinds = sorted(CTB_PRESETS)
    kind = kind or kinds[int(rng.integers(len(kinds)))]
    size, nominal = CTB_PRESETS[kind]
    size_a = np.asarray(size)
    mass = float(nominal * rng.uniform(0.6, 1.1))
    lump_frac = 0.3
    lump_pos = rng.uniform(-0.25, 0.25, 3) * size_a
    # uniform part centred at 0, lump at lump_pos: CoM = lump_frac * lump_pos.
    com = lump_frac * lump_pos
    uni = box_inertia(size, (1 - lump_frac) * mass)
    # parallel axis to the combined CoM for both parts.
    def shift(m: float, r: np.ndarray) -> np.ndarray:
        return m * (dot(r, r) * np.eye(3) - np.outer(r, r))
    tensor = uni + shift((1 - lump_frac) * mass, -com) + shift(lump_frac * mass, lump_pos - com)
    return LoadSpec(size=size, mass=mass, com_offset=tuple(com),
                    inertia=tuple(map(tuple, tensor)), name=kind)
