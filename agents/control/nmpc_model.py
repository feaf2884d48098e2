"""Prediction model of the NMPC: the robot alone or the robot plus a grasped load.

Frames and parameters (paper section 6, eq. 12-16)
--------------------------------------------------
* ``P_c`` is the robot's centre of mass and the origin of the body frame ``B``
  (the frame every controller tracks and :class:`~cobot_envs.robots.state.BodyState`
  reports). The actuation wrench ``[F; M] = A u`` acts at ``P_c``, ``F`` and ``M``
  in body axes, ``M`` about ``P_c``.
* ``P_s`` is the centre of mass of the combined robot + load body.
  ``p_off`` (:attr:`NmpcModel.com_offset`) is the vector from ``P_c`` to ``P_s``
  in body axes: ``p_s = p_c + R p_off`` (eq. 12).
* :attr:`NmpcModel.mass` is the mass of the whole body (robot + load) and
  :attr:`NmpcModel.inertia` its inertia tensor ``J_s`` about ``P_s`` in body
  axes. ``J_c`` about ``P_c`` follows from eq. 16:
  ``J_c = J_s + m [(p_off' p_off) I - p_off p_off']``.

Dynamics at ``P_c`` (eq. 14-15), with ``c = p_off``::

    m (p_c'' + R (omega' x c + omega x (omega x c))) = R F
    J_s omega' + omega x J_s omega + c x F = M

This module also holds a numpy right-hand side of the same physics written
independently, as the 6x6 spatial-inertia system about ``P_c`` (with ``J_c``);
tests and benchmarks use it as the plant, so the NMPC's casadi model is
checked against a separate derivation rather than against itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from cobot_envs.geometry import cross, quat_rate, quat_to_matrices
from cobot_envs.robots.cobot import CobotModel, check_inertia, skew
from cobot_envs.validation import check_finite, check_positive, check_vector

#: Length of :meth:`NmpcModel.parameter_vector`: [m, c (3), J_s (9), J_s^-1 (9)].
N_MODEL_PARAMETERS = 22


def _parallel_axis(mass: float, offset: np.ndarray) -> np.ndarray:
    """m [(d'd) I - d d'] (the shift term of eq. 16)."""
    return mass * (float(offset @ offset) * np.eye(3) - np.outer(offset, offset))


@dataclass(frozen=True)
class NmpcModel:
    """Inertial parameters the NMPC predicts with (frozen, validated).

    Attributes:
        mass: Mass of the whole body (robot + any grasped load), kg.
        inertia: Inertia tensor ``J_s`` about the combined CoM ``P_s``, body axes,
            3x3 nested tuples (kg m^2). Arrays are accepted and converted.
        com_offset: ``p_off``: vector from the robot CoM ``P_c`` (the tracked body
            frame origin) to ``P_s``, body axes, m.
    """

    mass: float
    inertia: tuple[tuple[float, float, float], ...]
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_positive("NmpcModel.mass", self.mass)
        inertia = check_finite("NmpcModel.inertia", np.asarray(self.inertia, dtype=float))
        check_inertia("NmpcModel.inertia", inertia)
        offset = check_vector("NmpcModel.com_offset", self.com_offset, 3)
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "inertia", tuple(tuple(float(x) for x in row) for row in inertia))
        object.__setattr__(self, "com_offset", tuple(float(x) for x in offset))

    # ---------------------------------------------------------------- builders
    @classmethod
    def from_robot(cls, robot: CobotModel) -> NmpcModel:
        """The robot alone: its mass and inertia, ``p_off = 0``."""
        return cls(robot.mass, robot.inertia_matrix, (0.0, 0.0, 0.0))

    @classmethod
    def from_estimate(
        cls, robot: CobotModel, mass: float, com_offset: np.ndarray, inertia_pc: np.ndarray
    ) -> NmpcModel:
        """From the estimator's parameters (eq. 19): combined ``m``, ``p_off``, ``J_c``.

        Args:
            robot: The robot carrying the load; a combined mass below half its
                mass is rejected as a broken estimate.
            mass: Estimated mass of robot + load, kg.
            com_offset: Estimated ``p_off`` (body frame, from ``P_c`` to ``P_s``), m.
            inertia_pc: Estimated inertia ``J_c`` about ``P_c`` (body axes), the
                quantity the regressor of eq. 17-19 identifies.

        Raises:
            ValueError: If the values are non-finite, the mass is implausible, or
                ``J_s = J_c - m [...]`` (eq. 16) is not a physical inertia tensor.
        """
        check_positive("NmpcModel.from_estimate mass", mass)
        if mass < 0.5 * robot.mass:
            raise ValueError(f"NmpcModel.from_estimate mass={mass} kg is below half the robot's "
                             f"mass ({robot.mass} kg): not a robot + load estimate")
        offset = check_vector("NmpcModel.from_estimate com_offset", com_offset, 3)
        j_c = check_finite("NmpcModel.from_estimate inertia_pc",
                           np.asarray(inertia_pc, dtype=float))
        if j_c.shape != (3, 3):
            raise ValueError(f"NmpcModel.from_estimate inertia_pc must be 3x3, got {j_c.shape}")
        j_s = j_c - _parallel_axis(float(mass), offset)
        check_inertia("NmpcModel.from_estimate inertia about P_s (J_c minus eq. 16 shift)", j_s)
        return cls(float(mass), j_s, tuple(offset))

    @classmethod
    def from_load(
        cls, robot: CobotModel, load_mass: float, load_com: np.ndarray,
        load_inertia: np.ndarray | None = None,
    ) -> NmpcModel:
        """Exact model of the robot rigidly holding a known load.

        Args:
            robot: The robot.
            load_mass: Load mass, kg.
            load_com: Load CoM in the robot body frame (from ``P_c``), m.
            load_inertia: Load inertia about its own CoM in robot body axes;
                ``None`` treats the load as a point mass.
        """
        check_positive("NmpcModel.from_load load_mass", load_mass)
        r = check_vector("NmpcModel.from_load load_com", load_com, 3)
        j_l = np.zeros((3, 3)) if load_inertia is None else check_finite(
            "NmpcModel.from_load load_inertia", np.asarray(load_inertia, dtype=float))
        if j_l.shape != (3, 3):
            raise ValueError(f"NmpcModel.from_load load_inertia must be 3x3, got {j_l.shape}")
        m = robot.mass + float(load_mass)
        c = float(load_mass) * r / m
        j_s = (robot.inertia_matrix + _parallel_axis(robot.mass, c) + j_l
               + _parallel_axis(float(load_mass), r - c))
        return cls(m, j_s, tuple(c))

    # -------------------------------------------------------------- properties
    @property
    def inertia_matrix(self) -> np.ndarray:
        """``J_s`` about ``P_s`` as a (3, 3) array."""
        return np.array(self.inertia, dtype=float)

    @property
    def offset(self) -> np.ndarray:
        """``p_off`` as a (3,) array."""
        return np.array(self.com_offset, dtype=float)

    @property
    def inertia_about_robot_frame(self) -> np.ndarray:
        """``J_c`` about ``P_c`` (eq. 16)."""
        return self.inertia_matrix + _parallel_axis(self.mass, self.offset)

    def parameter_vector(self) -> np.ndarray:
        """``[m, p_off (3), vec(J_s) (9), vec(J_s^-1) (9)]``, column-major, for casadi."""
        j_s = self.inertia_matrix
        return np.concatenate([[self.mass], self.offset, j_s.ravel(order="F"),
                               np.linalg.inv(j_s).ravel(order="F")])

    def inverse_dynamics(
        self, quaternions: np.ndarray, accelerations: np.ndarray, rates: np.ndarray,
        angular_accelerations: np.ndarray,
    ) -> np.ndarray:
        """Body wrenches ``[F; M]`` that produce the given motion of ``P_c`` (eq. 14-15).

        Args:
            quaternions: (n, 4) scalar-last attitudes.
            accelerations: (n, 3) world-frame accelerations of ``P_c``.
            rates: (n, 3) body rates.
            angular_accelerations: (n, 3) body angular accelerations.

        Returns:
            (n, 6) wrenches.
        """
        c, j_s = self.offset, self.inertia_matrix
        rot = quat_to_matrices(np.asarray(quaternions, dtype=float))
        a_body = np.einsum("nji,nj->ni", rot, accelerations)
        w, wd = np.asarray(rates, dtype=float), np.asarray(angular_accelerations, dtype=float)
        force = self.mass * (a_body + cross(wd, c) + cross(w, cross(w, c)))
        torque = wd @ j_s.T + cross(w, w @ j_s.T) + cross(c, force)
        return np.concatenate([force, torque], axis=1)


def loaded_rigid_body_rhs(
    state: np.ndarray, model: NmpcModel, force_body: np.ndarray, torque_body: np.ndarray
) -> np.ndarray:
    """Right-hand side of eq. 14-15 for the frame ``P_c`` (numpy, plant side).

    Solved as the coupled Newton-Euler system about ``P_c``::

        [ m I     -m S(c) ] [a_b   ]   [ F - m w x (w x c) ]
        [ m S(c)   J_c    ] [omega'] = [ M - w x (J_c w)   ]

    with ``a_b = R' p_c''``. For ``c = 0`` it is eq. 6.

    Args:
        state: ``[p, q (xyzw), v (world), omega (body)]`` of ``P_c``, (13,).
        model: Inertial parameters.
        force_body: Body force at ``P_c`` (N).
        torque_body: Body torque about ``P_c`` (N m).
    """
    q = state[3:7] / np.linalg.norm(state[3:7])
    w = state[10:13]
    m, c, j_c = model.mass, model.offset, model.inertia_about_robot_frame
    s_c = skew(c)
    lhs = np.block([[m * np.eye(3), -m * s_c], [m * s_c, j_c]])
    rhs = np.concatenate([force_body - m * np.cross(w, np.cross(w, c)),
                          torque_body - np.cross(w, j_c @ w)])
    sol = np.linalg.solve(lhs, rhs)
    rot = Rotation.from_quat(q).as_matrix()
    return np.concatenate([state[7:10], quat_rate(q, w), rot @ sol[:3], sol[3:]])


def integrate_loaded(
    state0: np.ndarray, model: NmpcModel, wrench_body: np.ndarray, duration: float,
    rtol: float = 1e-10, atol: float = 1e-12,
) -> np.ndarray:
    """Integrate :func:`loaded_rigid_body_rhs` under a constant wrench (DOP853).

    Returns:
        The final state (13,), quaternion renormalised.
    """
    wrench = np.asarray(wrench_body, dtype=float)
    sol = solve_ivp(
        lambda _t, x: loaded_rigid_body_rhs(x, model, wrench[:3], wrench[3:]),
        (0.0, duration), np.asarray(state0, dtype=float), method="DOP853", rtol=rtol, atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"loaded-body integration failed: {sol.message}")
    x = sol.y[:, -1].copy()
    x[3:7] /= np.linalg.norm(x[3:7])
    return x
