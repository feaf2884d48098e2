"""A recorded episode as a ROS 2 bag in MCAP (``mcap`` + ``mcap-ros2-support``, the ``ros`` extra).

Standard message types only (definitions: :mod:`baselines.record.msgdefs`), REP 103 / 105
conventions (SI units, quaternions x y z w, frame ``world`` at the station's origin,
X along the module axis), stamps in simulated time (``/clock`` drives ``use_sim_time``):

=================================  ===================================  ====================
topic                              type                                 when
=================================  ===================================  ====================
``/clock``                         rosgraph_msgs/Clock                  every step
``/tf_static``                     tf2_msgs/TFMessage                   once: ``world`` ->
                                                                        ``station``; each
                                                                        ``robot_i/base_link``
                                                                        -> its
                                                                        ``camera_optical_frame``
``/tf``                            tf2_msgs/TFMessage                   every step: ``world``
                                                                        -> ``robot_i/base_link``
                                                                        and ``load_j``
``/robot_i/pose``, ``/load_j/pose``   geometry_msgs/PoseStamped         every step (world)
``/robot_i/twist``, ``/load_j/twist`` geometry_msgs/TwistStamped        every step (own frame)
``/robot_i/wrench``                geometry_msgs/WrenchStamped          commanded, body frame
``/robot_i/reward``                std_msgs/Float64                     every step
``/task/infos``                    std_msgs/String (JSON)               every step: each
                                                                        agent's ``info``
``/task/status``                   diagnostic_msgs/DiagnosticArray      every step: caption,
                                                                        labels, time, step;
                                                                        each agent's label,
                                                                        reward and cost
``/task/goals``                    visualization_msgs/MarkerArray       when they change
``/station/markers``               visualization_msgs/MarkerArray       once: walls, racks,
                                                                        bulkheads, slots, hatch,
                                                                        interior edges
``/scene/bodies``                  visualization_msgs/MarkerArray       once: every body's
                                                                        parts, frame-locked
``/robot_i/camera/image_raw``      sensor_msgs/Image (rgb8)             each camera frame
``/robot_i/camera/depth``          sensor_msgs/Image (32FC1, m)         each camera frame, when
                                                                        the robots observe depth
``/robot_i/camera/camera_info``    sensor_msgs/CameraInfo               each camera frame
``/robot_i/camera/detections``     visualization_msgs/ImageMarker       each load seen (box)
=================================  ===================================  ====================

A twist is in the body's own frame (``nav_msgs/Odometry``'s convention): linear
``R^T v``, angular the body rate. The header of the episode (task, policy, seed,
config, agents, control rate, the camera's settings) is the MCAP metadata record
``cobot_episode``; each step's ``/task/status`` is written after its other messages.
:mod:`baselines.record.ros_read` reads a bag back into scenes and states.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from baselines.record.msgdefs import interface_name, msgdef
from baselines.record.scene import FORMAT_VERSION, Episode, Step
from cobot_envs.world.snapshot import HATCH_COLOUR, TARGET_COLOUR, Solid

WORLD = "world"
#: Marker types (visualization_msgs/Marker, ImageMarker).
CUBE, CYLINDER, LINE_STRIP, LINE_LIST = 1, 3, 4, 5
IMAGE_POLYGON = 3


def stamp(t: float) -> dict[str, int]:
    """builtin_interfaces/Time of ``t`` seconds."""
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def frame_id(name: str, kind: str) -> str:
    """A body's tf frame: ``robot_i/base_link`` for a robot, its name for a load."""
    return f"{name}/base_link" if kind == "robot" else name


def vec(v: Any) -> dict[str, float]:
    """geometry_msgs Vector3 / Point of a 3-vector."""
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quat(q: Any) -> dict[str, float]:
    """geometry_msgs Quaternion of (x, y, z, w)."""
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def colour(rgba: Any) -> dict[str, float]:
    """std_msgs ColorRGBA of an RGB(A) colour (0-1, or 0-255 ints when ``rgba`` has 3 ints)."""
    c = [x / 255.0 for x in rgba] + [1.0] if len(rgba) == 3 else list(rgba)
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


