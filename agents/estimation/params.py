"""Inertial parameters of the robot + load system and the unknown vector pi (eq. 19).

Conventions
-----------
* ``mass`` is the combined mass ``m`` (robot + grasped load).
* ``com_offset`` is ``p_off``: the combined centre of mass ``P_s`` relative to
  the robot's centre of mass ``P_c``, in the body frame (eq. 12).
* ``inertia_com`` is ``J_s``, the combined inertia tensor about ``P_s`` in the
  body frame (eq. 15); ``inertia_body`` is ``J_c``, the same about ``P_c``
  (eq. 16, parallel axis).
* ``pi = [m, m p_off (3), Jxx, Jxy, Jxz, Jyy, Jyz, Jzz]`` with the ``J``
  entries those of the *tensor* ``J_c`` (``Jxy = J_c[0, 1]``, i.e. minus the
  product of inertia).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Names of the ten entries of pi (eq. 19), in order.
PI_NAMES: tuple[str, ...] = (
    "m", "m*px", "m*py", "m*pz", "Jxx", "Jxy", "Jxz", "Jyy", "Jyz", "Jzz",
)

_J_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def parallel_axis(inertia_com: np.ndarray, mass: float, offset: np.ndarray) -> np.ndarray:
    """Eq. 16: inertia about a point displaced by ``-offset`` from the CoM.

    ``J_c = J_s + m [(p^T p) I - p p^T]`` with ``p`` the CoM relative to the new
    reference point.

    Args:
        inertia_com: Inertia about the centre of mass (3x3).
        mass: Mass in kg.
        offset: Centre of mass relative to the new reference point (3,).

    Returns:
        Inertia tensor about the reference point (3x3).
    """
    p = np.asarray(offset, dtype=float)
    return np.asarray(inertia_com, dtype=float) + mass * (float(p @ p) * np.eye(3) - np.outer(p, p))


def inertia_to_vector(inertia: np.ndarray) -> np.ndarray:
    """The six tensor entries ``[Jxx, Jxy, Jxz, Jyy, Jyz, Jzz]`` of a symmetric 3x3."""
    j = np.asarray(inertia, dtype=float)
    return np.array([j[i, k] for i, k in _J_INDEX])


def vector_to_inertia(values: np.ndarray) -> np.ndarray:
    """Symmetric 3x3 tensor from ``[Jxx, Jxy, Jxz, Jyy, Jyz, Jzz]``."""
    v = np.asarray(values, dtype=float)
    return np.array([[v[0], v[1], v[2]], [v[1], v[3], v[4]], [v[2], v[4], v[5]]])


def consistency_issues(mass: float, inertia_com: np.ndarray) -> tuple[str, ...]:
    """Reasons why ``(mass, J_s)`` cannot belong to a physical body (empty if none).

    Checks ``m > 0``, ``J_s`` symmetric positive definite and the triangle
    inequality of its principal moments (``I1 + I2 >= I3``).

    Args:
        mass: Mass in kg.
        inertia_com: Inertia about the centre of mass (3x3).

    Returns:
        Tuple of human-readable issue strings.
    """
    issues: list[str] = []
    if not np.isfinite(mass) or mass <= 0.0:
        issues.append(f"mass {mass:.6g} kg is not positive")
    j = np.asarray(inertia_com, dtype=float)
    if not np.all(np.isfinite(j)):
        return (*issues, "inertia has non-finite entries")
    eig = np.linalg.eigvalsh(0.5 * (j + j.T))
    if eig[0] <= 0.0:
        issues.append(f"J_s not positive definite (eigenvalues {np.round(eig, 6).tolist()})")
    elif eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
        issues.append(
            f"J_s principal moments {np.round(eig, 6).tolist()} break the triangle inequality"
        )
    return tuple(issues)


@dataclass(frozen=True)
class InertialParams:
    """Physical inertial parameters of the robot + load system.

    Attributes:
        mass: Combined mass m in kg.
        com_offset: p_off, combined CoM relative to the robot CoM, body frame (3,).
        inertia_com: J_s, combined inertia about the combined CoM, body frame (3x3).
    """

    mass: float
    com_offset: np.ndarray
    inertia_com: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", float(self.mass))
        off = np.array(self.com_offset, dtype=float).reshape(3)
        jac = np.array(self.inertia_com, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(off)) and np.all(np.isfinite(jac)) and np.isfinite(self.mass)):
            raise ValueError("InertialParams fields must be finite")
        if not np.allclose(jac, jac.T, rtol=1e-9, atol=1e-12):
            raise ValueError(f"InertialParams.inertia_com must be symmetric, got {jac.tolist()}")
        off.setflags(write=False)
        jac.setflags(write=False)
        object.__setattr__(self, "com_offset", off)
        object.__setattr__(self, "inertia_com", jac)

    @property
    def inertia_body(self) -> np.ndarray:
        """J_c, the inertia about the robot CoM P_c (eq. 16)."""
        return parallel_axis(self.inertia_com, self.mass, self.com_offset)

    @property
    def pi(self) -> np.ndarray:
        """The unknown vector of eq. 19."""
        return np.concatenate([[self.mass], self.mass * self.com_offset,
                               inertia_to_vector(self.inertia_body)])

    @classmethod
    def from_pi(cls, pi: np.ndarray) -> InertialParams:
        """Physical parameters from pi (eq. 19); raises if ``m`` is zero or non-finite."""
        pi = np.asarray(pi, dtype=float).reshape(10)
        m = float(pi[0])
        if not np.isfinite(m) or m == 0.0:
            raise ValueError(f"pi[0] (mass) must be finite and non-zero, got {m}")
        off = pi[1:4] / m
        j_c = vector_to_inertia(pi[4:10])
        j_s = j_c - m * (float(off @ off) * np.eye(3) - np.outer(off, off))
        return cls(mass=m, com_offset=off, inertia_com=j_s)

    def consistency_issues(self) -> tuple[str, ...]:
        """See :func:`consistency_issues`."""
        return consistency_issues(self.mass, self.inertia_com)

    @property
    def is_physical(self) -> bool:
        """True when mass > 0 and J_s is positive definite and triangle-consistent."""
        return not self.consistency_issues()

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly dictionary (lists of floats)."""
        return {
            "mass": self.mass,
            "com_offset": self.com_offset.tolist(),
            "inertia_com": self.inertia_com.tolist(),
            "inertia_body": self.inertia_body.tolist(),
        }
