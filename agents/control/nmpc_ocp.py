"""Casadi pieces of the NMPC: eq. 14-15 at ``P_c``, RK4 shooting step and its Jacobian.

The model parameters enter as a runtime vector (see
:meth:`agents.control.nmpc_model.NmpcModel.parameter_vector`), so switching
from the robot-only model to a robot + load estimate needs no rebuild. The
actuation matrix is the robot's ``A`` (``CobotModel.actuation_matrix``),
embedded as a constant.

State ``x = [p (3, world), q (4, xyzw), v (3, world), omega (3, body)]`` of the
robot frame ``P_c``, i.e. ``BodyState.as_vector()``; control ``u`` (6,), the
normalised rotor commands.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from agents.control.nmpc_model import N_MODEL_PARAMETERS
from cobot_envs.geometry import quat_rate_terms

NX = 13
NU = 6


def rotation_matrix(q: ca.SX) -> ca.SX:
    """R(q / |q|) for any non-zero scalar-last q: I + (2/|q|^2)(w S(v) + S(v)^2)."""
    v, w = q[0:3], q[3]
    s_v = ca.skew(v)
    return ca.SX.eye(3) + (2.0 / ca.sumsqr(q)) * (w * s_v + ca.mtimes(s_v, s_v))


def loaded_rhs(x: ca.SX, u: ca.SX, params: ca.SX, actuation: np.ndarray) -> ca.SX:
    """Continuous dynamics of ``P_c`` with a rigidly attached load (eq. 14-15)."""
    m, c = params[0], params[1:4]
    j_s = ca.reshape(params[4:13], 3, 3)
    j_s_inv = ca.reshape(params[13:22], 3, 3)
    q, v, w = x[3:7], x[7:10], x[10:13]
    wrench = ca.mtimes(ca.DM(actuation), u)
    force, torque = wrench[0:3], wrench[3:6]
    w_dot = ca.mtimes(j_s_inv, torque - ca.cross(c, force) - ca.cross(w, ca.mtimes(j_s, w)))
    acc_body = force / m - ca.cross(w_dot, c) - ca.cross(w, ca.cross(w, c))
    q_dot = 0.5 * ca.vertcat(*quat_rate_terms(q[0], q[1], q[2], q[3], w[0], w[1], w[2]))
    return ca.vertcat(v, q_dot, ca.mtimes(rotation_matrix(q), acc_body), w_dot)


def rk4_step(
    x: ca.SX, u: ca.SX, params: ca.SX, actuation: np.ndarray, dt: float, substeps: int
) -> ca.SX:
    """``substeps`` classic RK4 steps over ``dt`` with constant ``u``; quaternion renormalised."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = loaded_rhs(x, u, params, actuation)
        k2 = loaded_rhs(x + 0.5 * h * k1, u, params, actuation)
        k3 = loaded_rhs(x + 0.5 * h * k2, u, params, actuation)
        k4 = loaded_rhs(x + h * k3, u, params, actuation)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        x = ca.vertcat(x[0:3], x[3:7] / ca.norm_2(x[3:7]), x[7:13])
    return x


@dataclass(frozen=True)
class CostWeights:
    """Weights of the NMPC cost (see :class:`agents.control.nmpc.NmpcConfig`).

    ``speed_limit`` (m/s) and ``rate_limit`` (rad/s) are soft limits on ``|v|`` and
    ``|omega|`` penalised with ``limit_weight`` (0 disables them).
    """

    position: float
    attitude: float
    velocity: float
    rate: float
    control: float
    terminal: float
    speed_limit: float
    rate_limit: float
    limit_weight: float


