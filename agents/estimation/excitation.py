"""Excitation trajectory design (eq. 25-27).

The decision vector holds the free Fourier coefficients ``a_ik, b_ik`` for
``k = 2..n`` of each pose coordinate; ``a_i1, b_i1, a_i0`` follow from the
rest-to-rest conditions (eq. 27), which therefore hold exactly at both ends of
the period (:func:`agents.estimation.fourier.rest_to_rest_coefficients`).
Pose, velocity and acceleration bounds are linear in the decision vector and
imposed on a time grid (constant Jacobian); the result is then checked on a
fine grid and scaled down (which keeps rest-to-rest) if it overshoots between
grid points. SLSQP runs from several seeded random starts.

Objectives
----------
* ``"j1"``: the paper's ``J1 = cond(W) - sum_i q_i RMS(X_i)`` (eq. 26).
* ``"a_optimal"`` / ``"d_optimal"``: log-trace / log-determinant of the
  linearised covariance of pi-hat (pose noise propagated through the Fourier
  filter and the regressor, :mod:`agents.estimation.covariance`), with pi
  scaled by nominal magnitudes so that the criterion weighs relative errors.
  Unlike ``cond(W)``, this accounts for regressor noise growing as
  ``(k w_f)^2`` with the harmonic and for the actual noise levels.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from agents.estimation.covariance import parameter_covariance
from agents.estimation.fourier import FourierTrajectory, harmonic_basis, rest_to_rest_coefficients
from agents.estimation.params import InertialParams, inertia_to_vector
from agents.estimation.processing import DEFAULT_SAMPLE_HZ
from agents.estimation.regressor import stack_regressor
from cobot_envs.robots.cobot import CobotModel

OBJECTIVES = ("j1", "a_optimal", "d_optimal")

#: Default pose half-ranges (m, rad) about the start pose.
DEFAULT_POSE_BOUNDS: tuple[float, ...] = (0.4, 0.4, 0.4, 0.5, 0.5, 0.5)


@dataclass(frozen=True)
class ExcitationBounds:
    """Symmetric bounds about the rest pose: ``|X_i| <= pose_i`` etc. (eq. 27).

    Use :meth:`for_model` to derive the velocity and acceleration bounds
    from a :class:`CobotModel` (constants are never copied here).

    Attributes:
        velocity: Bounds on ``X_dot`` (m/s, rad/s).
        acceleration: Bounds on ``X_ddot`` (m/s^2, rad/s^2).
        pose: Half-ranges of ``[x, y, z, phi, theta, psi]`` (m, rad); the
            default keeps a robot + load of about 0.5 m radius inside the
            2 m x 2 m free cross-section of the module around a central start,
            and the Euler angles far from gimbal lock.
    """

    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    pose: tuple[float, ...] = DEFAULT_POSE_BOUNDS

    def __post_init__(self) -> None:
        for name in ("pose", "velocity", "acceleration"):
            v = getattr(self, name)
            if len(v) != 6 or min(v) <= 0 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"ExcitationBounds.{name} must be 6 finite numbers > 0, got {v}")

    @classmethod
    def for_model(
        cls,
        model: CobotModel | None = None,
        system_mass: float = 12.8,
        system_inertia: float = 0.5,
        *,
        pose: tuple[float, ...] = DEFAULT_POSE_BOUNDS,
        margin: float = 0.3,
    ) -> ExcitationBounds:
        """Velocity and acceleration bounds from the robot's limits with a load.

        Per axis (all axes may peak together, hence ``1/sqrt(3)``):
        velocity ``max_speed/sqrt(3)`` and ``max_rate/sqrt(3)``; acceleration
        ``margin * force_ball_radius / (sqrt(3) m)`` and
        ``margin * torque_ball_radius / (sqrt(3) J)``; the rest of the
        actuation is left for feedback and for the CoM-offset torque.

        Args:
            model: The robot (default :class:`CobotModel`).
            system_mass: Largest expected robot + load mass (kg); the default is
                the paper's mean + 2 sigma (8.8 + 2 x 2).
            system_inertia: Largest expected inertia about P_c (kg m^2); the
                default covers the paper's loads with the parallel-axis term.
            pose: Pose half-ranges (free space of the module around the start).
            margin: Fraction of the actuation given to the feed-forward.

        Returns:
            The bounds.
        """
        model = model or CobotModel()
        r3 = math.sqrt(3.0)
        lin_a = margin * model.force_ball_radius / (r3 * system_mass)
        ang_a = margin * model.torque_ball_radius / (r3 * system_inertia)
        return cls(pose=pose, velocity=(model.max_speed / r3,) * 3 + (model.max_rate / r3,) * 3,
                   acceleration=(lin_a,) * 3 + (ang_a,) * 3)


def default_nominal_load() -> InertialParams:
    """Mean of the paper's load distribution (used by the covariance objectives)."""
    j = np.full((3, 3), -0.06) + np.diag([0.21, 0.21, 0.21])
    return InertialParams(mass=8.8, com_offset=np.zeros(3), inertia_com=j)


