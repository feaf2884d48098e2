"""Task protocol: the configuration every task shares and the base class it extends.

A task is a *scenario*: it spawns bodies in a :class:`ZeroGWorld` at reset,
turns a :class:`Frame` (the world read once per control step) into
observations, and scores it (rewards, costs, success, failure, metrics).
The environment adapters (:mod:`cobot_envs.envs`) own the world, the rates,
the action modes, validation and the episode bookkeeping. Each task
subclasses :class:`Task` once (at most one level of inheritance: docs/architecture.md#conventions)
and its config subclasses :class:`TaskConfig`. A task's class docstring (Gymnasium's sections)
becomes its env class's docstring, whose Action Space and Observation Space sections
:mod:`cobot_envs.envs.docs` generates from the code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, is_dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from cobot_envs.robots.cobot import CobotModel
from cobot_envs.tasks.frame_geometry import RobotArrays, WallGeometry
from cobot_envs.tasks.layout import ObsLayout
from cobot_envs.tasks.safety import SafetyMonitor
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sensors import SensorNoise
from cobot_envs.world.sim import WorldConfig, ZeroGWorld
from cobot_envs.world.station import Station

if TYPE_CHECKING:
    from cobot_envs.world.markers_visual import MarkerVisuals

#: The action modes a config accepts; each is a plug-in of :mod:`cobot_envs.envs.actions`
#: (its ``ACTION_MODE_CLASSES`` table is keyed by these names; a test keeps them equal).
ACTION_MODES: tuple[str, ...] = ("rotor", "wrench", "setpoint", "velocity")
#: Camera observations: one image (``rgb``, ``depth``, ``segmentation``) or ``all`` three.
CAMERAS: tuple[str, ...] = ("none", "rgb", "depth", "segmentation", "all")
#: ``info`` layouts (``TaskConfig.info_schema``; :mod:`cobot_envs.envs.info_schema`).
INFO_SCHEMAS: tuple[str, ...] = ("default", "numeric")


@dataclass(frozen=True)
class TaskConfig:
    """Settings shared by every task (validated at construction).

    Attributes:
        n_robots: Number of robots (agents ``robot_0 .. robot_{n-1}``).
        physics_hz: Physics rate (Hz).
        control_hz: Control (environment step) rate; must divide ``physics_hz``.
        action_mode: ``rotor`` (u in [-1, 1]^6), ``wrench`` (body force / torque
            normalised by the force- and torque-ball radii, allocated) or
            ``setpoint`` (pose increments tracked by the PD + SO(3) tracker at the
            physics rate) or ``velocity`` (linear velocity and body-rate demands
            tracked by the same tracker, with the matching moving pose reference).
        max_seconds: Episode time limit (s) -> ``truncated``.
        position_noise, attitude_noise, velocity_noise, rate_noise: Std of the
            robots' state-estimate noise in the observations (m, rad, m/s, rad/s).
        actuator_noise: Std of additive noise on each rotor command.
        rotor_lag: First-order rotor time constant (s).
        rotor_failure_probability: Chance per episode that one rotor of one random
            robot gets stuck at ``rotor_failure_value`` at a uniformly random time.
        rotor_failure_value: Command of the stuck rotor (0 = dead).
        setpoint_position_scale: Position increment at action 1 (m), setpoint mode.
        setpoint_angle_scale: Attitude increment at action 1 (rad), setpoint mode.
        velocity_scale: Linear velocity demand at action 1 (m/s, world), velocity mode.
        rate_scale: Body-rate demand at action 1 (rad/s), velocity mode.
        tracker_hz: Rate of the setpoint / velocity-mode PD + SO(3) tracker (Hz; 0 = the physics
            rate). Between tracker updates the rotor commands are held, as a flight
            computer does; it must divide ``physics_hz`` and be a multiple of
            ``control_hz``.
        safe_separation: Minimum centre-to-centre distance between robots (m).
        wall_clearance: Minimum gap between a robot's bounding sphere and a wall (m).
        k_neighbors: Nearest robots in each observation.
        energy_weight: Reward weight per joule of rotor power proxy.
        render_width, render_height: ``rgb_array`` frame size (pixels).
        camera: Per-robot camera observation: ``none`` (flat vector observation),
            ``rgb``, ``depth`` or ``segmentation``; then each observation is a dict
            ``{"vector": ..., "camera": (H, W, 3) uint8 | (H, W, 1) float32 metres |
            (H, W, 1) int32 world body id (-1: none)}`` from a camera on the gripper side
            (optical axis body -Y, :class:`cobot_envs.world.camera.RobotCamera`); ``all``
            gives ``{"vector", "rgb", "depth", "segmentation"}``.
        camera_width, camera_height: Camera image size (pixels).
        camera_fov: Camera vertical field of view (degrees).
        camera_hz: Camera rate (Hz; 0 = every control step); must divide ``control_hz``.
            Between frames the last image is repeated.
        camera_markers: Draw the loads' fiducial markers (ArUco, :mod:`cobot_envs.markers`)
            when a camera is on (needs OpenCV, the ``vision`` extra). Visual only: the
            dynamics are those of the camera-less env.
        load_detector: Where the cargo tasks' load observation comes from: ``abstract``
            (range, field of view and noise on the true pose) or a registered
            :class:`cobot_envs.tasks.detectors.LoadDetector` name, e.g. ``markers``
            (camera + ArUco + PnP + Kalman tracker, ``agents.perception``).
        exact_free_flight: World RK4 free-flight step (see :class:`WorldConfig`).
        info_schema: ``default`` (today's ``info``: strings for ``failure`` and
            ``truncation_reason``, the task's own keys, fewer keys at reset) or ``numeric``
            (the same float-valued keys at reset and at every step, strings as integer
            codes; for wrappers that build fixed specs, e.g. TorchRL's
            ``PettingZooWrapper``). See :mod:`cobot_envs.envs.info_schema`.
    """

    n_robots: int = 1
    physics_hz: int = 240
    control_hz: int = 60
    action_mode: str = "wrench"
    max_seconds: float = 30.0
    position_noise: float = 0.0
    attitude_noise: float = 0.0
    velocity_noise: float = 0.0
    rate_noise: float = 0.0
    actuator_noise: float = 0.0
    rotor_lag: float = 0.0
    rotor_failure_probability: float = 0.0
    rotor_failure_value: float = 0.0
    setpoint_position_scale: float = 1.0
    setpoint_angle_scale: float = 0.5
    velocity_scale: float = 0.5
    rate_scale: float = math.radians(45.0)
    tracker_hz: int = 0
    safe_separation: float = 0.6
    wall_clearance: float = 0.05
    k_neighbors: int = 3
    energy_weight: float = 1e-3
    render_width: int = 640
    render_height: int = 360
    camera: str = "none"
    camera_width: int = 64
    camera_height: int = 48
    camera_fov: float = 90.0
    camera_hz: int = 0
    camera_markers: bool = True
    load_detector: str = "abstract"
    exact_free_flight: bool = False
    info_schema: str = "default"

    #: Largest number of robots the task supports (subclasses lower it).
    max_robots: ClassVar[int] = 16
    #: Whether the task reads ``load_detector`` (the cargo tasks that see a load).
    uses_load_detector: ClassVar[bool] = False

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("n_robots", "physics_hz", "control_hz", "tracker_hz", "k_neighbors", "render_width",
                  "render_height", "camera_width", "camera_height", "camera_hz"):
            v = getattr(self, f)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise ValueError(f"{name}.{f} must be an int, got {v!r}")
        check_range(f"{name}.n_robots", self.n_robots, 1, self.max_robots)
        check_range(f"{name}.physics_hz", self.physics_hz, 30, 100_000)
        check_range(f"{name}.control_hz", self.control_hz, 1, self.physics_hz)
        if self.physics_hz % self.control_hz:
            raise ValueError(f"{name}.control_hz={self.control_hz} must divide "
                             f"physics_hz={self.physics_hz}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"{name}.action_mode must be one of {ACTION_MODES}, "
                             f"got {self.action_mode!r}")
        check_positive(f"{name}.max_seconds", self.max_seconds)
        for f in ("position_noise", "attitude_noise", "velocity_noise", "rate_noise"):
            check_range(f"{name}.{f}", getattr(self, f), 0.0, 10.0)
        check_range(f"{name}.actuator_noise", self.actuator_noise, 0.0, 1.0)
        check_range(f"{name}.rotor_lag", self.rotor_lag, 0.0, 10.0)
        check_range(f"{name}.rotor_failure_probability", self.rotor_failure_probability, 0.0, 1.0)
        check_range(f"{name}.rotor_failure_value", self.rotor_failure_value, -1.0, 1.0)
        check_positive(f"{name}.setpoint_position_scale", self.setpoint_position_scale)
        check_range(f"{name}.setpoint_angle_scale", self.setpoint_angle_scale, 1e-6, math.pi)
        check_range(f"{name}.velocity_scale", self.velocity_scale, 1e-6, 10.0)
        check_range(f"{name}.rate_scale", self.rate_scale, 1e-6, 10.0)
        if self.tracker_hz and (self.tracker_hz < 0 or self.physics_hz % self.tracker_hz
                                or self.tracker_hz % self.control_hz):
            raise ValueError(f"{name}.tracker_hz={self.tracker_hz} must be 0 (physics rate) or "
                             f"divide physics_hz={self.physics_hz} and be a multiple of "
                             f"control_hz={self.control_hz}")
        check_range(f"{name}.safe_separation", self.safe_separation, 0.0, 10.0)
        check_range(f"{name}.wall_clearance", self.wall_clearance, 0.0, 1.0)
        check_range(f"{name}.k_neighbors", self.k_neighbors, 0, 15)
        check_range(f"{name}.energy_weight", self.energy_weight, 0.0, 1e3)
        check_range(f"{name}.render_width", self.render_width, 16, 4096)
        check_range(f"{name}.render_height", self.render_height, 16, 4096)
        if self.camera not in CAMERAS:
            raise ValueError(f"{name}.camera must be one of {CAMERAS}, got {self.camera!r}")
        check_range(f"{name}.camera_width", self.camera_width, 8, 1024)
        check_range(f"{name}.camera_height", self.camera_height, 8, 1024)
        check_range(f"{name}.camera_fov", self.camera_fov, 10.0, 170.0)
        if self.camera_hz < 0 or (self.camera_hz and self.control_hz % self.camera_hz):
            raise ValueError(f"{name}.camera_hz={self.camera_hz} must be 0 (every control step) "
                             f"or divide control_hz={self.control_hz}")
        if not isinstance(self.camera_markers, bool):
            raise ValueError(f"{name}.camera_markers must be a bool, got {self.camera_markers!r}")
        if not isinstance(self.load_detector, str) or not self.load_detector:
            raise ValueError(f"{name}.load_detector must be a detector name (e.g. 'abstract', "
                             f"'markers'), got {self.load_detector!r}")
        if self.load_detector != "abstract" and not self.uses_load_detector:
            raise ValueError(f"{name}.load_detector={self.load_detector!r}: this task has no "
                             "load detector; only 'abstract' is allowed")
        if self.info_schema not in INFO_SCHEMAS:
            raise ValueError(f"{name}.info_schema must be one of {INFO_SCHEMAS}, "
                             f"got {self.info_schema!r}")
        self.check()

    def check(self) -> None:
        """Task-specific validation (override; raise ``ValueError`` naming the field)."""

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> TaskConfig:
        """Build from keyword arguments; an unknown key raises naming the valid ones."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {unknown}; valid fields: {valid}")
        defaults = cls()
        for key, value in list(kwargs.items()):
            nested = getattr(defaults, key)
            if isinstance(value, dict) and is_dataclass(nested):  # detector={"camera_fov": ...}
                names = [f.name for f in fields(nested)]
                bad = sorted(set(value) - set(names))
                if bad:
                    raise ValueError(f"unknown {cls.__name__}.{key} field(s) {bad}; valid: {names}")
                kwargs[key] = replace(nested, **value)
        return cls(**kwargs)

    def robot_model(self) -> CobotModel:
        """The robots' model with this config's actuator noise and lag."""
        return CobotModel(rotor_time_constant=self.rotor_lag,
                          actuator_noise_std=self.actuator_noise)

    def world_config(self, seed: int, visuals: bool = True) -> WorldConfig:
        """World settings for one episode (``visuals``: bodies get visual shapes, for
        rendering and cameras)."""
        noise = SensorNoise(position=self.position_noise, attitude=self.attitude_noise,
                            linear_velocity=self.velocity_noise, angular_velocity=self.rate_noise)
        return WorldConfig(physics_hz=self.physics_hz, sensor_noise=noise, seed=seed,
                           exact_free_flight=self.exact_free_flight, visuals=visuals)

    def replace(self, **changes: Any) -> TaskConfig:
        """A validated copy with some fields changed."""
        return replace(self, **changes)


