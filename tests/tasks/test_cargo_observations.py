"""The compiled cargo terms and observation passes (transport, placement, unload) equal
numpy references written here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import cobot_envs
from agents.policies.registry import make_scripted
from cobot_envs.geometry import cross, matrix_to_quaternion, quat_to_matrices, quat_to_matrix
from cobot_envs.loads import random_ctb
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import frame_geometry, mission, routes, unload
from cobot_envs.tasks.cargo import load_geometry
from cobot_envs.tasks.cargo.load_kernels import carried_rows, face_goal, facing_frame, load_errors
from cobot_envs.tasks.cargo.scenes import box_distance
from cobot_envs.tasks.cargo.score_kernels import ApproachWeights, GraspWeights, approach_scores, grasp_scores
from cobot_envs.tasks.packs import pack
from tests.tasks.references import neighbours, own_state, route


def carried_pose(carry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Load position (n, 3) and rotation (n, 3, 3) of carried rows (``CARRY_BLOCKS``)."""
    c1, c2 = carry[:, 6:9], carry[:, 9:12]
    return carry[:, 0:3], np.stack([c1, c2, np.cross(c1, c2)], axis=2)


def matrix_rotvec(m: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices (scipy)."""
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec()


def _facing_reference(normal: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """The pre-kernel numpy ``load_geometry.facing_rotation``."""
    y = normal / np.linalg.norm(normal)
    if abs(float(hint @ y)) > 0.9:
        hint = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    z = hint - (hint @ y) * y
    z /= np.linalg.norm(z)
    return np.column_stack([cross(y, z), y, z])


def test_facing_frame_matches_the_numpy_formula_and_is_a_rotation() -> None:
    rng = np.random.default_rng(3)
    up = np.array([0.0, 0.0, 1.0])
    normals = list(rng.normal(size=(200, 3))) + [np.array([0.0, 0.0, 2.0]),  # along the hint
                                                  np.array([0.95, 0.0, 0.3]),
                                                  np.array([0.0, 0.0, -1.0])]
    for n in normals:
        got = np.empty((3, 3))
        facing_frame(n, up, got)
        np.testing.assert_allclose(got, _facing_reference(n, up), rtol=0, atol=1e-15)
        np.testing.assert_allclose(got @ got.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(got) > 0.999
        np.testing.assert_allclose(got[:, 1], n / np.linalg.norm(n), atol=1e-15)
    assert np.array_equal(load_geometry.facing_rotation(normals[0]), _facing_rotation_via_kernel(
        normals[0]))


def _facing_rotation_via_kernel(n: np.ndarray) -> np.ndarray:
    out = np.empty((3, 3))
    facing_frame(n, np.array([0.0, 0.0, 1.0]), out)
    return out


def test_face_goal_matches_the_numpy_formula() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        pos, point = rng.uniform(-2, 2, 3), rng.uniform(-0.3, 0.3, 3)
        normal = np.array([0.0, -1.0, 0.0])
        rot = quat_to_matrix(q)
        n = rot @ normal
        want_p = pos + rot @ point + n * 0.55
        want_q = matrix_to_quaternion(_facing_reference(n, np.array([0.0, 0.0, 1.0])))
        got = np.empty(7)
        face_goal(pos, q, point, normal, 0.55, np.array([0.0, 0.0, 1.0]), got)
        np.testing.assert_allclose(got[:3], want_p, rtol=0, atol=1e-14)
        np.testing.assert_allclose(got[3:], want_q, rtol=0, atol=1e-14)
        assert got[6] >= 0.0


def test_carried_rows_match_the_numpy_observation() -> None:
    rng = np.random.default_rng(5)
    spec = random_ctb(np.random.default_rng(1), "ctb_1.0")
    for n in (1, 2, 4):
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        r = frame_geometry.RobotArrays(rng.uniform(-1, 1, (n, 3)), quat, quat_to_matrices(quat),
                              rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))
        lq = rng.normal(size=4)
        load = BodyState(rng.uniform(-1, 1, 3), lq / np.linalg.norm(lq), rng.normal(size=3),
                         rng.normal(size=3))
        attached = rng.random(n) < 0.5
        rot_l = quat_to_matrix(load.quaternion)  # the pre-kernel numpy rows
        want = np.empty((n, 23))
        want[:, 0:3], want[:, 3:6] = load.position, load.linear_velocity
        want[:, 6:9], want[:, 9:12] = rot_l[:, 0], rot_l[:, 1]
        want[:, 12:15], want[:, 15:18] = rot_l @ load.angular_velocity, spec.size
        want[:, 18:21] = np.matmul(rot_l.T, (r.position - load.position)[:, :, None])[:, :, 0]
        want[:, 21], want[:, 22] = attached, float(attached.sum())
        np.testing.assert_array_equal(load_geometry.carried_observation(
            r, load, spec, attached, (0.0, 0.0, 0.0, 0.0), np.random.default_rng(0)),
            _carried(r, load, spec, attached))
        got = np.empty((n, 23))
        carried_rows(r.position, load.position, load.quaternion, load.linear_velocity,
                     load.angular_velocity, np.asarray(spec.size, dtype=float),
                     attached.astype(float), load_geometry.CARRIED_AT, got)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def _carried(r: frame_geometry.RobotArrays, load: BodyState, spec: object,
             attached: np.ndarray) -> np.ndarray:
    out = np.empty((r.n, 23))
    carried_rows(r.position, load.position, load.quaternion, load.linear_velocity,
                 load.angular_velocity, np.asarray(spec.size, dtype=float),  # type: ignore
                 attached.astype(float), load_geometry.CARRIED_AT, out)
    return out


def _aisle_reference(position: np.ndarray, way: np.ndarray) -> np.ndarray:
    """The pre-kernel ``unload.aisle_waypoint``."""
    if abs(position[0] - way[0]) <= 0.3:
        return way
    if math.hypot(position[1], position[2]) > 0.15:
        return np.array([position[0], 0.0, 0.0])
    return np.array([way[0], 0.0, 0.0])


def _wait_reference(task: unload.UnloadTask, position: np.ndarray, way: np.ndarray
                    ) -> np.ndarray:
    """The pre-kernel ``UnloadTask._wait_point``."""
    hx = task.station.config.hatch_x
    if abs(way[0] - hx) < mission.CORRIDOR or (way[0] - hx) * (position[0] - hx) < 0:
        side = 1.0 if position[0] > hx else -1.0
        return np.array([hx + side * mission.REQUEST_ZONE, 0.0, 0.0])
    return way


def _observe_reference(task: unload.UnloadTask, frame: object) -> np.ndarray:
    """The pre-kernel numpy ``UnloadTask.observe`` (noise-free)."""
    m = frame.measured  # type: ignore[attr-defined]
    c, n = task.config, task.n
    phase = np.zeros((n, len(mission.PHASES)))
    goal_p, goal_q = np.zeros((n, 3)), np.zeros((n, 4))
    carry = np.zeros((n, 23))
    load_way, load_rv, final = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 1))
    for i in range(n):
        k = task.holder[i]
        job = task.jobs[k] if k >= 0 else None
        phase[i, job.stage if job else mission.PARKED] = 1.0
        goal_p[i], goal_q[i] = task.robot_goal(i, frame.loads)  # type: ignore[attr-defined]
        if job is None:
            continue
        carry[i] = load_geometry.carried_observation(m.one(i), frame.loads[k], task.specs[k],  # type: ignore
                                             np.array([job.attachment >= 0]),
                                             (0.0, 0.0, 0.0, 0.0), task.rng)[0]
        pos, rot = carried_pose(carry[i:i + 1])
        plan_p, quat = job.plan[min(job.step, len(job.plan) - 1)]  # the pre-kernel load_goal
        way = route(pos[0], plan_p, routes.route_params(task.station, 1.3, 0.85, 0.06))
        if not task.granted[job.robot]:
            way = _wait_reference(task, pos[0], way)
        fin = job.step >= len(job.plan) - 1
        load_way[i] = way - pos[0]
        load_rv[i] = matrix_rotvec(rot[0].T @ quat_to_matrix(quat))[0]
        final[i] = float(fin)
    robot_way = np.array([route(p, g, routes.route_params(task.station))
                          for p, g in zip(m.position, goal_p)])
    for i in range(n):
        robot_way[i] = _aisle_reference(m.position[i], robot_way[i])
        if not task.granted[i]:
            robot_way[i] = _wait_reference(task, m.position[i], robot_way[i])
    left = np.full((n, 1), max(0.0, 1.0 - frame.time / c.max_seconds))  # type: ignore
    return np.concatenate([own_state(m, task.walls), phase, goal_p - m.position,
                           frame_geometry.rotvec_between(m.quaternion, goal_q), robot_way - m.position,
                           carry, load_way, load_rv, final, task.granted.astype(float)[:, None],
                           neighbours(m, min(c.k_neighbors, n - 1)), left], axis=1)


@pytest.mark.slow
def test_unload_observation_matches_the_numpy_formulas_through_the_phases() -> None:
    env = cobot_envs.parallel_env("unload", n_robots=3, n_loads=2)
    policy = make_scripted("unload", env)
    obs, _ = env.reset(seed=11)
    task = env.task
    seen_stages: set[int] = set()
    waited = 0  # sampled frames where denying the hatch moved a waypoint
    for t in range(9000):
        act, _ = policy.predict(obs, episode_start=t == 0)
        obs, _, _, _, _ = env.step(act)
        if not env.agents or mission.RETREAT in seen_stages:
            break
        if t % 11:
            continue
        frame = env._frame  # noqa: SLF001
        seen_stages.update(j.stage for j in task.jobs)
        granted = task.observe(frame)
        np.testing.assert_allclose(granted, _observe_reference(task, frame), rtol=0, atol=1e-12)
        kept, task.granted = task.granted, np.zeros(task.n, dtype=bool)  # everyone waits
        denied = task.observe(frame)
        np.testing.assert_allclose(denied, _observe_reference(task, frame), rtol=0, atol=1e-12)
        task.granted = kept
        ways = [env.observation_slices[b] for b in ("robot_waypoint", "load_waypoint")]
        waited += any(not np.array_equal(denied[:, w], granted[:, w]) for w in ways)
    # the comparison covered every phase of a job, and waypoints held at the hatch
    assert {mission.APPROACH, mission.GRASP, mission.CARRY, mission.PLACE, mission.RETREAT} <= \
        seen_stages
    assert waited > 0
    env.close()


def _carrier_reference(task: object, frame: object) -> np.ndarray:
    """The pre-kernel numpy ``TransportTask.observe`` / ``PlacementTask.observe``."""
    m, load = frame.measured, frame.loads[0]  # type: ignore[attr-defined]
    c = task.config  # type: ignore[attr-defined]
    sc = task.scene  # type: ignore[attr-defined]
    carry = load_geometry.carried_observation(m, load, sc.spec, sc.attached, (0.0, 0.0, 0.0, 0.0),
                                      np.random.default_rng(0))
    pos, rot = carried_pose(carry)
    target = task.target_position - pos  # type: ignore[attr-defined]
    rel = np.einsum("nji,jk->nik", rot, quat_to_matrix(task.target_quaternion))  # type: ignore
    blocks = [own_state(m, task.walls), carry, target,  # type: ignore[attr-defined]
              matrix_rotvec(rel)]
    if task.name == "transport":  # type: ignore[attr-defined]
        r = routes.route_params(task.station, 1.3, 0.85, 0.06)  # type: ignore[attr-defined]
        blocks.append(np.array([route(p, task.target_position, r)  # type: ignore
                                for p in pos]) - pos)
    else:
        blocks += [target, (box_distance(m.position, load, sc.spec)
                            - task.model.radius)[:, None]]  # type: ignore[attr-defined]
    left = np.full((task.n, 1), max(0.0, 1.0 - frame.time / c.max_seconds))  # type: ignore
    blocks += [neighbours(m, min(c.k_neighbors, task.n - 1)), left]  # type: ignore
    return np.concatenate(blocks, axis=1)


def test_carrier_observation_matches_the_numpy_formulas() -> None:
    for task_name, config in (("transport", {"n_robots": 1}), ("transport", {"n_robots": 3}),
                              ("transport", {"n_robots": 2, "route": "module"}),
                              ("placement", {"n_robots": 2}), ("placement", {"n_robots": 1})):
        env = cobot_envs.parallel_env(task_name, **config)
        env.reset(seed=2)
        rng = np.random.default_rng(0)
        for t in range(40):
            if not env.agents:
                env.reset()
            env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
            frame = env._frame  # noqa: SLF001
            if t % 5 == 0 and frame is not None:
                np.testing.assert_allclose(env.task.observe(frame),
                                           _carrier_reference(env.task, frame), rtol=0,
                                           atol=1e-12, err_msg=f"{task_name} {config}")
        env.close()


def _detector_reference(task: object, frame: object, grasp: bool) -> np.ndarray:
    """The pre-kernel numpy ``ApproachTask.observe`` / ``GraspTask.observe`` (after the
    task's own detector rows, which ``test_cargo_kernels`` checks)."""
    m, load = frame.measured, frame.loads[0]  # type: ignore[attr-defined]
    c, n = task.config, task.n  # type: ignore[attr-defined]
    seen = load_geometry.visible(m, task.model, load.position, task.detector)  # type: ignore
    if grasp:
        seen = seen | task.attached  # type: ignore[attr-defined]
    det = load_geometry.load_observation(m, task.model, load, task.scene.points_box,  # type: ignore
                                 task.scene.normals_box, seen, task.detector,  # type: ignore
                                 np.random.default_rng(0))
    if grasp:
        extra = [np.where(seen, 0.0, 10.0)[:, None], np.zeros((n, 1)),
                 task.attached[:, None].astype(float)]  # type: ignore[attr-defined]
    else:
        extra = [np.minimum(frame.time - task.last_seen, 10.0)[:, None],  # type: ignore
                 np.full((n, 1), c.d2)]
    left = np.full((n, 1), max(0.0, 1.0 - frame.time / c.max_seconds))  # type: ignore
    return np.concatenate([own_state(m, task.walls), det, *extra,  # type: ignore
                           neighbours(m, min(c.k_neighbors, n - 1)), left], axis=1)


def test_detector_observation_matches_the_numpy_formulas() -> None:
    for task_name, n in (("approach", 1), ("approach", 2), ("grasp", 1), ("grasp", 2)):
        # a noise-free detector: the reference draws no noise of its own
        env = cobot_envs.parallel_env(task_name, n_robots=n, detector={
            "position_noise": 0.0, "attitude_noise": 0.0, "velocity_noise": 0.0})
        env.reset(seed=4)
        rng = np.random.default_rng(1)
        checked = 0
        for t in range(60):
            if not env.agents:
                env.reset()
            env.step({a: rng.uniform(-0.3, 0.3, 6) for a in env.agents})
            if t % 6 == 0 and env.agents:
                frame = env._frame  # noqa: SLF001
                np.testing.assert_allclose(env.task.observe(frame),
                                           _detector_reference(env.task, frame,
                                                               task_name == "grasp"),
                                           rtol=0, atol=1e-12, err_msg=f"{task_name} {n}")
                checked += 1
        assert checked >= 5
        env.close()


def test_approach_and_grasp_scores_match_the_numpy_formulas() -> None:
    rng = np.random.default_rng(8)
    for n in (1, 2, 3):
        err, speed, angle = rng.uniform(0, 0.2, n), rng.uniform(0, 0.1, n), rng.uniform(0, 1, n)
        prev_e, prev_a = rng.uniform(0, 0.2, n), rng.uniform(0, 1, n)
        seen, energy, coll = rng.random(n) < 0.7, rng.uniform(0, 0.1, n), rng.random(n) < 0.2
        for weight in (0.0, 0.3):
            params = pack(ApproachWeights(0.05, 0.3, 0.05, 0.2, 0.01, 1e-3, 1.0, weight, 0.02))
            got = np.empty(n)
            ok, e_max, s_max, a_max, view = approach_scores(err, speed, angle, seen, prev_e, prev_a,
                                                            energy, coll.astype(float), params, got)
            want = ((prev_e - err) + 0.2 * (prev_a - angle)
                    + 0.01 * seen - 1e-3 * energy - coll.astype(float))
            if weight:
                want = want + weight * (np.exp(-50.0 * err) - np.exp(-50.0 * prev_e))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
            assert ok == bool(np.all((err < 0.05) & (speed < 0.05) & (angle < 0.3) & seen))
            assert (e_max, s_max, a_max, view) == (err.max(), speed.max(), angle.max(),
                                                   seen.mean())
        attached, newly = rng.random(n) < 0.5, (rng.random(n) < 0.3).astype(float)
        imp, before = rng.uniform(0, 0.1, n), rng.uniform(0, 1, n)
        got = np.empty(n)
        far, d_max, s_max, a_max, share, pushed = grasp_scores(
            err, speed, angle, attached, newly, imp, before, prev_e, energy,
            pack(GraspWeights(0.1, 1.0, 10.0, 1e-3)), got)
        want = ((prev_e - err) * ~attached + newly - 10.0 * imp - 1e-3 * energy)
        assert np.array_equal(got, want)
        assert far == bool(np.any(~attached & (err > 0.1)))
        assert (d_max, s_max, a_max, share, pushed) == (err.max(), speed.max(), angle.max(),
                                                        attached.mean(), before.max())


def test_load_errors_match_the_numpy_formulas() -> None:
    from cobot_envs.world.station import Station

    rng = np.random.default_rng(9)
    station = Station()
    params = routes.load_route(station)
    for k in range(40):
        q, g = rng.normal(size=4), rng.normal(size=4)
        q, g = q / np.linalg.norm(q), g / np.linalg.norm(g)
        pos = np.array([rng.uniform(1.0, 11.0), *rng.uniform(-0.3, 0.3, 2)])
        target = np.array([rng.uniform(1.0, 11.0), *rng.uniform(-0.3, 0.3, 2)])
        vel, rate = rng.normal(size=3), rng.normal(size=3)
        straight = k % 2 == 1
        got = load_errors(pos, q, vel, rate, target, g, not straight, pack(params))
        way = target if straight else route(pos, target, params)
        want = [np.linalg.norm(target - pos), np.linalg.norm(frame_geometry.rotvec_between(q, g)),
                np.linalg.norm(vel), np.linalg.norm(rate),
                np.linalg.norm(way - pos) + np.linalg.norm(target - way)]
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)
