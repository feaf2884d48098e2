"""ZeroGWorld: the only module that talks to pybullet (besides ``render``).

One DIRECT client per world, gravity exactly zero, no damping, no sleeping.
Connection is lazy: a world that has not been started pickles (its config
only), so environments survive being copied into vector-env workers.

Frames. pybullet stores a base's pose at its inertial (principal-axes) frame.
The world hides that: robots are read at their body frame (the CoM, axes of
Fig. 4) and loads at their box frame (geometric centre), whatever their CoM
offset and inertia tensor.

Actuation. Each robot holds rotor commands ``u``; at every physics substep the
world turns them into the body wrench ``A @ u`` (the model's actuation matrix)
and applies it at the CoM, because pybullet clears external forces after each
``stepSimulation``. The wrench is handed to pybullet in the body's own frame
(``LINK_FRAME``), so pybullet rotates it by the current attitude inside the
step, with no state read per substep; this equals rotating it in Python and
applying it in ``WORLD_FRAME`` up to round-off (a few 1e-16 per substep,
``tests/world/test_fast_paths.py``). With ``exact_free_flight`` the world-frame
wrench is needed for the RK4 step anyway, so that mode applies it in
``WORLD_FRAME``. Optional first-order rotor lag and actuator noise come from
the :class:`CobotModel`.

Integrator accuracy (measured by ``tests/world/test_integration.py`` and
``cobot bench drift``). pybullet's integrator is first order. At 240 Hz a
constant-wrench flight of 5 s (1 m, 70 deg) stays within 0.9 mm / 0.03 deg of
a DOP853 integration of eq. 6, and the error halves when the rate doubles.
For a torque-free tumble pybullet's explicit gyroscopic term drifts: over
20 s at 240 Hz, 3e-4 (momentum) and 4e-4 (energy) at 0.2 rad/s, 5e-3 and
1.3e-2 at 1.2 rad/s, halving with each doubling of ``physics_hz``. With
``exact_free_flight=True`` every free body (no contact, no attachment) is
advanced by RK4 of eq. 6 instead, and the drift falls below 1e-11 at 240 Hz
for both rates. Rates that keep the drift under 1e-3 without it: any rate at
0.2 rad/s; ``physics_hz >= 3840`` at 1.2 rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from cobot_envs.kernels import body_frames, clip_rows, held_wrenches, rotor_wrenches
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.rotations import (
    compose,
    cross,
    invert,
    quat_to_matrix,
)
from cobot_envs.robots.state import BodyState
from cobot_envs.validation import check_range, check_vector
from cobot_envs.world.sensors import ImuReading, SensorNoise, imu_reading, noisy_state
from cobot_envs.world.station import Station, StationConfig

_IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)
_ORIGIN = (0.0, 0.0, 0.0)
#: Body kinds in the order a contact's kind names them ('robot-wall', 'load-wall', ...).
_KIND_ORDER = {"robot": 0, "load": 1, "wall": 2}


@dataclass(frozen=True)
class WorldConfig:
    """World settings.

    Attributes:
        physics_hz: Physics rate (Hz); one ``stepSimulation`` lasts ``1/physics_hz``.
        with_station: Build the station and logistics modules.
        station: Station dimensions.
        sensor_noise: Noise of :meth:`ZeroGWorld.measure`.
        seed: Seed of the world's noise generator (sensors and actuators).
        solver_iterations: pybullet constraint solver iterations (attachments).
        constraint_max_force: Max force of attachment constraints (N).
        track_acceleration: Keep the CoM acceleration of each robot for the IMU.
        exact_free_flight: After each substep, replace pybullet's first-order update of
            every body that is free (no contact in that substep, no attachment) by an
            RK4 step of eq. 6 (Euler's equations with the gyroscopic term). Bounds the
            momentum/energy drift of fast tumbles at 240 Hz; costs about 2x per body.
        visuals: Give bodies visual shapes (what rendering and cameras draw). Without
            them a reset is cheaper and the dynamics are the same.
    """

    physics_hz: int = 240
    with_station: bool = True
    station: StationConfig = field(default_factory=StationConfig)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    seed: int = 0
    solver_iterations: int = 50
    constraint_max_force: float = 1e5
    track_acceleration: bool = False
    exact_free_flight: bool = False
    visuals: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.physics_hz, int) or isinstance(self.physics_hz, bool):
            raise ValueError(f"WorldConfig.physics_hz must be an int, got {self.physics_hz!r}")
        check_range("WorldConfig.physics_hz", self.physics_hz, 30, 100_000)
        check_range("WorldConfig.solver_iterations", self.solver_iterations, 1, 10_000)
        check_range("WorldConfig.constraint_max_force", self.constraint_max_force, 1.0, 1e9)


@dataclass(frozen=True)
class Contact:
    """Contact between two bodies accumulated over the last :meth:`ZeroGWorld.step`.

    Attributes:
        kind: 'robot-wall', 'robot-robot', 'robot-load', 'load-wall' or 'load-load'.
        a, b: World body ids (robot / load ids as returned by ``add_*``; -1 for walls).
        impulse: Normal impulse summed over the substeps (N s).
        peak_force: Largest normal force in one substep (N).
    """

    kind: str
    a: int
    b: int
    impulse: float
    peak_force: float


@dataclass
class _Body:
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
        if self.inertial_pos != _ORIGIN or self.inertial_orn != _IDENTITY_Q:
            self.frame_inverse = invert(np.asarray(self.inertial_pos),
                                        np.asarray(self.inertial_orn))


def principal_axes(inertia: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Principal moments and the quaternion of the principal frame in the body frame."""
    vals, vecs = np.linalg.eigh(inertia)
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] = -vecs[:, 0]
    return vals, tuple(float(x) for x in Rotation.from_matrix(vecs).as_quat())