@dataclass(frozen=True)
class ExcitationConfig:
    """Settings of the excitation design.

    Attributes:
        period: T_f in s.
        n_harmonics: n (>= 2: rest-to-rest uses three conditions per coordinate).
        objective: One of ``"j1"``, ``"a_optimal"``, ``"d_optimal"``.
        rms_weights: q of eq. 26 (J1 only).
        grid: Samples per period for W and the bounds during optimisation.
        check_grid: Samples per period of the final bound check (then polished).
        restarts: Number of seeded random starts.
        maxiter: SLSQP iteration limit per start.
        seed: Seed of the starts.
        nominal: Load used to linearise the covariance objectives.
        pose_noise_std: Pose noise (6,) of the covariance objectives.
        sample_hz: Sampling rate assumed by the covariance objectives.
        cycles: Cycles averaged, assumed by the covariance objectives.
        offset_scale: CoM offset scale (m) used to weigh ``m p_off``.
    """

    period: float = 20.0
    n_harmonics: int = 3
    objective: str = "j1"
    rms_weights: tuple[float, ...] = (1.0,) * 6
    grid: int = 60
    check_grid: int = 2000
    restarts: int = 4
    maxiter: int = 150
    seed: int = 0
    nominal: InertialParams = field(default_factory=default_nominal_load)
    pose_noise_std: tuple[float, ...] = (0.05, 0.05, 0.05, 0.03, 0.03, 0.03)
    sample_hz: float = DEFAULT_SAMPLE_HZ
    cycles: int = 10
    offset_scale: float = 0.08

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"ExcitationConfig.objective must be one of {OBJECTIVES}, got "
                             f"{self.objective!r}")
        if self.n_harmonics < 2:
            raise ValueError(f"ExcitationConfig.n_harmonics must be >= 2, got {self.n_harmonics}")
        if self.grid < 4 * self.n_harmonics:
            raise ValueError(f"ExcitationConfig.grid must be >= 4 n_harmonics, got {self.grid}")
        if self.period <= 0 or self.restarts < 1 or self.maxiter < 1:
            raise ValueError("ExcitationConfig.period, restarts and maxiter must be positive")
        if len(self.rms_weights) != 6 or len(self.pose_noise_std) != 6:
            raise ValueError("ExcitationConfig.rms_weights and pose_noise_std need 6 entries")


@dataclass(frozen=True)
class ExcitationDesign:
    """Result of :func:`design_excitation`.

    Attributes:
        trajectory: The designed trajectory (starts and ends at rest at zero).
        cond_w: cond(W) of the trajectory on the design grid.
        objective: Objective value of the chosen start.
        objective_name: Which objective was minimised.
        bound_ratio: Largest |quantity| / bound in continuous time (<= 1).
        rest_violation: Largest |X|, |X_dot|, |X_ddot| at both ends.
        start_objectives: Objective value reached from every start.
        wall_time_s: Design wall time.
    """

    trajectory: FourierTrajectory
    cond_w: float
    objective: float
    objective_name: str
    bound_ratio: float
    rest_violation: float
    start_objectives: tuple[float, ...]
    wall_time_s: float


