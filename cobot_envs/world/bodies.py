"""The world's bodies: registration, pybullet bodies of robots and loads, and state reads.

pybullet stores a base's pose at its inertial (principal-axes) frame. The world
hides that: robots are read at their body frame (the CoM, axes of Fig. 4) and
loads at their box frame (geometric centre), whatever their CoM offset and
inertia tensor. :class:`WorldBodies` is the part of
:class:`~cobot_envs.world.sim.ZeroGWorld` that adds, moves and reads bodies; the
reads go through cached plans and one compiled frame conversion
(:func:`cobot_envs.geometry.body_frames`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.geometry import body_frames, compose, cross, invert, matrix_to_quaternion, quat_to_matrix
from cobot_envs.geometry.linalg import matvec, sym_eig3, vec_norm
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.validation import check_vector
from cobot_envs.world.station import Station

IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)
ORIGIN = (0.0, 0.0, 0.0)
#: Colours (RGBA, 0-1) of the world's visual shapes: the station's walls, robots and loads.
WALL_RGBA = (0.75, 0.78, 0.82, 1.0)
ROBOT_RGBA = (0.1, 0.35, 0.8, 1.0)
LOAD_RGBA = (0.93, 0.9, 0.8, 1.0)


@dataclass(frozen=True)
class BodyShape:
    """What a robot or load looks like: its shape in its body (box) frame and its colour.

    Attributes:
        kind: ``robot`` or ``load``.
        geometry: ``cylinder`` (a robot: axis along body z) or ``box`` (a load).
        size: Full extents (m): a box's (x, y, z); a cylinder's (diameter, diameter, length).
        rgba: Colour of its visual shape (0-1).
    """

    kind: str
    geometry: str
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass
class Body:
    """One pybullet body and the world's bookkeeping for it."""

    kind: str  # 'robot' | 'load' | 'wall'
    uid: int
    mass: float
    inertial_pos: tuple[float, float, float]
    inertial_orn: tuple[float, float, float, float]
    model: CobotModel | None = None
    u_cmd: np.ndarray | None = None
    u_act: np.ndarray | None = None
    accel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wrench: np.ndarray | None = None  # cached (3, 2) [force, torque] when u is held
    local: tuple[list[float], list[float]] | None = None  # cached wrench, inertial frame
    inertial_rot_t: np.ndarray | None = None  # R_inertial^T when principal axes are rotated
    moments: np.ndarray | None = None  # principal moments of inertia
    # the wrench stays the same from substep to substep while u is held (no rotor lag,
    # no actuator noise)
    steady: bool = field(init=False, default=True)
    # the inverse of the inertial frame in the body frame; None when they coincide
    frame_inverse: tuple[np.ndarray, np.ndarray] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        if self.model is not None:
            self.steady = (self.model.rotor_time_constant == 0
                           and self.model.actuator_noise_std == 0)
        if self.inertial_pos != ORIGIN or self.inertial_orn != IDENTITY_Q:
            self.frame_inverse = invert(np.asarray(self.inertial_pos),
                                        np.asarray(self.inertial_orn))


