"""Scene components of the cargo tasks and the observations built on them.

Two kinds of load scene: a :class:`FloatingLoadScene` (a drifting, tumbling box
that robots approach and grasp: ``approach``, ``grasp``) and a
:class:`CarriedLoadScene` (a box held by a formation: ``transport``,
``placement``). Each is spawned by one function and observed through one block
layout and one compiled pass; tasks compose them (no task imports another).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot_envs.geometry import cross, matrix_to_quaternion, quat_multiply_rows, quat_to_matrices
from cobot_envs.geometry.linalg import matvec
from cobot_envs.loads import CTB_PRESETS, LoadSpec, random_ctb
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import frame_geometry, layout, sampling
from cobot_envs.tasks.base import Frame, Task, TaskConfig
from cobot_envs.tasks.cargo import load_geometry
from cobot_envs.tasks.cargo.load_kernels import box_surface_distance
from cobot_envs.tasks.cargo.observation_kernels import (
    CarrierObsAt,
    DetectorObsAt,
    carrier_observation,
    detector_observation,
)
from cobot_envs.tasks.layout import ObsLayout, tail_blocks
from cobot_envs.validation import check_range
from cobot_envs.world.sim import ZeroGWorld


def yaw_quaternion(yaw: float) -> np.ndarray:
    """Rotation about world Z."""
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


@dataclass(frozen=True)
class FloatingLoad:
    """A free-floating cargo box: size class, drift and tumble.

    Attributes:
        kind: CTB preset (mass and CoM are randomised around it, :func:`random_ctb`).
        drift_speed: Drift speed (m/s); the paper's 0.03.
        tumble_rate: Largest body rate (rad/s), uniform in [0, tumble_rate].
    """

    kind: str = "ctb_0.5"
    drift_speed: float = 0.03
    tumble_rate: float = math.radians(1.0)

    def __post_init__(self) -> None:
        if self.kind not in CTB_PRESETS:
            raise ValueError(f"FloatingLoad.kind must be one of {sorted(CTB_PRESETS)}, "
                             f"got {self.kind!r}")
        check_range("FloatingLoad.drift_speed", self.drift_speed, 0.0, 0.2)
        check_range("FloatingLoad.tumble_rate", self.tumble_rate, 0.0, 0.5)


# ============================================================ a floating load
@dataclass
class FloatingLoadScene:
    """A free-floating load and the face each robot works on (box frame).

    Attributes:
        spec: The load's size and (randomised) mass properties.
        points_box: (n, 3) grasp point of each robot (its face's centre).
        normals_box: (n, 3) outward normal of each robot's face.
    """

    spec: LoadSpec
    points_box: np.ndarray
    normals_box: np.ndarray


def check_floating_types(config: TaskConfig) -> None:
    """The nested ``load`` / ``detector`` fields have the right types."""
    name = type(config).__name__
    for f, cls in (("load", FloatingLoad), ("detector", load_geometry.DetectorConfig)):
        if not isinstance(getattr(config, f), cls):
            raise ValueError(f"{name}.{f} must be a {cls.__name__} (or a dict of its fields), "
                             f"got {getattr(config, f)!r}")


def spawn_floating(task: Task, world: ZeroGWorld, rng: np.random.Generator,
                   load: FloatingLoad, distance: tuple[float, float], lateral: float,
                   angle: float) -> FloatingLoadScene:
    """A drifting, tumbling CTB in the station module, robot ``i`` in front of face
    ``+x`` / ``-x`` at a gripper-to-grasp distance drawn from ``distance``, up to
    ``lateral`` off the normal and ``angle`` off facing it, moving with the load."""
    spec = random_ctb(rng, load.kind)
    q_load = sampling.random_quaternion(rng, math.radians(15.0))
    pos = np.array([rng.uniform(3.5, 4.5), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)])
    drift = frame_geometry.unit(rng.normal(size=3) * np.array([1.0, 0.3, 0.3])) * load.drift_speed
    tumble = frame_geometry.unit(rng.normal(size=3)) * rng.uniform(0.0, load.tumble_rate)
    task.load_ids.append(world.add_load(spec, pos, q_load, drift, tumble))
    pts = [load_geometry.grasp_point(spec, f) for f in ["+x", "-x"][: task.n]]
    scene = FloatingLoadScene(spec, np.array([p for p, _ in pts]), np.array([n for _, n in pts]))
    rot_l = quat_to_matrices(q_load[None])[0]
    for p_box, n_box in pts:
        n = matvec(rot_l, n_box)
        side = frame_geometry.unit(cross(n, rng.normal(size=3)))
        grip = pos + matvec(rot_l, p_box) + n * rng.uniform(*distance) + side * rng.uniform(0, lateral)
        rot = load_geometry.facing_rotation(n)
        q = quat_multiply_rows(matrix_to_quaternion(rot), sampling.random_quaternion(rng, angle))[0]
        centre = grip - matvec(quat_to_matrices(q[None])[0], task.model.gripper_point)
        task.robot_ids.append(world.add_robot(task.model, centre, q, drift))
    return scene


def detector_layout(k: int, standoff: str, attached: bool) -> ObsLayout:
    """The observation blocks of robots seeing a load through the detector (approach,
    grasp): own state, the detector's, the time unseen, the ``standoff`` target (what it
    is), the attached flag when asked, ``k`` neighbours and the time left."""
    return ObsLayout(list(layout.OWN_STATE_BLOCKS) + list(load_geometry.DETECTION_BLOCKS) + [
        ("unseen_time", 1, "seconds since the load was last seen (capped at 10)"),
        ("standoff", 1, standoff),
    ] + ([("attached", 1, "1 once this robot's gripper holds the load")] if attached else [])
        + tail_blocks(k))


def detector_rows(task: Task, frame: Frame, det: np.ndarray, unseen: np.ndarray,
                  standoff: float, attached: np.ndarray) -> np.ndarray:
    """The :func:`detector_layout` observation of ``task`` from its detector rows ``det``
    (one compiled pass: :func:`~cobot_envs.tasks.cargo.observation_kernels.detector_observation`;
    ``attached`` is read only when the layout has the block)."""
    m = frame.measured
    wall_vec, wall_dist = m.walls(task.walls)
    rel, dist = m.pairs()
    out = np.zeros((task.n, task.layout.size))
    detector_observation(m.position, m.velocity, m.rotation, m.angular_velocity, wall_vec,
                         wall_dist, rel, dist, det, unseen, float(standoff), attached, task.k,
                         task.time_left(frame), task.layout.offsets(DetectorObsAt), out)
    return out


# ============================================================= a carried load
@dataclass
class CarriedLoadScene:
    """A load held by the task's robots in formation.

    Attributes:
        spec: The load's size and (randomised, unobserved) mass properties.
        attachments: World attachment id of each robot's grip.
        points_box: (n, 3) grasp point of each robot (box frame).
        attached: (n,) whether each robot still holds the load.
    """

    spec: LoadSpec
    attachments: list[int]
    points_box: np.ndarray
    attached: np.ndarray

    def release(self, world: ZeroGWorld) -> None:
        """Open every gripper."""
        for att in self.attachments:
            world.detach(att)
        self.attached[:] = False


def box_distance(points: np.ndarray, box: BodyState, spec: LoadSpec) -> np.ndarray:
    """Distance from world points to the surface of a load's box (0 inside; compiled:
    :func:`~cobot_envs.tasks.cargo.load_kernels.box_surface_distance`)."""
    p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    out = np.empty(p.shape[0])
    box_surface_distance(p, np.asarray(box.position, dtype=float),
                         np.asarray(box.quaternion, dtype=float),
                         np.asarray(spec.size, dtype=float) / 2, out)
    return out


def spawn_carried(task: Task, world: ZeroGWorld, spec: LoadSpec, position: np.ndarray,
                  quaternion: np.ndarray) -> CarriedLoadScene:
    """``spec`` at the given pose with the task's robots attached in formation
    (:func:`cobot_envs.tasks.cargo.load_geometry.attach_formation`); their pairs exempt from the
    separation check."""
    task.load_ids.append(world.add_load(spec, position, quaternion))
    ids, attachments, points_box = load_geometry.attach_formation(
        world, task.model, task.load_ids[0], spec, position, quaternion,
        load_geometry.FORMATION_FACES[: task.n])
    task.robot_ids.extend(ids)
    task.safety.exempt_group(range(task.n))
    return CarriedLoadScene(spec, attachments, points_box, np.ones(task.n, dtype=bool))


def carrier_layout(k: int, target: str, waypoint: str, clearance: bool) -> ObsLayout:
    """The observation blocks of robots carrying one load (transport, placement): own
    state, the carried load, the target's position and attitude (``target``: what it
    is), the next ``waypoint``, then the clearance to the load when asked, ``k``
    neighbours and the time left."""
    return ObsLayout(list(layout.OWN_STATE_BLOCKS) + list(load_geometry.CARRY_BLOCKS) + [
        ("target_position", 3, f"{target} minus load position, world frame (m)"),
        ("target_attitude", 3, f"rotation vector from load to {target} attitude, box frame"),
        ("waypoint", 3, waypoint),
    ] + ([("load_clearance", 1, "own bounding sphere to the load box surface (m)")]
         if clearance else []) + tail_blocks(k))


def carrier_rows(task: Task, frame: Frame, scene: CarriedLoadScene, rng: np.random.Generator,
                 target_position: np.ndarray, target_rotation: np.ndarray, via_hatch: bool,
                 route: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """The :func:`carrier_layout` observation (one compiled pass:
    :func:`~cobot_envs.tasks.cargo.observation_kernels.carrier_observation`): the load's next waypoint
    by the route pack ``route`` when ``via_hatch`` (else the target), each robot's ``clearance`` (read
    only when the layout has the block)."""
    m = frame.measured
    c = task.config
    noise = (c.position_noise, c.attitude_noise, c.velocity_noise, c.rate_noise)
    carry = load_geometry.carried_observation(m, frame.loads[0], scene.spec, scene.attached, noise, rng)
    wall_vec, wall_dist = m.walls(task.walls)
    rel, dist = m.pairs()
    out = np.zeros((task.n, task.layout.size))
    carrier_observation(m.position, m.velocity, m.rotation, m.angular_velocity, wall_vec,
                        wall_dist, rel, dist, carry, load_geometry.CARRIED_AT, target_position,
                        target_rotation, via_hatch, route, clearance, task.k,
                        task.time_left(frame), task.layout.offsets(CarrierObsAt), out)
    return out