class ZeroGWorld:
    """A zero-g pybullet world holding a station, CoBots and cargo loads."""

    def __init__(self, config: WorldConfig | None = None) -> None:
        self._client: int | None = None
        # robot inertia (bytes) -> principal moments, frame and whether it is the body frame
        self._robot_frames: dict[bytes, tuple[np.ndarray, tuple[float, ...], bool]] = {}
        self._start(config or WorldConfig())

    def _start(self, config: WorldConfig) -> None:
        """The fields of a new, empty world (the pybullet client is left alone)."""
        self.config = config
        old = getattr(self, "station", None)  # immutable: kept while its config is the same
        self.station = old if old is not None and old.config == config.station else \
            Station(config.station)
        self.dt = 1.0 / self.config.physics_hz
        self._bodies: dict[int, _Body] = {}
        # (wids, kind) -> bodies and stacked frame offsets of body_states (cleared on changes)
        self._read_plans: dict[tuple[tuple[int, ...], str | None], Any] = {}
        # robot ids -> bodies and whether their wrenches batch (set_rotor_commands_many)
        self._command_plans: dict[tuple[int, ...], Any] = {}
        # (uid, force, torque) of every robot while all are held by one batched call
        self._substep_plan: list[tuple[int, list[float], list[float]]] | None = None
        self._robots: list[_Body] = []  # the robot bodies, in creation order
        self._by_uid: dict[int, int] = {}
        self._constraints: dict[int, tuple[int, int]] = {}
        self._contacts: dict[tuple[int, int], list[float]] = {}
        self._next_id = 0
        self.steps = 0
        self.rng = np.random.default_rng(self.config.seed)

    # ------------------------------------------------------------ lifecycle
    @property
    def connected(self) -> bool:
        """True once the pybullet client exists."""
        return self._client is not None

    @property
    def client(self) -> int:
        """The pybullet client id (connects on first use)."""
        if self._client is None:
            self._connect()
        assert self._client is not None
        return self._client

    def _connect(self) -> None:
        cid = pb.connect(pb.DIRECT)
        if cid < 0:
            raise RuntimeError("pybullet could not open a DIRECT client")
        self._client = cid
        self._setup()

    def _setup(self) -> None:
        """Empty the client's simulation and set it up for this world's config."""
        cid = self._client
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, 0.0, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt, numSubSteps=0, numSolverIterations=self.config.solver_iterations,
            deterministicOverlappingPairs=1, physicsClientId=cid)
        if self.config.with_station:
            self._build_station()

    def restart(self, config: WorldConfig | None = None) -> None:
        """Become a new, empty world with ``config`` (default: the current one), as if
        just constructed: no bodies, time 0, ids from 0, the noise generator reseeded.

        An open pybullet client is kept and emptied with ``resetSimulation``, the call a
        new connection starts with anyway (a new DIRECT connection costs about 15 ms,
        most of an environment reset); a closed world stays lazy.
        """
        self._start(config or self.config)
        if self._client is not None:
            self._setup()

    def close(self) -> None:
        """Disconnect the pybullet client; the world can be started again afterwards."""
        if self._client is not None:
            try:
                pb.disconnect(physicsClientId=self._client)
            except pb.error:
                pass
        self._client = None
        self._bodies.clear()
        self._read_plans.clear()
        self._command_plans.clear()
        self._substep_plan = None
        self._robots.clear()
        self._by_uid.clear()
        self._constraints.clear()
        self._contacts.clear()
        self.steps = 0

    def __enter__(self) -> ZeroGWorld:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __getstate__(self) -> dict[str, Any]:
        if self._client is not None:
            raise TypeError("a started ZeroGWorld cannot be pickled (it owns a pybullet client); "
                            "pickle it before the first add_*/step, or close() it first")
        return {"config": self.config, "rng": self.rng}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["config"])  # type: ignore[misc]
        self.rng = state["rng"]

    @property
    def time(self) -> float:
        """Simulated time in seconds since the world started."""
        return self.steps * self.dt

    # ------------------------------------------------------------- building
    def _register(self, body: _Body) -> int:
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
                                        rgbaColors=[[0.75, 0.78, 0.82, 1.0]] * n,
                                        physicsClientId=cid) if self.config.visuals else -1
        uid = pb.createMultiBody(0.0, col, vis, basePosition=[0.0, 0.0, 0.0], physicsClientId=cid)
        self._register(_Body("wall", uid, 0.0, (0.0, 0.0, 0.0), _IDENTITY_Q))

    def add_robot(self, model: CobotModel, position: Any, quaternion: Any = _IDENTITY_Q,
                  linear_velocity: Any = (0.0, 0.0, 0.0),
                  angular_velocity_body: Any = (0.0, 0.0, 0.0)) -> int:
        """Add a CoBot with its body frame at ``position``/``quaternion``; returns its id."""
        if not isinstance(model, CobotModel):
            raise ValueError(f"model must be a CobotModel, got {type(model).__name__}")
        cid = self.client
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=model.radius,
                                      height=model.body_height, physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=model.radius, length=model.body_height,
                                   rgbaColor=[0.1, 0.35, 0.8, 1.0],
                                   physicsClientId=cid) if self.config.visuals else -1
        inertia = np.asarray(model.inertia_matrix, dtype=float)
        frame = self._robot_frames.get(inertia.tobytes())
        if frame is None:  # the same for every robot of a model: computed once
            moments, orn = principal_axes(inertia)
            frame = self._robot_frames[inertia.tobytes()] = (
                moments, orn, bool(np.allclose(orn, _IDENTITY_Q)))
        moments, orn, aligned = frame[0].copy(), frame[1], frame[2]
        uid = pb.createMultiBody(model.mass, col, vis, basePosition=[0, 0, 0],
                                 baseInertialFramePosition=[0, 0, 0],
                                 baseInertialFrameOrientation=orn, physicsClientId=cid)
        self._free_dynamics(uid, moments)
        body = _Body("robot", uid, model.mass, (0.0, 0.0, 0.0), orn, model=model,
                     u_cmd=np.zeros(6), u_act=np.zeros(6), moments=moments)
        if not aligned:
            body.inertial_rot_t = quat_to_matrix(orn).T
        wid = self._register(body)
        self.set_body_state(wid, position, quaternion, linear_velocity, angular_velocity_body)
        return wid

    def add_load(self, spec: LoadSpec, position: Any, quaternion: Any = _IDENTITY_Q,
                 linear_velocity: Any = (0.0, 0.0, 0.0),
                 angular_velocity_body: Any = (0.0, 0.0, 0.0)) -> int:
        """Add a cargo box with its box frame at ``position``/``quaternion``; returns its id."""
        if not isinstance(spec, LoadSpec):
            raise ValueError(f"spec must be a LoadSpec, got {type(spec).__name__}")
        cid = self.client
        half = [s / 2 for s in spec.size]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.93, 0.9, 0.8, 1.0],
                                   physicsClientId=cid) if self.config.visuals else -1
        moments, orn = principal_axes(spec.inertia_matrix)
        uid = pb.createMultiBody(spec.mass, col, vis, basePosition=[0, 0, 0],
                                 baseInertialFramePosition=spec.com_offset,
                                 baseInertialFrameOrientation=orn, physicsClientId=cid)
        self._free_dynamics(uid, moments)
        wid = self._register(_Body("load", uid, spec.mass, spec.com_offset, orn, moments=moments))
        self.set_body_state(wid, position, quaternion, linear_velocity, angular_velocity_body)
        return wid

    def _get(self, wid: int, kind: str | None = None) -> _Body:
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

    def body_uid(self, wid: int) -> int:
        """pybullet unique id of body ``wid`` (what camera segmentation masks hold)."""
        return self._get(wid).uid

    # --------------------------------------------------------------- state
    def set_body_state(self, wid: int, position: Any, quaternion: Any = _IDENTITY_Q,
                       linear_velocity: Any = (0.0, 0.0, 0.0),
                       angular_velocity_body: Any = (0.0, 0.0, 0.0)) -> None:
        """Teleport a robot or load: pose and twist of its body/box frame."""
        body = self._get(wid)
        if body.kind == "wall":
            raise ValueError(f"body {wid} is a wall and cannot be moved")
        pos = check_vector(f"body {wid} position", position, 3)
        quat = check_vector(f"body {wid} quaternion", quaternion, 4)
        norm = float(np.linalg.norm(quat))
        if not 0.5 < norm < 1.5:
            raise ValueError(f"body {wid} quaternion must be unit (x, y, z, w), norm is {norm}")
        quat = quat / norm
        vel = check_vector(f"body {wid} linear_velocity", linear_velocity, 3)
        rate = check_vector(f"body {wid} angular_velocity_body", angular_velocity_body, 3)
        cid = self.client
        com_pos, com_orn = compose(pos, quat, np.asarray(body.inertial_pos),
                                   np.asarray(body.inertial_orn))
        omega_w = quat_to_matrix(quat) @ rate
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
        (:func:`cobot_envs.kernels.body_frames`) for the whole frame.

        Returns:
            position (n, 3), quaternion (n, 4, x y z w, w >= 0), rotation matrix
            (n, 3, 3, world <- body), linear velocity (n, 3, world) and angular
            velocity (n, 3, body frame) of each robot's body frame / load's box frame.

        Raises:
            FloatingPointError: naming the first body whose state is not finite.
        """
        key = (tuple(wids), kind)
        plan = self._read_plans.get(key)
        if plan is None:
            bodies = [self._get(w, kind) for w in wids]
            plan = self._read_plans[key] = ([b.uid for b in bodies], bodies,
                                            *self._frame_offsets(bodies))
        uids, bodies, arm, turn, moved = plan
        cid = self._client if self._client is not None else self.client
        pose, twist = pb.getBasePositionAndOrientation, pb.getBaseVelocity
        flat: list[float] = []  # one flat list converts faster than a list of rows
        for uid in uids:
            (p, o), (v, w) = (pose(uid, physicsClientId=cid), twist(uid, physicsClientId=cid))
            flat += p
            flat += o
            flat += v
            flat += w
        raw = np.array(flat, dtype=float).reshape(len(uids), 13)  # CoM pose and twist
        pos, quat, rot, vel, rate, bad = body_frames(raw, arm, turn, moved)
        if bad >= 0:
            raise FloatingPointError(f"body {wids[bad]} ({bodies[bad].kind}) state is not "
                                     "finite: the simulation blew up")
        return pos, quat, rot, vel, rate

    @staticmethod
    def _frame_offsets(bodies: list[_Body]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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

    def measure(self, wid: int) -> BodyState:
        """Noisy measurement of a body's state (``config.sensor_noise``)."""
        return noisy_state(self.body_state(wid), self.config.sensor_noise, self.rng)

    def imu(self, wid: int) -> ImuReading:
        """IMU of robot ``wid`` (needs ``track_acceleration=True``)."""
        body = self._get(wid, "robot")
        if not self.config.track_acceleration:
            raise ValueError("ZeroGWorld.imu needs WorldConfig.track_acceleration=True")
        return imu_reading(self.body_state(wid), body.accel, self.config.sensor_noise, self.rng)

    # ------------------------------------------------------------ actuation
    def set_rotor_commands(self, wid: int, u: Any) -> None:
        """Hold rotor commands ``u`` (6 values in [-1, 1]) on robot ``wid`` until changed."""
        body = self._get(wid, "robot")
        try:
            arr = np.asarray(u, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"robot {wid} rotor commands must be 6 numbers, got {u!r}") from None
        if arr.shape != (6,):
            raise ValueError(f"robot {wid} rotor commands must have shape (6,), got {arr.shape}")
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"robot {wid} rotor command u[{i}] is not finite ({arr[i]})")
        over = np.abs(arr) > 1.0 + 1e-9
        if over.any():
            i = int(np.argmax(over))
            raise ValueError(f"robot {wid} rotor command u[{i}]={arr[i]} is outside [-1, 1]")
        self._hold(body, np.clip(arr, -1.0, 1.0))

    def set_rotor_commands_many(self, wids: Sequence[int], u: Any) -> None:
        """:meth:`set_rotor_commands` of several robots: row ``i`` of ``u`` (n, 6) on robot
        ``wids[i]`` (one compiled validation for the whole array; errors name the robot).
        Robots whose wrench is steady get it computed here, all in one kernel call."""
        key = tuple(wids)
        plan = self._command_plans.get(key)
        if plan is None:
            bodies = [self._get(w, "robot") for w in wids]
            models = {id(b.model) for b in bodies}
            batch = len(models) == 1 and all(b.steady and b.inertial_rot_t is None
                                             for b in bodies)
            # every robot of the world, in its order: the substep plan can be kept as is
            whole = [id(b) for b in bodies] == [id(b) for b in self._robots]
            plan = self._command_plans[key] = (bodies, batch, whole)
        bodies, batch, whole = plan
        self._substep_plan = None
        arr = np.asarray(u, dtype=float)
        n = len(bodies)
        if arr.shape != (n, 6):
            raise ValueError(f"rotor commands of robots {list(wids)} must have shape "
                             f"({n}, 6), got {arr.shape}")
        clipped, wrench = np.empty((n, 6)), np.empty((n, 6))
        if batch:
            bad = held_wrenches(bodies[0].model.actuation_matrix,  # type: ignore[union-attr]
                                arr, 1.0 + 1e-9, clipped, wrench)
        else:
            bad = clip_rows(arr, 1.0 + 1e-9, clipped)
        if bad >= 0:  # raises naming the robot and saying what is wrong
            self.set_rotor_commands(wids[bad], arr[bad])
        if not batch:
            for body, row in zip(bodies, clipped, strict=True):
                self._hold(body, row)
            return
        plan = []
        for body, row, w in zip(bodies, clipped, wrench.tolist(), strict=True):
            body.u_cmd = body.u_act = row  # steady: no lag, no actuator noise
            body.wrench = None
            force, torque = w[:3], w[3:]
            body.local = (force, torque)
            plan.append((body.uid, force, torque))
        if whole:  # what step() would build from the bodies, built once here
            self._substep_plan = plan

    def _hold(self, body: _Body, u: np.ndarray) -> None:
        body.u_cmd = u
        body.wrench = None
        body.local = None
        self._substep_plan = None

    def rotor_commands(self, wid: int) -> np.ndarray:
        """The effective rotor commands of robot ``wid`` (after lag) at the last substep."""
        body = self._get(wid, "robot")
        assert body.u_act is not None
        return body.u_act.copy()

    def _effective_u(self, body: _Body) -> np.ndarray:
        model = body.model
        assert model is not None and body.u_cmd is not None and body.u_act is not None
        if model.rotor_time_constant > 0:
            alpha = 1.0 - math.exp(-self.dt / model.rotor_time_constant)
            body.u_act = body.u_act + alpha * (body.u_cmd - body.u_act)
        else:
            body.u_act = body.u_cmd
        u = body.u_act
        if model.actuator_noise_std > 0:
            u = np.clip(u + self.rng.normal(0.0, model.actuator_noise_std, 6), -1.0, 1.0)
        return u

    def step(self, n_substeps: int = 1) -> None:
        """Advance ``n_substeps`` physics steps, applying every robot's wrench at each."""
        if not isinstance(n_substeps, int) or n_substeps < 1:
            raise ValueError(f"n_substeps must be a positive int, got {n_substeps!r}")
        cid = self._client if self._client is not None else self.client
        robots = self._robots
        track = self.config.track_acceleration
        v0 = [pb.getBaseVelocity(b.uid, physicsClientId=cid)[0] for b in robots] if track else []
        if self._contacts:
            self._contacts.clear()
        if self.config.exact_free_flight:
            for _ in range(n_substeps):
                applied = self._apply_world_wrenches(cid, robots)
                before = self._snapshot_free()
                pb.stepSimulation(physicsClientId=cid)
                self.steps += 1
                touching = self._accumulate_contacts(cid)
                for uid, (body, snap) in before.items():
                    if uid not in touching:
                        self._exact_step(body, snap, applied.get(uid))
        else:
            # held commands (no lag, no actuator noise): one wrench for every substep
            plan = self._substep_plan  # set only when every robot is held
            held = plan is not None or all(b.steady for b in robots)
            if held and plan is None:
                plan = self._body_wrenches(robots)
            force, torque, link = pb.applyExternalForce, pb.applyExternalTorque, pb.LINK_FRAME
            simulate, contact_points = pb.stepSimulation, pb.getContactPoints
            for _ in range(n_substeps):
                for uid, f, t in (plan if held else self._body_wrenches(robots)):
                    force(uid, -1, f, _ORIGIN, link, physicsClientId=cid)
                    torque(uid, -1, t, link, physicsClientId=cid)
                simulate(physicsClientId=cid)
                points = contact_points(physicsClientId=cid)
                if points:
                    self._fold_contacts(points)
            self.steps += n_substeps
        if track:
            for body, v in zip(robots, v0):
                v1 = pb.getBaseVelocity(body.uid, physicsClientId=cid)[0]
                body.accel = (np.asarray(v1) - np.asarray(v)) / (n_substeps * self.dt)

    def _body_wrenches(self, robots: list[_Body]) -> list[tuple[int, list[float], list[float]]]:
        """(uid, force, torque) of every robot in its own inertial frame, for pybullet's
        ``LINK_FRAME`` (pybullet rotates them by the current attitude)."""
        return [(body.uid, *self._local_wrench(body)) for body in robots]

    def _apply_world_wrenches(self, cid: int, robots: list[_Body]
                              ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Apply every robot's wrench rotated to the world frame; uid -> (force, torque)."""
        applied: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for body in robots:
            wrench = self._wrench(body)
            pos, orn = pb.getBasePositionAndOrientation(body.uid, physicsClientId=cid)
            rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
            if body.inertial_rot_t is not None:  # principal axes differ from body axes
                rot = rot @ body.inertial_rot_t
            fw = rot @ wrench
            pb.applyExternalForce(body.uid, -1, fw[:, 0].tolist(), pos, pb.WORLD_FRAME,
                                  physicsClientId=cid)
            pb.applyExternalTorque(body.uid, -1, fw[:, 1].tolist(), pb.WORLD_FRAME,
                                   physicsClientId=cid)
            applied[body.uid] = (fw[:, 0], fw[:, 1])
        return applied

    def _wrench(self, body: _Body) -> np.ndarray:
        """Body force and torque as the columns of a 3x2 array (cached when constant)."""
        model = body.model
        assert model is not None
        if body.wrench is not None and body.steady:
            return body.wrench
        row = np.empty((1, 6))
        rotor_wrenches(model.actuation_matrix, self._effective_u(body)[None, :], row)
        wrench = row.reshape(2, 3).T
        body.wrench = wrench
        return wrench

    def _local_wrench(self, body: _Body) -> tuple[list[float], list[float]]:
        """Force and torque in pybullet's inertial frame of the body, as lists (cached
        when constant)."""
        if body.local is not None and body.steady:
            return body.local
        wrench = self._wrench(body)
        if body.inertial_rot_t is not None:  # principal axes differ from body axes
            wrench = body.inertial_rot_t @ wrench
        body.local = (wrench[:, 0].tolist(), wrench[:, 1].tolist())
        return body.local

    def _snapshot_free(self) -> dict[int, tuple[_Body, tuple[Any, ...]]]:
        cid = self._client
        held = {self._bodies[i].uid for pair in self._constraints.values() for i in pair}
        snap = {}
        for body in self._bodies.values():
            if body.kind != "wall" and body.uid not in held:
                pos, orn = pb.getBasePositionAndOrientation(body.uid, physicsClientId=cid)
                vel, omega = pb.getBaseVelocity(body.uid, physicsClientId=cid)
                snap[body.uid] = (body, (pos, orn, vel, omega))
        return snap

    def _exact_step(self, body: _Body, snap: tuple[Any, ...],
                    wrench_world: tuple[np.ndarray, np.ndarray] | None) -> None:
        """RK4 of eq. 6 over one substep from the pre-step state (principal frame)."""
        pos, orn, vel, omega_w = (np.asarray(x, dtype=float) for x in snap)
        dt, moments = self.dt, body.moments
        assert moments is not None
        force = wrench_world[0] if wrench_world is not None else np.zeros(3)
        torque_w = wrench_world[1] if wrench_world is not None else np.zeros(3)
        rot0 = quat_to_matrix(orn)  # torque is held constant in the world frame over dt

        def deriv(q: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            x, y, z, s = q
            dq = 0.5 * np.array([s * w[0] + y * w[2] - z * w[1], s * w[1] + z * w[0] - x * w[2],
                                 s * w[2] + x * w[1] - y * w[0], -x * w[0] - y * w[1] - z * w[2]])
            tau_b = quat_to_matrix(q).T @ torque_w
            dw = (tau_b - np.cross(w, moments * w)) / moments
            return dq, dw

        q0, w0 = orn, rot0.T @ omega_w
        k1q, k1w = deriv(q0, w0)
        k2q, k2w = deriv(q0 + 0.5 * dt * k1q, w0 + 0.5 * dt * k1w)
        k3q, k3w = deriv(q0 + 0.5 * dt * k2q, w0 + 0.5 * dt * k2w)
        k4q, k4w = deriv(q0 + dt * k3q, w0 + dt * k3w)
        q1 = q0 + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        q1 /= np.linalg.norm(q1)
        w1 = w0 + dt / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
        acc = force / body.mass
        p1 = pos + vel * dt + 0.5 * acc * dt * dt
        v1 = vel + acc * dt
        cid = self._client
        pb.resetBasePositionAndOrientation(body.uid, p1.tolist(), q1.tolist(), physicsClientId=cid)
        pb.resetBaseVelocity(body.uid, v1.tolist(), (quat_to_matrix(q1) @ w1).tolist(),
                             physicsClientId=cid)

    def _accumulate_contacts(self, cid: int) -> set[int]:
        """Accumulate this substep's contacts; returns the pybullet uids in contact."""
        points = pb.getContactPoints(physicsClientId=cid)
        self._fold_contacts(points)
        touching: set[int] = set()
        for pt in points:
            touching.add(pt[1])
            touching.add(pt[2])
        return touching

    def _fold_contacts(self, points: Sequence[Any]) -> None:
        """Add one substep's contact points to the per-pair impulse and peak force."""
        by_uid, acc_all, dt = self._by_uid, self._contacts, self.dt
        for pt in points:
            a, b, force = by_uid.get(pt[1], -1), by_uid.get(pt[2], -1), pt[9]
            key = (a, b) if a <= b else (b, a)
            acc = acc_all.get(key)
            if acc is None:
                acc = acc_all[key] = [0.0, 0.0]
            acc[0] += force * dt
            if force > acc[1]:
                acc[1] = force

    def contacts(self) -> list[Contact]:
        """Contacts accumulated over the last :meth:`step`, one entry per body pair."""
        if not self._contacts:
            return []
        order = _KIND_ORDER
        out = []
        for (a, b), (impulse, peak) in sorted(self._contacts.items()):
            if a not in self._bodies or b not in self._bodies:
                continue
            ba, bb = self._bodies[a], self._bodies[b]
            if order[ba.kind] > order[bb.kind]:
                a, b, ba, bb = b, a, bb, ba
            out.append(Contact(f"{ba.kind}-{bb.kind}", a if ba.kind != "wall" else -1,
                               b if bb.kind != "wall" else -1, impulse, peak))
        return out

    # --------------------------------------------------------- attachments
    def _relative_fixed(self, parent: _Body, child: _Body) -> int:
        cid = self.client
        p_pos, p_orn = pb.getBasePositionAndOrientation(parent.uid, physicsClientId=cid)
        c_pos, c_orn = pb.getBasePositionAndOrientation(child.uid, physicsClientId=cid)
        inv_pos, inv_orn = invert(np.asarray(p_pos), np.asarray(p_orn))
        rel_pos, rel_orn = compose(inv_pos, inv_orn, np.asarray(c_pos), np.asarray(c_orn))
        cons = pb.createConstraint(parent.uid, -1, child.uid, -1, pb.JOINT_FIXED, [0, 0, 0],
                                   rel_pos.tolist(), [0, 0, 0], rel_orn.tolist(), _IDENTITY_Q,
                                   physicsClientId=cid)
        pb.changeConstraint(cons, maxForce=self.config.constraint_max_force, physicsClientId=cid)
        pb.setCollisionFilterPair(parent.uid, child.uid, -1, -1, 0, physicsClientId=cid)
        return cons

    def _point_world(self, wid: int, point: Any) -> np.ndarray:
        st = self.body_state(wid)
        return st.position + st.rotation @ check_vector(f"body {wid} attach point", point, 3)

    def attach(self, robot: int, load: int, robot_point: Any = None, load_point: Any = (0, 0, 0),
               max_gap: float = 0.05) -> int:
        """Rigidly attach ``load`` to ``robot`` at their current relative pose.

        Args:
            robot: Robot id.
            load: Load id.
            robot_point: Gripper point on the robot (body frame); default the model's.
            load_point: Grasp point on the load (box frame).
            max_gap: Largest allowed distance (m) between the two points.

        Returns:
            The attachment id, for :meth:`detach`.
        """
        rb, lb = self._get(robot, "robot"), self._get(load, "load")
        rp = rb.model.gripper_point if robot_point is None else robot_point  # type: ignore[union-attr]
        gap = float(np.linalg.norm(self._point_world(robot, rp) - self._point_world(load, load_point)))
        if gap > max_gap:
            raise ValueError(f"robot {robot} gripper is {gap:.3f} m from load {load}'s grasp point "
                             f"(max_gap {max_gap} m): move closer before attaching")
        cons = self._relative_fixed(rb, lb)
        self._constraints[cons] = (robot, load)
        return cons

    def dock(self, robot_a: int, robot_b: int, port_a: int = 0, port_b: int = 1,
             max_gap: float = 0.05) -> int:
        """Dock two robots by their docking ports (fixed constraint); returns its id."""
        ra, rb = self._get(robot_a, "robot"), self._get(robot_b, "robot")
        pa = ra.model.docking_ports[port_a]  # type: ignore[union-attr]
        pbp = rb.model.docking_ports[port_b]  # type: ignore[union-attr]
        gap = float(np.linalg.norm(self._point_world(robot_a, pa) - self._point_world(robot_b, pbp)))
        if gap > max_gap:
            raise ValueError(f"robots {robot_a} and {robot_b} docking ports are {gap:.3f} m apart "
                             f"(max_gap {max_gap} m)")
        cons = self._relative_fixed(ra, rb)
        self._constraints[cons] = (robot_a, robot_b)
        return cons

    def detach(self, attachment: int) -> None:
        """Remove an attachment or docking made by :meth:`attach` / :meth:`dock`."""
        if attachment not in self._constraints:
            raise ValueError(f"unknown attachment {attachment}; active: {sorted(self._constraints)}")
        a, b = self._constraints.pop(attachment)
        cid = self.client
        pb.removeConstraint(attachment, physicsClientId=cid)
        pb.setCollisionFilterPair(self._bodies[a].uid, self._bodies[b].uid, -1, -1, 1,
                                  physicsClientId=cid)

    @property
    def attachments(self) -> dict[int, tuple[int, int]]:
        """Active attachments: id -> (parent, child) world ids."""
        return dict(self._constraints)