@dataclass
class Frame:
    """The world read once per control step (true and measured robot states).

    Attributes:
        time: Simulated time (s).
        robots: True robot states (agent order).
        measured: Robot state estimates (with the configured noise).
        loads: True load states (task order).
        contacts: ``Contact`` records accumulated over the control step.
        energy: Energy used by each robot over the step (J, rotor power proxy).
        robot_ids: World ids of the robots (agent order).
        load_ids: World ids of the loads.
    """

    time: float
    robots: RobotArrays
    measured: RobotArrays
    loads: list[Any]
    contacts: list[Any]
    energy: np.ndarray
    robot_ids: list[int]
    load_ids: list[int]


@dataclass
class Outcome:
    """What :meth:`Task.score_step` returns for one control step.

    Attributes:
        rewards: One reward per robot.
        costs: Per-robot cost components (name -> (n,) array), summed into ``cost``.
        success: The task is accomplished (-> terminated).
        failure: A reason string when the task failed (-> terminated).
        metrics: Episode-level numbers for ``info`` (JSON-ready floats).
        finished: Per-robot termination: ``(n,)`` bool, the robots that are done (for good:
            once set, a robot stays finished). The env terminates each on the step it
            first appears, removes it from ``agents`` and holds it at its pose from then
            on; None (the default): the robots finish together, with the episode.
    """

    rewards: np.ndarray
    costs: dict[str, np.ndarray]
    success: bool
    failure: str | None
    metrics: dict[str, float]
    finished: np.ndarray | None = None


