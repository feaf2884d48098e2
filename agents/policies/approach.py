"""Scripted approach and grasp: section 5's three-phase guidance on the detector's output.

The guidance is :class:`agents.control.approach_guidance.ApproachGuidance` with one
change (:class:`FaceGuidance`): a cargo box is grasped on a face, so the
approach direction ``u_hat`` is the grasp face's outward normal (from the
detector) instead of eq. 11's line of sight orthogonal to the drift. The
load's world state is rebuilt from the robot's own state estimate and the
detector's relative blocks; while the load is out of view the last estimate
is propagated at constant velocity (the camera keeps pointing at it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.control.approach_guidance import ApproachConfig, ApproachGuidance
from agents.policies.base import ScriptedPolicy, env_info, matrix_log
from cobot_envs.geometry import cross
from cobot_envs.geometry.linalg import dot, matmul, matvec, vec_norm
from cobot_envs.robots.state import BodyState


class FaceGuidance(ApproachGuidance):
    """Eq. 11 guidance approaching along a given face normal (set ``normal`` before update)."""

    normal: np.ndarray = np.array([0.0, 1.0, 0.0])

    def axes(self, robot: BodyState, x_g: np.ndarray, v_obj: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """``u_hat`` = face normal; ``v_hat`` = the robot's X axis made orthogonal to it."""
        u_hat = self.normal / vec_norm(self.normal)
        rot = robot.rotation
        for axis in (rot[:, 0], rot[:, 2]):
            v = axis - dot(axis, u_hat) * u_hat
            n = vec_norm(v)
            if n > 1e-3:
                return v / n, u_hat
        return np.array([1.0, 0.0, 0.0]), u_hat


class ApproachPolicy(ScriptedPolicy):
    """Match at D1, close at constant rate to D2 and hold (the env scores D2).

    Attributes:
        guidance_class: The guidance built per grasp point (a :class:`FaceGuidance`).

    Args:
        env: The environment (slices and config only).
        guidance: Approach settings (distances, rates, tolerances).
        gains: Load filter gains per detection (position, velocity, attitude, rate).
    """

    guidance_class: type[FaceGuidance] = FaceGuidance

    def __init__(self, env: Any, guidance: ApproachConfig | None = None,
                 gains: tuple[float, float, float, float] = (0.2, 0.1, 0.2, 0.05)) -> None:
        super().__init__(env)
        self.gains = gains
        d2 = float(getattr(self.config, "d2", 0.1))
        self.guidance_config = guidance or ApproachConfig(
            d1=0.4, d2=d2, approach_speed=0.04, match_hold=1.0, match_position_tol=0.03,
            match_velocity_tol=0.02, match_attitude_tol=math.radians(5.0))

    def load_estimate(self, obs: np.ndarray, own: BodyState, mem: dict[str, Any]
                      ) -> tuple[BodyState, np.ndarray, np.ndarray] | None:
        """Filtered load state (world), grasp point (box frame) and face normal (world).

        A constant-velocity predictor corrected by each detection with fixed gains
        (``gains``: position, velocity, attitude, rate): the detector's noise would
        otherwise keep the guidance's match tolerances from holding. Returns None
        until the load has been seen once.
        """
        from scipy.spatial.transform import Rotation

        f = mem.get("filter")
        if f is not None:  # predict
            f["p"] = f["p"] + f["v"] * self.dt
            f["R"] = matmul(Rotation.from_rotvec(f["w"] * self.dt).as_matrix(), f["R"])
        if self.get(obs, "detected")[0] > 0.5:
            rot = own.rotation
            att = self.get(obs, "load_attitude_body")
            rel_r = np.column_stack([att[:3], att[3:], cross(att[:3], att[3:])])
            rel_p = self.get(obs, "load_position_body")
            meas = {"p": own.position + matvec(rot, rel_p), "R": matmul(rot, rel_r),
                    "v": own.linear_velocity + matvec(rot, self.get(obs, "load_velocity_body")),
                    "w": matvec(rot, self.get(obs, "load_angular_velocity_body")),
                    "p_box": matvec(rel_r.T, self.get(obs, "grasp_point") + self.model.gripper_point
                                    - rel_p),
                    "n_box": matvec(rel_r.T, self.get(obs, "grasp_normal"))}
            if f is None:
                f = mem["filter"] = meas
            else:
                kp, kv, kr, kw = self.gains
                f["p"] = f["p"] + kp * (meas["p"] - f["p"])
                f["v"] = f["v"] + kv * (meas["v"] - f["v"])
                corr = matrix_log(matmul(f["R"].T, meas["R"]))
                f["R"] = matmul(f["R"], Rotation.from_rotvec(kr * corr).as_matrix())
                f["w"] = f["w"] + kw * (meas["w"] - f["w"])
                f["p_box"] = f["p_box"] + kp * (meas["p_box"] - f["p_box"])
                f["n_box"] = f["n_box"] + kp * (meas["n_box"] - f["n_box"])
        if f is None:
            return None
        from cobot_envs.geometry import matrix_to_quaternion_floats

        load = BodyState(f["p"], np.array(matrix_to_quaternion_floats(f["R"])), f["v"],
                         matvec(f["R"].T, f["w"]))
        return load, f["p_box"], matvec(f["R"], f["n_box"] / vec_norm(f["n_box"]))

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """One robot's action."""
        mem = self.memory.setdefault(key, {"t": 0.0})
        own = self.own_state(obs)
        est = self.load_estimate(obs, own, mem)
        if est is None:  # never seen: hold still
            return self.wrench_action(np.zeros(6)) if self.mode != "setpoint" else np.zeros(6)
        load, p_box, normal = est
        guide = mem.get("guide")
        if guide is None or vec_norm(guide.grasp_point - p_box) > 0.05:
            guide = self.guidance_class(self.model, self.guidance_config, p_box)
            mem["guide"] = guide
        guide.normal = normal
        status = guide.update(mem["t"], own, load)
        mem["status"] = status
        mem["t"] += self.dt
        return self.track(own, status.reference)


def grasp_policy(env: Any, policy: type[ApproachPolicy] | None = None, **kwargs: Any) -> ApproachPolicy:
    """Grasp: from D2, close in at a slow constant rate until the env's gripper attaches
    (the same guidance with D1 = the start standoff and D2 just short of contact).

    Args:
        env: The environment.
        policy: The :class:`ApproachPolicy` (sub)class to build (default ApproachPolicy).
        **kwargs: Its further arguments.
    """
    _, config = env_info(env)
    start = float(getattr(config, "d2", 0.1))
    return (policy or ApproachPolicy)(env, guidance=ApproachConfig(
        d1=start, d2=0.005, approach_speed=0.02, approach_accel=0.02, match_hold=0.3,
        match_position_tol=0.02, match_velocity_tol=0.02, match_attitude_tol=math.radians(4.0)),
        **kwargs)
