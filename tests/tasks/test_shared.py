"""The modules every task shares: frame geometry, layouts, routes, sampling, phases, safety."""

import math
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs import geometry
from cobot_envs.geometry import quat_from_rotvec, quat_multiply_rows
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import frame_geometry, layout, phases, routes, sampling
from cobot_envs.tasks.layout import nearest_neighbours
from cobot_envs.tasks.packs import indices, pack, pack_fields
from cobot_envs.tasks.routes import route_points
from cobot_envs.tasks.safety import SafetyMonitor
from cobot_envs.world.station import Station

STATION = Station()


def arrays(positions, velocities=None) -> frame_geometry.RobotArrays:
    p = np.asarray(positions, dtype=float)
    v = np.zeros_like(p) if velocities is None else np.asarray(velocities, dtype=float)
    states = [BodyState(pi, np.array([0, 0, 0, 1.0]), vi, np.zeros(3)) for pi, vi in zip(p, v)]
    return frame_geometry.RobotArrays.stack(states)


def test_quaternion_helpers_match_scipy() -> None:
    a, b = Rotation.random(6, random_state=1), Rotation.random(6, random_state=2)
    np.testing.assert_allclose(frame_geometry.rotvec_between(a.as_quat(), b.as_quat()),
                               (a.inv() * b).as_rotvec(), atol=1e-12)
    prod = quat_multiply_rows(a.as_quat(), b.as_quat())
    np.testing.assert_allclose(Rotation.from_quat(prod).as_matrix(), (a * b).as_matrix(),
                               atol=1e-12)
    v = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_allclose(Rotation.from_quat(quat_from_rotvec(v)).as_rotvec(), v,
                               atol=1e-12)
    np.testing.assert_allclose(geometry.quat_to_matrices(a.as_quat()), a.as_matrix(), atol=1e-12)
    # the short way round: 350 deg about z is -10 deg
    q = Rotation.from_euler("z", 350, degrees=True).as_quat()
    np.testing.assert_allclose(frame_geometry.rotvec_between(np.array([0, 0, 0, 1.0]), q),
                               [[0, 0, -math.radians(10)]], atol=1e-12)


def test_wall_geometry_matches_the_station() -> None:
    walls = frame_geometry.WallGeometry(STATION)
    pts = np.random.default_rng(3).uniform([0, -1, -1], [12, 1, 1], (50, 3))
    vec, dist = walls.nearest(pts)
    expect = [STATION.wall_clearance(p) for p in pts]
    np.testing.assert_allclose(dist, expect, atol=1e-12)
    free = dist > 0  # outside every wall box the vector reaches the nearest surface
    np.testing.assert_allclose(np.linalg.norm(vec[free], axis=1), dist[free], atol=1e-12)
    v, d = walls.nearest(np.array([[4.0, 0.7, 0.0]]))
    np.testing.assert_allclose(v, [[0, 0.3, 0]], atol=1e-12)
    assert d[0] == pytest.approx(0.3)


def _route(margin: float = 0.7, clear_length: float = 0.3) -> np.ndarray:
    return pack(routes.route_params(STATION, margin=margin, clear_length=clear_length))


def test_route_goes_through_the_hatch_and_clears_it() -> None:
    goal = np.array([3.0, 0.5, 0.0])
    # far on the wrong side: the entry point, just inside the margin, on the axis
    np.testing.assert_allclose(routes.route_waypoint([11, 0.5, 0.3], goal, _route(1.0)),
                               [8.85, 0, 0])
    # inside the margin but off the axis: line up at the entry point first
    np.testing.assert_allclose(routes.route_waypoint([8.9, 0.3, 0], goal, _route(1.0)),
                               [8.85, 0, 0])
    # inside the margin and on the axis: straight through, past the clearance line
    np.testing.assert_allclose(
        routes.route_waypoint([8.9, 0.01, 0], goal, _route(1.0, clear_length=0.5)), [7.25, 0, 0])
    # through but not yet clear: keep straight on; clear: the goal
    np.testing.assert_allclose(
        routes.route_waypoint([7.8, 0.02, 0], goal, _route(clear_length=0.5)), [7.25, 0.02, 0])
    np.testing.assert_allclose(routes.route_waypoint([7.0, 0, 0], goal, _route()), goal)
    # same side: the goal, also next to the bulkhead outside the opening
    np.testing.assert_allclose(routes.route_waypoint([7.9, 0.6, 0], goal, _route()), goal)
    out = route_points(np.array([[11, 0, 0], [2, 0, 0]], dtype=float), np.array([goal, goal]),
                       _route())
    np.testing.assert_allclose(out[1], goal)
    np.testing.assert_array_equal(out[0], routes.route_waypoint([11, 0, 0], goal, _route()))
    # the robot and load routes: the station's hatch with their own margins
    assert routes.route_params(STATION).margin == 0.7 and routes.load_route(STATION).margin == 1.3