class Task:
    """Base class of every task (override the methods marked *task*).

    Life cycle, driven by the environment adapters::

        task.reset(world, rng)          # spawn bodies, draw goals (task)
        obs = task.observe(frame)       # (n, layout.size) (task)
        outcome = task.score_step(world, frame)  # after each control step (task)
    """

    name: ClassVar[str] = "task"
    config_class: ClassVar[type[TaskConfig]] = TaskConfig
    #: The load detector of a cargo task (:mod:`cobot_envs.tasks.detectors`); None without.
    load_detector: Any = None
    #: The keys of ``Outcome.metrics``, every one (``info_schema="numeric"`` carries them, 0 at
    #: reset; ``tests/envs/test_info_schema.py`` checks each task's against its metrics).
    info_metrics: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: TaskConfig | None = None) -> None:
        config = config or self.config_class()
        if not isinstance(config, self.config_class):
            raise ValueError(f"{type(self).__name__} needs a {self.config_class.__name__}, "
                             f"got {type(config).__name__}")
        self.config = config
        #: Number of robots (``config.n_robots``; the config is frozen).
        self.n: int = config.n_robots
        #: Neighbours in each observation: ``min(k_neighbors, n - 1)``.
        self.k: int = min(config.k_neighbors, self.n - 1)
        self.model = config.robot_model()
        self.station = Station()
        self.walls = WallGeometry(self.station)
        self.layout = self.observation_layout()
        self.robot_ids: list[int] = []
        self.load_ids: list[int] = []
        self.safety = self._new_monitor()

    # ----------------------------------------------------------------- shared
    def agents(self) -> list[str]:
        """Agent names, ``robot_0 ...``."""
        return [f"robot_{i}" for i in range(self.n)]

    def _new_monitor(self) -> SafetyMonitor:
        c = self.config
        return SafetyMonitor(self.n, c.safe_separation, c.wall_clearance, self.model.radius)

    def begin_episode(self) -> None:
        """Reset the shared per-episode bookkeeping (called by :meth:`reset`)."""
        self.robot_ids, self.load_ids = [], []
        self.safety = self._new_monitor()

    def park_pose(self, i: int, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Where robot ``i`` is held after it finished alone (:attr:`Outcome.finished`):
        ``(position, quaternion)``; by default its estimated pose in ``frame``."""
        m = frame.measured
        return m.position[i].copy(), m.quaternion[i].copy()

    def needs_markers(self) -> bool:
        """Whether the task's load detector reads the loads' fiducial markers (then the env
        draws them at reset and hands them over with :meth:`attach_markers`)."""
        return bool(self.load_detector is not None and self.load_detector.needs_markers)

    def attach_markers(self, markers: MarkerVisuals | None) -> None:
        """The loads' marker quads of this episode (None: not drawn); called by the env after
        :meth:`reset`, before the first observation (handed to the load detector)."""
        if self.load_detector is not None:
            self.load_detector.attach_markers(markers)

    def safety_costs(self, frame: Frame) -> dict[str, np.ndarray]:
        """Fold a frame into the safety monitor; the per-robot cost components."""
        index = {wid: i for i, wid in enumerate(frame.robot_ids)} if frame.contacts else {}
        return self.safety.update(frame.robots, self.walls, frame.contacts, index, frame.energy)

    def time_left(self, frame: Frame) -> float:
        """Fraction of the episode time left at ``frame`` (the ``time_left`` block)."""
        return max(0.0, 1.0 - frame.time / self.config.max_seconds)

    def state_size(self) -> int:
        """Size of :meth:`global_state` (default: 13 per robot and per load)."""
        return 13 * (self.n + self.n_loads())

    def n_loads(self) -> int:
        """Loads in the scene (override when the task has loads)."""
        return 0

    def global_state(self, frame: Frame) -> np.ndarray:
        """True state of every robot then every load, [p, q, v, w_body] each."""
        r = frame.robots
        parts = [np.concatenate([r.position, r.quaternion, r.velocity, r.angular_velocity],
                                axis=1).reshape(-1)]
        parts += [s.as_vector() for s in frame.loads]
        return np.concatenate(parts) if parts else np.zeros(0)

    # ---------------------------------------------------------------- task API
    def observation_layout(self) -> ObsLayout:
        """Named observation blocks (*task*)."""
        raise NotImplementedError

    def reset(self, world: ZeroGWorld, rng: np.random.Generator) -> None:
        """Spawn robots (``self.robot_ids``) and loads (``self.load_ids``) (*task*)."""
        raise NotImplementedError

    def observe(self, frame: Frame) -> np.ndarray:
        """Observations of all robots, shape (n, layout.size) (*task*)."""
        raise NotImplementedError

    def score_step(self, world: ZeroGWorld, frame: Frame) -> Outcome:
        """Score the step; may act on the world (attach, detach) (*task*)."""
        raise NotImplementedError
