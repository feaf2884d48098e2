"""NMPC: model (eq. 14-16), casadi discretisation, bounds, convergence, load model, warm start."""
# ruff: noqa: E402  (the agents.control.nmpc* imports need casadi, checked first)

from __future__ import annotations

import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

ca = pytest.importorskip("casadi")  # the ``mpc`` extra

from agents.control.nmpc import (
    NmpcConfig,
    NmpcController,
    NmpcReference,
    NmpcSolverError,
)
from agents.control.nmpc_model import (
    NmpcModel,
    integrate_loaded,
    loaded_rigid_body_rhs,
)
from agents.control.nmpc_ocp import loaded_rhs
from agents.control.nmpc_sim import (
    lissajous_trajectory,
    loaded_plant,
    nmpc_policy,
    rigid_plant,
    setpoint_trajectory,
    simulate_closed_loop,
)
from baselines.bench.nmpc import bench_model, bench_nmpc
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.dynamics import rigid_body_rhs
from cobot_envs.robots.state import BodyState

ROBOT = CobotModel()
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _state(p=(0, 0, 0), q=IDENTITY, v=(0, 0, 0), w=(0, 0, 0)) -> np.ndarray:
    return np.concatenate([np.asarray(p, float), np.asarray(q, float), np.asarray(v, float),
                           np.asarray(w, float)])


def _random_state(rng: np.random.Generator) -> np.ndarray:
    return _state(rng.normal(size=3), Rotation.random(random_state=rng).as_quat(),
                  0.3 * rng.normal(size=3), 0.5 * rng.normal(size=3))


@pytest.fixture(scope="module")
def controller() -> NmpcController:
    return NmpcController(ROBOT)


# ------------------------------------------------------------------ the model
def test_model_from_robot_is_the_robot() -> None:
    m = NmpcModel.from_robot(ROBOT)
    assert m.mass == ROBOT.mass
    np.testing.assert_array_equal(m.inertia_matrix, ROBOT.inertia_matrix)
    np.testing.assert_array_equal(m.offset, np.zeros(3))
    np.testing.assert_array_equal(m.inertia_about_robot_frame, ROBOT.inertia_matrix)


def test_model_from_load_point_mass_and_eq16_round_trip() -> None:
    r = np.array([0.1, -0.4, 0.05])
    m = NmpcModel.from_load(ROBOT, 5.0, r)
    assert m.mass == pytest.approx(11.0)
    np.testing.assert_allclose(m.offset, 5.0 * r / 11.0, rtol=1e-14)
    # About P_c a point load adds m_l (|r|^2 I - r r^T) to the robot's inertia.
    j_c = ROBOT.inertia_matrix + 5.0 * (r @ r * np.eye(3) - np.outer(r, r))
    np.testing.assert_allclose(m.inertia_about_robot_frame, j_c, atol=1e-14)
    # from_estimate takes J_c (what the regressor identifies) and undoes eq. 16.
    back = NmpcModel.from_estimate(ROBOT, m.mass, m.offset, j_c)
    np.testing.assert_allclose(back.inertia_matrix, m.inertia_matrix, atol=1e-14)


