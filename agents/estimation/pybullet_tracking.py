"""Tracking callback in the pybullet :class:`~cobot_envs.world.sim.ZeroGWorld` (Algorithm 1 line 2).

:class:`PybulletTracking` follows the study's callback protocol
(:mod:`agents.estimation.study`)::

    track(trajectory, model, load_params, seed) -> (t, pose, wrench, saturated_fraction)

For each call it starts a fresh world (no station by default: the excitation
stays within the pose bounds of :class:`~agents.estimation.excitation.ExcitationBounds`
around the start, the middle of the module), spawns the robot at rest at
``start_position`` with identity attitude, builds a load body that makes
robot + load have exactly ``load_params`` (:func:`load_body_from_combined`),
attaches it at the gripper with ``world.attach`` and tracks ``cycles`` periods
of ``trajectory.shifted(origin)`` with

* ``"nmpc"``: :class:`~agents.control.nmpc.NmpcController` with the robot-only
  model (:meth:`NmpcModel.from_robot`), as the paper does; or
* ``"pd"``: :class:`~cobot_envs.robots.tracker.PoseTracker` (PD + SO(3)) on the robot's
  :class:`CobotModel`.

``controller_params`` replaces the robot-only model by a model of robot +
load (an estimate, or the truth), for the model-based control comparison
(:func:`agents.estimation.pybullet_study.model_based_control`).

Measurements
------------
* Pose: the true body frame (``P_c``) of the robot at each sample time
  ``k / sample_hz`` as ``X = [x, y, z, phi, theta, psi]`` (Z-Y-X Euler angles,
  unwrapped), plus white Gaussian noise of ``pose_noise_std`` added to each
  coordinate (the paper's 0.05 m / 0.03 rad by default, the same model as
  :class:`~agents.estimation.study.PerfectTracking`, so the linearised floor
  applies unchanged).
* Wrench: ``A @ u`` with ``u = world.rotor_commands(robot)``, the command the
  world actually applied, logged at every physics substep. With
  ``wrench_window=True`` (default) sample ``k`` is the mean of that wrench over
  ``[t_k - T_s/2, t_k + T_s/2]`` (an integrate-and-dump force sensor centred
  on the pose sample; exact for a piecewise-constant signal), shifted by
  ``wrench_shift_substeps`` (default half a substep): pybullet's
  semi-implicit Euler makes the second difference of the positions at substep
  ``n`` equal to the force of substep ``n``, i.e. the pose stamped ``t_n``
  pairs with the force centred at ``t_n + dt/2``. Sampling the
  zero-order-held command at the control instants instead
  (``wrench_window=False``) time-shifts the wrench by half a control period
  (25 ms at 20 Hz) with respect to the pose, which biases the estimate. The
  errors of the three choices: docs/estimation.md#wrench-timing-and-the-harmonic-cut.
* Saturated fraction: control steps whose command touches the bounds
  (``max |u_i| >= 1 - 1e-6``) or whose wrench the PD allocation had to scale.

The controllers get the true state (a navigation filter is not modelled); only
the logged pose is noisy.

Imperfect tracking and the harmonic cut. With the robot-only model the
executed motion is not band-limited like the reference: the unmodelled load
(mass, CoM offset coupling rotation and translation) leaves tracking errors at
harmonics above the design's ``n``. Noise-free, Algorithm 1 then selects a high
``n`` and the estimate is exact, but at the paper's noise the least residual is
reached at a low ``n`` and the cut-off harmonics bias the estimate, most for
designs that move little along some axes (the A-optimal ones), where mm of
tracking error are a large relative error. ``refine_cycles`` flies a first
pass, estimates, and flies the measured cycles with the estimated model, which
cuts the tracking error (and that bias). Figures:
docs/estimation.md#wrench-timing-and-the-harmonic-cut.

Optional ``start_offset`` starts the robot off the reference (position in m,
attitude in rad) to create transient cycles.

Load body
---------
The load body that makes robot + load have the combined parameters, and when one
exists, is :mod:`agents.estimation.load_bodies`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from agents.estimation.euler import quaternion_to_euler_zyx, unwrap_angles
from agents.estimation.fourier import FourierTrajectory, ReferenceArrays
from agents.estimation.load_bodies import load_body_from_combined, pd_model_from_params
from agents.estimation.params import InertialParams
from agents.estimation.processing import DEFAULT_SAMPLE_HZ
from agents.estimation.study import PAPER_POSE_NOISE, TrackResult
from cobot_envs.robots.cobot import CobotModel

CONTROLLERS: tuple[str, ...] = ("nmpc", "pd")

#: Default control rates (Hz): the NMPC's own default and 50 Hz for PD + SO(3).
DEFAULT_CONTROL_HZ: dict[str, float] = {"nmpc": 20.0, "pd": 50.0}


def _nmpc_reference(ref: ReferenceArrays):  # noqa: ANN202 - returns a closure
    from agents.control.nmpc import NmpcReference

    def reference(times: np.ndarray) -> NmpcReference:
        j = ref.index(float(times[0]))
        sl = slice(j, j + len(times))
        return NmpcReference(ref.position[sl], ref.quaternion[sl], ref.velocity[sl],
                             ref.rate[sl])

    return reference


def _pd_sample(ref: ReferenceArrays, j: int):  # noqa: ANN202 - ReferenceSample
    from cobot_envs.robots.tracker import ReferenceSample

    return ReferenceSample(tuple(ref.position[j].tolist()), tuple(ref.velocity[j].tolist()),
                           tuple(ref.acceleration[j].tolist()),
                           tuple(ref.quaternion[j].tolist()), tuple(ref.rate[j].tolist()),
                           tuple(ref.rate_dot[j].tolist()))


# ------------------------------------------------------------------- callback
@dataclass
class PybulletTracking:
    """Tracking callback that flies the loaded robot in the pybullet world.

    Attributes:
        controller: ``"nmpc"`` or ``"pd"``.
        cycles: Periods C tracked.
        sample_hz: Measurement rate (Hz); ``period * sample_hz`` and
            ``physics_hz / sample_hz`` must be integers.
        pose_noise_std: Pose noise std ``(6,)`` (m, rad) added to the logged pose.
        wrench_noise_std: Noise std ``(6,)`` added to the logged wrench (N, N m).
        physics_hz: World physics rate; a multiple of the control and sample rates.
        control_hz: Control rate; None = :data:`DEFAULT_CONTROL_HZ`.
        start_position: Robot start (world, m); the trajectory is shifted there.
        with_station: Build the station walls (off by default, see module doc).
        wrench_window: Centre-window averaging of the logged wrench (see module doc).
        wrench_shift_substeps: Time shift of that window, in physics substeps (see
            module doc: 0.5 aligns it with pybullet's semi-implicit Euler).
        controller_params: Model the controller uses; None = the robot alone.
        nmpc_config: NMPC settings (its ``control_hz`` is overridden by ``control_hz``).
        pd_gains: PD + SO(3) gains.
        start_offset: ``(metres, radians)`` initial error w.r.t. the reference.
        max_reach: See :func:`realisation_issues`.
        refine_cycles: When > 0, a first pass of this many cycles on the given model
            (robot only by default) is estimated (Algorithm 1) and the returned data
            come from a second pass of ``cycles`` flown with the estimated model
            (``last_info["refine"]``); the first pass is kept if its estimate is
            not usable. Costs ``refine_cycles`` more periods of flight.
        last_info: Diagnostics of the last call (tracking RMS, solve times, ...).
    """

    controller: str = "nmpc"
    cycles: int = 10
    sample_hz: float = DEFAULT_SAMPLE_HZ
    pose_noise_std: tuple[float, ...] = PAPER_POSE_NOISE
    wrench_noise_std: tuple[float, ...] = (0.0,) * 6
    physics_hz: int = 300
    control_hz: float | None = None
    start_position: tuple[float, float, float] = (4.0, 0.0, 0.0)
    with_station: bool = False
    wrench_window: bool = True
    wrench_shift_substeps: float = 0.5
    controller_params: InertialParams | None = None
    nmpc_config: Any = None
    pd_gains: Any = None
    start_offset: tuple[float, float] = (0.0, 0.0)
    max_reach: float = 1.0
    refine_cycles: int = 0
    last_info: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"PybulletTracking.controller must be one of {CONTROLLERS}, got "
                             f"{self.controller!r}")
        if self.cycles < 1:
            raise ValueError(f"PybulletTracking.cycles must be >= 1, got {self.cycles}")
        for name in ("pose_noise_std", "wrench_noise_std"):
            v = getattr(self, name)
            if len(v) != 6 or min(v) < 0:
                raise ValueError(f"PybulletTracking.{name} must be 6 numbers >= 0, got {v}")
        hz = self.rate_of_control
        for name, rate in (("sample_hz", self.sample_hz), ("control_hz", hz)):
            ratio = self.physics_hz / rate
            if rate <= 0 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"PybulletTracking.physics_hz={self.physics_hz} must be a "
                                 f"multiple of {name}={rate}")

    @property
    def rate_of_control(self) -> float:
        """The control rate in use (Hz)."""
        return float(self.control_hz or DEFAULT_CONTROL_HZ[self.controller])

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state["last_info"] = {}
        return state

    # ------------------------------------------------------------ controllers
    def _make_controller(self, model: CobotModel,
                         params: InertialParams | None):  # noqa: ANN202 - step closure
        hz = self.rate_of_control
        if self.controller == "nmpc":
            from agents.control.nmpc import NmpcConfig, NmpcController
            from agents.control.nmpc_model import NmpcModel

            cfg = self.nmpc_config or NmpcConfig()
            cfg = dataclasses.replace(cfg, control_hz=hz)
            nmodel = (NmpcModel.from_robot(model) if params is None else
                      NmpcModel.from_estimate(model, params.mass, params.com_offset,
                                              params.inertia_body))
            ctrl = NmpcController(model, cfg, nmodel)
            solve: list[float] = []

            def step_nmpc(state, ref: ReferenceArrays, j: int, t: float):  # noqa: ANN001, ANN202
                u, info = ctrl.compute(state, reference, t)
                solve.append(info["solve_time"])
                return u, bool(np.max(np.abs(u)) >= 1.0 - 1e-6), info["fallback"]

            reference = None

            def bind(ref: ReferenceArrays) -> None:
                nonlocal reference
                reference = _nmpc_reference(ref)

            return step_nmpc, bind, solve, cfg.horizon
        from cobot_envs.robots.tracker import PoseTracker

        pd_model = model if params is None else pd_model_from_params(model, params)
        tracker = PoseTracker(pd_model, self.pd_gains)
        solve_pd: list[float] = []

        def step_pd(state, ref: ReferenceArrays, j: int, t: float):  # noqa: ANN001, ANN202
            t0 = time.perf_counter()
            out = tracker.step(state, _pd_sample(ref, j))
            solve_pd.append(time.perf_counter() - t0)
            sat = out.saturated or bool(np.max(np.abs(out.u)) >= 1.0 - 1e-6)
            return out.u, sat, False

        return step_pd, (lambda ref: None), solve_pd, 0

    # -------------------------------------------------------------------- run
    def __call__(self, trajectory: FourierTrajectory, model: CobotModel,
                 load_params: InertialParams, seed: int) -> TrackResult:
        """Track ``cycles`` periods in pybullet; see the module docstring."""
        params = self.controller_params
        refine: dict[str, object] = {}
        if self.refine_cycles > 0:
            params, refine = self._refine(trajectory, model, load_params, seed, params)
        t, pose, wrench, sat, info = self._fly(trajectory, model, load_params, seed,
                                               self.cycles, params, np.random.default_rng(seed))
        info["controller_model"] = ("robot" if params is None else
                                    "estimated (refine pass)" if refine.get("used") else "given")
        if refine:
            info["refine"] = refine
        self.last_info = info
        return t, pose, wrench, sat

    def _refine(self, trajectory: FourierTrajectory, model: CobotModel,
                load_params: InertialParams, seed: int, params: InertialParams | None
                ) -> tuple[InertialParams | None, dict[str, object]]:
        """First pass: fly ``refine_cycles``, estimate, return the model for the second."""
        from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters

        t, pose, wrench, sat, info = self._fly(trajectory, model, load_params, seed,
                                               self.refine_cycles, params,
                                               np.random.default_rng([seed, 1]))
        n = trajectory.n_harmonics
        res = estimate_inertial_parameters(
            t, pose, wrench, trajectory.period,
            EstimatorConfig(n_ref=n, n_end=max(10, n),
                            pose_noise_std=tuple(float(x) for x in self.pose_noise_std)),
            truth=load_params)
        out: dict[str, object] = {"cycles": self.refine_cycles, "errors": res.errors,
                                  "rms_position_m": info["rms_position_m"],
                                  "rms_attitude_deg": info["rms_attitude_deg"],
                                  "used": False}
        if res.params is None or not res.physical:
            out["reason"] = "; ".join(res.consistency_issues) or "no estimate"
            return params, out
        if self.controller == "nmpc":
            from agents.control.nmpc_model import NmpcModel

            try:
                NmpcModel.from_estimate(model, res.params.mass, res.params.com_offset,
                                        res.params.inertia_body)
            except ValueError as exc:
                out["reason"] = str(exc)
                return params, out
        out["used"] = True
        return res.params, out

    def _fly(self, trajectory: FourierTrajectory, model: CobotModel,
             load_params: InertialParams, seed: int, cycles: int,
             params: InertialParams | None, rng: np.random.Generator
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, dict[str, object]]:
        """One flight of ``cycles`` periods; returns (t, noisy pose, wrench, sat, info)."""
        from cobot_envs.world.sim import WorldConfig, ZeroGWorld

        wall0 = time.perf_counter()
        period = trajectory.period
        n_per = round(period * self.sample_hz)
        if abs(n_per - period * self.sample_hz) > 1e-6:
            raise ValueError("PybulletTracking needs period * sample_hz to be an integer")
        ctrl_hz = self.rate_of_control
        sub_ctrl = round(self.physics_hz / ctrl_hz)
        sub_sample = round(self.physics_hz / self.sample_hz)
        n_samples = cycles * n_per
        # simulate half a sample interval past the last sample (centred wrench window)
        total_sub = (n_samples - 1) * sub_sample + math.ceil(
            sub_sample / 2 + abs(self.wrench_shift_substeps)) + 1
        n_ctrl = -(-total_sub // sub_ctrl)
        body = load_body_from_combined(model, load_params, self.max_reach)
        step_fn, bind, solve_times, horizon = self._make_controller(model, params)
        origin = np.concatenate([np.asarray(self.start_position, float), np.zeros(3)])
        traj = trajectory.shifted(origin)
        ref = ReferenceArrays.sample(traj, 1.0 / ctrl_hz, n_ctrl + horizon + 2)
        bind(ref)

        world = ZeroGWorld(WorldConfig(physics_hz=self.physics_hz,
                                       with_station=self.with_station, seed=seed))
        try:
            p0 = np.asarray(self.start_position, float)
            q0 = np.array([0.0, 0.0, 0.0, 1.0])
            off_m, off_rad = self.start_offset
            if off_m or off_rad:
                p0 = p0 + off_m * np.array([1.0, -1.0, 1.0]) / math.sqrt(3.0)
                q0 = Rotation.from_rotvec(off_rad * np.array([0.0, 0.6, 0.8])).as_quat()
            rid = world.add_robot(model, p0, q0)
            rot0 = Rotation.from_quat(q0).as_matrix()
            lid = world.add_load(body.spec, p0 + rot0 @ body.centre_in_body, q0)
            world.attach(rid, lid, model.gripper_point, body.load_point)
            amat = np.asarray(model.actuation_matrix)
            wrench_sub = np.zeros((total_sub, 6))
            pose_true = np.zeros((n_samples, 6))
            quats = np.zeros((n_samples, 4))
            pos_err = np.zeros(n_ctrl)
            att_err = np.zeros(n_ctrl)
            saturated = 0
            fallbacks = 0
            sub = 0
            for j in range(n_ctrl):
                state = world.robot_state(rid)
                pos_err[j] = float(np.linalg.norm(state.position - ref.position[j]))
                dq = Rotation.from_quat(ref.quaternion[j]).inv() * Rotation.from_quat(
                    state.quaternion)
                att_err[j] = float(dq.magnitude())
                u, sat, fb = step_fn(state, ref, j, j / ctrl_hz)
                saturated += sat
                fallbacks += fb
                world.set_rotor_commands(rid, np.clip(u, -1.0, 1.0))
                for _ in range(sub_ctrl):
                    if sub >= total_sub:
                        break
                    if sub % sub_sample == 0 and sub // sub_sample < n_samples:
                        k = sub // sub_sample
                        st = state if sub == j * sub_ctrl else world.robot_state(rid)
                        pose_true[k, :3] = st.position
                        quats[k] = st.quaternion
                    world.step(1)
                    wrench_sub[sub] = amat @ world.rotor_commands(rid)
                    sub += 1
        finally:
            world.close()
        pose_true[:, 3:6] = quaternion_to_euler_zyx(quats)
        pose_true = unwrap_angles(pose_true)
        wrench = self._sample_wrench(wrench_sub, n_samples, sub_sample)
        t = np.arange(n_samples) / self.sample_hz
        pose = pose_true + rng.standard_normal(pose_true.shape) * np.asarray(self.pose_noise_std)
        wrench = wrench + rng.standard_normal(wrench.shape) * np.asarray(self.wrench_noise_std)
        per_ctrl = round(period * ctrl_hz)
        steady = slice(per_ctrl if cycles > 1 else 0, None)  # tracking RMS after cycle 1
        info: dict[str, object] = {
            "controller": self.controller,
            "control_hz": ctrl_hz, "physics_hz": self.physics_hz,
            "saturated_fraction": saturated / n_ctrl,
            "fallbacks": fallbacks,
            "rms_position_m": float(np.sqrt(np.mean(pos_err[steady] ** 2))),
            "rms_attitude_deg": float(np.degrees(np.sqrt(np.mean(att_err[steady] ** 2)))),
            "rms_position_first_cycle_m": float(np.sqrt(np.mean(pos_err[:per_ctrl] ** 2))),
            "max_position_error_m": float(np.max(pos_err)),
            "median_control_us": float(np.median(solve_times) * 1e6) if solve_times else 0.0,
            "simulated_s": total_sub / self.physics_hz,
            "wall_time_s": time.perf_counter() - wall0,
            "load_mass_kg": body.spec.mass,
            "load_com_in_body_m": body.centre_in_body.tolist(),
        }
        return t, pose, wrench, saturated / n_ctrl, info

    def _sample_wrench(self, wrench_sub: np.ndarray, n_samples: int, sub_sample: int
                       ) -> np.ndarray:
        """Per-sample wrench from the per-substep log (see the module docstring)."""
        if not self.wrench_window:
            return wrench_sub[np.arange(n_samples) * sub_sample]
        # cumulative integral (in substep units) at substep boundaries, with zero wrench
        # before t = 0 (the robot starts at rest with no command)
        cum = np.vstack([np.zeros((1, 6)), np.cumsum(wrench_sub, axis=0)])
        centres = np.arange(n_samples) * sub_sample
        half = sub_sample / 2.0
        shift = self.wrench_shift_substeps
        lo, hi = centres - half + shift, centres + half + shift

        def at(x: np.ndarray) -> np.ndarray:
            x = np.clip(x, 0.0, wrench_sub.shape[0])
            i = np.minimum(np.floor(x).astype(int), wrench_sub.shape[0] - 1)
            frac = (x - i)[:, None]
            return cum[i] + frac * wrench_sub[i]

        return (at(hi) - at(lo)) / sub_sample
