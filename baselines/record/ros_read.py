"""Reading a recorded bag (:mod:`baselines.record.ros_bag`) back into a scene and its states.

:func:`read_bag` rebuilds the :class:`~cobot_envs.world.snapshot.SceneSpec` from the
messages alone: the station's walls, slots, hatch and interior from
``/station/markers``, every body's parts from ``/scene/bodies``, the camera from the
static camera transform and ``camera_info``; and one
:class:`~cobot_envs.world.snapshot.SceneState` per ``/task/status`` message: the poses
from ``/tf``, goals and targets from the latest ``/task/goals``, caption and labels from
the status, and the camera panels from the latest images and detections. Decoding uses
``mcap-ros2-support`` with the schemas the bag carries.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.record.ros_bag import CUBE, LINE_LIST, LINE_STRIP
from cobot_envs.envs.render_view import CAMERA_PANELS, camera_panel
from cobot_envs.world.snapshot import (
    BodyLook,
    CameraSpec,
    Detection,
    Marker,
    SceneSpec,
    SceneState,
    Solid,
)

#: The topics a replay reads (the rest: poses, twists, wrenches, rewards, depth, are skipped).
_SCENE_TOPICS = ("/station/markers", "/scene/bodies", "/tf", "/task/goals", "/task/status")
_CAMERA_TOPICS = ("/camera/image_raw", "/camera/detections")


@dataclass
class Recording:
    """A bag read back: its metadata, scene and states (one per recorded step)."""

    metadata: dict[str, str]
    spec: SceneSpec
    states: list[SceneState]
    steps: list[int]

    @property
    def control_hz(self) -> int:
        """The env's control rate (steps per simulated second)."""
        return int(self.metadata["control_hz"])


def _xyz(v: Any) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


def _xyzw(q: Any) -> tuple[float, float, float, float]:
    return (float(q.x), float(q.y), float(q.z), float(q.w))


def _rgba(c: Any) -> tuple[float, float, float, float]:
    return (float(c.r), float(c.g), float(c.b), float(c.a))


def _rgb255(c: Any) -> tuple[int, int, int]:
    return (int(round(c.r * 255)), int(round(c.g * 255)), int(round(c.b * 255)))


def _solid(m: Any) -> Solid:
    return Solid(m.text.split("/")[-1], "box" if m.type == CUBE else "cylinder", _xyz(m.scale),
                 _rgba(m.color), _xyz(m.pose.position), _xyzw(m.pose.orientation))


def _station(markers: list[Any]) -> dict[str, Any]:
    walls, slots, out = [], [], {}
    for m in markers:
        if m.ns == "walls":
            walls.append(Solid(m.text, "box", _xyz(m.scale), _rgba(m.color), _xyz(m.pose.position)))
        elif m.ns == "slots":
            slots.append((m.text, _xyz(m.pose.position)))
        elif m.ns == "hatch" and m.type == LINE_STRIP:
            pts = np.array([_xyz(p) for p in m.points])
            span = pts.max(axis=0) - pts.min(axis=0)
            out["hatch"] = (float(pts[0, 0]), float(span[1]), float(span[2]))
        elif m.ns == "interior" and m.type == LINE_LIST:
            pts = np.array([_xyz(p) for p in m.points])
            out["interior"] = (tuple(float(x) for x in pts.min(axis=0)),
                               tuple(float(x) for x in pts.max(axis=0)))
    return {"walls": tuple(walls), "slots": tuple(slots), **out}


def _bodies(markers: list[Any]) -> tuple[BodyLook, ...]:
    order: list[str] = []
    parts: dict[str, list[Any]] = {}
    kinds: dict[str, str] = {}
    for m in markers:
        if m.ns not in parts:
            order.append(m.ns)
            parts[m.ns] = []
            kinds[m.ns] = m.text.split("/")[0]
        parts[m.ns].append(m)
    return tuple(BodyLook(n, kinds[n], tuple(_solid(m) for m in sorted(parts[n], key=lambda m: m.id)))
                 for n in order)


def _image(msg: Any) -> np.ndarray:
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    return data.reshape(msg.height, msg.width, 3).copy()


def _time(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def read_bag(path: str | Path) -> Recording:
    """The scene and states of a bag (see the module doc).

    Raises:
        ValueError: Not a bag written by ``cobot record`` (no ``cobot_episode`` metadata).
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        if "cobot_episode" not in meta:
            raise ValueError(f"{path}: no cobot_episode metadata; not a bag of `cobot record`")
        wanted = [c.topic for c in reader.get_summary().channels.values()  # what a picture needs
                  if c.topic in _SCENE_TOPICS or c.topic.endswith(_CAMERA_TOPICS)]
        raw = [(r.log_time, c.topic, m) for _, c, r, m in reader.iter_decoded_messages(wanted)]
    # a step's messages share its stamp; its status closes it
    raw.sort(key=lambda x: (x[0], x[1] == "/task/status"))
    msgs = [(topic, m) for _, topic, m in raw]
    episode = meta["cobot_episode"]
    agents = json.loads(episode["agents"])
    names = json.loads(episode["bodies"])
    station: dict[str, Any] = {}
    bodies: tuple[BodyLook, ...] = ()
    for topic, m in msgs:
        if topic == "/station/markers":
            station = _station(m.markers)
        elif topic == "/scene/bodies":
            bodies = _bodies(m.markers)
    cam = json.loads(episode.get("camera", "null"))
    camera = None if cam is None else CameraSpec(**{**cam, **{k: tuple(cam[k]) for k in (
        "position", "quaternion", "images")}})
    spec = SceneSpec(episode["task"], station["walls"], station["slots"], station["hatch"],
                     station["interior"], bodies, camera)
    index = {frame: k for k, frame in enumerate(
        f"{n}/base_link" if n in agents else n for n in names)}
    poses = np.zeros((len(names), 3)), np.tile([0.0, 0.0, 0.0, 1.0], (len(names), 1))
    goals: tuple[Marker, ...] = ()
    images: dict[str, np.ndarray] = {}
    seen: dict[str, tuple[int, list[Detection]]] = {}
    states, steps = [], []
    for topic, m in msgs:
        if topic == "/tf":
            for t in m.transforms:
                k = index[t.child_frame_id]
                poses[0][k] = _xyz(t.transform.translation)
                poses[1][k] = _xyzw(t.transform.rotation)
        elif topic == "/task/goals":
            goals = tuple(Marker(_xyz(g.pose.position), _rgb255(g.color),
                                 "ring" if g.ns == "goals" else "square", float(g.scale.x) / 2)
                          for g in m.markers if g.action == 0)
        elif topic.endswith("/camera/image_raw"):
            images[topic.split("/")[1]] = _image(m)
            seen[topic.split("/")[1]] = (_time(m.header), [])
        elif topic.endswith("/camera/detections"):
            agent = topic.split("/")[1]
            xs = [p.x for p in m.points]
            ys = [p.y for p in m.points]
            if seen.get(agent, (None,))[0] == _time(m.header):
                seen[agent][1].append(Detection((min(xs), min(ys), max(xs), max(ys)), m.ns))
        elif topic == "/task/status":
            values = {kv.key: kv.value for kv in m.status[0].values}
            panels = tuple(camera_panel(i, images[a], tuple(seen[a][1]))
                           for i, a in enumerate(agents[:CAMERA_PANELS]) if a in images)
            states.append(SceneState(float(values["time"]), poses[0].copy(), poses[1].copy(), goals,
                                     m.status[0].message, tuple(json.loads(values["labels"])),
                                     panels))
            steps.append(int(values["step"]))
    return Recording(episode, spec, states, steps)