def principal_axes(inertia: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Principal moments (ascending) and the quaternion (``w >= 0``) of the principal frame
    in the body frame (fixed-order Jacobi and Shepperd: no LAPACK)."""
    vals, vecs = sym_eig3(np.asarray(inertia, dtype=float))
    return vals, tuple(float(x) for x in matrix_to_quaternion(vecs))




class WorldBodies:
    """Bodies of a :class:`~cobot_envs.world.sim.ZeroGWorld`: adding, moving and reading them.

    Reads and writes the world's fields (set by ``ZeroGWorld._start``).
    """

    client: int
    config: Any
    station: Station
    _client: int | None
    _bodies: dict[int, Body]
    _robots: list[Body]
    _by_uid: dict[int, int]
    _next_id: int
    _robot_frames: dict[bytes, tuple[np.ndarray, tuple[float, ...], bool]]
    _read_plans: dict[tuple[tuple[int, ...], str | None], Any]
    _command_plans: dict[tuple[int, ...], Any]
    _substep_plan: list[tuple[int, list[float], list[float]]] | None

    def _register(self, body: Body) -> int:
        wid = self._next_id
        self._next_id += 1
        self._bodies[wid] = body
        self._read_plans.clear()
        self._command_plans.clear()
        self._substep_plan = None
        self._by_uid[body.uid] = wid
        if body.kind == "robot":
            self._robots.append(body)
        return wid

    def _free_dynamics(self, uid: int, inertia_diag: np.ndarray | None) -> None:
        kwargs: dict[str, Any] = dict(linearDamping=0.0, angularDamping=0.0,
                                      activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                                      lateralFriction=0.3, restitution=0.2,
                                      physicsClientId=self.client)
        if inertia_diag is not None:
            kwargs["localInertiaDiagonal"] = [float(x) for x in inertia_diag]
        pb.changeDynamics(uid, -1, **kwargs)

    def _build_station(self) -> None:
        """The station's wall boxes as one static compound body (one ``createMultiBody``
        instead of one per box: a third of an environment reset)."""
        cid = self._client
        boxes = self.station.boxes
        n = len(boxes)
        half = [list(b.half_extents) for b in boxes]
        centers = [list(b.center) for b in boxes]
        col = pb.createCollisionShapeArray([pb.GEOM_BOX] * n, halfExtents=half,
                                           collisionFramePositions=centers, physicsClientId=cid)
        vis = pb.createVisualShapeArray([pb.GEOM_BOX] * n, halfExtents=half,
                                        visualFramePositions=centers,
                                        rgbaColors=[list(WALL_RGBA)] * n,
                                        physicsClientId=cid) if self.config.visuals else -1
        uid = pb.createMultiBody(0.0, col, vis, basePosition=[0.0, 0.0, 0.0], physicsClientId=cid)
        self._register(Body("wall", uid, 0.0, (0.0, 0.0, 0.0), IDENTITY_Q))

    def add_robot(self, model: CobotModel, position: Any, quaternion: Any = IDENTITY_Q,
                  linear_velocity: Any = (0.0, 0.0, 0.0),
                  angular_velocity_body: Any = (0.0, 0.0, 0.0)) -> int:
        """Add a CoBot with its body frame at ``position``/``quaternion``; returns its id."""
        if not isinstance(model, CobotModel):
            raise ValueError(f"model must be a CobotModel, got {type(model).__name__}")
        cid = self.client
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=model.radius,
                                      height=model.body_height, physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=model.radius, length=model.body_height,
                                   rgbaColor=list(ROBOT_RGBA),
                                   physicsClientId=cid) if self.config.visuals else -1
        inertia = np.asarray(model.inertia_matrix, dtype=float)
        frame = self._robot_frames.get(inertia.tobytes())
        if frame is None:  # the same for every robot of a model: computed once
            moments, orn = principal_axes(inertia)
            frame = self._robot_frames[inertia.tobytes()] = (
                moments, orn, bool(np.allclose(orn, IDENTITY_Q)))
        moments, orn, aligned = frame[0].copy(), frame[1], frame[2]
        uid = pb.createMultiBody(model.mass, col, vis, basePosition=[0, 0, 0],
                                 baseInertialFramePosition=[0, 0, 0],
                                 baseInertialFrameOrientation=orn, physicsClientId=cid)
        self._free_dynamics(uid, moments)
        body = Body("robot", uid, model.mass, (0.0, 0.0, 0.0), orn, model=model,
                     u_cmd=np.zeros(6), u_act=np.zeros(6), moments=moments)
        if not aligned:
            body.inertial_rot_t = quat_to_matrix(orn).T
        wid = self._register(body)
        self.set_body_state(wid, position, quaternion, linear_velocity, angular_velocity_body)
        return wid

    def add_load(self, spec: LoadSpec, position: Any, quaternion: Any = IDENTITY_Q,
                 linear_velocity: Any = (0.0, 0.0, 0.0),
                 angular_velocity_body: Any = (0.0, 0.0, 0.0)) -> int:
        """Add a cargo box with its box frame at ``position``/``quaternion``; returns its id."""
        if not isinstance(spec, LoadSpec):
            raise ValueError(f"spec must be a LoadSpec, got {type(spec).__name__}")
        cid = self.client
        half = [s / 2 for s in spec.size]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=list(LOAD_RGBA),
                                   physicsClientId=cid) if self.config.visuals else -1
        moments, orn = principal_axes(spec.inertia_matrix)
        uid = pb.createMultiBody(spec.mass, col, vis, basePosition=[0, 0, 0],
                                 baseInertialFramePosition=spec.com_offset,
                                 baseInertialFrameOrientation=orn, physicsClientId=cid)
        self._free_dynamics(uid, moments)
        wid = self._register(Body("load", uid, spec.mass, spec.com_offset, orn, moments=moments))
        self.set_body_state(wid, position, quaternion, linear_velocity, angular_velocity_body)
        return wid

    def _get(self, wid: int, kind: str | None = None) -> Body:
        body = self._bodies.get(wid)
        if body is None or (kind is not None and body.kind != kind):
            what = kind or "body"
            known = sorted(k for k, b in self._bodies.items() if kind is None or b.kind == kind)
            raise ValueError(f"unknown {what} id {wid!r}; known {what} ids: {known}")
        return body

    @property
    def robot_ids(self) -> list[int]:
        """Ids of all robots, in creation order."""
        return [k for k, b in self._bodies.items() if b.kind == "robot"]

    @property
    def load_ids(self) -> list[int]:
        """Ids of all loads, in creation order."""
        return [k for k, b in self._bodies.items() if b.kind == "load"]

    def set_body_state(self, wid: int, position: Any, quaternion: Any = IDENTITY_Q,
                       linear_velocity: Any = (0.0, 0.0, 0.0),
                       angular_velocity_body: Any = (0.0, 0.0, 0.0)) -> None:
        """Teleport a robot or load: pose and twist of its body/box frame."""
        body = self._get(wid)
        if body.kind == "wall":
            raise ValueError(f"body {wid} is a wall and cannot be moved")
        pos = check_vector(f"body {wid} position", position, 3)
        quat = check_vector(f"body {wid} quaternion", quaternion, 4)
        norm = vec_norm(quat)
        if not 0.5 < norm < 1.5:
            raise ValueError(f"body {wid} quaternion must be unit (x, y, z, w), norm is {norm}")
        quat = quat / norm
        vel = check_vector(f"body {wid} linear_velocity", linear_velocity, 3)
        rate = check_vector(f"body {wid} angular_velocity_body", angular_velocity_body, 3)
        cid = self.client
        com_pos, com_orn = compose(pos, quat, np.asarray(body.inertial_pos),
                                   np.asarray(body.inertial_orn))
        omega_w = matvec(quat_to_matrix(quat), rate)
        v_com = vel + cross(omega_w, com_pos - pos)
        pb.resetBasePositionAndOrientation(body.uid, com_pos.tolist(), com_orn.tolist(),
                                          physicsClientId=cid)
        pb.resetBaseVelocity(body.uid, v_com.tolist(), omega_w.tolist(), physicsClientId=cid)

    def body_state(self, wid: int, kind: str | None = None) -> BodyState:
        """True state of a robot's body frame or a load's box frame (of ``kind`` if given):
        row 0 of :meth:`body_states` of ``[wid]``."""
        pos, quat, _, vel, rate = self.body_states([wid], kind)
        return BodyState(pos[0], quat[0], vel[0], rate[0])

    def body_states(self, wids: Sequence[int], kind: str | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """True states of several bodies (all of ``kind`` if given), stacked in the order
        of ``wids``: one pybullet read per body, one compiled conversion
        (:func:`cobot_envs.geometry.body_frames`) for the whole frame.

        Returns:
            position (n, 3), quaternion (n, 4, x y z w, w >= 0), rotation matrix
            (n, 3, 3, world <- body), linear velocity (n, 3, world) and angular
            velocity (n, 3, body frame) of each robot's body frame / load's box frame.

        Raises:
            FloatingPointError: naming the first body whose state is not finite.
        """
        return read_states([self], [wids], kind)

    def _read_plan(self, wids: Sequence[int], kind: str | None) -> tuple[Any, ...]:
        """The cached plan of a read of ``wids``: uids, bodies, frame offsets."""
        key = (tuple(wids), kind)
        plan = self._read_plans.get(key)
        if plan is None:
            bodies = [self._get(w, kind) for w in wids]
            plan = self._read_plans[key] = ([b.uid for b in bodies], bodies,
                                            *self._frame_offsets(bodies))
        return plan

    @staticmethod
    def _frame_offsets(bodies: list[Body]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body frames in the inertial frames (``frame_inverse``) stacked for the kernel."""
        n = len(bodies)
        arm, turn, moved = np.zeros((n, 3)), np.zeros((n, 4)), np.zeros(n, dtype=np.bool_)
        turn[:, 3] = 1.0
        for i, body in enumerate(bodies):
            if body.frame_inverse is not None:
                arm[i], turn[i] = body.frame_inverse
                moved[i] = True
        return arm, turn, moved

    def robot_state(self, wid: int) -> BodyState:
        """True state of robot ``wid`` (body frame at its CoM)."""
        return self.body_state(wid, "robot")

    def load_state(self, wid: int) -> BodyState:
        """True state of load ``wid`` (box frame at its geometric centre)."""
        return self.body_state(wid, "load")

    def body_shape(self, wid: int) -> BodyShape:
        """Shape and colour of robot or load ``wid`` (a load's box from its collision shape,
        a robot's cylinder from its model), what renders and recordings draw."""
        body = self._get(wid)
        if body.kind == "robot":
            assert body.model is not None
            d = 2.0 * body.model.radius
            return BodyShape("robot", "cylinder", (d, d, float(body.model.body_height)), ROBOT_RGBA)
        if body.kind != "load":
            raise ValueError(f"body {wid} is a {body.kind}; shapes are of robots and loads")
        data = pb.getCollisionShapeData(body.uid, -1, physicsClientId=self.client)
        size = tuple(float(x) for x in data[0][3])
        return BodyShape("load", "box", (size[0], size[1], size[2]), LOAD_RGBA)

    def body_uid(self, wid: int) -> int:
        """pybullet unique id of body ``wid`` (what camera segmentation masks hold, and
        what the bench floor drives directly)."""
        return self._get(wid).uid


