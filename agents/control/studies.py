"""Closed-loop studies of the pose tracker: convergence, far goals, pose noise, an unmodelled load.

These are the numbers the docs and ``cobot bench`` report; the unit tests
run them on small seeded samples. All runs are deterministic for a seed.

* :func:`convergence_study`: random initial conditions (position error up to
  2 m, attitude error up to 170 deg, body rate up to 30 deg/s) regulated to a
  set-point on eq. 6 (RK4, 50 Hz zero-order hold); time to reach and stay
  within 2 cm / 1 deg, and the exponential rate of the error.
* :func:`far_goal_study`: a step to a goal metres away (far beyond one step of
  authority): overshoot, |u| and saturation, with and without the speed/rate
  limits.
* :func:`noise_study`: 5 mm / 0.5 deg white pose noise on the measurement.
* :func:`load_study`: an unmodelled 5 kg box attached off-centre at the
  gripper, in the pybullet world.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from agents.control.closed_loop import Trajectory, simulate_rk4, simulate_world
from agents.control.reference import HoldPose, MinJerkPose
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import PoseTracker, TrackerGains
from cobot_envs.world.sensors import SensorNoise

POSITION_TOL = 0.02
ATTITUDE_TOL = math.radians(1.0)


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_initial_state(rng: np.random.Generator, max_position: float = 2.0,
                         max_angle: float = math.radians(170.0),
                         max_rate: float = math.radians(30.0),
                         max_speed: float = 0.0) -> BodyState:
    """Error state w.r.t. the origin/identity: random directions, magnitudes uniform."""
    p = _unit(rng) * rng.uniform(0.0, max_position)
    q = Rotation.from_rotvec(_unit(rng) * rng.uniform(0.0, max_angle)).as_quat()
    w = _unit(rng) * rng.uniform(0.0, max_rate)
    v = _unit(rng) * rng.uniform(0.0, max_speed)
    return BodyState(p, q, v, w)


def _fit_rate(t: np.ndarray, err: np.ndarray, hi: float, lo: float) -> float | None:
    """-slope of log(err) by least squares over the tail where lo < err <= hi, after
    the last time err exceeded hi."""
    above = np.nonzero(err > hi)[0]
    start = int(above[-1]) + 1 if len(above) else 0
    sel = np.arange(start, len(t))
    sel = sel[err[sel] > lo]
    if len(sel) < 5:
        return None
    slope = np.polyfit(t[sel], np.log(err[sel]), 1)[0]
    return float(-slope)


def converged_time(traj: Trajectory, position_tol: float = POSITION_TOL,
                   attitude_tol: float = ATTITUDE_TOL) -> float | None:
    """First time after which both errors stay within tolerance to the end (None: never)."""
    bad = (traj.position_error >= position_tol) | (traj.attitude_error >= attitude_tol)
    idx = np.nonzero(bad)[0]
    if len(idx) == 0:
        return float(traj.t[0])
    if idx[-1] == len(bad) - 1:
        return None
    return float(traj.t[idx[-1] + 1])


def convergence_case(state0: BodyState, *, model: CobotModel | None = None,
                     gains: TrackerGains | None = None, duration: float = 25.0,
                     control_hz: float = 50.0) -> dict[str, float | bool | None]:
    """Regulate ``state0`` to the origin/identity and measure convergence."""
    tracker = PoseTracker(model, gains)
    traj = simulate_rk4(tracker, HoldPose((0.0, 0.0, 0.0)), state0, duration,
                        control_hz=control_hz)
    t_conv = converged_time(traj)
    e = np.hypot(traj.position_error / POSITION_TOL, traj.attitude_error / ATTITUDE_TOL)
    return {
        "position0": float(np.linalg.norm(state0.position)),
        "angle0_deg": math.degrees(traj.attitude_error[0]),
        "rate0_deg_s": math.degrees(float(np.linalg.norm(state0.angular_velocity))),
        "converged": t_conv is not None, "t_converged": t_conv,
        "rate": _fit_rate(traj.t, e, 1.0, 1e-4),
        "position_rate": _fit_rate(traj.t, traj.position_error, POSITION_TOL, 1e-6),
        "attitude_rate": _fit_rate(traj.t, traj.attitude_error, ATTITUDE_TOL, 1e-6),
        "final_position_error": float(traj.position_error[-1]),
        "final_attitude_error_deg": math.degrees(traj.attitude_error[-1]),
        "u_max": float(traj.u_max.max()), "saturation_fraction": traj.saturation_fraction,
    }


def convergence_study(n: int = 100, seed: int = 0, duration: float = 25.0,
                      gains: TrackerGains | None = None) -> dict[str, object]:
    """Regulation to a set-point from ``n`` seeded random initial conditions.

    Returns:
        Summary (``all_converged``, ``t_converged_max`` / median, ``rate_min`` /
        median of the log error norm (1/s), position/attitude rates, ``u_max``,
        saturation) and the per-case rows under ``cases``.
    """
    rng = np.random.default_rng(seed)
    cases = [convergence_case(random_initial_state(rng), gains=gains, duration=duration)
             for _ in range(n)]

    def col(key: str) -> np.ndarray:
        return np.array([c[key] for c in cases if c[key] is not None], dtype=float)

    tc = col("t_converged")
    return {
        "n": n, "seed": seed, "duration": duration,
        "all_converged": all(c["converged"] for c in cases),
        "converged": int(sum(bool(c["converged"]) for c in cases)),
        "t_converged_median": float(np.median(tc)) if len(tc) else None,
        "t_converged_max": float(np.max(tc)) if len(tc) else None,
        "rate_median": float(np.median(col("rate"))), "rate_min": float(np.min(col("rate"))),
        "position_rate_median": float(np.median(col("position_rate"))),
        "attitude_rate_median": float(np.median(col("attitude_rate"))),
        "u_max": float(np.max(col("u_max"))),
        "saturation_fraction_mean": float(np.mean(col("saturation_fraction"))),
        "cases": cases,
    }


def far_goal_study(distance_vector: tuple[float, float, float] = (6.0, 1.5, -1.0),
                   yaw_deg: float = 120.0, gains: TrackerGains | None = None,
                   duration: float = 40.0) -> dict[str, float]:
    """Step from rest at the origin to a far set-point: overshoot along the line of
    travel (fraction of the distance), |u| max, saturation, final errors."""
    goal = np.asarray(distance_vector, dtype=float)
    qg = Rotation.from_euler("z", yaw_deg, degrees=True).as_quat()
    s0 = BodyState(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    tracker = PoseTracker(gains=gains)
    traj = simulate_rk4(tracker, HoldPose(goal, qg), s0, duration)
    dist = float(np.linalg.norm(goal))
    along = traj.states[:, :3] @ (goal / dist)
    t_conv = converged_time(traj)
    return {"distance": dist, "overshoot": float(max(0.0, (along.max() - dist) / dist)),
            "u_max": float(traj.u_max.max()), "saturation_fraction": traj.saturation_fraction,
            "max_speed": float(np.linalg.norm(traj.states[:, 7:10], axis=1).max()),
            "max_rate_deg_s": math.degrees(float(
                np.linalg.norm(traj.states[:, 10:13], axis=1).max())),
            "t_converged": t_conv if t_conv is not None else math.nan,
            "final_position_error": float(traj.position_error[-1])}


def _steady(traj: Trajectory, after: float) -> dict[str, float]:
    k = traj.t >= after
    return {"rms_position_error": float(np.sqrt(np.mean(traj.position_error[k] ** 2))),
            "max_position_error": float(np.max(traj.position_error[k])),
            "rms_attitude_error_deg": math.degrees(float(np.sqrt(np.mean(
                traj.attitude_error[k] ** 2)))),
            "max_attitude_error_deg": math.degrees(float(np.max(traj.attitude_error[k]))),
            "u_max": float(traj.u_max.max()), "saturation_fraction": traj.saturation_fraction}


def noise_study(position_std: float = 0.005, attitude_std: float = math.radians(0.5),
                duration: float = 30.0, settle: float = 10.0, seed: int = 0) -> dict[str, float]:
    """Hold a set-point 0.5 m / 60 deg away with white pose noise on the measurement
    (velocities exact); steady-state true errors after ``settle`` seconds."""
    s0 = BodyState(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    goal_q = Rotation.from_euler("z", 60.0, degrees=True).as_quat()
    traj = simulate_rk4(PoseTracker(), HoldPose((0.5, 0.0, 0.0), goal_q), s0, duration,
                        noise=SensorNoise(position=position_std, attitude=attitude_std),
                        seed=seed)
    return {"position_noise": position_std, "attitude_noise_deg": math.degrees(attitude_std),
            **_steady(traj, settle)}


def load_study(load_mass: float = 5.0, offset_x: float = 0.08, duration: float = 40.0,
               settle: float = 25.0, noise: SensorNoise | None = None,
               seed: int = 0) -> dict[str, float]:
    """A 0.2 m cube of ``load_mass`` kg attached at the gripper (its +Y face centre
    ``offset_x`` m off the body's Y axis), unknown to the tracker, which flies a
    1.1 m / 90 deg min-jerk move in the pybullet world; transient and steady errors."""
    s0 = BodyState(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    model = CobotModel()
    half = 0.1
    load = LoadSpec(size=(2 * half,) * 3, mass=load_mass, name="unmodelled_load")
    centre = np.array([offset_x, model.gripper_point[1] - half, 0.0])
    ref = MinJerkPose((0, 0, 0), (0, 0, 0, 1), (1.0, 0.5, 0.0),
                      Rotation.from_euler("z", 90.0, degrees=True).as_quat(), model=model)
    traj = simulate_world(PoseTracker(model), ref, s0, duration, load=load,
                          load_position_body=centre,
                          load_point=np.array([-offset_x, half, 0.0]), noise=noise, seed=seed)
    combined_com = load_mass * np.linalg.norm(centre) / (load_mass + model.mass)
    return {"load_mass": load_mass, "combined_com_offset": float(combined_com),
            "reference_duration": ref.duration,
            "transient_max_position_error": float(traj.position_error.max()),
            "transient_max_attitude_error_deg": math.degrees(float(traj.attitude_error.max())),
            "stable": bool(np.all(np.isfinite(traj.position_error))
                           and traj.position_error[-1] < 0.05),
            **_steady(traj, settle)}