class _Problem:
    """Linear maps from the decision vector to X, X_dot, X_ddot on a grid."""

    def __init__(self, cfg: ExcitationConfig, bounds: ExcitationBounds, samples: int) -> None:
        self.cfg = cfg
        self.n_free = 2 * (cfg.n_harmonics - 1)
        self.times = np.arange(samples) * cfg.period / samples
        maps = [np.empty((samples, self.n_free)) for _ in range(3)]
        for j in range(self.n_free):
            free = np.zeros((6, 2, cfg.n_harmonics - 1))
            free[0].flat[j] = 1.0
            traj = FourierTrajectory(cfg.period, *rest_to_rest_coefficients(cfg.period, free))
            for m, q in zip(maps, traj.evaluate(self.times), strict=True):
                m[:, j] = q[:, 0]
        self.px, self.pv, self.pa = maps
        self.limits = [np.asarray(b, float) for b in (bounds.pose, bounds.velocity,
                                                      bounds.acceleration)]

    def kinematics(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zz = z.reshape(6, self.n_free)
        return self.px @ zz.T, self.pv @ zz.T, self.pa @ zz.T

    def bound_ratio(self, z: np.ndarray) -> float:
        return float(max(np.max(np.abs(q) / lim) for q, lim in zip(self.kinematics(z),
                                                                   self.limits, strict=True)))

    def constraint_jacobian(self) -> np.ndarray:
        rows = []
        for p, lim in zip((self.px, self.pv, self.pa), self.limits, strict=True):
            for i in range(6):
                block = np.zeros((p.shape[0], 6 * self.n_free))
                block[:, i * self.n_free:(i + 1) * self.n_free] = p / lim[i]
                rows.append(block)
        g = np.vstack(rows)
        return np.vstack([-g, g])  # 1 - g z >= 0 and 1 + g z >= 0

    def trajectory(self, z: np.ndarray) -> FourierTrajectory:
        free = z.reshape(6, 2, self.cfg.n_harmonics - 1)
        return FourierTrajectory(self.cfg.period, *rest_to_rest_coefficients(self.cfg.period, free))


def bound_ratio(trajectory: FourierTrajectory, bounds: ExcitationBounds,
                samples: int = 2000) -> float:
    """Largest ``|X_i| / pose_i``, ``|X_dot_i| / velocity_i``, ``|X_ddot_i| / acceleration_i``.

    The maxima are located on a grid of ``samples`` points per period and then
    polished by a bounded scalar search around each grid maximum, so the
    result is the continuous-time maximum to about 1e-12.

    Args:
        trajectory: Trajectory to check.
        bounds: The bounds.
        samples: Grid points per period.

    Returns:
        The ratio (<= 1 means every bound holds).
    """
    dt = trajectory.period / samples
    t = np.arange(samples) * dt
    limits = [np.asarray(b, float) for b in (bounds.pose, bounds.velocity, bounds.acceleration)]
    worst = 0.0
    for order, (q, lim) in enumerate(zip(trajectory.evaluate(t), limits, strict=True)):
        for i in range(6):
            j = int(np.argmax(np.abs(q[:, i])))

            def neg(tt: float, order: int = order, i: int = i) -> float:
                return -abs(float(trajectory.evaluate(np.array([tt]))[order][0, i]))

            res = scipy.optimize.minimize_scalar(neg, bounds=(t[j] - dt, t[j] + dt),
                                                 method="bounded", options={"xatol": 1e-10})
            peak = max(abs(float(q[j, i])), -float(res.fun))
            worst = max(worst, peak / lim[i])
    return worst


def _cond(w: np.ndarray) -> float:
    s = np.linalg.svd(w, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 1e-300 else 1e300


def _parameter_scales(cfg: ExcitationConfig) -> np.ndarray:
    nom = cfg.nominal
    jv = inertia_to_vector(nom.inertia_body)
    j_scale = float(np.linalg.norm(jv)) / math.sqrt(6.0)
    return np.array([nom.mass] + [nom.mass * cfg.offset_scale] * 3 + [j_scale] * 6)


def _objective_fn(prob: _Problem):  # noqa: ANN202 - internal closure factory
    cfg = prob.cfg
    q = np.asarray(cfg.rms_weights, float)
    scales = _parameter_scales(cfg)
    pi_nom = cfg.nominal.pi
    averaged = cfg.cycles * cfg.period * cfg.sample_hz

    def j1(z: np.ndarray) -> float:
        x, v, a = prob.kinematics(z)
        rms = np.sqrt(np.mean(x**2, axis=0))
        return _cond(stack_regressor(x, v, a)) - float(q @ rms)

    def cov_obj(z: np.ndarray) -> float:
        x, v, a = prob.kinematics(z)
        w = stack_regressor(x, v, a)
        if _cond(w) > 1e10:
            return 1e3
        cov = parameter_covariance(prob.times, cfg.period, cfg.n_harmonics, x, v, a, pi_nom,
                                   np.asarray(cfg.pose_noise_std), averaged)
        rel = cov / np.outer(scales, scales)
        if cfg.objective == "a_optimal":
            return float(np.log(np.trace(rel)))
        sign, logdet = np.linalg.slogdet(rel)
        return float(logdet / 10.0) if sign > 0 else 1e3

    return j1 if cfg.objective == "j1" else cov_obj


def trajectory_cond(trajectory: FourierTrajectory, samples: int = 200) -> float:
    """cond(W) of a trajectory sampled uniformly over one period."""
    t = np.arange(samples) * trajectory.period / samples
    return _cond(stack_regressor(*trajectory.evaluate(t)))


def design_excitation(
    config: ExcitationConfig | None = None, bounds: ExcitationBounds | None = None
) -> ExcitationDesign:
    """Design an excitation trajectory (eq. 25-27) by SLSQP with seeded restarts.

    Args:
        config: :class:`ExcitationConfig` (defaults if None).
        bounds: :class:`ExcitationBounds` (``ExcitationBounds.for_model()`` if None).

    Returns:
        :class:`ExcitationDesign` of the best start that satisfies the bounds.
    """
    cfg = config or ExcitationConfig()
    bnd = bounds or ExcitationBounds.for_model()
    start = time.perf_counter()
    prob = _Problem(cfg, bnd, cfg.grid)
    fun = _objective_fn(prob)
    jac_g = prob.constraint_jacobian()
    cons = {"type": "ineq", "fun": lambda z: 1.0 + jac_g @ z, "jac": lambda z: jac_g}
    rng = np.random.default_rng(cfg.seed)
    best: tuple[float, np.ndarray] | None = None
    values = []
    for _ in range(cfg.restarts):
        z0 = rng.standard_normal(6 * prob.n_free)
        z0 *= 0.7 / prob.bound_ratio(z0)
        res = scipy.optimize.minimize(fun, z0, method="SLSQP", constraints=[cons],
                                      options={"maxiter": cfg.maxiter, "ftol": 1e-7})
        z = res.x
        ratio = bound_ratio(prob.trajectory(z), bnd, cfg.check_grid)
        if ratio > 1.0:
            z = z / (ratio * (1.0 + 1e-9))
        value = float(fun(z))
        values.append(value)
        if best is None or value < best[0]:
            best = (value, z)
    assert best is not None
    traj = prob.trajectory(best[1])
    return ExcitationDesign(
        trajectory=traj, cond_w=_cond(stack_regressor(*prob.kinematics(best[1]))),
        objective=best[0], objective_name=cfg.objective,
        bound_ratio=bound_ratio(traj, bnd, cfg.check_grid),
        rest_violation=traj.rest_violation(), start_objectives=tuple(values),
        wall_time_s=time.perf_counter() - start,
    )


__all__ = [
    "OBJECTIVES",
    "ExcitationBounds",
    "ExcitationConfig",
    "ExcitationDesign",
    "FourierTrajectory",
    "bound_ratio",
    "default_nominal_load",
    "design_excitation",
    "harmonic_basis",
    "trajectory_cond",
]