def node_cost_function(weights: CostWeights, terminal: bool) -> ca.Function:
    """Gauss-Newton Hessian, gradient and value of the cost of one node.

    Tracking part: ``0.5 (x - r)' Q (x - r)`` with the attitude residual
    ``2 vec(q_ref^* (x) q) = 2 E(q_ref) q``, which is linear in ``q``, so this part
    is quadratic and its Gauss-Newton Hessian exact (``E q_ref = 0``, so
    subtracting ``r``, which holds ``q_ref``, leaves the attitude term unchanged).
    Limit part: ``0.5 w_l max(0, |v|^2 / v_max^2 - 1)^2`` and the same for
    ``omega``, a soft (always feasible) speed and rate limit. The penalty is
    convex, and its exact Hessian is used (the Gauss-Newton one alone lets full
    SQP steps chatter across the kink).

    Returns:
        ``node(x, r) -> (H (13, 13), grad (13,), cost)``.
    """
    r = ca.SX.sym("r", NX)
    x = ca.SX.sym("x", NX)
    scale = weights.terminal if terminal else 1.0
    qv, qw = r[3:6], r[6]
    e = ca.horzcat(qw * ca.SX.eye(3) - ca.skew(qv), -qv)
    h = scale * ca.diagcat(weights.position * ca.SX.eye(3),
                           4.0 * weights.attitude * ca.mtimes(e.T, e),
                           weights.velocity * ca.SX.eye(3), weights.rate * ca.SX.eye(3))
    d = x - r
    g = ca.mtimes(h, d)
    cost = 0.5 * ca.dot(d, g)
    if weights.limit_weight > 0.0:
        sqrt_w = np.sqrt(weights.limit_weight)
        for sl, limit in ((slice(7, 10), weights.speed_limit),
                          (slice(10, 13), weights.rate_limit)):
            excess = ca.sumsqr(x[sl]) / limit**2 - 1.0
            active = excess > 0.0
            res = sqrt_w * active * excess
            jac = ca.SX(1, NX)
            jac[0, sl] = sqrt_w * active * 2.0 * x[sl].T / limit**2
            # Exact Hessian of the (convex) penalty: GN term + curvature of |v|^2.
            curv = ca.SX(NX, NX)
            curv[sl, sl] = sqrt_w * res * 2.0 / limit**2 * ca.SX.eye(3)
            h = h + ca.mtimes(jac.T, jac) + curv
            g = g + jac.T * res
            cost = cost + 0.5 * res**2
    return ca.Function("nmpc_node_terminal" if terminal else "nmpc_node", [x, r],
                       [h, g, cost], {"cse": True})


@dataclass(frozen=True)
class ShootingFunctions:
    """Compiled casadi functions of one discretisation.

    Attributes:
        step: ``(x, u, p) -> x+`` for one control interval.
        stage_map: ``(X (13, N), U (6, N), p) -> (X+ (13, N), J (13, 19 N))`` with
            ``J[:, 19k:19k+19] = d x+_k / d [x_k; u_k]``.
        rollout: ``(x0, U (6, N), p) -> X (13, N)``, the states after each step.
        qp_data: ``(z, R (13, N+1), U_ff (6, N), p) -> (H, g, A, b, lbx, ubx, cost, max_gap)``:
            the Gauss-Newton QP in the step ``dz`` at the iterate ``z``:
            ``min 0.5 dz' H dz + g' dz`` s.t. ``A dz = b``, ``lbx <= dz <= ubx``;
            ``cost`` is the NMPC cost at ``z`` and ``max_gap`` its largest shooting defect.
    """

    step: ca.Function
    stage_map: ca.Function
    rollout: ca.Function
    qp_data: ca.Function


