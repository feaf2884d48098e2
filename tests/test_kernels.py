"""The compiled hot-path kernels (the geometry ones and the tasks' per-frame ones) against
independent references (scipy, plain numpy)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs import geometry as G
from cobot_envs.geometry import compose
from cobot_envs.robots import allocation as AL
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.tasks import frame_geometry, layout, packs, routes, safety
from cobot_envs.tasks.cargo import load_kernels as LK

SEEDS = range(4)
MODEL = CobotModel()


def _quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", SEEDS)
def test_quaternion_kernels_match_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, g = _quats(rng, 9), _quats(rng, 9)
    want = (Rotation.from_quat(q).inv() * Rotation.from_quat(g)).as_rotvec()
    np.testing.assert_allclose(G.rotvecs_between(q, g), want, atol=1e-12)
    one = G.rotvecs_between(q, g[:1])  # one goal for every row
    np.testing.assert_allclose(one, (Rotation.from_quat(q).inv() * Rotation.from_quat(g[0])
                                     ).as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(G.rotvecs_between(q, q), 0.0, atol=1e-15)
    np.testing.assert_allclose(G.rotvecs_between(q, -q), 0.0, atol=1e-15)  # same attitude


@pytest.mark.parametrize("seed", SEEDS)
def test_body_frames_convert_the_inertial_frame(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 6
    raw = np.concatenate([rng.normal(size=(n, 3)), _quats(rng, n) * 1.3,  # unnormalised
                          rng.normal(size=(n, 3)), rng.normal(size=(n, 3))], axis=1)
    arm, turn = rng.normal(size=(n, 3)) * 0.2, _quats(rng, n)
    moved = np.array([True, False] * 3)
    pos, quat, rot, vel, rate, bad = G.body_frames(raw, arm, turn, moved)
    assert bad == -1
    for i in range(n):
        q_com = raw[i, 3:7] / np.linalg.norm(raw[i, 3:7])
        p, q = compose(raw[i, :3], q_com, arm[i], turn[i]) if moved[i] else (raw[i, :3], q_com)
        q = q / np.linalg.norm(q) * (1 if q[3] >= 0 else -1)
        w_world = raw[i, 10:13]
        v = raw[i, 7:10] + np.cross(w_world, p - raw[i, :3])
        r = Rotation.from_quat(q).as_matrix()
        np.testing.assert_allclose(pos[i], p, atol=1e-14)
        np.testing.assert_allclose(quat[i], q, atol=1e-14)
        assert quat[i, 3] >= 0
        np.testing.assert_allclose(rot[i], r, atol=1e-14)
        np.testing.assert_allclose(vel[i], v, atol=1e-14)
        np.testing.assert_allclose(rate[i], r.T @ w_world, atol=1e-14)
    raw[3, 8] = np.nan
    assert G.body_frames(raw, arm, turn, moved)[-1] == 3


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_pairs_neighbours_and_separation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, k = 7, 3
    pos, vel = rng.uniform(-2, 2, (n, 3)), rng.normal(size=(n, 3))
    pos[5] = pos[2] + [0.0, 0.0, 1.0]  # a tie: 2 and 5 both 1 m from ...
    pos[6] = pos[2] - [0.0, 0.0, 1.0]  # ... 6 is also 1 m from 2 (ties by index)
    rel, dist = G.pair_geometry(pos)
    want = np.linalg.norm(pos[None] - pos[:, None], axis=2)
    np.fill_diagonal(want, np.inf)
    np.testing.assert_allclose(dist, want, atol=1e-15)
    np.testing.assert_allclose(rel, pos[None] - pos[:, None], atol=1e-15)
    out = layout.nearest_neighbours(rel, dist, vel, k)
    for i in range(n):
        order = np.argsort(want[i], kind="stable")[:k]
        block = np.concatenate([pos[order] - pos[i], vel[order] - vel[i], np.ones((k, 1))],
                               axis=1).reshape(-1)
        np.testing.assert_allclose(out[i], block, atol=1e-15)
    assert np.array_equal(layout.nearest_neighbours(rel[:2, :2], dist[:2, :2], vel[:2], 3)[:, 7:],
                          np.zeros((2, 14)))  # padded when fewer than k others
    exempt = np.zeros((n, n), dtype=bool)
    exempt[0, 1] = exempt[1, 0] = True
    walls = rng.uniform(0.1, 1.0, n)
    sep = np.where(exempt, np.inf, want).min(axis=1)
    gap = walls - 0.2
    safe, clear = float(np.median(sep)), float(np.median(gap))  # both outcomes occur
    table = np.zeros((7, n))
    table[0, 2] = 1.0  # a collision onset of robot 2
    total, step, hits = rng.uniform(0, 5, n), rng.uniform(0, 1, n), np.arange(n)
    before = total.copy()
    smin, gmin, energy = safety.safety_step(dist, exempt, walls, 0.2, safe, clear, total, step, hits,
                                       table)
    assert (smin, gmin) == (sep.min(), gap.min())
    assert energy == sum((before + step).tolist())
    costs = table
    np.testing.assert_array_equal(costs[1], (sep < safe).astype(float))
    np.testing.assert_array_equal(costs[2], (gap < clear).astype(float))
    np.testing.assert_array_equal(costs[3], costs[0] + costs[1] + costs[2])
    np.testing.assert_array_equal(costs[4], hits)
    np.testing.assert_array_equal(total, before + step)  # accumulated in place
    np.testing.assert_array_equal(costs[5], total)
    np.testing.assert_array_equal(costs[6], step)
    assert 0 < costs[1].sum() < n and 0 < costs[2].sum() < n  # both outcomes exercised


@pytest.mark.parametrize("seed", SEEDS)
def test_wall_nearest_matches_the_box_distance(seed: int) -> None:
    rng = np.random.default_rng(seed)
    center, half = rng.uniform(-3, 3, (5, 3)), rng.uniform(0.1, 1.0, (5, 3))
    pts = np.concatenate([rng.uniform(-4, 4, (20, 3)), center[:2] + 0.05])  # two inside
    vec, dist = G.wall_nearest(pts, center, half, center - half, center + half)
    q = np.abs(pts[:, None] - center[None]) - half[None]
    d = np.linalg.norm(np.maximum(q, 0), axis=2) + np.minimum(q.max(axis=2), 0)
    np.testing.assert_allclose(dist, d.min(axis=1), atol=1e-14)
    assert (dist[-2:] < 0).all()
    kk = d.argmin(axis=1)
    closest = np.clip(pts, (center - half)[kk], (center + half)[kk])
    np.testing.assert_allclose(vec, closest - pts, atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_allocate_rows_solves_inside_and_saturates_torque_first(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, inv = MODEL.actuation_matrix, MODEL.actuation_inverse
    w = rng.normal(size=(40, 6)) * rng.uniform(0.05, 4.0, (40, 1)) * \
        np.array([MODEL.force_ball_radius] * 3 + [MODEL.torque_ball_radius] * 3)
    u, alpha, beta, sat = AL.allocate_rows(inv, w)
    exact = np.linalg.solve(a, w.T).T
    inside = np.abs(exact).max(axis=1) <= 1.0
    assert inside.any() and (~inside).any()
    np.testing.assert_allclose(u[inside], exact[inside], atol=1e-12)
    assert np.array_equal(sat, ~inside)
    assert np.abs(u).max() <= 1.0 + 1e-12
    got = u @ a.T  # delivered wrench = (alpha F, beta M)
    np.testing.assert_allclose(got[:, :3], alpha[:, None] * w[:, :3], atol=1e-9)
    np.testing.assert_allclose(got[:, 3:], beta[:, None] * w[:, 3:], atol=1e-9)
    mixed = sat & (beta == 1.0)
    # alpha is the largest feasible: some rotor is at its bound
    assert np.allclose(np.abs(u[mixed]).max(axis=1), 1.0)


def test_blowup_code_and_route_points() -> None:
    rng = np.random.default_rng(0)
    pos, vel, rate = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)

    def code(p: np.ndarray, v: np.ndarray, w: np.ndarray) -> int:
        return int(frame_geometry.blowup_code(p, v, w, 5.0, 6.0, lo, hi))

    assert code(pos, vel, rate) == 0
    fast, spun, out = vel.copy(), rate.copy(), pos.copy()
    fast[3, 2], spun[1, 0], out[4, 1] = -5.5, 6.5, 10.5
    assert code(pos, fast, rate) == 2 and code(pos, vel, spun) == 3
    assert code(out, vel, rate) == 4 and code(out, fast, spun) == 2  # checked in order
    fast[0, 0] = np.nan
    assert code(out, fast, spun) == 1  # NaN comes first
    # hatch at x = 4 (1 x 1 m opening), goal across it
    goals = np.array([[6.0, 0.5, 0.2]] * 4)
    p = np.array([[1.0, 1.0, 0.0],    # far on the wrong side: the entry point
                  [3.5, 0.0, 0.05],   # in line within the margin: straight through
                  [4.1, 0.2, 0.1],    # just across, in the opening: straight on
                  [5.0, 0.0, 0.0]])   # clear: the goal
    out = routes.route_points(p, goals, packs.pack(routes.RouteParams(4.0, 1.0, 1.0, 0.7, 0.3, 0.08)))
    np.testing.assert_allclose(out, [[3.45, 0, 0], [4.55, 0, 0], [4.55, 0.2, 0.1],
                                     [6.0, 0.5, 0.2]])


def test_matrix_rotvecs_match_scipy() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    rot = Rotation.random(200, random_state=4)
    vecs = rot.as_rotvec()
    extra = np.array([[0.0, 0.0, 0.0], [1e-9, -2e-9, 0.0], [np.pi - 1e-9, 0.0, 0.0],
                      [0.0, -np.pi + 1e-7, 0.0], [0.0, 0.0, 3.0]])
    vecs = np.concatenate([vecs, extra, rng.normal(size=(20, 3)) * 0.01])
    mats = Rotation.from_rotvec(vecs).as_matrix()
    out = np.empty((len(mats), 3))
    G.matrix_rotvecs(mats, out)
    want = Rotation.from_matrix(mats).as_rotvec()
    near_pi = np.linalg.norm(want, axis=1) > np.pi - 1e-6  # +-pi: either sign is the rotation
    np.testing.assert_allclose(out[~near_pi], want[~near_pi], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.abs(out[near_pi]), np.abs(want[near_pi]), atol=1e-6)
    np.testing.assert_allclose(Rotation.from_rotvec(out).as_matrix(), mats, atol=1e-12)


def test_frames_from_columns_complete_the_rotation() -> None:
    from scipy.spatial.transform import Rotation

    mats = Rotation.random(30, random_state=5).as_matrix()
    out = np.empty_like(mats)
    G.frames_from_columns(np.ascontiguousarray(mats[:, :, 0]), np.ascontiguousarray(mats[:, :, 1]),
                          out)
    np.testing.assert_array_equal(out[:, :, :2], mats[:, :, :2])
    np.testing.assert_array_equal(out[:, :, 2], np.cross(mats[:, :, 0], mats[:, :, 1]))
    np.testing.assert_allclose(out, mats, atol=1e-15)


def test_box_surface_distance_matches_the_box_formula() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(9)
    rot = Rotation.random(random_state=2)
    center, half = rng.normal(size=3), np.array([0.3, 0.2, 0.1])
    pts = np.concatenate([rng.normal(size=(40, 3)), center[None] + 0.01])  # one inside
    out = np.empty(len(pts))
    LK.box_surface_distance(pts, center, rot.as_quat(), half, out)
    local = (pts - center) @ rot.as_matrix()
    want = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1)
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-14)
    assert out[-1] == 0.0 and (out[:-1] > 0).all()


def test_matrix_quaternions_match_scipy() -> None:
    from scipy.spatial.transform import Rotation

    rot = Rotation.random(100, random_state=6)
    out = np.empty((100, 4))
    G.matrices_to_quaternions_into(rot.as_matrix(), out)
    want = rot.as_quat()
    want[want[:, 3] < 0] *= -1
    np.testing.assert_allclose(out, want, atol=1e-14)
    assert (out[:, 3] >= 0).all()


def test_guard_and_geometry_is_the_guard_pairs_and_walls_in_one_pass() -> None:
    from cobot_envs.tasks.frame_geometry import WallGeometry
    from cobot_envs.world.station import Station

    walls = WallGeometry(Station())
    rng = np.random.default_rng(12)
    lo, hi = np.array([-1.0, -2.0, -2.0]), np.array([13.0, 2.0, 2.0])
    for n_robots, n_loads in ((1, 0), (3, 1), (5, 2)):
        m = n_robots + n_loads
        pos = rng.uniform([0.5, -0.8, -0.8], [11.5, 0.8, 0.8], (m, 3))
        vel, rate = rng.normal(0, 1, (m, 3)), rng.normal(0, 1, (m, 3))
        for case in range(3):
            if case == 1:
                vel[-1, 0] = 25.0  # too fast: verdict 2
            if case == 2:
                pos[-1, 1] = 3.0  # outside the box: verdict 4 once the speed is sound
                vel[-1, 0] = 0.0
            rel, dist = np.zeros((n_robots, n_robots, 3)), np.empty((n_robots, n_robots))
            vec, gap = np.empty((n_robots, 3)), np.empty(n_robots)
            code = frame_geometry.guard_and_geometry(pos, vel, rate, n_robots, 20.0, 60.0, lo, hi,
                                                     walls.centers, walls.half, walls.lo, walls.hi,
                                                     rel, dist, vec, gap)
            assert code == frame_geometry.blowup_code(pos, vel, rate, 20.0, 60.0, lo, hi) == (0, 2, 4)[case]
            want_rel, want_dist = G.pair_geometry(pos[:n_robots])
            want_vec, want_gap = walls.nearest(pos[:n_robots])
            for got, want in ((rel, want_rel), (dist, want_dist), (vec, want_vec), (gap, want_gap)):
                assert np.array_equal(got, want)


def test_allocate_scaled_is_the_allocation_of_the_scaled_actions() -> None:
    from cobot_envs.robots.allocation import allocate_many

    model = CobotModel()
    scale = np.array([model.force_ball_radius] * 3 + [model.torque_ball_radius] * 3)
    rng = np.random.default_rng(13)
    for n in (1, 4, 16):
        act = rng.uniform(-1, 1, (n, 6))  # most of them saturate: both branches run
        got = np.empty((n, 6))
        AL.allocate_scaled(act, scale, model.actuation_inverse, got)
        assert np.array_equal(got, allocate_many(model, act * scale))