def test_neighbours_are_sorted_padded_and_relative() -> None:
    r = arrays([[0, 0, 0], [3, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 1, 0], [0.5, 0, 0]])
    rel, dist = r.pairs()
    nb = nearest_neighbours(rel, dist, r.velocity, 3).reshape(3, 3, 7)
    np.testing.assert_allclose(nb[0, 0], [1, 0, 0, 0.5, 0, 0, 1])
    np.testing.assert_allclose(nb[0, 1], [3, 0, 0, 0, 1, 0, 1])
    np.testing.assert_allclose(nb[0, 2], np.zeros(7))  # padding, valid = 0
    np.testing.assert_allclose(dist.min(axis=1), [1, 2, 1])


def test_robot_arrays_geometry_is_computed_on_demand_or_handed_over() -> None:
    walls = frame_geometry.WallGeometry(STATION)
    r = arrays([[4, 0, 0], [4.5, 0.2, 0], [6, 0, 0.3]])
    rel, dist = r.pairs()  # computed from the positions on first use, then kept
    assert r.pairs()[1] is dist and r.distances() is dist
    np.testing.assert_allclose(rel[0, 1], [0.5, 0.2, 0])
    assert dist[0, 0] == np.inf and dist[0, 2] == pytest.approx(math.hypot(2, 0.3))
    vec, wd = r.walls(walls)
    np.testing.assert_array_equal(wd, walls.nearest(r.position)[1])
    other = frame_geometry.WallGeometry(STATION)  # another geometry: not the kept one
    assert r.walls(other)[1] is not wd
    s = arrays([[4, 0, 0], [4.5, 0.2, 0], [6, 0, 0.3]])
    s.set_geometry(rel, dist, walls, vec, wd)
    assert s.pairs()[0] is rel and s.walls(walls)[0] is vec
    with pytest.raises(ValueError, match="n=3"):
        s.set_geometry(rel[:2, :2], dist[:2, :2], walls, vec, wd)
    one = r.one(1)
    assert one.n == 1 and np.array_equal(one.position, r.position[1:2])


def test_frame_memo_computes_once_per_robot_arrays() -> None:
    memo, calls = frame_geometry.FrameMemo(), []
    a, b = arrays([[1, 0, 0]]), arrays([[1, 0, 0]])
    for r in (a, a, b, b, a):
        memo.get(r, lambda: calls.append(1) or len(calls))
    assert len(calls) == 3  # a, then b, then a again


def test_phase_checks_hold_timer_and_terminal_reward() -> None:
    tol = phases.Tolerance(0.1, 0.2, 0.3)
    assert phases.within(0.05, 0.1, 0.2, 1e9, tol)  # rate not checked (inf)
    assert not phases.within(0.1, 0.1, 0.2, 0.0, tol)  # strict bounds
    assert not phases.within(0.0, 0.0, 0.0, 0.5, tol._replace(rate=0.5))
    for args in ((0.05, 0.1, 0.2, 1e9), (0.1, 0.1, 0.2, 0.0), (0.0, 0.25, 0.0, 0.0)):
        assert phases.within_jit(*args, tol) == phases.within(*args, tol)  # one rule
    hold = phases.HoldTimer(0.5)
    assert [hold.update(ok, t) for ok, t in ((True, 0.0), (True, 0.3), (False, 0.4),
                                             (True, 0.5), (True, 1.0))] == \
        [False, False, False, False, True]
    assert hold.since == 0.5
    np.testing.assert_array_equal(
        phases.terminal_reward(np.array([1.0, 2.0]), True, "x", 10.0, 5.0), [6.0, 7.0])
    assert phases.terminal_reward(1.0, False, None, 10.0, 5.0) == 1.0
    assert phases.all_clear(np.array([0.2, 0.3]), 0.2) and not phases.all_clear([0.19], 0.2)
    # the phase tasks' configs and unload's read the same default tolerances
    from cobot_envs.tasks.grasp import GraspConfig
    from cobot_envs.tasks.placement import PlacementConfig
    from cobot_envs.tasks.unload import UnloadConfig

    reached, ready, _, placed = UnloadConfig().phase_checks()
    assert GraspConfig().grasp_ready() == ready == phases.GRASP_READY
    assert PlacementConfig().placed()[:2] == placed[:2] and reached == phases.REACHED


