"""Scripted unload: the other scripted behaviours switched by the observed phase.

* ``parked``, ``approach``, ``retreat``: the navigation velocity field
  (:class:`~agents.policies.navigation.NavigationPolicy`) towards the goal
  pose, through ``robot_waypoint`` (hatch-aware, holds when not granted).
* ``grasp``: a slow (3 cm/s) straight move onto the contact pose; the env's
  gripper closes within its tolerances.
* ``carry``, ``place``: the load PD (:class:`~agents.policies.transport.LoadController`)
  to the plan point in ``load_waypoint`` / ``load_waypoint_attitude``, slower
  for the final slot point, the carrier applying its decentralised share.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.policies.base import ScriptedPolicy, quat_apply_rotvec, saturate
from agents.policies.navigation import NavigationPolicy
from agents.policies.transport import LoadController, formation_guess
from cobot_envs.geometry.linalg import matvec, vec_norm
from cobot_envs.robots.tracker import ReferenceSample

PHASES = ("parked", "approach", "grasp", "carry", "place", "retreat")


class UnloadPolicy(ScriptedPolicy):
    """Phase-switched mission policy (decentralised, one robot per load).

    Args:
        env: The environment (slices and config only).
        carry_speed: Load speed between plan points (m/s).
        place_speed: Load speed towards the slot (m/s).
        grasp_speed: Closing speed of the final grasp move (m/s).
    """

    modes = ("wrench", "rotor")

    def __init__(self, env: Any, carry_speed: float = 0.15, place_speed: float = 0.06,
                 grasp_speed: float = 0.03) -> None:
        super().__init__(env)
        self.nav = NavigationPolicy(env)
        self.nav.slices = {**self.slices, "waypoint": self.slices["robot_waypoint"]}
        self.controller = LoadController(self, speed=carry_speed)
        self.place_speed = place_speed
        self.grasp_speed = grasp_speed

    def phase(self, obs: np.ndarray) -> str:
        """The observed phase name."""
        return PHASES[int(np.argmax(self.get(obs, "phase")))]

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """One robot's action for its phase."""
        phase = self.phase(obs)
        if phase in ("parked", "approach", "retreat"):
            return self.nav.act(obs, key)
        st = self.own_state(obs)
        if phase == "grasp":  # closing speed tapering from 2x to 1/2 x grasp_speed
            g = self.tracker.gains
            goal = self.get(obs, "goal_position")
            speed = min(2.0 * self.grasp_speed, max(0.5 * self.grasp_speed,
                                                    0.3 * vec_norm(goal)))
            step = saturate(goal, speed * g.k_v / g.k_x)
            q = quat_apply_rotvec(st.quaternion, self.get(obs, "goal_attitude"))
            return self.track(st, ReferenceSample(tuple((st.position + step).tolist()),
                                                  quaternion=tuple(q.tolist())))
        n = max(1, int(round(float(self.get(obs, "attached_count")[0]))))
        own = self.get(obs, "grasp_offset")
        _, rot_l, _, _ = self.controller.load_frame(obs)
        final = self.get(obs, "load_waypoint_final")[0] > 0.5
        w = self.controller.pd_wrench(obs, formation_guess(own, n),
                                      -self.get(obs, "load_waypoint"), np.zeros(3),
                                      matvec(rot_l, self.get(obs, "load_waypoint_attitude")),
                                      speed=self.place_speed if final else None)
        return self.wrench_action(self.controller.share(obs, w, n))
