"""ZeroGWorld: the zero-g pybullet world (``cobot_envs.world`` is the only package that
imports pybullet).

One DIRECT client per world, gravity exactly zero, no damping, no sleeping.
Connection is lazy: a world that has not been started pickles (its config
only), so environments survive being copied into vector-env workers.

Its parts, one concern each, beside this module: ``bodies`` (registration,
pybullet bodies, body frames and state reads), ``rotor_commands`` (rotor commands
and the wrenches they apply), ``contacts`` (contact impulses, attachments,
docking) and ``free_flight`` (the exact free-flight substep, whose maths is
:func:`cobot_envs.robots.dynamics.free_flight_step`). Only ``cobot_envs.world``
imports pybullet.

Integrator. pybullet's step is first order, with an explicit gyroscopic term that lets
the momentum and energy of a fast tumble drift; with ``exact_free_flight=True`` every free
body (no contact, no attachment) is advanced by RK4 of eq. 6 instead. The accuracy and the
drift against the physics rate (``tests/world/test_integration.py``, ``cobot bench drift``)
are in docs/environments.md#integrator-accuracy-and-drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.robots.state import BodyState
from cobot_envs.validation import check_range
from cobot_envs.world.bodies import ORIGIN, Body, WorldBodies
from cobot_envs.world.contacts import Contact, WorldContacts
from cobot_envs.world.free_flight import WorldFreeFlight
from cobot_envs.world.rotor_commands import WorldActuation
from cobot_envs.world.sensors import ImuReading, SensorNoise, imu_reading, noisy_state
from cobot_envs.world.station import Station, StationConfig

__all__ = ["Contact", "WorldConfig", "ZeroGWorld"]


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


class ZeroGWorld(WorldBodies, WorldActuation, WorldContacts, WorldFreeFlight):
    """A zero-g pybullet world holding a station, CoBots and cargo loads.

    Its parts, one concern each: :class:`~cobot_envs.world.bodies.WorldBodies`
    (adding, moving and reading bodies), :class:`~cobot_envs.world.rotor_commands.WorldActuation`
    (rotor commands and wrenches), :class:`~cobot_envs.world.contacts.WorldContacts`
    (contacts, attachments) and :class:`~cobot_envs.world.free_flight.WorldFreeFlight`
    (the exact free-flight substep). This class holds the fields they share, the
    pybullet client's lifecycle, :meth:`step` and the sensors.
    """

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
        self._bodies: dict[int, Body] = {}
        # (wids, kind) -> bodies and stacked frame offsets of body_states (cleared on changes)
        self._read_plans: dict[tuple[tuple[int, ...], str | None], Any] = {}
        # robot ids -> bodies and whether their wrenches batch (set_rotor_commands_many)
        self._command_plans: dict[tuple[int, ...], Any] = {}
        # (uid, force, torque) of every robot while all are held by one batched call
        self._substep_plan: list[tuple[int, list[float], list[float]]] | None = None
        self._robots: list[Body] = []  # the robot bodies, in creation order
        self._by_uid: dict[int, int] = {}
        self._constraints: dict[int, tuple[int, int]] = {}
        self._contacts: dict[tuple[int, int], list[float]] = {}
        self._next_id = 0
        self.steps = 0
        self.rng = np.random.default_rng(self.config.seed)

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

    def measure(self, wid: int) -> BodyState:
        """Noisy measurement of a body's state (``config.sensor_noise``)."""
        return noisy_state(self.body_state(wid), self.config.sensor_noise, self.rng)

    def imu(self, wid: int) -> ImuReading:
        """IMU of robot ``wid`` (needs ``track_acceleration=True``)."""
        body = self._get(wid, "robot")
        if not self.config.track_acceleration:
            raise ValueError("ZeroGWorld.imu needs WorldConfig.track_acceleration=True")
        return imu_reading(self.body_state(wid), body.accel, self.config.sensor_noise, self.rng)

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
            # positional arguments (pybullet parses keywords slowly): the same calls
            for _ in range(n_substeps):
                for uid, f, t in (plan if held else self._body_wrenches(robots)):
                    force(uid, -1, f, ORIGIN, link, cid)
                    torque(uid, -1, t, link, cid)
                simulate(cid)
                points = contact_points(-1, -1, -2, -2, cid)  # every body pair
                if points:
                    self._fold_contacts(points)
            self.steps += n_substeps
        if track:
            for body, v in zip(robots, v0):
                v1 = pb.getBaseVelocity(body.uid, physicsClientId=cid)[0]
                body.accel = (np.asarray(v1) - np.asarray(v)) / (n_substeps * self.dt)