def solid_marker(s: Solid, ns: str, ident: int, frame: str, t: dict[str, int],
                 text: str, locked: bool = False) -> dict[str, Any]:
    """A CUBE / CYLINDER marker of a solid."""
    return {"header": {"stamp": t, "frame_id": frame}, "ns": ns, "id": ident,
            "type": CUBE if s.geometry == "box" else CYLINDER, "action": 0,
            "pose": {"position": vec(s.position), "orientation": quat(s.quaternion)},
            "scale": vec(s.size), "color": colour(s.rgba), "frame_locked": locked, "text": text}


def line_marker(points: np.ndarray, ns: str, kind: int, rgb: Any, t: dict[str, int],
                width: float = 0.02) -> dict[str, Any]:
    """A LINE_STRIP / LINE_LIST marker in the world frame."""
    return {"header": {"stamp": t, "frame_id": WORLD}, "ns": ns, "id": 0, "type": kind,
            "action": 0, "pose": {"position": vec((0, 0, 0)), "orientation": quat((0, 0, 0, 1))},
            "scale": vec((width, 0, 0)), "color": colour(rgb),
            "points": [vec(p) for p in np.asarray(points, float)]}


def interior_edges(lo: Any, hi: Any) -> np.ndarray:
    """The 12 edges of a box as 24 LINE_LIST points."""
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.array([c[k] for pair in pairs for k in pair])


