"""The three-phase approach and grasp flown in the pybullet world: the paper's Fig. 6
scenario, seeded random scenarios (drifting and tumbling objects) and the grasp study.

The guidance itself (eq. 11) is :class:`agents.control.approach_guidance.ApproachGuidance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agents.control.approach_guidance import ApproachConfig, ApproachGuidance, Phase
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.tracker import PoseTracker, TrackerGains
from cobot_envs.validation import check_positive, check_range
from cobot_envs.world.sensors import SensorNoise

#: The paper's small free-flying object: a 10 cm, 1 kg cube (grasped at its centre).
SMALL_OBJECT = LoadSpec(size=(0.1, 0.1, 0.1), mass=1.0, name="small_cube")


@dataclass(frozen=True)
class ApproachScenario:
    """One approach-and-grasp run in the pybullet world (no station: open space).

    Attributes:
        object_position: Object box centre at t = 0 (m).
        object_velocity: Object drift velocity (m/s); the paper: 0.03 m/s along Y.
        object_quaternion: Object attitude (x, y, z, w).
        object_angular_velocity: Object body rate (rad/s), for tumbling.
        robot_position, robot_quaternion: Robot pose at t = 0 (at rest).
        grasp_point: Grasp point on the object, box frame (m).
        spec: Object mass properties and size.
        max_time: Give up after this many seconds without a grasp.
        post_grasp: Time simulated after the grasp, rotors off (s).
        control_hz: Control rate (must divide physics_hz).
        physics_hz: World physics rate.
    """

    object_position: tuple[float, float, float] = (1.0, 0.0, 0.0)
    object_velocity: tuple[float, float, float] = (0.0, 0.03, 0.0)
    object_quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    object_angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    robot_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    robot_quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    grasp_point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spec: LoadSpec = field(default_factory=lambda: SMALL_OBJECT)
    max_time: float = 90.0
    post_grasp: float = 3.0
    control_hz: int = 60
    physics_hz: int = 240

    def __post_init__(self) -> None:
        check_positive("ApproachScenario.max_time", self.max_time)
        check_range("ApproachScenario.post_grasp", self.post_grasp, 0.0, 1e4)
        if self.physics_hz % self.control_hz:
            raise ValueError(f"ApproachScenario.control_hz={self.control_hz} must divide "
                             f"physics_hz={self.physics_hz}")


@dataclass
class ApproachResult:
    """Time series and outcome of :func:`run_approach`.

    Attributes:
        t, distance, phase, standoff: Per control step (s, m, Phase value, m).
        grasp_time: Time of the attach (s) or None.
        phase_start: Start time of each phase reached (name -> s).
        max_impulse_before_grasp: Largest robot-object contact impulse in one
            control step before the grasp (N s).
        contact_steps_before_grasp: Control steps with a robot-object contact.
        success: Grasped, and no contact above the safe threshold before it.
        u_max: Largest |u_i| commanded.
        saturation_fraction: Fraction of steps the allocation saturated.
        grasp_conditions: True distance and the (measured) relative speed,
            attitude and position errors at the grasp.
        attach_refused: Grasp attempts the world refused (gap too large; noisy runs).
    """

    t: list[float]
    distance: list[float]
    phase: list[int]
    standoff: list[float]
    grasp_time: float | None
    phase_start: dict[str, float]
    max_impulse_before_grasp: float
    contact_steps_before_grasp: int
    success: bool
    u_max: float
    saturation_fraction: float
    grasp_conditions: dict[str, float]
    attach_refused: int = 0

    def to_json(self) -> dict[str, object]:
        """JSON-ready dict (the Fig. 6 data)."""
        return dict(self.__dict__)


def run_approach(scenario: ApproachScenario | None = None, *, model: CobotModel | None = None,
                 gains: TrackerGains | None = None, config: ApproachConfig | None = None,
                 noise: SensorNoise | None = None, seed: int = 0) -> ApproachResult:
    """Fly one approach-and-grasp in :class:`ZeroGWorld` and attach on ``ready``.

    Args:
        scenario: Initial conditions and rates (default: the paper's Fig. 6 case).
        model: Robot model (default CobotModel()).
        gains: Tracker gains.
        config: Approach distances, rates and tolerances.
        noise: If given, guidance and tracker see ``world.measure`` (this noise on
            robot and object states) instead of the true states. Unfiltered: the
            grasp tolerances assume an estimate better than the tolerances.
        seed: World seed (noise generator).
    """
    from cobot_envs.world.sim import WorldConfig, ZeroGWorld

    sc = scenario or ApproachScenario()
    model = model or CobotModel()
    cfg = config or ApproachConfig()
    tracker = PoseTracker(model, gains)
    guidance = ApproachGuidance(model, cfg, sc.grasp_point)
    sub = sc.physics_hz // sc.control_hz
    ts, ds, ph, so = [], [], [], []
    grasp_time: float | None = None
    max_imp, contact_steps, u_max, attach_refused = 0.0, 0, 0.0, 0
    cond: dict[str, float] = {}
    wcfg = WorldConfig(physics_hz=sc.physics_hz, with_station=False, seed=seed,
                       sensor_noise=noise or SensorNoise())
    with ZeroGWorld(wcfg) as world:
        read = world.measure if noise is not None else world.body_state
        rid = world.add_robot(model, sc.robot_position, sc.robot_quaternion)
        lid = world.add_load(sc.spec, sc.object_position, sc.object_quaternion,
                             sc.object_velocity, sc.object_angular_velocity)
        n_max = int(round(sc.max_time * sc.control_hz))
        n_post = int(round(sc.post_grasp * sc.control_hz))
        k, end = 0, n_max
        g_b = np.asarray(model.gripper_point)
        while k <= end:
            t = k / sc.control_hz
            true_r, true_o = world.body_state(rid), world.body_state(lid)
            robot, obj = (read(rid), read(lid)) if noise is not None else (true_r, true_o)
            # logged distance: always the true one
            dist = float(np.linalg.norm(true_r.position + true_r.rotation @ g_b
                                        - guidance.object_point(true_o)[0]))
            u = np.zeros(6)
            if grasp_time is None:
                st = guidance.update(t, robot, obj)
                attached = False
                if st.ready:
                    # gap check with a margin over the tolerance (D2 is "within reach")
                    try:
                        world.attach(rid, lid, load_point=sc.grasp_point,
                                     max_gap=cfg.d2 + 2 * cfg.grasp_position_tol)
                        attached = True
                    except ValueError:  # only with noisy estimates: keep trying
                        attach_refused += 1
                if attached:
                    guidance.mark_grasped(t)
                    grasp_time = t
                    cond = {"distance": dist, "relative_speed": st.relative_speed,
                            "attitude_error_deg": math.degrees(st.attitude_error),
                            "position_error": st.position_error}
                    end = k + n_post
                else:
                    u = tracker.step(robot, st.reference).u
                phase, standoff = int(guidance.phase), st.standoff
            else:
                phase, standoff = int(Phase.DONE), cfg.d2
            ts.append(t)
            ds.append(dist)
            ph.append(phase)
            so.append(standoff)
            u_max = max(u_max, float(np.max(np.abs(u))))
            if k == end:
                break
            world.set_rotor_commands(rid, u)
            world.step(sub)
            if grasp_time is None:
                imp = sum(c.impulse for c in world.contacts() if c.kind == "robot-load")
                if imp > 0.0:
                    contact_steps += 1
                    max_imp = max(max_imp, imp)
            k += 1
    success = grasp_time is not None and max_imp <= cfg.safe_contact_impulse
    return ApproachResult(ts, ds, ph, so, grasp_time,
                          {p.name: v for p, v in guidance.phase_start.items()}, max_imp,
                          contact_steps, success, u_max, tracker.saturation_fraction, cond,
                          attach_refused)


def random_scenario(rng: np.random.Generator, *, max_speed: float = 0.1,
                    distance: tuple[float, float] = (1.0, 3.0),
                    max_tumble: float = math.radians(5.0)) -> ApproachScenario:
    """Robot at the origin at rest; object 1-3 m away in a random direction, drifting
    in a random direction at up to ``max_speed`` and tumbling at up to ``max_tumble``."""
    def unit() -> np.ndarray:
        v = rng.normal(size=3)
        return v / np.linalg.norm(v)

    pos = unit() * rng.uniform(*distance)
    vel = unit() * rng.uniform(0.0, max_speed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w = unit() * rng.uniform(0.0, max_tumble)
    rq = rng.normal(size=4)
    rq /= np.linalg.norm(rq)
    return ApproachScenario(object_position=tuple(pos.tolist()),
                            object_velocity=tuple(vel.tolist()),
                            object_quaternion=tuple(q.tolist()),
                            object_angular_velocity=tuple(w.tolist()),
                            robot_quaternion=tuple(rq.tolist()))


def grasp_study(n: int = 100, seed: int = 0, **scenario_kwargs: float) -> dict[str, object]:
    """Success rate of :func:`run_approach` over ``n`` seeded :func:`random_scenario` draws.

    Returns:
        ``{"n", "success_rate", "grasped", "max_impulse_before_grasp", "grasp_time_median",
        "grasp_time_max", "failures": [...], "cases": [...]}``.
    """
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        sc = random_scenario(rng, **scenario_kwargs)
        res = run_approach(sc)
        cases.append({"case": i, "success": res.success, "grasp_time": res.grasp_time,
                      "max_impulse": res.max_impulse_before_grasp,
                      "speed": float(np.linalg.norm(sc.object_velocity)),
                      "distance0": float(np.linalg.norm(sc.object_position)),
                      "u_max": res.u_max, **{f"grasp_{k}": v
                                             for k, v in res.grasp_conditions.items()}})
    times = [c["grasp_time"] for c in cases if c["grasp_time"] is not None]
    return {"n": n, "seed": seed,
            "success_rate": float(np.mean([c["success"] for c in cases])),
            "grasped": len(times),
            "max_impulse_before_grasp": float(max(c["max_impulse"] for c in cases)),
            "grasp_time_median": float(np.median(times)) if times else None,
            "grasp_time_max": float(max(times)) if times else None,
            "u_max": float(max(c["u_max"] for c in cases)),
            "failures": [c for c in cases if not c["success"]], "cases": cases}
