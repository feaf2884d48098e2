"""Exact measurement data from the Newton-Euler equations (eq. 14-15).

The wrench is computed *directly* from eq. 14-15 with ``(m, p_off, J_s)``,
not through the regressor, so that recovering the parameters from these data
checks the regressor (eq. 16-18) independently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.estimation.fourier import FourierTrajectory
from agents.estimation.params import InertialParams
from agents.estimation.regressor import body_kinematics


def newton_euler_wrench(
    params: InertialParams, pose: np.ndarray, pose_dot: np.ndarray, pose_ddot: np.ndarray
) -> np.ndarray:
    """Body wrench ``[F; M]`` about P_c that produces the given motion (eq. 14-15).

    ``F = R^T m (p_c_ddot + R (w_dot x p + w x (w x p)))`` and
    ``M = J_s w_dot + w x J_s w + p x F`` with ``p = p_off``.

    Args:
        params: True inertial parameters of robot + load.
        pose: X, shape ``(N, 6)``.
        pose_dot: X_dot, shape ``(N, 6)``.
        pose_ddot: X_ddot, shape ``(N, 6)``.

    Returns:
        Wrenches, shape ``(N, 6)``.
    """
    rot, _, w, wd = body_kinematics(pose, pose_dot, pose_ddot)
    p = params.com_offset
    acc_world = np.asarray(pose_ddot, dtype=float)[:, 0:3]
    lever = np.cross(wd, p) + np.cross(w, np.cross(w, p))
    rhs_world = params.mass * (acc_world + np.einsum("nij,nj->ni", rot, lever))  # eq. 14: = R F
    force = np.einsum("nji,nj->ni", rot, rhs_world)
    js = params.inertia_com
    moment = wd @ js.T + np.cross(w, w @ js.T) + np.cross(p, force)  # eq. 15
    return np.hstack([force, moment])


@dataclass(frozen=True)
class SyntheticData:
    """Sampled measurements along a trajectory.

    Attributes:
        t: Sample times, shape ``(N,)``.
        pose: Measured pose X (with noise if requested), shape ``(N, 6)``.
        wrench: Applied wrench (with noise if requested), shape ``(N, 6)``.
        true_pose: Noise-free pose, shape ``(N, 6)``.
    """

    t: np.ndarray
    pose: np.ndarray
    wrench: np.ndarray
    true_pose: np.ndarray


def synthetic_data(
    trajectory: FourierTrajectory,
    params: InertialParams,
    *,
    cycles: int,
    sample_hz: float,
    pose_noise_std: np.ndarray | float = 0.0,
    wrench_noise_std: np.ndarray | float = 0.0,
    rng: np.random.Generator | None = None,
    transient: tuple[float, float] | None = None,
) -> SyntheticData:
    """Exact data from eq. 14-15 along ``trajectory`` for ``cycles`` periods.

    Args:
        trajectory: The executed trajectory (the "truth").
        params: True parameters.
        cycles: Number of periods C.
        sample_hz: Sampling rate in Hz (``period * sample_hz`` must be an integer).
        pose_noise_std: Gaussian pose noise std, scalar or (6,).
        wrench_noise_std: Gaussian wrench noise std, scalar or (6,).
        rng: Random generator (required if any noise is non-zero).
        transient: Optional ``(amplitude, time_constant)``: a decaying start-up
            error ``amplitude * exp(-t / tau)`` added to every pose coordinate
            (the wrench stays that of the reference), to emulate transient cycles.

    Returns:
        :class:`SyntheticData`.
    """
    n_per = round(trajectory.period * sample_hz)
    if n_per < 4 or abs(n_per - trajectory.period * sample_hz) > 1e-6:
        raise ValueError(f"period*sample_hz must be an integer >= 4, got "
                         f"{trajectory.period * sample_hz}")
    if cycles < 1:
        raise ValueError(f"cycles must be >= 1, got {cycles}")
    t = np.arange(cycles * n_per) / sample_hz
    x, xd, xdd = trajectory.evaluate(t)
    wrench = newton_euler_wrench(params, x, xd, xdd)
    pose = x.copy()
    if transient is not None:
        amp, tau = transient
        pose = pose + amp * np.exp(-t / tau)[:, None]
    pn = np.broadcast_to(np.asarray(pose_noise_std, dtype=float), (6,))
    wn = np.broadcast_to(np.asarray(wrench_noise_std, dtype=float), (6,))
    if np.any(pn > 0) or np.any(wn > 0):
        if rng is None:
            raise ValueError("rng is required when noise is requested")
        pose = pose + rng.standard_normal(pose.shape) * pn
        wrench = wrench + rng.standard_normal(wrench.shape) * wn
    return SyntheticData(t=t, pose=pose, wrench=wrench, true_pose=x)
