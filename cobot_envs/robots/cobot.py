"""The Space CoBot hexarotor: one frozen description shared by simulator and controllers.

Everything numeric about the robot lives here, once (docs/architecture.md#conventions, 1):
the simulator applies ``A @ u`` as the net body wrench, and the controllers,
the allocation and the estimator use the very same ``A``.

Conventions
-----------
* Body frame ``B`` is centred on the robot's centre of mass (CoM), Z along the
  hexarotor's symmetry axis (paper Fig. 4).
* Rotor ``i`` sits at ``r_i = d [cos(theta_i), sin(theta_i), 0]``. Its thrust axis
  is the body Z axis tilted by ``phi_i`` about the (radial) arm axis, which gives
  ``u_hat_i = [sin(phi_i) sin(theta_i), -sin(phi_i) cos(theta_i), cos(phi_i)]``;
  the tilt is tangential, so the rotors also create torque about Z.
* Eq. 1-2: ``a_i = [K1 u_hat_i ; K1 r_i x u_hat_i - w_i K2 u_hat_i]`` with
  ``K1 = rho D^4 C_T`` and ``K2 = rho D^5 C_P / (2 pi)``; the rotor signal is
  ``n_i^2`` (rev/s squared). We normalise it: ``u_i = sign(n_i) n_i^2 / n_max^2``
  so that ``u_i`` is in ``[-1, 1]`` (eq. 4) and the columns of ``A`` are
  ``a_i n_max^2``.

Reading of the paper's "10 N thrust" (Table 1)
---------------------------------------------
The paper gives one thrust figure for the whole robot. We read it as the
*guaranteed force in every direction at zero torque*, i.e. the radius of the
largest force ball of section 3 (eq. 5). With Table 2 that radius is
``1.99991 x`` the per-rotor maximum thrust, so each rotor gives at most
``10 / 1.99991 = 5.0002 N``, and ``n_max`` follows from ``K1``. The radius is a
function of the angles only (not of ``d`` or ``K2``), so this reading is stable.

Mass distribution (inertia)
---------------------------
The 6 kg are split into a core module, a solid cylinder of radius
``core_radius`` and the full body height, holding ``mass - 6 * pod_mass``, and
six propulsion pods, point masses ``pod_mass`` at the rotor positions. With
the defaults this gives ``J = diag(0.0666, 0.0666, 0.1022) kg m^2``. The
collision shape is a cylinder 0.45 m across and 0.21 m tall (Table 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from cobot_envs.geometry import skew as skew  # S(v) of eq. 7, importable from here
from cobot_envs.geometry.linalg import inverse
from cobot_envs.validation import check_finite, check_positive, check_range

#: Table 2 of the paper (degrees and spin flags).
TABLE2_THETA_DEG: tuple[float, ...] = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)
TABLE2_PHI_DEG: tuple[float, ...] = (55.0, -55.0, 55.0, -55.0, 55.0, -55.0)
TABLE2_SPIN: tuple[int, ...] = (-1, 1, -1, 1, -1, 1)


@dataclass(frozen=True)
class PropellerParams:
    """Propeller constants of eq. 2 (momentum blade-element theory).

    Attributes:
        air_density: Cabin air density rho in kg/m^3 (ISS cabin, 101 kPa, 22 C).
        diameter: Propeller diameter D in m (a 6-inch propeller fits the 0.45 m frame).
        thrust_coefficient: Dimensionless C_T of a small fixed-pitch blade.
        power_coefficient: Dimensionless C_P of the same blade.
    """

    air_density: float = 1.2
    diameter: float = 0.152
    thrust_coefficient: float = 0.1
    power_coefficient: float = 0.04

    def __post_init__(self) -> None:
        for name in ("air_density", "diameter", "thrust_coefficient", "power_coefficient"):
            check_positive(f"PropellerParams.{name}", getattr(self, name))

    @property
    def k1(self) -> float:
        """K1 = rho D^4 C_T, thrust per (rev/s)^2 in N s^2 (eq. 2)."""
        return self.air_density * self.diameter**4 * self.thrust_coefficient

    @property
    def k2(self) -> float:
        """K2 = rho D^5 C_P / (2 pi), drag torque per (rev/s)^2 in N m s^2 (eq. 2)."""
        return self.air_density * self.diameter**5 * self.power_coefficient / (2.0 * math.pi)


def _default_inertia(
    mass: float, height: float, core_radius: float, pod_mass: float, arm: float
) -> tuple[float, float, float]:
    core_mass = mass - 6.0 * pod_mass
    core_xx = core_mass * (3.0 * core_radius**2 + height**2) / 12.0
    core_zz = core_mass * core_radius**2 / 2.0
    # Six pods at 60 degree spacing on a circle of radius d: sum of sin^2 = 3.
    pods_xx = pod_mass * arm**2 * 3.0
    pods_zz = pod_mass * arm**2 * 6.0
    return (core_xx + pods_xx, core_xx + pods_xx, core_zz + pods_zz)


@dataclass(frozen=True)
class CobotModel:
    """Frozen physical description of one Space CoBot.

    Attributes:
        mass: Robot mass in kg (Table 1: 6 kg).
        body_diameter: Outer diameter of the body in m (Table 1: 0.45 m).
        body_height: Body height in m (Table 1: 0.21 m).
        arm_length: Rotor arm length d in m (Fig. 2: about 0.2 m).
        core_radius: Radius of the core module cylinder used for the inertia model.
        pod_mass: Mass of each propulsion pod (point mass at the rotor) in kg.
        inertia: Body inertia tensor about the CoM (3x3, kg m^2). ``None`` derives
            it from the documented mass distribution.
        theta_deg, phi_deg, spin: Table 2 angles (degrees) and spin flags w_i.
        propeller: Propeller constants of eq. 2.
        thrust_spec: The paper's thrust figure in N, read as the force-ball radius.
        rotor_time_constant: First-order rotor lag in s (0 = no lag, the default).
            A 6-inch propeller spins up in about 0.05 s.
        actuator_noise_std: Std of additive Gaussian noise on each u_i (0 = off).
        max_speed: Flight speed limit in m/s used by guidance (Astrobee: 0.5 m/s).
        max_rate: Body-rate limit in rad/s used by guidance (Astrobee: 45 deg/s).
    """

    mass: float = 6.0
    body_diameter: float = 0.45
    body_height: float = 0.21
    arm_length: float = 0.2
    core_radius: float = 0.12
    pod_mass: float = 0.3
    inertia: tuple[tuple[float, float, float], ...] | None = None
    theta_deg: tuple[float, ...] = TABLE2_THETA_DEG
    phi_deg: tuple[float, ...] = TABLE2_PHI_DEG
    spin: tuple[int, ...] = TABLE2_SPIN
    propeller: PropellerParams = field(default_factory=PropellerParams)
    thrust_spec: float = 10.0
    rotor_time_constant: float = 0.0
    actuator_noise_std: float = 0.0
    max_speed: float = 0.5
    max_rate: float = math.radians(45.0)

    def __post_init__(self) -> None:
        if not isinstance(self.propeller, PropellerParams):
            raise ValueError(f"CobotModel.propeller must be a PropellerParams, got {self.propeller!r}")
        for name in ("mass", "body_diameter", "body_height", "arm_length", "core_radius",
                     "thrust_spec", "max_speed", "max_rate"):
            check_positive(f"CobotModel.{name}", getattr(self, name))
        check_range("CobotModel.pod_mass", self.pod_mass, 0.0, self.mass / 6.0, hi_open=True)
        check_range("CobotModel.rotor_time_constant", self.rotor_time_constant, 0.0, 10.0)
        check_range("CobotModel.actuator_noise_std", self.actuator_noise_std, 0.0, 1.0)
        if self.core_radius > self.body_diameter / 2:
            raise ValueError(
                f"CobotModel.core_radius={self.core_radius} must not exceed body_diameter/2="
                f"{self.body_diameter / 2}"
            )
        for name in ("theta_deg", "phi_deg", "spin"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"CobotModel.{name} must have 6 entries (one per rotor), "
                                 f"got {len(getattr(self, name))}")
        if any(w not in (-1, 1) for w in self.spin):
            raise ValueError(f"CobotModel.spin entries must be -1 or 1, got {self.spin}")
        if self.inertia is not None:
            object.__setattr__(self, "inertia", tuple(tuple(float(x) for x in row)
                                                      for row in np.asarray(self.inertia)))
            check_inertia("CobotModel.inertia", np.asarray(self.inertia))
        if np.linalg.matrix_rank(self.unit_actuation_matrix) < 6:
            raise ValueError("CobotModel geometry (theta_deg, phi_deg, spin) gives a rank-"
                             "deficient actuation matrix: the robot would not be holonomic")

    # ----------------------------------------------------------------- inertia
    @cached_property
    def inertia_matrix(self) -> np.ndarray:
        """Inertia tensor J about the CoM in the body frame (3x3, kg m^2)."""
        if self.inertia is not None:
            return np.array(self.inertia, dtype=float)
        return np.diag(_default_inertia(self.mass, self.body_height, self.core_radius,
                                        self.pod_mass, self.arm_length))

    # ---------------------------------------------------------------- geometry
    @cached_property
    def rotor_positions(self) -> np.ndarray:
        """Rotor centres r_i in the body frame, shape (6, 3)."""
        th = np.radians(self.theta_deg)
        return self.arm_length * np.stack([np.cos(th), np.sin(th), np.zeros(6)], axis=1)

    @cached_property
    def rotor_axes(self) -> np.ndarray:
        """Unit thrust axes u_hat_i in the body frame, shape (6, 3)."""
        th, ph = np.radians(self.theta_deg), np.radians(self.phi_deg)
        return np.stack([np.sin(ph) * np.sin(th), -np.sin(ph) * np.cos(th), np.cos(ph)], axis=1)

    @cached_property
    def unit_actuation_matrix(self) -> np.ndarray:
        """A for K1 = 1 N per unit command: columns [u_hat ; r x u_hat - w (K2/K1) u_hat]."""
        ratio = self.propeller.k2 / self.propeller.k1
        cols = []
        for r, axis, w in zip(self.rotor_positions, self.rotor_axes, self.spin):
            cols.append(np.concatenate([axis, np.cross(r, axis) - w * ratio * axis]))
        return np.stack(cols, axis=1)

    @cached_property
    def unit_force_ball_radius(self) -> float:
        """Force-ball radius (M = 0) per newton of per-rotor thrust."""
        return _ball_radius(self.unit_actuation_matrix, slice(0, 3))

    @cached_property
    def max_rotor_thrust(self) -> float:
        """Per-rotor maximum thrust K1 n_max^2 in N (from ``thrust_spec``)."""
        return self.thrust_spec / self.unit_force_ball_radius

    @cached_property
    def n_max(self) -> float:
        """Maximum propeller speed in rev/s implied by ``max_rotor_thrust`` and K1."""
        return math.sqrt(self.max_rotor_thrust / self.propeller.k1)

    @cached_property
    def actuation_matrix(self) -> np.ndarray:
        """Actuation matrix A (eq. 3): body wrench [F; M] = A u, u in [-1, 1]^6."""
        a = self.unit_actuation_matrix * self.max_rotor_thrust
        a.setflags(write=False)
        return a

    @cached_property
    def actuation_inverse(self) -> np.ndarray:
        """A^-1 (A is square and full rank for Table 2; fixed-order Gauss elimination)."""
        inv = inverse(self.actuation_matrix)
        inv.setflags(write=False)
        return inv

    @cached_property
    def force_ball_radius(self) -> float:
        """Largest force (N) available in every direction at zero torque (eq. 5, 1/p)."""
        return _ball_radius(self.actuation_matrix, slice(0, 3))

    @cached_property
    def torque_ball_radius(self) -> float:
        """Largest torque (N m) available about every axis at zero force (eq. 5, 1/q)."""
        return _ball_radius(self.actuation_matrix, slice(3, 6))

    @property
    def radius(self) -> float:
        """Bounding radius of the body (m), for separation and clearance checks."""
        return self.body_diameter / 2.0

    @cached_property
    def gripper_point(self) -> np.ndarray:
        """Gripper point on the body rim, body frame: on -Y, facing the target.

        The approach attitude of section 5 (``R_d = [v_obj, u_obj, v_obj x u_obj]``)
        puts the object on the body's -Y side, so the gripper and the camera are
        there too.
        """
        return np.array([0.0, -self.radius, 0.0])

    @cached_property
    def gripper_axis(self) -> np.ndarray:
        """Outward direction of the gripper and of the camera's optical axis (body frame)."""
        return np.array([0.0, -1.0, 0.0])

    @cached_property
    def docking_ports(self) -> np.ndarray:
        """The two docking ports on opposite sides of the core (body +Z and -Z faces), (2, 3)."""
        h = self.body_height / 2.0
        return np.array([[0.0, 0.0, h], [0.0, 0.0, -h]])

    def rotor_speeds(self, u: np.ndarray) -> np.ndarray:
        """Signed propeller speeds n_i in rev/s for commands u (u = sign(n) n^2 / n_max^2)."""
        u = np.asarray(u, dtype=float)
        return np.sign(u) * np.sqrt(np.abs(u)) * self.n_max

    def rotor_power_proxy(self, u: np.ndarray) -> float:
        """Aerodynamic power in W: sum of 2 pi K2 |n_i|^3 (a proxy for energy use)."""
        n = np.abs(self.rotor_speeds(u))
        return float(np.sum(2.0 * math.pi * self.propeller.k2 * n**3))


def _ball_radius(a: np.ndarray, rows: slice) -> float:
    """Radius of the largest ball in the wrench sub-space ``rows`` with the other part zero.

    For square, invertible A the feasible set at zero complementary wrench is
    ``{w : |A^-1[:, rows] w|_inf <= 1}``; its in-radius is 1 / max_i ||row_i||.
    """
    inv = inverse(a)[:, rows]
    return float(1.0 / np.max(np.linalg.norm(inv, axis=1)))


def check_inertia(name: str, inertia: np.ndarray) -> None:
    """Raise ValueError unless ``inertia`` is a symmetric positive definite 3x3 tensor
    whose principal moments satisfy the triangle inequality."""
    inertia = np.asarray(inertia, dtype=float)
    if inertia.shape != (3, 3):
        raise ValueError(f"{name} must be a 3x3 matrix, got shape {inertia.shape}")
    check_finite(name, inertia)
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {inertia.tolist()}")
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0.0:
        raise ValueError(f"{name} must be positive definite, eigenvalues {eig.tolist()}")
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
        raise ValueError(f"{name} principal moments {eig.tolist()} break the triangle "
                         "inequality (no physical body has them)")
