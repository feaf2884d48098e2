"""Visual servoing: the scripted approach with the camera kept on the tracked load.

:class:`ServoApproachPolicy` is :class:`agents.policies.approach.ApproachPolicy` (the
paper's three-phase guidance on the observed load) whose attitude reference is turned,
about the gripper point, so the camera axis (the gripper axis, body -Y) points at the
estimated load centre (:func:`point_camera`). Far from the load the pointing has full
weight; it fades out between ``far`` and ``near`` metres, where the guidance's own
attitude (gripper axis along the grasp face's inward normal) takes over: on the face
normal the two agree, off it the pointing keeps the load in view while the guidance
brings the robot onto the normal.

Under tumble the guidance's reference (the D1 / D2 point and the facing attitude, both
fixed to the grasp face) turns with the load, but eq. 11's reference velocity holds only
the grasp point's own velocity and no rate: the robot lags behind the turning face by a
few centimetres, about the match tolerance, and may never leave MATCH.
:meth:`ServoApproachPolicy.track` adds the rigid-body feed-forward of the estimated load
rate (:func:`turning_with`): the reference's velocity gains ``w x (x_d - x_g)``, its rate
and angular acceleration are the load's. The phase tolerances (match velocity, grasp
relative speed) are judged the same way, in the frame turning with the load
(:class:`TurningFaceGuidance`): against eq. 11's reference a robot that turns with the
load has a velocity error of ``w |x_d - x_g|``, above the 0.02 m/s match tolerance from
a tumble of 1.8 deg/s at D1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from agents.control.approach_guidance import ApproachStatus
from agents.policies.approach import ApproachPolicy, FaceGuidance
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import ReferenceSample


def point_camera(ref: ReferenceSample, model: CobotModel, target: np.ndarray,
                 weight: float = 1.0) -> ReferenceSample:
    """``ref`` turned about its gripper point so the camera axis points at ``target``.

    Args:
        ref: Tracker reference (body-centre position, attitude).
        model: The robot (gripper point and axis, body frame).
        target: World point to look at (m).
        weight: Fraction of the rotation applied (0: ``ref`` unchanged, 1: pointing).
    """
    if weight <= 0.0:
        return ref
    r_d = Rotation.from_quat(ref.quaternion)
    grip = np.asarray(model.gripper_point, dtype=float)
    eye = np.asarray(ref.position) + r_d.apply(grip)
    axis = r_d.apply(np.asarray(model.gripper_axis, dtype=float))
    look = np.asarray(target, dtype=float) - eye
    dist = float(np.linalg.norm(look))
    if dist < 1e-6:
        return ref
    look /= dist
    turn = np.cross(axis, look)
    s, c = float(np.linalg.norm(turn)), float(axis @ look)
    if s < 1e-9:
        return ref
    rot = Rotation.from_rotvec(turn / s * np.arctan2(s, c) * min(weight, 1.0)) * r_d
    position = eye - rot.apply(grip)
    return ReferenceSample(tuple(position.tolist()), ref.velocity, ref.acceleration,
                           tuple(rot.as_quat().tolist()), ref.angular_velocity,
                           ref.angular_acceleration)


def turning_with(ref: ReferenceSample, load: BodyState, grasp_point: np.ndarray) -> ReferenceSample:
    """``ref`` (whose velocity is the load's grasp point's) made to turn with ``load``: velocity
    plus ``w x (x_d - x_g)``, acceleration plus ``w x (w x (x_d - x_g))`` and the rate ``w``
    (body frame of ``ref``), ``w`` the load's world-frame angular velocity.

    Args:
        ref: Guidance reference (body centre, attitude).
        load: Load state (box frame rate).
        grasp_point: The grasp point (world, m).
    """
    w = load.rotation @ np.asarray(load.angular_velocity, dtype=float)
    arm = np.asarray(ref.position) - np.asarray(grasp_point, dtype=float)
    wr = np.cross(w, arm)
    r_d = Rotation.from_quat(ref.quaternion)
    return ReferenceSample(ref.position, tuple((np.asarray(ref.velocity) + wr).tolist()),
                           tuple((np.asarray(ref.acceleration) + np.cross(w, wr)).tolist()),
                           ref.quaternion, tuple(r_d.inv().apply(w).tolist()),
                           ref.angular_acceleration)


class TurningFaceGuidance(FaceGuidance):
    """:class:`FaceGuidance` whose tolerances read the robot's motion relative to the
    rigid motion of the load (see the module doc); the reference is unchanged."""

    def update(self, t: float, robot: BodyState, obj: BodyState) -> ApproachStatus:
        """:meth:`FaceGuidance.update` on the robot's twist minus the load's rotation about
        the grasp point (velocity ``v - w x (p - x_g)``, body rate ``w_r - R^T w``)."""
        w = obj.rotation @ np.asarray(obj.angular_velocity, dtype=float)
        x_g = obj.position + obj.rotation @ self.grasp_point
        rel = BodyState(robot.position, robot.quaternion,
                        robot.linear_velocity - np.cross(w, robot.position - x_g),
                        robot.angular_velocity - robot.rotation.T @ w)
        return super().update(t, rel, obj)


class ServoApproachPolicy(ApproachPolicy):
    """The scripted approach with the camera pointed at the estimated load (see module doc).

    Args:
        env: The environment.
        near, far: Distance gripper point to load centre (m) between which the pointing
            fades in (none at ``near``, full at ``far``).
        feedforward: Turn the reference with the estimated load rate (:func:`turning_with`)
            and judge the tolerances in the turning frame (:class:`TurningFaceGuidance`).
        **kwargs: :class:`ApproachPolicy` arguments.
    """

    def __init__(self, env: Any, near: float = 0.5, far: float = 1.0, feedforward: bool = True,
                 **kwargs: Any) -> None:
        super().__init__(env, **kwargs)
        self.feedforward = feedforward
        if feedforward:
            self.guidance_class = TurningFaceGuidance
        if not 0 <= near < far:
            raise ValueError(f"ServoApproachPolicy needs 0 <= near < far, got {near}, {far}")
        self.near, self.far = near, far
        self._target: np.ndarray | None = None
        self._estimate: tuple[BodyState, np.ndarray, np.ndarray] | None = None

    def load_estimate(self, obs: np.ndarray, own: BodyState, mem: dict[str, Any]
                      ) -> tuple[BodyState, np.ndarray, np.ndarray] | None:
        """The parent's estimate; its load centre is kept for :meth:`track`."""
        est = super().load_estimate(obs, own, mem)
        self._target = None if est is None else est[0].position
        self._estimate = est
        return est

    def track(self, state: BodyState, ref: ReferenceSample) -> np.ndarray:
        """Track ``ref`` (turned with the load, :func:`turning_with`) with the camera turned
        towards the load."""
        if self.feedforward and self._estimate is not None:
            load, p_box, _ = self._estimate
            ref = turning_with(ref, load, load.position + load.rotation @ p_box)
        if self._target is not None:
            eye = state.position + state.rotation @ np.asarray(self.model.gripper_point)
            dist = float(np.linalg.norm(self._target - eye))
            weight = float(np.clip((dist - self.near) / (self.far - self.near), 0.0, 1.0))
            ref = point_camera(ref, self.model, self._target, weight)
        return super().track(state, ref)