def build_shooting_functions(
    actuation: np.ndarray, dt: float, horizon: int, weights: CostWeights, substeps: int = 1,
    jit: bool = False,
) -> ShootingFunctions:
    """Build the RK4 shooting functions for the given rate and horizon.

    Args:
        actuation: The robot's 6x6 actuation matrix ``A``.
        dt: Control interval, s.
        horizon: Number of shooting intervals N.
        weights: Tracking-cost weights.
        substeps: RK4 steps per interval.
        jit: Compile the stage Jacobian to C with the system compiler (about 1 s
            once per controller, about 5x faster evaluation). Needs a C compiler.
    """
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", N_MODEL_PARAMETERS)
    x_next = rk4_step(x, u, p, actuation, dt, substeps)
    step = ca.Function("nmpc_step", [x, u, p], [x_next], {"cse": True})
    opts: dict = {"cse": True}
    if jit:
        opts.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"]}})
    stage = ca.Function("nmpc_stage", [x, u, p],
                        [x_next, ca.jacobian(x_next, ca.vertcat(x, u))], opts)
    stage_map = stage.map(horizon)
    rollout = step.mapaccum("nmpc_rollout", horizon, [0], [0])
    return ShootingFunctions(step, stage_map, rollout,
                             _qp_data(stage_map, weights, horizon))


def _qp_data(stage_map: ca.Function, weights: CostWeights, n: int) -> ca.Function:
    """Assemble the structured QP (decision layout ``[x0, u0, x1, u1, ..., xN]``).

    Rows of ``A`` are the linearised gaps ``x_{k+1} - F(x_k, u_k)``, stage by stage,
    and ``H`` is block diagonal: exactly the OCP structure HPIPM expects. The
    initial state is fixed through ``lbx = ubx = 0`` on ``dx_0``.
    """
    stride = NX + NU
    nz = n * stride + NX
    z = ca.MX.sym("z", nz)
    ref = ca.MX.sym("ref", NX, n + 1)
    u_ff = ca.MX.sym("u_ff", NU, n)
    p = ca.MX.sym("p", N_MODEL_PARAMETERS)
    grid = ca.reshape(ca.vertcat(z, ca.MX.zeros(NU)), stride, n + 1)
    xs, us = grid[:NX, :], grid[NX:, :n]
    f_next, jac = stage_map(xs[:, :n], us, p)
    gaps = f_next - xs[:, 1:]
    blocks = ca.horzsplit(jac, stride)
    shift = ca.DM(n * NX, nz)
    for k in range(n):
        for i in range(NX):
            shift[k * NX + i, (k + 1) * stride + i] = 1.0
    a = ca.horzcat(ca.diagcat(*[-b for b in blocks]), ca.MX(n * NX, NX)) + shift
    h_stage, g_stage, c_stage = node_cost_function(weights, False).map(n)(xs[:, :n], ref[:, :n])
    h_term, g_term, c_term = node_cost_function(weights, True)(xs[:, n], ref[:, n])
    hx = ca.horzsplit(h_stage, NX)
    hu = weights.control * ca.DM.eye(NU)
    h_blocks: list = []
    for k in range(n):
        h_blocks += [hx[k], hu]
    h = ca.diagcat(*h_blocks, h_term)
    gx = ca.horzcat(g_stage, g_term)
    cx = ca.sum2(c_stage) + c_term
    du = us - u_ff
    g = ca.vec(ca.vertcat(gx, ca.horzcat(weights.control * du, ca.MX.zeros(NU, 1))))[:nz]
    cost = cx + 0.5 * weights.control * ca.sumsqr(du)
    inf = ca.MX.inf(NX, n + 1)
    inf_x = ca.horzcat(ca.MX.zeros(NX, 1), inf[:, 1:])
    lbx = ca.vec(ca.vertcat(-inf_x, ca.horzcat(-1.0 - us, ca.MX.zeros(NU, 1))))[:nz]
    ubx = ca.vec(ca.vertcat(inf_x, ca.horzcat(1.0 - us, ca.MX.zeros(NU, 1))))[:nz]
    max_gap = ca.mmax(ca.fabs(gaps))
    return ca.Function("nmpc_qp_data", [z, ref, u_ff, p],
                       [h, g, a, ca.vec(gaps), lbx, ubx, cost, max_gap],
                       ["z", "ref", "u_ff", "p"],
                       ["h", "g", "a", "b", "lbx", "ubx", "cost", "max_gap"])
