"""Loads x trajectories estimation study (paper Fig. 8) with a pluggable tracker.

A *tracking callback* has the signature

    track(trajectory, model, load_params, seed) -> (t, pose, wrench, saturated_fraction)

* ``trajectory``: the :class:`FourierTrajectory` to track (starts at rest at
  zero; shift it with ``trajectory.shifted(origin)`` for a world start pose);
* ``model``: the robot's :class:`CobotModel` (what the controller knows);
* ``load_params``: the true combined :class:`InertialParams` (what the
  simulator must use);
* returns uniform sample times ``t`` (N,) starting at a cycle start, the
  *measured* pose ``X`` (N, 6) with Euler angles unwrapped (noise included),
  the applied body wrench ``[F; M]`` about P_c (N, 6) (e.g. ``A @ u``), and the
  fraction of saturated rotor commands.

:class:`PerfectTracking` is a pure-numpy callback: the reference is followed
exactly, the wrench is the exact one of eq. 14-15 along it, and Gaussian
noise is added to the pose (and optionally the wrench).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from agents.estimation.covariance import percent_error_samples, physical_covariance
from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters
from agents.estimation.fourier import FourierTrajectory
from agents.estimation.params import InertialParams, inertia_to_vector
from agents.estimation.processing import DEFAULT_SAMPLE_HZ
from agents.estimation.synthetic import newton_euler_wrench
from cobot_envs.robots.cobot import CobotModel

TrackResult = tuple[np.ndarray, np.ndarray, np.ndarray, float]
TrackFn = Callable[[FourierTrajectory, CobotModel, InertialParams, int], TrackResult]

#: The paper's measurement noise: 0.05 m on positions, 0.03 rad on attitudes.
PAPER_POSE_NOISE: tuple[float, ...] = (0.05, 0.05, 0.05, 0.03, 0.03, 0.03)


@dataclass(frozen=True)
class PerfectTracking:
    """Tracking callback with exact tracking and exact wrenches (no simulator).

    Attributes:
        cycles: Number of periods C tracked.
        sample_hz: Sampling rate in Hz.
        pose_noise_std: Pose noise std (6,).
        wrench_noise_std: Wrench noise std (6,).
    """

    cycles: int = 10
    sample_hz: float = DEFAULT_SAMPLE_HZ
    pose_noise_std: tuple[float, ...] = PAPER_POSE_NOISE
    wrench_noise_std: tuple[float, ...] = (0.0,) * 6

    def __call__(self, trajectory: FourierTrajectory, model: CobotModel,
                 load_params: InertialParams, seed: int) -> TrackResult:
        """Sample C cycles of the reference with noise; see the module docstring."""
        n_per = round(trajectory.period * self.sample_hz)
        if abs(n_per - trajectory.period * self.sample_hz) > 1e-6:
            raise ValueError("PerfectTracking needs period * sample_hz to be an integer")
        rng = np.random.default_rng(seed)
        t = np.arange(self.cycles * n_per) / self.sample_hz
        x, xd, xdd = trajectory.evaluate(t)
        wrench = newton_euler_wrench(load_params, x, xd, xdd)
        u = wrench @ np.asarray(model.actuation_inverse).T
        saturated = float(np.mean(np.max(np.abs(u), axis=1) > 1.0))
        pose = x + rng.standard_normal(x.shape) * np.asarray(self.pose_noise_std)
        wrench = wrench + rng.standard_normal(wrench.shape) * np.asarray(self.wrench_noise_std)
        return t, pose, wrench, saturated


def _one_estimate(task: tuple) -> dict[str, object]:
    """One load x trajectory estimate (module level so that worker processes can run it)."""
    i, j, load, traj, track, model, base, s, floor_draws = task
    t0 = time.perf_counter()
    t, pose, wrench, sat = track(traj, model, load, s)
    track_time = time.perf_counter() - t0
    cfg = dataclasses.replace(base, n_ref=traj.n_harmonics,
                              n_end=max(base.n_end, traj.n_harmonics))
    res = estimate_inertial_parameters(t, pose, wrench, traj.period, cfg, truth=load)
    rec: dict[str, object] = {
        "load": i, "trajectory": j, "seed": s,
        "truth": load.as_dict(),
        "saturated_fraction": sat,
        "tracking_wall_time_s": track_time,
        **res.as_dict(),
    }
    info = getattr(track, "last_info", None)
    if info:
        rec["tracking"] = dict(info)
    if res.pi_hat is not None:
        cov_phys = physical_covariance(load.pi, res.cov_pi)
        rec["floor_samples"] = percent_error_samples(
            load.mass, load.com_offset, inertia_to_vector(load.inertia_body), cov_phys,
            floor_draws, np.random.default_rng(s))
    return rec


def run_estimation_study(
    loads: Sequence[InertialParams],
    trajectories: Sequence[FourierTrajectory],
    track: TrackFn,
    model: CobotModel | None = None,
    config: EstimatorConfig | None = None,
    seed: int = 0,
    floor_draws: int = 500,
    workers: int = 1,
    on_done: Callable[[dict[str, object]], None] | None = None,
) -> list[dict[str, object]]:
    """Run every load with every trajectory and estimate (Algorithm 1).

    Args:
        loads: True combined parameters.
        trajectories: Excitation trajectories.
        track: Tracking callback (see the module docstring). If it has a
            ``last_info`` dict after a call (e.g.
            :class:`agents.estimation.pybullet_tracking.PybulletTracking`), it is
            kept as ``tracking`` in the record.
        model: Robot model (default :class:`CobotModel`).
        config: Estimator settings; ``n_ref`` is set per trajectory to its
            harmonic count when it is lower.
        seed: Base seed; estimate ``(i, j)`` uses ``seed * 1000 + i * 100 + j``.
        floor_draws: Draws of the linearised error model kept per estimate
            (``floor_samples`` in the record, for pooled floors).
        workers: Processes running estimates in parallel (1 = in this process);
            the callback must then be picklable. Results do not depend on it.
        on_done: Called with each record as its estimate finishes (in order), e.g. to
            advance a progress bar.

    Returns:
        One JSON-friendly record per estimate, in (load, trajectory) order
        (``floor_samples`` holds arrays; drop it before serialising).
    """
    model = model or CobotModel()
    base = config or EstimatorConfig()
    tasks = [(i, j, load, traj, track, model, base, seed * 1000 + i * 100 + j, floor_draws)
             for i, load in enumerate(loads) for j, traj in enumerate(trajectories)]
    records: list[dict[str, object]] = []
    if workers <= 1 or len(tasks) <= 1:
        results: Iterable[dict[str, object]] = map(_one_estimate, tasks)
        for rec in results:
            records.append(rec)
            if on_done is not None:
                on_done(rec)
        return records
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
        for rec in pool.map(_one_estimate, tasks):
            records.append(rec)
            if on_done is not None:
                on_done(rec)
    return records


def summarise(records: Sequence[dict[str, object]]) -> dict[str, object]:
    """Medians of percent and absolute errors, pooled linearised floor, bias.

    Args:
        records: Output of :func:`run_estimation_study`.

    Returns:
        JSON-friendly summary.
    """
    ok = [r for r in records if r.get("errors")]
    out: dict[str, object] = {"estimates": len(records), "with_numbers": len(ok)}
    if not ok:
        return out
    errs = {k: np.array([r["errors"][k] for r in ok]) for k in ok[0]["errors"]}  # type: ignore[index]
    out["median"] = {k: float(np.median(v)) for k, v in errs.items() if k != "mass_signed"}
    signed = errs["mass_signed"]
    out["mass_bias_kg"] = {"mean": float(np.mean(signed)),
                           "stderr": float(np.std(signed, ddof=1) / np.sqrt(len(signed)))
                           if len(signed) > 1 else float("nan")}
    pooled = [r["floor_samples"] for r in ok if "floor_samples" in r]
    if pooled:
        out["linearised_floor_median_pct"] = {
            k: float(np.median(np.concatenate([p[k] for p in pooled])))  # type: ignore[index]
            for k in ("mass", "inertia", "com_offset")}
    out["median_cond_w"] = float(np.median([r["cond_w"] for r in ok]))  # type: ignore[misc]
    out["median_processing_s"] = float(np.median([r["wall_time_s"] for r in ok]))  # type: ignore[misc]
    out["physical_fraction"] = float(np.mean([bool(r["physical"]) for r in ok]))
    out["n_selected"] = sorted({int(r["n_selected"]) for r in ok})  # type: ignore[call-overload]
    out["median_cycles_used"] = float(np.median([r["cycles_used"] for r in ok]))  # type: ignore[misc]
    out["median_saturated_fraction"] = float(np.median([r["saturated_fraction"] for r in ok]))  # type: ignore[misc]
    tracked = [r["tracking"] for r in ok if isinstance(r.get("tracking"), dict)]
    if tracked:
        out["median_tracking"] = {
            k: float(np.median([t[k] for t in tracked]))
            for k in ("rms_position_m", "rms_attitude_deg", "median_control_us", "wall_time_s")
            if all(k in t for t in tracked)}
    return out


def benchmark(seed: int = 0, objective: str = "j1", restarts: int = 3) -> dict[str, float]:
    """Wall times of one excitation design and of one estimate (processing only).

    Paper settings: T_f = 20 s, n = 3, C = 10 cycles at DEFAULT_SAMPLE_HZ, paper noise,
    harmonics 3..10 searched, perfect tracking for the data.

    Args:
        seed: Seed of the load draw, the design and the noise.
        objective: Excitation objective.
        restarts: SLSQP starts of the design.

    Returns:
        ``{"design_s", "processing_s", "tracking_s"}``.
    """
    from agents.estimation.excitation import ExcitationConfig, design_excitation
    from agents.estimation.loads_paper import sample_paper_loads

    model = CobotModel()
    load = sample_paper_loads(1, np.random.default_rng(seed))[0][0]
    t0 = time.perf_counter()
    traj = design_excitation(ExcitationConfig(objective=objective, restarts=restarts,
                                              seed=seed)).trajectory
    t1 = time.perf_counter()
    t, pose, wrench, _ = PerfectTracking()(traj, model, load, seed)
    t2 = time.perf_counter()
    res = estimate_inertial_parameters(t, pose, wrench, traj.period,
                                       EstimatorConfig(pose_noise_std=PAPER_POSE_NOISE), load)
    return {"design_s": t1 - t0, "tracking_s": t2 - t1, "processing_s": res.wall_time_s}
