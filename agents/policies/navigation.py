"""Scripted navigation: a velocity field (goal attraction, robot and wall repulsion)
tracked by the PD + SO(3) tracker; decentralised, from each robot's observation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.policies.base import ScriptedPolicy, quat_apply_rotvec, saturate
from cobot_envs.geometry import cross
from cobot_envs.geometry.linalg import dot, vec_norm
from cobot_envs.robots.tracker import ReferenceSample


class NavigationPolicy(ScriptedPolicy):
    """Goal-seeking velocity field with reciprocal avoidance.

    Per robot: ``v = v_goal + v_robots + v_walls`` saturated at ``speed``;
    ``v_goal`` points at the route waypoint (``waypoint`` block: the hatch
    first when the goal is across it) with a linear slow-down inside
    ``slow_radius``; ``v_robots`` pushes away from neighbours closer than
    ``avoid_radius`` (with a sideways component so that head-on encounters
    pass right-handed instead of stalling); ``v_walls`` removes the velocity
    towards a wall whose gap (from the body's bounding sphere) is below
    ``wall_radius`` and pushes off very close ones. Close to the goal, with nobody near, the
    reference becomes the goal pose itself so the tracker settles on it.

    Args:
        env: The environment (slices and config only).
        speed: Cruise speed (m/s).
        avoid_radius: Neighbour distance below which robots repel (m).
    """

    def __init__(self, env: Any, speed: float = 0.3, avoid_radius: float = 1.1,
                 slow_radius: float = 0.6, wall_radius: float = 0.25, buffer: float = 0.1) -> None:
        super().__init__(env)
        self.speed = speed
        self.avoid_radius = avoid_radius
        self.slow_radius = slow_radius
        self.wall_radius = wall_radius
        self.safe = self.config.safe_separation
        self.buffer = buffer
        # the cylinder's rim corner, not its radius, bounds the body
        self.bound = math.hypot(self.model.radius, self.model.body_height / 2)

    def velocity_field(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        """Desired velocity and whether a neighbour is within the avoidance radius."""
        way = self.get(obs, "waypoint")
        goal = self.get(obs, "goal_position")
        d = vec_norm(way)
        crossing = vec_norm(goal - way) > 1e-6
        v = way / d * self.speed * (1.0 if crossing else min(1.0, d / self.slow_radius)) \
            if d > 1e-9 else np.zeros(3)
        crowded = False
        nb = self.get(obs, "neighbors").reshape(-1, 7)
        for rel, rel_v, valid in zip(nb[:, :3], nb[:, 3:6], nb[:, 6], strict=True):
            if valid < 0.5:
                continue
            r = vec_norm(rel)
            if r >= self.avoid_radius or r < 1e-6:
                continue
            n = rel / r
            closing = -dot(rel_v, n)
            # neighbours parked farther than safe + buffer do not repel (goals are apart)
            if closing < 0.02 and r > self.safe + self.buffer:
                continue
            crowded = True
            strength = 1.5 * self.speed * (self.avoid_radius - r) / (self.avoid_radius - self.safe)
            v = v - n * strength
            side = cross(n, [0.0, 0.0, 1.0])
            if vec_norm(side) < 0.3:
                side = cross(n, [0.0, 1.0, 0.0])
            v = v + side / vec_norm(side) * 0.5 * strength * (1.0 if closing > -0.05 else 0.3)
        wall = self.get(obs, "wall")
        gap = float(wall[3]) - self.bound
        norm = vec_norm(wall[:3])
        if gap < self.wall_radius and norm > 1e-9:
            d = wall[:3] / norm
            toward = dot(v, d)
            if toward > 0.0:  # slow the approach to the wall down to nothing at contact
                v = v - d * toward * min(1.0, 1.0 - gap / self.wall_radius)
            if gap < 0.3 * self.wall_radius:  # and push off when very close
                v = v - d * self.speed * (1.0 - gap / (0.3 * self.wall_radius))
        return saturate(v, self.speed), crowded

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """One robot's action."""
        st = self.own_state(obs)
        q_goal = quat_apply_rotvec(st.quaternion, self.get(obs, "goal_attitude"))
        goal = self.get(obs, "goal_position")
        v, crowded = self.velocity_field(obs)
        way = self.get(obs, "waypoint")
        at_route_end = vec_norm(goal - way) < 1e-6
        if at_route_end and not crowded and vec_norm(goal) < 0.25:
            ref = ReferenceSample(tuple((st.position + goal).tolist()),
                                  quaternion=tuple(q_goal.tolist()))
        else:
            ref = ReferenceSample(tuple(st.position.tolist()), tuple(v.tolist()),
                                  quaternion=tuple(q_goal.tolist()))
        return self.track(st, ref)