@pytest.mark.parametrize("kwargs, field", [
    ({"mass": -1.0, "inertia": np.eye(3)}, "NmpcModel.mass"),
    ({"mass": 6.0, "inertia": np.diag([1.0, 1.0, 3.0])}, "triangle"),
    ({"mass": 6.0, "inertia": np.eye(3), "com_offset": (0.0, np.nan, 0.0)},
     "NmpcModel.com_offset"),
])
def test_model_validation(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        NmpcModel(**kwargs)


def test_from_estimate_rejects_unphysical_estimates() -> None:
    with pytest.raises(ValueError, match="half the robot"):
        NmpcModel.from_estimate(ROBOT, 2.0, np.zeros(3), ROBOT.inertia_matrix)
    # J_c too small for the offset: J_s = J_c - m[...] is not positive definite.
    with pytest.raises(ValueError, match="about P_s"):
        NmpcModel.from_estimate(ROBOT, 11.0, [0.0, -0.3, 0.0], ROBOT.inertia_matrix)


def test_loaded_rhs_without_offset_is_eq6() -> None:
    rng = np.random.default_rng(1)
    model = NmpcModel.from_robot(ROBOT)
    for _ in range(5):
        x, wrench = _random_state(rng), rng.normal(size=6)
        np.testing.assert_allclose(
            loaded_rigid_body_rhs(x, model, wrench[:3], wrench[3:]),
            rigid_body_rhs(x, ROBOT.mass, ROBOT.inertia_matrix, wrench[:3], wrench[3:]),
            atol=1e-12)


def test_casadi_eq14_15_matches_independent_numpy_derivation() -> None:
    """casadi (explicit J_s form) vs numpy (6x6 spatial inertia about P_c with J_c)."""
    rng = np.random.default_rng(2)
    truth = bench_model(ROBOT)
    x_s, u_s = ca.SX.sym("x", 13), ca.SX.sym("u", 6)
    p_s = ca.SX.sym("p", 22)
    f = ca.Function("f", [x_s, u_s, p_s], [loaded_rhs(x_s, u_s, p_s, ROBOT.actuation_matrix)])
    for _ in range(5):
        x, u = _random_state(rng), rng.uniform(-1, 1, 6)
        wrench = ROBOT.actuation_matrix @ u
        expected = loaded_rigid_body_rhs(x, truth, wrench[:3], wrench[3:])
        got = np.asarray(f(x, u, truth.parameter_vector())).ravel()
        np.testing.assert_allclose(got, expected, atol=1e-11)


def test_rk4_step_matches_dop853_over_one_interval(controller: NmpcController) -> None:
    rng = np.random.default_rng(3)
    truth = bench_model(ROBOT)
    for _ in range(3):
        x, u = _random_state(rng), rng.uniform(-1, 1, 6)
        step = np.asarray(controller._fns.step(x, u, truth.parameter_vector())).ravel()
        ref = integrate_loaded(x, truth, ROBOT.actuation_matrix @ u, controller.dt)
        np.testing.assert_allclose(step, ref, atol=2e-6)


def test_lissajous_body_rates_match_quaternion_derivative() -> None:
    traj = lissajous_trajectory()
    t, h = np.array([0.7, 3.1, 8.4]), 1e-6
    _, q0, v, w = traj(t)
    p_m, q_m, _, _ = traj(t - h)
    p_p, q_p, _, _ = traj(t + h)
    np.testing.assert_allclose((p_p - p_m) / (2 * h), v, atol=1e-7)
    rates = (Rotation.from_quat(q_m).inv() * Rotation.from_quat(q_p)).as_rotvec() / (2 * h)
    np.testing.assert_allclose(rates, w, atol=1e-6)


# ----------------------------------------------------------- the controller
def test_commands_stay_within_bounds_and_saturate_when_far() -> None:
    ctl = NmpcController(ROBOT)
    rng = np.random.default_rng(4)
    peaks = []
    for _ in range(6):
        ctl.reset()
        x = _state(5.0 * rng.normal(size=3), Rotation.random(random_state=rng).as_quat(),
                   rng.normal(size=3), np.radians(60) * rng.normal(size=3))
        u, info = ctl.compute(x, NmpcReference.hold(np.zeros(3)))
        assert u.shape == (6,)
        assert np.all(np.abs(u) <= 1.0)
        assert np.all(np.abs(info["planned_controls"]) <= 1.0)
        peaks.append(np.max(np.abs(u)))
    assert max(peaks) == pytest.approx(1.0, abs=1e-9)  # the bounds are active, not just loose


@pytest.mark.slow
def test_setpoint_convergence_on_eq6_plant() -> None:
    """From 1.2 m, 120 deg and 30 deg/s off, on the scipy DOP853 integration of eq. 6."""
    ctl = NmpcController(ROBOT)
    axis = np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
    x0 = _state([0.9, -0.6, 0.5], Rotation.from_rotvec(np.radians(120) * axis).as_quat(),
                w=np.radians(30) * np.array([0.0, 0.6, 0.8]))
    goal = setpoint_trajectory([0.0, 0.0, 0.0])
    rollout = simulate_closed_loop(nmpc_policy(ctl, goal), rigid_plant(ROBOT), x0, goal, 6.0,
                                   ctl.dt)
    assert np.all(np.abs(rollout.controls) <= 1.0)
    assert rollout.position_errors[-1] < 1e-4
    assert np.degrees(rollout.attitude_errors[-1]) < 0.01
    late = rollout.times >= 5.0
    assert np.max(rollout.position_errors[late]) < 1e-3
    # The soft speed and rate limits (robot.max_speed, robot.max_rate) hold within 5 %.
    assert np.max(np.linalg.norm(rollout.states[:, 7:10], axis=1)) < 1.05 * ROBOT.max_speed
    assert np.max(np.linalg.norm(rollout.states[:, 10:13], axis=1)) < 1.05 * ROBOT.max_rate


@pytest.mark.slow
def test_far_setpoint_reached_without_overshoot() -> None:
    ctl = NmpcController(ROBOT)
    goal_p = np.array([3.0, 0.0, 0.0])
    goal = setpoint_trajectory(goal_p)
    rollout = simulate_closed_loop(nmpc_policy(ctl, goal), rigid_plant(ROBOT), _state(), goal,
                                   7.5, ctl.dt)
    progress = rollout.states[:, 0]
    assert (progress.max() - 3.0) / 3.0 < 0.01
    assert rollout.position_errors[-1] < 2e-3
    assert np.max(np.abs(rollout.controls[:3])) == pytest.approx(1.0)  # starts saturated


def _loaded_rollout(model: NmpcModel, duration: float = 8.0):
    truth = bench_model(ROBOT)
    traj = lissajous_trajectory()
    p, q, v, w = traj(np.array([0.0]))
    x0 = _state(p[0] + [0.1, -0.1, 0.05], q[0], v[0], w[0])
    ctl = NmpcController(ROBOT, NmpcConfig(), model)
    return simulate_closed_loop(nmpc_policy(ctl, traj), loaded_plant(ROBOT, truth), x0, traj,
                                duration, ctl.dt)


@pytest.mark.slow
def test_known_load_model_tracks_better_than_robot_only() -> None:
    """5 kg load with its CoM 0.4 m out: eq. 14-15 model vs the robot-only model."""
    known = _loaded_rollout(bench_model(ROBOT))
    robot_only = _loaded_rollout(NmpcModel.from_robot(ROBOT))
    settle = 2.0
    assert known.rms_position(settle) < 1e-3
    assert known.rms_position(settle) < 0.1 * robot_only.rms_position(settle)
    assert known.rms_attitude(settle) < 0.1 * robot_only.rms_attitude(settle)
    assert robot_only.rms_position(settle) > 2e-3  # the robot-only model really is off


@pytest.mark.slow
def test_imperfect_load_estimate_still_beats_robot_only() -> None:
    truth = bench_model(ROBOT)
    estimate = NmpcModel.from_estimate(
        ROBOT, 1.05 * truth.mass, truth.offset + [0.01, -0.01, 0.0],
        1.1 * truth.inertia_about_robot_frame)
    est = _loaded_rollout(estimate, 6.0)
    robot_only = _loaded_rollout(NmpcModel.from_robot(ROBOT), 6.0)
    assert est.rms_position(2.0) < 0.5 * robot_only.rms_position(2.0)
    assert est.rms_attitude(2.0) < 0.5 * robot_only.rms_attitude(2.0)


@pytest.mark.slow
def test_warm_start_reduces_sqp_iterations() -> None:
    traj = lissajous_trajectory()
    p, q, v, w = traj(np.array([0.0]))
    x0 = _state(p[0] + 0.2, q[0], v[0], w[0])
    iterations = {}
    for warm in (True, False):
        cfg = NmpcConfig(warm_start=warm, max_sqp_iterations=20, cold_start_iterations=20,
                         step_tolerance=1e-6)
        ctl = NmpcController(ROBOT, cfg)
        policy = nmpc_policy(ctl, traj)
        simulate_closed_loop(policy, rigid_plant(ROBOT), x0, traj, 1.5, ctl.dt)
        assert all(i["converged"] for i in policy.infos)
        iterations[warm] = np.mean([i["sqp_iterations"] for i in policy.infos[1:]])
    assert iterations[True] < 0.75 * iterations[False]


def test_solve_time_and_stats_recorded() -> None:
    ctl = NmpcController(ROBOT)
    x = _state([0.2, 0.0, 0.0])
    for _ in range(3):
        _, info = ctl.compute(BodyState.from_vector(x), NmpcReference.hold(np.zeros(3)))
    assert ctl.last_solve_time == info["solve_time"] > 0.0
    assert len(ctl.stats) == 3 and len(ctl.solve_times) == 3
    assert ctl.stats[-1].sqp_iterations == info["sqp_iterations"] >= 1
    assert info["predicted_states"].shape == (21, 13)
    assert info["planned_controls"].shape == (20, 6)


def test_failed_qp_falls_back_on_shifted_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    ctl = NmpcController(ROBOT, NmpcConfig(max_fallback_steps=2))
    ref = NmpcReference.hold([1.0, 0.0, 0.0])
    x = _state()
    _, first = ctl.compute(x, ref)

    def broken(_data: dict) -> None:
        raise RuntimeError("injected QP failure")

    monkeypatch.setattr(ctl, "_solve_qp", broken)
    for k in (1, 2):
        u, info = ctl.compute(x, ref)
        assert info["fallback"] and "injected" in info["status"]
        np.testing.assert_array_equal(u, first["planned_controls"][k])
    with pytest.raises(NmpcSolverError, match="2 consecutive fallbacks"):
        ctl.compute(x, ref)
    ctl.reset()
    with pytest.raises(NmpcSolverError, match="no previous plan"):
        ctl.compute(x, ref)
    monkeypatch.undo()
    _, info = ctl.compute(x, ref)
    assert not info["fallback"] and info["sqp_iterations"] >= 1


def test_callable_reference_evaluated_on_the_horizon_grid(controller: NmpcController) -> None:
    seen = []

    def reference(times: np.ndarray) -> NmpcReference:
        seen.append(times.copy())
        return NmpcReference(np.zeros((len(times), 3)), np.tile(IDENTITY, (len(times), 1)))

    controller.reset()
    controller.compute(_state(), reference, t=2.0)
    np.testing.assert_allclose(seen[0], 2.0 + 0.05 * np.arange(21))


def test_sampler_reference_matches_arrays(controller: NmpcController) -> None:
    """Objects with ``sample(t)`` (the tracker's reference classes) are accepted."""
    traj = lissajous_trajectory()

    class Sampler:
        def sample(self, t: float) -> SimpleNamespace:
            p, q, v, w = (a[0] for a in traj(np.array([t])))
            return SimpleNamespace(position=p, quaternion=q, velocity=v, angular_velocity=w)

    x = np.concatenate([a[0] for a in traj(np.array([0.5]))])
    controller.reset()
    u_obj, _ = controller.compute(x, Sampler(), t=0.5)
    controller.reset()
    u_arr, _ = controller.compute(x, NmpcReference(*traj(controller.reference_times(0.5))), t=0.5)
    np.testing.assert_array_equal(u_obj, u_arr)


@pytest.mark.parametrize("ref, match", [
    (NmpcReference(np.zeros((5, 3)), np.tile(IDENTITY, (21, 1))), "positions"),
    (NmpcReference(np.zeros(3), np.zeros(4)), "zero-norm"),
    (NmpcReference(np.zeros(3), IDENTITY, np.full((21, 3), np.nan)), "linear_velocities"),
])
def test_bad_reference_raises(controller: NmpcController, ref: NmpcReference, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        controller.compute(_state(), ref)


def test_bad_state_and_config_raise(controller: NmpcController) -> None:
    with pytest.raises(ValueError, match="13 entries"):
        controller.compute(np.zeros(12), NmpcReference.hold(np.zeros(3)))
    with pytest.raises(ValueError, match="NmpcConfig.horizon"):
        NmpcConfig(horizon=0)
    with pytest.raises(ValueError, match="NmpcConfig.qp_solver"):
        NmpcConfig(qp_solver="ipopt")
    with pytest.raises(ValueError, match="NmpcConfig.control_weight"):
        NmpcConfig(control_weight=0.0)


def test_quaternion_sign_and_determinism() -> None:
    x = _state([0.3, -0.2, 0.1], Rotation.from_euler("xyz", [40, -20, 70], degrees=True).as_quat(),
               w=[0.1, 0.0, -0.2])
    x_flipped = x.copy()
    x_flipped[3:7] *= -1.0
    ref = NmpcReference.hold(np.zeros(3))
    u1, _ = NmpcController(ROBOT).compute(x, ref)
    u2, _ = NmpcController(ROBOT).compute(x, ref)
    u3, _ = NmpcController(ROBOT).compute(x_flipped, ref)
    np.testing.assert_array_equal(u1, u2)
    np.testing.assert_allclose(u1, u3, atol=1e-6)


def test_set_model_changes_feedforward_without_rebuild() -> None:
    ctl = NmpcController(ROBOT)
    traj = lissajous_trajectory()
    ref = NmpcReference(*traj(ctl.reference_times(1.0)))
    x = np.concatenate([a[0] for a in traj(np.array([1.0]))])
    _, light = ctl.compute(x, ref)
    ctl.set_model(bench_model(ROBOT))
    assert ctl.model.mass == pytest.approx(11.0)
    _, heavy = ctl.compute(x, ref)
    forces = {name: info["feedforward"] @ ROBOT.actuation_matrix[:3].T
              for name, info in (("light", light), ("heavy", heavy))}
    ratio = np.linalg.norm(forces["heavy"]) / np.linalg.norm(forces["light"])
    assert ratio > 1.5


def test_osqp_backend_agrees_with_hpipm() -> None:
    x = _state([0.4, 0.1, -0.2], Rotation.from_euler("z", 30, degrees=True).as_quat())
    ref = NmpcReference.hold(np.zeros(3))
    cfg = dict(max_sqp_iterations=10, step_tolerance=1e-7)
    u_h, i_h = NmpcController(ROBOT, NmpcConfig(**cfg)).compute(x, ref)
    u_o, i_o = NmpcController(ROBOT, NmpcConfig(qp_solver="osqp", **cfg)).compute(x, ref)
    assert np.max(np.abs(u_h - u_o)) < 5e-3
    assert i_h["cost"] == pytest.approx(i_o["cost"], rel=1e-3)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="jit needs a C compiler")
def test_jit_gives_the_same_commands() -> None:
    x = _state([0.4, 0.1, -0.2], Rotation.from_euler("z", 30, degrees=True).as_quat())
    ref = NmpcReference.hold(np.zeros(3))
    u_vm, _ = NmpcController(ROBOT).compute(x, ref)
    u_jit, _ = NmpcController(ROBOT, NmpcConfig(jit=True)).compute(x, ref)
    np.testing.assert_allclose(u_jit, u_vm, atol=1e-9)


def test_bench_nmpc_reports_microseconds() -> None:
    result = bench_nmpc(n_steps=6)
    assert result["horizon"] == 20 and result["n_steps"] == 6
    assert 0.0 < result["median_us"] <= result["p95_us"] <= result["max_us"]
    assert result["fallbacks"] == 0