def read_states(worlds: Sequence[WorldBodies], wids: Sequence[Sequence[int]],
                kind: str | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`WorldBodies.body_states` of several worlds at once: the states of ``wids[k]``
    of ``worlds[k]`` stacked world after world, one pybullet read per body and one compiled
    conversion for all of them (what one world's read is, with one world).

    Raises:
        FloatingPointError: naming the first body (and its world, with several) whose
            state is not finite.
    """
    plans = [world._read_plan(ids, kind) for world, ids in zip(worlds, wids, strict=True)]
    flat: list[float] = []  # one flat list converts faster than a list of rows
    pose, twist = pb.getBasePositionAndOrientation, pb.getBaseVelocity
    for world, plan in zip(worlds, plans, strict=True):
        cid = world._client if world._client is not None else world.client
        for uid in plan[0]:
            (p, o), (v, w) = pose(uid, cid), twist(uid, cid)  # positional: parsed faster
            flat += p
            flat += o
            flat += v
            flat += w
    raw = np.array(flat, dtype=float).reshape(-1, 13)  # CoM pose and twist
    if len(plans) == 1:
        arm, turn, moved = plans[0][2:]
    else:
        arm, turn, moved = (np.concatenate([plan[c] for plan in plans]) for c in (2, 3, 4))
    pos, quat, rot, vel, rate, bad = body_frames(raw, arm, turn, moved)
    if bad >= 0:
        for k, plan in enumerate(plans):
            if bad < len(plan[0]):
                where = f"world {k}: " if len(plans) > 1 else ""
                raise FloatingPointError(f"{where}body {wids[k][bad]} ({plan[1][bad].kind}) state "
                                         "is not finite: the simulation blew up")
            bad -= len(plan[0])
    return pos, quat, rot, vel, rate
