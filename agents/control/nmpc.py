"""Nonlinear MPC for 6-DoF pose / trajectory tracking of a Space CoBot (casadi).

Problem (multiple shooting, RK4)
--------------------------------
Over ``N = config.horizon`` intervals of ``dt = 1 / config.control_hz``
(defaults 20 steps at 20 Hz, a 1 s look-ahead)::

    min   sum_{k=0}^{N}   |x_k - r_k|^2_{Q_k} + L(v_k, omega_k)
        + sum_{k=0}^{N-1} w_u |u_k - u_ff,k|^2
    s.t.  x_0 = measured state
          x_{k+1} = RK4(x_k, u_k)            (eq. 14-15 at P_c, wrench = A u)
          -1 <= u_k <= 1                     (eq. 4, hard bounds)

* State ``x = [p, q (xyzw), v, omega]`` of the robot frame ``P_c`` (the body frame
  of :class:`~cobot_envs.robots.state.BodyState`): position and velocity in the
  world frame, angular velocity in the body frame. Decision variables are the
  N + 1 shooting nodes and the N rotor-command vectors.
* The prediction model is an explicit :class:`~agents.control.nmpc_model.NmpcModel`
  (mass, inertia ``J_s`` about the combined CoM, CoM offset ``p_off``): the robot
  alone or robot + estimated load. ``A`` is the robot's ``actuation_matrix``.
* The attitude error is ``2 vec(q_ref^* (x) q)`` (about the rotation vector for
  small errors, ``2 sin(theta/2)`` in general); its square does not depend on the
  sign of either quaternion, so there is no unwinding.
* ``L`` is a soft speed and body-rate limit, ``0.5 w_l max(0, |v|^2/v_max^2 - 1)^2``
  (same for ``omega``), defaults ``robot.max_speed`` and ``robot.max_rate``: a
  raw far setpoint is flown at about the speed limit instead of full thrust.
  Being a penalty, it is always feasible; it is exceeded by a few per cent.
* ``u_ff`` is the rotor command that realises the reference exactly according to
  the model (inverse dynamics with finite-difference accelerations); the small
  control weight pulls towards it, so tracking an accelerating reference costs
  no bias. For a fixed setpoint it is 0.
* The tracking cost is quadratic in ``x`` for a given reference (the attitude
  residual is linear in ``q``), so its Gauss-Newton Hessian is exact; ``L`` is
  convex and enters with its exact Hessian.

Solver
------
A Gauss-Newton SQP written on casadi functions: each iteration evaluates the
mapped RK4 stage function and its Jacobian, and solves the structured QP with
HPIPM (Riccati-based interior point, through ``casadi.conic``); ``osqp`` and
``qrqp`` are available as generic sparse alternatives. At most
``max_sqp_iterations`` iterations per call (default 2; 1 gives the real-time
iteration scheme), stopping early once the step is below ``step_tolerance``.
The previous solution, shifted by one interval, warm-starts the next call
(a call without one, e.g. the first, runs up to ``cold_start_iterations``
from a rollout of the clipped feed-forward). If
a QP fails, the shifted previous plan is applied and ``info["fallback"]`` is
set; with no plan left :class:`NmpcSolverError` is raised.

Reference
---------
:class:`NmpcReference` arrays with ``H + 1 = horizon + 1`` rows, row ``k`` at
time ``t + k dt``: positions (world, m), quaternions (xyzw, body to world),
linear velocities (world, m/s) and body angular velocities (rad/s). A single
row is broadcast (setpoint). ``compute`` also takes a callable
``reference(times) -> NmpcReference`` evaluated at those times, or any object
with ``sample(t)`` such as the tracker's ``agents.control.reference`` classes.

Not modelled: rotor lag (``CobotModel.rotor_time_constant``) and actuator noise.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import casadi as ca
import numpy as np

from agents.control.nmpc_model import NmpcModel
from agents.control.nmpc_ocp import NU, NX, CostWeights, build_shooting_functions
from agents.control.nmpc_reference import NmpcReference as NmpcReference
from agents.control.nmpc_reference import ReferenceLike
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.validation import check_finite, check_positive, check_range

QP_SOLVERS = ("hpipm", "osqp", "qrqp")
_QP_DEFAULT_ITERATIONS = {"hpipm": 50, "osqp": 10000, "qrqp": 1000}
_STRIDE = NX + NU


class NmpcSolverError(RuntimeError):
    """The NMPC could not produce a command: the QP failed and no plan is left."""


@dataclass(frozen=True)
class NmpcConfig:
    """NMPC settings (frozen, validated).

    Attributes:
        horizon: Number of shooting intervals N.
        control_hz: Control rate; the shooting interval is ``1 / control_hz`` and
            ``compute`` is meant to be called at this rate (the warm start shifts
            by one interval).
        rk4_substeps: RK4 steps per shooting interval.
        position_weight: Weight on position error, 1/m^2.
        attitude_weight: Weight on the attitude error ``2 vec(q_ref^* q)``, 1/rad^2.
        velocity_weight: Weight on linear velocity error, s^2/m^2.
        rate_weight: Weight on body-rate error, s^2/rad^2.
        control_weight: Weight on ``u - u_ff`` (> 0: keeps the QP strictly convex).
        terminal_weight: Multiplier on the state weights of the last node.
        speed_limit: Soft limit on ``|v|`` in m/s; ``None`` = ``robot.max_speed``.
        rate_limit: Soft limit on ``|omega|`` in rad/s; ``None`` = ``robot.max_rate``.
        limit_weight: Weight of the limit penalty ``0.5 w max(0, |v|^2/v_max^2 - 1)^2``
            (same for the rate); 0 disables both limits.
        max_sqp_iterations: Gauss-Newton SQP iterations per call (1 = real-time iteration).
        cold_start_iterations: Iteration limit of a call without a previous plan to
            start from (the first call, after :meth:`NmpcController.reset`, or always
            with ``warm_start=False``).
        step_tolerance: Stop iterating when ``max |dz|`` is below this.
        qp_solver: ``"hpipm"`` (structured, fastest), ``"osqp"`` or ``"qrqp"``.
        qp_max_iterations: Iteration limit of the QP solver; ``None`` picks one per
            solver (hpipm 50, osqp 10000, qrqp 1000).
        warm_start: Start each call from the previous solution shifted by one interval
            (``False``: from a rollout of the clipped feed-forward).
        jit: Compile the stage Jacobian with the system C compiler (faster; needs gcc).
        max_fallback_steps: Consecutive failed solves bridged with the previous plan
            before :class:`NmpcSolverError`; ``None`` means ``horizon - 1``.
        stats_history: Number of most recent calls kept in :attr:`NmpcController.stats`.
    """

    horizon: int = 20
    control_hz: float = 20.0
    rk4_substeps: int = 1
    position_weight: float = 400.0
    attitude_weight: float = 100.0
    velocity_weight: float = 20.0
    rate_weight: float = 2.0
    control_weight: float = 0.2
    terminal_weight: float = 10.0
    speed_limit: float | None = None
    rate_limit: float | None = None
    limit_weight: float = 1e4
    max_sqp_iterations: int = 2
    cold_start_iterations: int = 10
    step_tolerance: float = 1e-3
    qp_solver: str = "hpipm"
    qp_max_iterations: int | None = None
    warm_start: bool = True
    jit: bool = False
    max_fallback_steps: int | None = None
    stats_history: int = 100_000

    def __post_init__(self) -> None:
        for name, lo, hi in (("horizon", 1, 500), ("rk4_substeps", 1, 50),
                             ("max_sqp_iterations", 1, 100), ("cold_start_iterations", 1, 100),
                             ("qp_max_iterations", 1, 100000), ("stats_history", 1, 10**9)):
            value = getattr(self, name)
            if name == "qp_max_iterations" and value is None:
                continue
            if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
                raise ValueError(f"NmpcConfig.{name} must be an integer in [{lo}, {hi}], "
                                 f"got {value!r}")
        check_range("NmpcConfig.control_hz", self.control_hz, 0.1, 1000.0)
        for name in ("position_weight", "attitude_weight", "control_weight", "terminal_weight",
                     "step_tolerance"):
            check_positive(f"NmpcConfig.{name}", getattr(self, name))
        for name in ("velocity_weight", "rate_weight", "limit_weight"):
            check_range(f"NmpcConfig.{name}", getattr(self, name), 0.0, 1e12)
        for name in ("speed_limit", "rate_limit"):
            if getattr(self, name) is not None:
                check_positive(f"NmpcConfig.{name}", getattr(self, name))
        if self.qp_solver not in QP_SOLVERS:
            raise ValueError(f"NmpcConfig.qp_solver must be one of {QP_SOLVERS}, "
                             f"got {self.qp_solver!r}")
        if self.max_fallback_steps is not None and not (
                isinstance(self.max_fallback_steps, int) and 0 <= self.max_fallback_steps
                < self.horizon):
            raise ValueError(f"NmpcConfig.max_fallback_steps must be None or an integer in "
                             f"[0, {self.horizon - 1}], got {self.max_fallback_steps!r}")

    @property
    def dt(self) -> float:
        """Shooting interval in s."""
        return 1.0 / self.control_hz


@dataclass(frozen=True)
class NmpcStats:
    """Per-call record kept in :attr:`NmpcController.stats`."""

    solve_time: float
    sqp_iterations: int
    qp_iterations: int
    converged: bool
    fallback: bool
    status: str


class NmpcController:
    """NMPC tracking controller; see the module docstring for the formulation.

    Args:
        robot: The robot; its actuation matrix maps commands to the body wrench.
        config: NMPC settings (defaults: 20 steps at 20 Hz).
        model: Prediction model; ``None`` uses :meth:`NmpcModel.from_robot`.
    """

    def __init__(self, robot: CobotModel, config: NmpcConfig | None = None,
                 model: NmpcModel | None = None) -> None:
        self.robot = robot
        self.config = config if config is not None else NmpcConfig()
        if not ca.has_conic(self.config.qp_solver):
            raise ValueError(f"NmpcConfig.qp_solver={self.config.qp_solver!r}: this casadi "
                             f"({ca.__version__}) has no such QP plugin; try 'osqp' or 'qrqp'")
        self._model = model if model is not None else NmpcModel.from_robot(robot)
        self._params = self._model.parameter_vector()
        cfg = self.config
        n = cfg.horizon
        self._n = n
        self._dt = cfg.dt
        weights = CostWeights(
            cfg.position_weight, cfg.attitude_weight, cfg.velocity_weight, cfg.rate_weight,
            cfg.control_weight, cfg.terminal_weight,
            robot.max_speed if cfg.speed_limit is None else cfg.speed_limit,
            robot.max_rate if cfg.rate_limit is None else cfg.rate_limit, cfg.limit_weight)
        self._fns = build_shooting_functions(robot.actuation_matrix, self._dt, n, weights,
                                             cfg.rk4_substeps, cfg.jit)
        self._nz = n * _STRIDE + NX
        self._x_idx = np.arange(n + 1)[:, None] * _STRIDE + np.arange(NX)[None, :]
        self._u_idx = np.arange(n)[:, None] * _STRIDE + NX + np.arange(NU)[None, :]
        self._qp = self._make_qp_solver()
        self._z: np.ndarray | None = None
        self._fallbacks = 0
        self._max_fallbacks = (n - 1 if cfg.max_fallback_steps is None
                               else cfg.max_fallback_steps)
        self.stats: deque[NmpcStats] = deque(maxlen=cfg.stats_history)
        self.last_solve_time: float = math.nan

    # ------------------------------------------------------------------ setup
    def _make_qp_solver(self) -> ca.Function:
        cfg, n = self.config, self._n
        max_iter = cfg.qp_max_iterations or _QP_DEFAULT_ITERATIONS[cfg.qp_solver]
        structure = {"h": self._fns.qp_data.sparsity_out("h"),
                     "a": self._fns.qp_data.sparsity_out("a")}
        if cfg.qp_solver == "hpipm":
            opts = {"N": n, "nx": [NX] * (n + 1), "nu": [NU] * n + [0], "ng": [0] * (n + 1),
                    "inf": 1e6, "error_on_fail": False,
                    "hpipm": {"mode": "speed_abs", "iter_max": max_iter}}
        elif cfg.qp_solver == "osqp":
            opts = {"error_on_fail": False, "warm_start_primal": True,
                    "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                             "max_iter": max_iter, "polish": True}}
        else:
            opts = {"error_on_fail": False, "print_iter": False, "print_header": False,
                    "print_info": False, "max_iter": max_iter}
        return ca.conic("nmpc_qp", cfg.qp_solver, structure, opts)

    # ------------------------------------------------------------- properties
    @property
    def model(self) -> NmpcModel:
        """The prediction model in use."""
        return self._model

    def set_model(self, model: NmpcModel) -> None:
        """Swap the prediction model (e.g. after load estimation); no rebuild, warm start kept."""
        self._model = model
        self._params = model.parameter_vector()

    @property
    def dt(self) -> float:
        """Shooting interval (s)."""
        return self._dt

    @property
    def solve_times(self) -> np.ndarray:
        """Wall time of every ``compute`` call so far, s."""
        return np.array([s.solve_time for s in self.stats])

    def reset(self) -> None:
        """Forget the warm start (call at episode start); keeps :attr:`stats`."""
        self._z = None
        self._fallbacks = 0

    def reference_times(self, t: float) -> np.ndarray:
        """Times of the H+1 reference rows for a call at time ``t``."""
        return t + self._dt * np.arange(self._n + 1)

    # ---------------------------------------------------------------- helpers
    def _feedforward(self, ref: np.ndarray) -> np.ndarray:
        acc = np.diff(ref[:, 7:10], axis=0) / self._dt
        ang_acc = np.diff(ref[:, 10:13], axis=0) / self._dt
        wrench = self._model.inverse_dynamics(ref[:-1, 3:7], acc, ref[:-1, 10:13], ang_acc)
        return wrench @ self.robot.actuation_inverse.T

    def _cold_start(self, x0: np.ndarray, u_ff: np.ndarray) -> np.ndarray:
        z = np.empty(self._nz)
        u0 = np.clip(u_ff, -1.0, 1.0)
        xs = np.asarray(self._fns.rollout(x0, u0.T, self._params)).T
        z[self._x_idx[0]] = x0
        z[self._x_idx[1:]] = xs
        z[self._u_idx] = u0
        return z

    def _shifted(self) -> np.ndarray:
        z_prev = self._z
        z = np.empty(self._nz)
        z[self._x_idx[:-1]] = z_prev[self._x_idx[1:]]
        z[self._u_idx[:-1]] = z_prev[self._u_idx[1:]]
        z[self._u_idx[-1]] = z_prev[self._u_idx[-1]]
        z[self._x_idx[-1]] = np.asarray(self._fns.step(
            z_prev[self._x_idx[-1]], z_prev[self._u_idx[-1]], self._params)).ravel()
        return z

    def _solve_qp(self, data: dict) -> tuple[np.ndarray, float, int]:
        """One QP; returns (step, predicted cost change, iterations). Raises RuntimeError."""
        sol = self._qp(h=data["h"], g=data["g"], a=data["a"], lba=data["b"], uba=data["b"],
                       lbx=data["lbx"], ubx=data["ubx"])
        st = self._qp.stats()
        dz = sol["x"].full().ravel()
        iters = int(st.get("iter_count", -1))
        status = str(st.get("return_status", ""))
        ok = bool(st.get("success", False))
        if self.config.qp_solver == "hpipm" and status == "1":
            ok = True  # iteration limit in speed_abs mode: the iterate is still usable
        if not ok or not np.all(np.isfinite(dz)):
            raise RuntimeError(f"{self.config.qp_solver} failed (status {status!r})")
        return dz, float(sol["cost"]), iters

    # ---------------------------------------------------------------- compute
    def compute(self, state: BodyState | np.ndarray, reference: ReferenceLike,
                t: float = 0.0) -> tuple[np.ndarray, dict]:
        """Rotor commands for the current state.

        Args:
            state: Measured state of the robot frame ``P_c`` (``BodyState`` or its
                13-vector ``[p, q xyzw, v world, omega body]``).
            reference: :class:`NmpcReference` with H+1 rows (or 1), a callable
                ``f(times (H+1,)) -> NmpcReference`` evaluated at ``t + k dt``, or an
                object with ``sample(t)`` (see :meth:`NmpcReference.from_sampler`).
            t: Current time, s (only used to evaluate a callable reference).

        Returns:
            ``(u, info)``: ``u`` (6,) in ``[-1, 1]``; ``info`` with ``solve_time`` (s),
            ``sqp_iterations``, ``qp_iterations``, ``converged``, ``step_norm``,
            ``fallback``, ``status``, ``cost``, ``max_gap`` (largest shooting defect
            at the last linearisation), ``predicted_states`` (H+1, 13),
            ``planned_controls`` (H, 6) and ``feedforward`` (H, 6).

        Raises:
            ValueError: On a malformed state or reference.
            NmpcSolverError: When the QP fails and no previous plan can bridge it.
        """
        t_start = time.perf_counter()
        cfg, n = self.config, self._n
        x0 = check_finite("NmpcController state",
                          state.as_vector() if isinstance(state, BodyState) else state)
        if x0.shape != (NX,):
            raise ValueError(f"NmpcController state must have 13 entries, got {x0.shape}")
        x0 = x0.copy()
        qn = np.linalg.norm(x0[3:7])
        if qn < 1e-9:
            raise ValueError("NmpcController state has a zero quaternion")
        x0[3:7] /= qn
        if not isinstance(reference, NmpcReference):
            if hasattr(reference, "sample"):
                reference = NmpcReference.from_sampler(reference, self.reference_times(t))
            elif callable(reference):
                reference = reference(self.reference_times(t))
        if not isinstance(reference, NmpcReference):
            raise ValueError("reference must be an NmpcReference, a callable returning one or "
                             f"an object with sample(t), got {type(reference).__name__}")
        ref = reference.stacked(n + 1)
        u_ff = self._feedforward(ref)

        plan: np.ndarray | None = None
        if self._z is not None:
            plan = self._shifted()
        if plan is not None and cfg.warm_start:
            z = plan.copy()
            if float(z[self._x_idx[0, 3:7]] @ x0[3:7]) < 0.0:
                x0[3:7] = -x0[3:7]
            z[self._x_idx[0]] = x0
            max_iter = cfg.max_sqp_iterations
        else:
            z = self._cold_start(x0, u_ff)
            max_iter = cfg.cold_start_iterations

        ref_t, u_ff_t = ref.T, u_ff.T
        qp_iters = n_solved = 0
        step = math.inf
        max_gap = cost = math.nan
        status = "ok"
        failure = ""
        for _ in range(max_iter):
            data = self._fns.qp_data(z=z, ref=ref_t, u_ff=u_ff_t, p=self._params)
            max_gap = float(data["max_gap"])
            cost = float(data["cost"])
            try:
                dz, d_cost, it_qp = self._solve_qp(data)
            except RuntimeError as exc:
                failure = str(exc)
                break
            n_solved += 1
            qp_iters += max(it_qp, 0)
            cost += d_cost
            z = z + dz
            z[self._u_idx] = np.clip(z[self._u_idx], -1.0, 1.0)
            step = float(np.max(np.abs(dz)))
            if step < cfg.step_tolerance:
                break

        fallback = False
        if failure and n_solved == 0:
            # The very first QP failed: bridge with the previous plan if there is one.
            if plan is None or self._fallbacks >= self._max_fallbacks:
                self._z = None
                why = ("no previous plan" if plan is None
                       else f"{self._fallbacks} consecutive fallbacks")
                raise NmpcSolverError(f"NMPC QP failed ({failure}) and {why} to fall back on")
            z = plan
            fallback = True
            self._fallbacks += 1
            status = f"fallback: {failure}"
        else:
            self._fallbacks = 0
            if failure:
                status = f"sqp stopped after iteration {n_solved}: {failure}"
            elif step >= cfg.step_tolerance:
                status = "iteration_limit"
        converged = not fallback and not failure and step < cfg.step_tolerance
        self._z = z
        u = np.clip(z[self._u_idx[0]], -1.0, 1.0)
        solve_time = time.perf_counter() - t_start
        self.last_solve_time = solve_time
        self.stats.append(NmpcStats(solve_time, n_solved, qp_iters, converged, fallback, status))
        info = {
            "solve_time": solve_time, "sqp_iterations": n_solved,
            "qp_iterations": qp_iters, "converged": converged, "step_norm": step,
            "fallback": fallback, "status": status, "cost": cost, "max_gap": max_gap,
            "predicted_states": z[self._x_idx].copy(),
            "planned_controls": z[self._u_idx].copy(), "feedforward": u_ff,
        }
        return u, info
