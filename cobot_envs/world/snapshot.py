"""What a picture or a recording of an episode holds: the scene once, then one state per step.

* :class:`SceneSpec`: the episode's fixed scene, read from the world and its station
  (:func:`scene_spec`): the station's wall boxes (``Station.boxes``, names such as
  ``rack_port``, ``bulkhead_top``), its cargo slots, the hatch opening, and every
  robot and load as :class:`Solid` parts in its own body (box) frame: a robot's
  cylinder (tinted with its label colour, :data:`PALETTE`) and gripper pad, a load's
  box and the six fiducial markers of :class:`cobot_envs.markers.LoadManifest` (a white
  quad with its black square, per face), plus the robot camera when one is on.
* :class:`SceneState`: one step: time, every body's pose (float64, exactly the
  world's), the goal and target :class:`Marker` s, the caption and the robots'
  labels, and the camera :class:`Panel` s.

Pure data (no pybullet): :mod:`cobot_envs.world.overview` draws a spec and a state,
:mod:`cobot_envs.envs.render_view` builds them from a task, and a recording that
stores them (``baselines.record``) can be drawn again without the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from cobot_envs.markers import LoadManifest, load_identity

#: Colours (RGB, 0-255) of robot 0, 1, ... (bodies, labels, trails and goal rings), cycled.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (23, 190, 207),
    (227, 119, 194), (188, 189, 34), (140, 86, 75), (31, 119, 180), (127, 127, 127))
#: Colour of load targets (slots, placement and transport goals).
TARGET_COLOUR = (255, 200, 0)
#: Colour of the hatch's outline.
HATCH_COLOUR = (230, 90, 20)
#: RGBA (0-1) of marker quads (white) and their black squares, and of the gripper pads.
MARKER_WHITE = (0.97, 0.97, 0.97, 1.0)
MARKER_BLACK = (0.05, 0.05, 0.05, 1.0)
GRIPPER_RGBA = (0.2, 0.2, 0.22, 1.0)
_PLATE = 0.004  # thickness of drawn marker quads (m)


def palette(i: int) -> tuple[int, int, int]:
    """Colour of robot ``i``."""
    return PALETTE[i % len(PALETTE)]


@dataclass(frozen=True)
class Solid:
    """A box or a cylinder: a station wall (world frame) or a part of a body (its frame).

    Attributes:
        name: What it is (``rack_port``, ``body``, ``marker_7`` ...).
        geometry: ``box`` or ``cylinder`` (axis along its z).
        size: Full extents (m): box (x, y, z); cylinder (diameter, diameter, length).
        rgba: Colour (0-1).
        position: Centre in its frame (m).
        quaternion: Orientation in its frame (x, y, z, w).
    """

    name: str
    geometry: str
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if self.geometry not in ("box", "cylinder"):
            raise ValueError(f"Solid.geometry must be 'box' or 'cylinder', got {self.geometry!r}")
        # colours are float32, as in a ROS ColorRGBA: a recording holds them exactly
        object.__setattr__(self, "rgba", tuple(float(np.float32(c)) for c in self.rgba))


@dataclass(frozen=True)
class BodyLook:
    """A robot or load as drawn: its name (``robot_0``, ``load_0``), kind and parts."""

    name: str
    kind: str
    parts: tuple[Solid, ...]


@dataclass(frozen=True)
class CameraSpec:
    """The robots' camera: image size, vertical field of view (deg), clip distances (m), its
    optical frame in the body frame (``position``, ``quaternion`` of R_bc, columns right,
    down, forward) and the images the robots observe (``rgb``, ``depth``, ``segmentation``)."""

    width: int
    height: int
    fov: float
    near: float
    far: float
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    images: tuple[str, ...] = ("rgb",)


@dataclass(frozen=True)
class SceneSpec:
    """The fixed scene of an episode (see the module doc).

    Attributes:
        task: Task name.
        walls: Station boxes (world frame), named as in ``Station.boxes``.
        slots: Cargo slots: ``(name, position)`` of a stowed bag's centre.
        hatch: ``(x, width, height)`` of the hatch opening (in y and z).
        interior: ``(lo, hi)`` corners of the station's free space.
        bodies: Robots (agent order), then loads (task order).
        camera: The robots' camera, None without one.
    """

    task: str
    walls: tuple[Solid, ...]
    slots: tuple[tuple[str, tuple[float, float, float]], ...]
    hatch: tuple[float, float, float]
    interior: tuple[tuple[float, float, float], tuple[float, float, float]]
    bodies: tuple[BodyLook, ...]
    camera: CameraSpec | None = None

    @property
    def n_robots(self) -> int:
        """Robots in the scene."""
        return sum(b.kind == "robot" for b in self.bodies)


@dataclass(frozen=True)
class Marker:
    """A goal (``ring``) or a load target (``square``) drawn as pixels.

    Attributes:
        position: World position (m).
        colour: RGB, 0-255.
        shape: ``ring`` or ``square``.
        radius: Half size (m).
    """

    position: tuple[float, float, float]
    colour: tuple[int, int, int]
    shape: str = "ring"
    radius: float = 0.2


@dataclass(frozen=True)
class Detection:
    """A box in a camera image: pixel corners ``(x0, y0, x1, y1)`` and what it is."""

    box: tuple[float, float, float, float]
    label: str


@dataclass
class Panel:
    """A camera view beside the overview: its title, RGB image and detections."""

    title: str
    image: np.ndarray
    detections: tuple[Detection, ...] = ()


@dataclass
class SceneState:
    """One step of an episode (see the module doc).

    Attributes:
        time: Simulated time (s).
        positions: (n_bodies, 3) body (box) frame origins, world (m), bodies in spec order.
        quaternions: (n_bodies, 4) orientations (x, y, z, w).
        markers: Goals and targets.
        caption: The task, its phase and progress (the time is added when drawn).
        labels: One label per robot (its index, and its phase where it has one).
        panels: Camera views.
    """

    time: float
    positions: np.ndarray
    quaternions: np.ndarray
    markers: tuple[Marker, ...] = ()
    caption: str = ""
    labels: tuple[str, ...] = ()
    panels: tuple[Panel, ...] = field(default_factory=tuple)


def quaternion_of(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix."""
    q = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_quat()
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def station_walls(station: Any, rgba: tuple[float, float, float, float]) -> tuple[Solid, ...]:
    """The station's boxes as solids (world frame)."""
    return tuple(Solid(b.name, "box", tuple(2.0 * h for h in b.half_extents), rgba,
                       tuple(b.center)) for b in station.boxes)


