"""ROS 2 bags of ``cobot record``: read back with an independent reader (``rosbags``) and its
standard message definitions, every topic's type checked, every pose equal to the env's."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")

from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

import cobot_envs  # noqa: E402
from agents.policies.registry import make_scripted  # noqa: E402
from baselines.record import msgdefs  # noqa: E402
from baselines.record.ros_bag import BagWriter  # noqa: E402
from baselines.record.scene import fly  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)


def _expected_types(robots: list[str], loads: list[str], camera: bool) -> dict[str, str]:
    m = "{}_msgs/msg/{}".format
    out = {"/clock": m("rosgraph", "Clock"), "/tf": m("tf2", "TFMessage"),
           "/tf_static": m("tf2", "TFMessage"), "/task/status": m("diagnostic", "DiagnosticArray"),
           "/task/infos": m("std", "String"),
           "/task/goals": m("visualization", "MarkerArray"),
           "/station/markers": m("visualization", "MarkerArray"),
           "/scene/bodies": m("visualization", "MarkerArray")}
    for body in robots + loads:
        out[f"/{body}/pose"] = m("geometry", "PoseStamped")
        out[f"/{body}/twist"] = m("geometry", "TwistStamped")
    for r in robots:
        out[f"/{r}/wrench"] = m("geometry", "WrenchStamped")
        out[f"/{r}/reward"] = m("std", "Float64")
        if camera:
            out[f"/{r}/camera/image_raw"] = m("sensor", "Image")
            out[f"/{r}/camera/depth"] = m("sensor", "Image")
            out[f"/{r}/camera/camera_info"] = m("sensor", "CameraInfo")
    return out


def _record(tmp_path, task: str, steps: int, **config):
    config = {"action_mode": "wrench", **config}
    env = cobot_envs.parallel_env(task, **config)
    seen = []

    def log(e, k):  # what the env holds at each step: true float64 poses, state(), commands
        f = e.frame
        seen.append({"robots": (f.robots.position.copy(), f.robots.quaternion.copy()),
                     "loads": [(s.position.copy(), s.quaternion.copy()) for s in f.loads],
                     "rates": f.robots.angular_velocity.copy(), "state": e.state(),
                     "u": [e.world.rotor_commands(w) for w in e.task.robot_ids], "time": f.time})

    path = tmp_path / f"{task}.mcap"
    k, _ = fly(env, make_scripted(task, env), 3, [BagWriter(path)], "scripted", config, steps,
               on_step=log)
    actuation = env.task.model.actuation_matrix
    env.close()
    assert k == steps
    return path, seen, actuation


def _read(path) -> tuple[dict[str, str], dict[str, list]]:
    types, msgs = {}, {}
    with Reader(path) as reader:
        for c in reader.connections:
            types[c.topic] = c.msgtype
        for c, t, raw in reader.messages():
            msgs.setdefault(c.topic, []).append((t, STORE.deserialize_cdr(raw, c.msgtype)))
    return types, msgs


def _check_poses(msgs, seen, names_robots, names_loads) -> None:
    n = len(names_robots)
    for k, want in enumerate(seen):
        pos, quat = want["robots"]
        for i, r in enumerate(names_robots):
            t, msg = msgs[f"/{r}/pose"][k]
            p, q = msg.pose.position, msg.pose.orientation
            got_p, got_q = np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])
            assert np.array_equal(got_p, pos[i]) and np.array_equal(got_q, quat[i])  # float64
            # state(): every robot's [p, q, v, w] in float32, the same numbers rounded
            assert np.array_equal(want["state"][13 * i:13 * i + 7],
                                  np.concatenate([got_p, got_q]).astype(np.float32))
            assert msg.header.frame_id == "world"
            assert t == int(round(want["time"] * 1e9))  # log time: simulated time
            tw = msgs[f"/{r}/twist"][k][1].twist.angular
            assert np.array_equal([tw.x, tw.y, tw.z], want["rates"][i])
        for j, name in enumerate(names_loads):
            p = msgs[f"/{name}/pose"][k][1].pose.position
            assert np.array_equal([p.x, p.y, p.z], want["loads"][j][0])
        tf = {x.child_frame_id: x.transform.translation for x in msgs["/tf"][k][1].transforms}
        assert sorted(tf) == sorted([f"{r}/base_link" for r in names_robots] + names_loads)
        assert np.array_equal([tf["robot_0/base_link"].x, tf["robot_0/base_link"].y,
                               tf["robot_0/base_link"].z], pos[0])
    assert len(msgs["/task/status"]) == len(seen) and n == len(names_robots)


def test_every_message_definition_is_the_standard_one() -> None:
    for store in (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY):
        ts = get_typestore(store)
        for name in msgdefs.DEFINITIONS:
            ros2 = msgdefs.interface_name(name)
            consts, fields = get_types_from_msg(msgdefs.DEFINITIONS[name], ros2)[ros2]
            want_consts, want_fields = ts.fielddefs[ros2]
            assert list(fields) == list(want_fields), (store, name)
            assert set(consts) <= set(want_consts), (store, name)  # Jazzy adds ARROW_STRIP


def test_navigation_bag_holds_every_robots_pose_as_the_env_had_it(tmp_path) -> None:
    path, seen, actuation = _record(tmp_path, "navigation", 24, n_robots=4)
    types, msgs = _read(path)
    robots = [f"robot_{i}" for i in range(4)]
    assert types == _expected_types(robots, [], camera=False)
    assert all(t in STORE.fielddefs for t in types.values())  # standard types, decoded by them
    _check_poses(msgs, seen, robots, [])
    for k, want in enumerate(seen):  # commanded wrench: the actuation matrix on the rotor commands
        w = msgs["/robot_2/wrench"][k][1].wrench
        got = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
        assert np.allclose(got, actuation @ want["u"][2], rtol=0, atol=1e-12)
    clock = [m.clock.sec + m.clock.nanosec * 1e-9 for _, m in msgs["/clock"]]
    assert clock == pytest.approx([s["time"] for s in seen], abs=1e-9)
    goals = msgs["/task/goals"][0][1].markers
    assert [g.ns for g in goals if g.action == 0] == ["goals"] * 4  # one ring per robot


def test_unload_bag_holds_robots_loads_station_and_status(tmp_path) -> None:
    path, seen, _ = _record(tmp_path, "unload", 20)
    types, msgs = _read(path)
    robots, loads = [f"robot_{i}" for i in range(4)], ["load_0", "load_1", "load_2"]
    assert types == _expected_types(robots, loads, camera=False)
    _check_poses(msgs, seen, robots, loads)
    station = msgs["/station/markers"][0][1].markers
    walls = {m.text for m in station if m.ns == "walls"}
    assert {"rack_port", "rack_starboard", "bulkhead_top", "endcap_aft"} <= walls
    assert sum(m.ns == "slots" for m in station) == 18 and any(m.ns == "hatch" for m in station)
    bodies = msgs["/scene/bodies"][0][1].markers
    assert {m.header.frame_id for m in bodies} == {*(f"{r}/base_link" for r in robots), *loads}
    assert all(m.frame_locked for m in bodies)
    status = msgs["/task/status"][-1][1].status
    assert status[0].message == "unload | loads stowed 0/3"
    assert [s.name for s in status[1:]] == robots
    assert status[1].message == "0 approach"  # robot 0's label: its phase
    assert {kv.key for kv in status[1].values} == {"reward", "cost"}
    info = json.loads(msgs["/task/infos"][-1][1].data)
    assert info["step"] == 20 and info["infos"]["robot_0"]["loads_total"] == 3.0
    assert info["infos"]["robot_1"]["time"] == pytest.approx(seen[-1]["time"])


def test_a_camera_adds_images_camera_info_and_detections(tmp_path) -> None:
    path, _, _ = _record(tmp_path, "approach", 6, camera="all", camera_width=64, camera_height=48)
    types, msgs = _read(path)
    want = _expected_types(["robot_0"], ["load_0"], camera=True)
    want["/robot_0/camera/detections"] = "visualization_msgs/msg/ImageMarker"
    assert types == want
    img = msgs["/robot_0/camera/image_raw"][-1][1]
    assert (img.encoding, img.width, img.height, len(img.data)) == ("rgb8", 64, 48, 64 * 48 * 3)
    assert img.header.frame_id == "robot_0/camera_optical_frame"
    depth = msgs["/robot_0/camera/depth"][-1][1]
    assert (depth.encoding, len(depth.data)) == ("32FC1", 64 * 48 * 4)
    metres = np.frombuffer(bytes(depth.data), "<f4")
    assert 0.05 < metres.min() and metres.max() <= 5.0  # along the optical axis, clipped at FAR
    info = msgs["/robot_0/camera/camera_info"][-1][1]
    assert info.k[0] == pytest.approx(24.0) and info.k[2] == 32.0  # fy = (48 / 2) / tan(45 deg)
    static = msgs["/tf_static"][0][1].transforms
    assert "robot_0/camera_optical_frame" in {t.child_frame_id for t in static}
    det = msgs["/robot_0/camera/detections"][-1][1]
    assert det.ns == "load 0" and len(det.points) == 4