class BagWriter:
    """Writes one episode to an MCAP file (see the module doc).

    Args:
        path: The ``.mcap`` file to write.
    """

    def __init__(self, path: str | Path) -> None:
        from mcap_ros2.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self._writer = Writer(self._file)
        self._schemas: dict[str, Any] = {}
        self._episode: Episode | None = None
        self._goals: Any = None
        self._camera_times: list[float] = []
        self.messages = 0

    def _put(self, topic: str, type_name: str, message: dict[str, Any], t: float) -> None:
        schema = self._schemas.get(type_name)
        if schema is None:
            schema = self._schemas[type_name] = self._writer.register_msgdef(
                interface_name(type_name), msgdef(type_name))
        ns = int(round(t * 1e9))
        self._writer.write_message(topic, schema, message, log_time=ns, publish_time=ns)
        self.messages += 1

    def begin(self, episode: Episode) -> None:
        """Metadata, ``/tf_static``, the station's and the bodies' markers."""
        self._episode = episode
        spec = episode.spec
        self._writer.add_metadata("cobot_episode", {
            "format_version": FORMAT_VERSION, "task": episode.task, "policy": episode.policy,
            "seed": str(episode.seed), "config": json.dumps(episode.config, sort_keys=True),
            "agents": json.dumps(episode.agents), "control_hz": str(episode.control_hz),
            "bodies": json.dumps(episode.body_names),
            "camera": json.dumps(None if spec.camera is None else asdict(spec.camera))})
        t0 = stamp(0.0)
        static = [{"header": {"stamp": t0, "frame_id": WORLD}, "child_frame_id": "station",
                   "transform": {"translation": vec((0, 0, 0)), "rotation": quat((0, 0, 0, 1))}}]
        if spec.camera is not None:
            for b in spec.bodies:
                if b.kind == "robot":
                    static.append({"header": {"stamp": t0, "frame_id": frame_id(b.name, "robot")},
                                   "child_frame_id": f"{b.name}/camera_optical_frame",
                                   "transform": {"translation": vec(spec.camera.position),
                                                 "rotation": quat(spec.camera.quaternion)}})
        self._put("/tf_static", "tf2_msgs/TFMessage", {"transforms": static}, 0.0)
        station = [solid_marker(w, "walls", k, WORLD, t0, w.name) for k, w in enumerate(spec.walls)]
        station += [solid_marker(Solid(name, "box", (0.4, 0.02, 0.4), (0.42, 0.44, 0.49, 1.0), p),
                                 "slots", k, WORLD, t0, name) for k, (name, p) in enumerate(spec.slots)]
        hx, hw, hh = spec.hatch
        corners = [(hx, -hw / 2, -hh / 2), (hx, hw / 2, -hh / 2), (hx, hw / 2, hh / 2),
                   (hx, -hw / 2, hh / 2), (hx, -hw / 2, -hh / 2)]
        station.append(line_marker(np.array(corners), "hatch", LINE_STRIP, HATCH_COLOUR, t0, 0.04))
        station.append(line_marker(interior_edges(*spec.interior), "interior", LINE_LIST,
                                   (150, 160, 175), t0))
        self._put("/station/markers", "visualization_msgs/MarkerArray", {"markers": station}, 0.0)
        bodies = [solid_marker(part, b.name, k, frame_id(b.name, b.kind), t0,
                               f"{b.kind}/{part.name}", locked=True)
                  for b in spec.bodies for k, part in enumerate(b.parts)]
        self._put("/scene/bodies", "visualization_msgs/MarkerArray", {"markers": bodies}, 0.0)

    def write(self, step: Step) -> None:
        """Every topic of one step (see the module doc)."""
        assert self._episode is not None, "begin() first"
        ep, s = self._episode, step.scene
        t, hdr = s.time, stamp(s.time)
        self._put("/clock", "rosgraph_msgs/Clock", {"clock": hdr}, t)
        kinds = [b.kind for b in ep.spec.bodies]
        names = ep.body_names
        tf = [{"header": {"stamp": hdr, "frame_id": WORLD},
               "child_frame_id": frame_id(name, kind),
               "transform": {"translation": vec(p), "rotation": quat(q)}}
              for name, kind, p, q in zip(names, kinds, s.positions, s.quaternions, strict=True)]
        self._put("/tf", "tf2_msgs/TFMessage", {"transforms": tf}, t)
        rot = Rotation.from_quat(np.asarray(s.quaternions, float)).as_matrix()
        for k, (name, kind) in enumerate(zip(names, kinds, strict=True)):
            self._put(f"/{name}/pose", "geometry_msgs/PoseStamped",
                      {"header": {"stamp": hdr, "frame_id": WORLD},
                       "pose": {"position": vec(s.positions[k]), "orientation": quat(s.quaternions[k])}}, t)
            self._put(f"/{name}/twist", "geometry_msgs/TwistStamped",
                      {"header": {"stamp": hdr, "frame_id": frame_id(name, kind)},
                       "twist": {"linear": vec(rot[k].T @ step.velocities[k]),
                                 "angular": vec(step.rates[k])}}, t)
        for i, agent in enumerate(ep.agents):
            w = step.wrenches[i]
            self._put(f"/{agent}/wrench", "geometry_msgs/WrenchStamped",
                      {"header": {"stamp": hdr, "frame_id": frame_id(agent, "robot")},
                       "wrench": {"force": vec(w[:3]), "torque": vec(w[3:])}}, t)
            self._put(f"/{agent}/reward", "std_msgs/Float64", {"data": float(step.rewards[i])}, t)
        goals = [(m.position, m.colour, m.shape, m.radius) for m in s.markers]
        if goals != self._goals:
            self._goals = goals
            marks = [{"header": {"stamp": hdr, "frame_id": WORLD},
                      "ns": "goals" if shape == "ring" else "targets", "id": k,
                      "type": 2 if shape == "ring" else CUBE, "action": 0,
                      "pose": {"position": vec(p), "orientation": quat((0, 0, 0, 1))},
                      "scale": vec((2 * r, 2 * r, 2 * r) if shape == "ring" else (2 * r, 0.02, 2 * r)),
                      "color": {**colour(c), "a": 0.6}}
                     for k, (p, c, shape, r) in enumerate(goals)]
            self._put("/task/goals", "visualization_msgs/MarkerArray",
                      {"markers": [{"action": 3, "header": {"stamp": hdr, "frame_id": WORLD}}] + marks}, t)
        self._cameras(step, hdr, t)
        self._status(step, hdr, t)  # last: a step's other messages come before it

    def _status(self, step: Step, hdr: dict[str, int], t: float) -> None:
        s, agents = step.scene, self._episode.agents  # type: ignore[union-attr]
        episode = {"level": 0, "name": "episode", "message": s.caption, "hardware_id": "",
                   "values": [{"key": "time", "value": repr(float(s.time))},
                              {"key": "step", "value": str(step.index)},
                              {"key": "labels", "value": json.dumps(list(s.labels))}]}
        robots = [{"level": 0, "name": agent, "hardware_id": agent,
                   "message": s.labels[i] if i < len(s.labels) else "",
                   "values": [{"key": "reward", "value": repr(float(step.rewards[i]))},
                              *({"key": k, "value": repr(float(step.infos[agent][k]))}
                                for k in ("cost",) if k in step.infos.get(agent, {}))]}
                  for i, agent in enumerate(agents)]
        self._put("/task/infos", "std_msgs/String", {"data": json.dumps(
            {"step": step.index, "time": s.time, "infos": step.infos}, default=float)}, t)
        self._put("/task/status", "diagnostic_msgs/DiagnosticArray",
                  {"header": {"stamp": hdr, "frame_id": ""}, "status": [episode] + robots}, t)

    def _cameras(self, step: Step, hdr: dict[str, int], t: float) -> None:
        cam = self._episode.spec.camera  # type: ignore[union-attr]
        if cam is None or not step.cameras:
            return
        fy = (cam.height / 2.0) / np.tan(np.radians(cam.fov) / 2.0)
        cx, cy = cam.width / 2.0, cam.height / 2.0 - 1.0  # cobot_envs.world.camera.Intrinsics
        k = [fy, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
        info_msg = {"height": cam.height, "width": cam.width, "distortion_model": "plumb_bob",
                    "d": [0.0] * 5, "k": k, "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                    "p": [fy, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]}
        for i, frame in enumerate(step.cameras):
            if i < len(self._camera_times) and self._camera_times[i] == frame.time:
                continue  # the same frame again (camera_hz below control_hz)
            self._camera_times[i:i + 1] = [frame.time]
            agent = self._episode.agents[i]  # type: ignore[union-attr]
            h = {"stamp": hdr, "frame_id": f"{agent}/camera_optical_frame"}
            rgb = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
            self._put(f"/{agent}/camera/image_raw", "sensor_msgs/Image",
                      {"header": h, "height": rgb.shape[0], "width": rgb.shape[1], "encoding": "rgb8",
                       "is_bigendian": 0, "step": 3 * rgb.shape[1], "data": rgb.tobytes()}, t)
            if "depth" in cam.images:
                depth = np.ascontiguousarray(frame.depth, dtype="<f4")
                self._put(f"/{agent}/camera/depth", "sensor_msgs/Image",
                          {"header": h, "height": depth.shape[0], "width": depth.shape[1],
                           "encoding": "32FC1", "is_bigendian": 0, "step": 4 * depth.shape[1],
                           "data": depth.tobytes()}, t)
            self._put(f"/{agent}/camera/camera_info", "sensor_msgs/CameraInfo",
                      {"header": h, **info_msg}, t)
            for j, det in enumerate(step.detections[i]):
                x0, y0, x1, y1 = det.box
                self._put(f"/{agent}/camera/detections", "visualization_msgs/ImageMarker",
                          {"header": h, "ns": det.label, "id": j, "type": IMAGE_POLYGON, "action": 0,
                           "scale": 2.0, "outline_color": colour(TARGET_COLOUR),
                           "points": [vec((x0, y0, 0)), vec((x1, y0, 0)), vec((x1, y1, 0)),
                                      vec((x0, y1, 0))]}, t)

    def close(self) -> None:
        """Finish the MCAP file (safe to call twice)."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()