def load_parts(size: np.ndarray, rgba: tuple[float, float, float, float],
               manifest: LoadManifest, identity: str) -> tuple[Solid, ...]:
    """A load's box and its six markers (white quad, black square) in its box frame."""
    parts = [Solid("box", "box", tuple(float(s) for s in size), rgba)]
    for e in manifest.markers_of(identity):
        q = quaternion_of(e.rotation)
        normal = e.rotation[:, 2]
        for name, side, lift, colour in (("quad", e.quad_size, 0.0, MARKER_WHITE),
                                         ("square", e.size, _PLATE, MARKER_BLACK)):
            centre = e.position + normal * (_PLATE / 2 + lift)
            parts.append(Solid(f"marker_{e.marker_id}_{name}", "box", (side, side, _PLATE), colour,
                               tuple(float(c) for c in centre), q))
    return tuple(parts)


def robot_parts(i: int, shape: Any, gripper_point: np.ndarray) -> tuple[Solid, ...]:
    """A robot's cylinder in its label colour and its gripper pad (on the gripper side)."""
    rgba = tuple(c / 255.0 for c in palette(i)) + (1.0,)
    d, _, h = shape.size
    pad = (0.1, 0.03, 0.1)
    centre = np.asarray(gripper_point, dtype=float) * (1.0 + pad[1] / 2 / max(d / 2, 1e-9))
    return (Solid("body", "cylinder", shape.size, rgba),  # type: ignore[arg-type]
            Solid("gripper", "box", (pad[0], pad[1], min(pad[2], h)), GRIPPER_RGBA,
                  tuple(float(c) for c in centre)))


def scene_spec(task: str, world: Any, robot_ids: list[int], load_ids: list[int],
               gripper_point: np.ndarray, camera: CameraSpec | None = None) -> SceneSpec:
    """The :class:`SceneSpec` of a world's episode: its station, robots and loads.

    Args:
        task: Task name.
        world: The running :class:`~cobot_envs.world.sim.ZeroGWorld`.
        robot_ids, load_ids: World ids of the robots (agent order) and loads.
        gripper_point: The robots' gripper point (body frame).
        camera: The robots' camera, if any.
    """
    from cobot_envs.world.bodies import WALL_RGBA

    station = world.station
    c = station.config
    robots = [BodyLook(f"robot_{i}", "robot", robot_parts(i, world.body_shape(w), gripper_point))
              for i, w in enumerate(robot_ids)]
    shapes = [world.body_shape(w) for w in load_ids]
    manifest = LoadManifest([(load_identity(k), s.size) for k, s in enumerate(shapes)])
    loads = [BodyLook(load_identity(k), "load",
                      load_parts(np.asarray(s.size), s.rgba, manifest, load_identity(k)))
             for k, s in enumerate(shapes)]
    hw = c.half_width
    return SceneSpec(task, station_walls(station, WALL_RGBA),
                     tuple((s.name, tuple(float(x) for x in s.position)) for s in station.slots),
                     (float(c.hatch_x), float(c.hatch_width), float(c.hatch_height)),
                     ((0.0, -hw, -hw), (float(c.length), hw, hw)), tuple(robots + loads), camera)