def test_safety_monitor_counts_contact_onsets_once() -> None:
    mon = SafetyMonitor(2, 0.6, 0.05, 0.225)
    walls = frame_geometry.WallGeometry(STATION)
    r = arrays([[4, 0, 0], [4.5, 0, 0]])
    touch = [SimpleNamespace(kind="robot-robot", a=0, b=1, impulse=0.2)]
    c1 = mon.update(r, walls, touch, {0: 0, 1: 1}, np.array([1.0, 2.0]))
    c2 = mon.update(r, walls, touch, {0: 0, 1: 1}, np.zeros(2))  # still touching
    mon.update(r, walls, [], {0: 0, 1: 1}, np.zeros(2))
    c4 = mon.update(r, walls, touch, {0: 0, 1: 1}, np.zeros(2))  # a new onset
    assert c1["cost_collision"].tolist() == [1, 1] and c2["cost_collision"].tolist() == [0, 0]
    assert c4["cost_collision"].tolist() == [1, 1]
    assert c1["cost_separation"].tolist() == [1, 1]  # 0.5 m < 0.6 m
    s = mon.summary()
    assert s["robot_collisions"] == 2 and s["impulse_robot_robot"] == pytest.approx(0.6)
    assert s["min_separation"] == pytest.approx(0.5) and s["energy"] == 3.0
    assert s["min_wall_gap"] == pytest.approx(1 - 0.225)


def test_sampling_keeps_spacing_and_falls_back_to_the_lattice() -> None:
    rng = np.random.default_rng(0)
    lo, hi = np.array([0, 0, 0.0]), np.array([3, 1, 1.0])
    for n in (4, 16):  # 16 is the full lattice of pitch 1 (4 x 2 x 2)
        pts = sampling.sample_separated(rng, n, lo, hi, 1.0)
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(n) * 9
        assert len(pts) == n and d.min() >= 1.0 - 1e-9
        assert np.all(pts >= lo - 1e-9) and np.all(pts <= hi + 1e-9)
    assert sampling.grid_capacity(lo, hi, 1.0) == 16
    with pytest.raises(ValueError, match="could not place 17"):
        sampling.sample_separated(rng, 17, lo, hi, 1.0)


def test_obs_layout_slices_and_table() -> None:
    lay = layout.ObsLayout([("a", 3, "first"), ("b", 0, "empty"), ("c", 2, "last")])
    assert lay.size == 5 and lay.slices["c"] == slice(3, 5)
    assert lay.split(np.arange(5.0))["a"].tolist() == [0, 1, 2]
    assert "| 3:5 | c | 2 | last |" in lay.table()
    with pytest.raises(ValueError, match="duplicate"):
        layout.ObsLayout([("a", 1, ""), ("a", 2, "")])


class _At(NamedTuple):
    c: int
    a: int
    z: int = -1


def test_obs_layout_offsets_feed_the_kernels() -> None:
    lay = layout.ObsLayout([("a", 3, "first"), ("b", 0, "empty"), ("c", 2, "last")])
    at = lay.offsets(_At)
    assert at.tolist() == [3, 0, -1] and lay.offsets(_At) is at  # computed once
    assert at[indices(_At).c] == 3 and indices(_At) == _At(0, 1, 2)
    with pytest.raises(ValueError, match="needs the observation block 'c'"):
        layout.ObsLayout([("a", 1, "")]).offsets(_At)


def test_weight_packs_are_built_by_field_name() -> None:
    """Every entry of a task's weight pack is the config field of the same name (the
    kernel reads it by that name), whatever the field order."""
    from cobot_envs.tasks.approach import ApproachConfig
    from cobot_envs.tasks.cargo.score_kernels import ApproachWeights, GraspWeights
    from cobot_envs.tasks.grasp import GraspConfig
    from cobot_envs.tasks.navigation import NavigationConfig
    from cobot_envs.tasks.navigation_kernels import NavigationWeights

    nav = NavigationConfig(goal_tolerance=0.2, wall_weight=0.3, separation_weight=0.4)
    app, grasp = ApproachConfig(view_reward=0.02), GraspConfig(reach=0.25)
    cases = [(nav.weights(0.225), NavigationWeights, nav, {"radius": 0.225}),
             (app.weights(), ApproachWeights, app, {}), (grasp.weights(), GraspWeights, grasp, {})]
    for got, cls, config, given in cases:
        assert got.shape == (len(cls._fields),)
        for name, i in zip(cls._fields, indices(cls)):
            assert got[i] == (given[name] if name in given else getattr(config, name)), name

    class _Two(NamedTuple):
        b: float
        a: float

    src = SimpleNamespace(a=1.0, b=2.0)
    assert pack_fields(_Two, src).tolist() == [2.0, 1.0]
    assert pack_fields(_Two, src, a=5.0).tolist() == [2.0, 5.0]
    with pytest.raises(ValueError, match="_Two.a: SimpleNamespace has no field 'a'"):
        pack_fields(_Two, SimpleNamespace(b=1.0))
    with pytest.raises(ValueError, match=r"no field\(s\) \['c'\]"):
        pack_fields(_Two, src, c=1.0)
