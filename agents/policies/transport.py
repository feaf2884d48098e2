"""Scripted transport: one wrench on the load, shared out across the attached robots.

:class:`LoadController` turns the carried-load observation into the wrench
the whole rigid assembly needs (about the box centre, world frame): along the
module axis while the route crosses the hatch, then a saturated PD to the
target pose, with the attitude held module-aligned in the corridor. The
load's mass properties are unknown: the controller uses a packing-density
prior on the visible box (about 290 kg/m^3, the CTB presets) plus the robots,
so the true mass is within about -40 %/+10 % of its guess and the PD stays
well damped.

Two ways to share that wrench:

* :class:`CentralisedTransportPolicy` (one planner sees every robot's
  observation): the weighted minimum-norm split ``a = G^+ W`` over all the
  robots' normalised body wrenches, which uses force couples for torque.
* :class:`DecentralisedTransportPolicy` (each robot alone): every robot
  computes the same ``W`` from its own observation and applies ``F / n`` and
  ``M / n - r_i x F / n`` (its own lever ``r_i`` from ``grasp_offset``,
  ``n`` from ``attached_count``); the shares sum exactly to ``W``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.policies.base import ScriptedPolicy, matrix_log, saturate, vector_of
from cobot_envs.geometry import cross
from cobot_envs.geometry.linalg import dot, matmul, matvec, min_norm_solve, vec_norm
from cobot_envs.loads import box_inertia
from cobot_envs.robots.cobot import skew

#: Prior packing density of cargo bags (kg/m^3), from the CTB presets.
CTB_DENSITY = 290.0


class LoadController:
    """Wrench on the carried load from one robot's observation (see module doc).

    Args:
        policy: The scripted policy (observation slices, robot model).
        speed: Cruise speed of the load (m/s).
        position_hz, attitude_rad_s: Natural frequencies of the two loops.
    """

    def __init__(self, policy: ScriptedPolicy, speed: float = 0.15, position_w: float = 0.6,
                 attitude_w: float = 1.0) -> None:
        self.p = policy
        self.speed = speed
        self.kx, self.kv = position_w**2, 2.0 * position_w
        self.kr, self.kw = attitude_w**2, 2.0 * attitude_w

    def load_frame(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Load position, rotation (world <- box), velocity and rate (world)."""
        att = self.p.get(obs, "load_attitude")
        rot = np.column_stack([att[:3], att[3:], cross(att[:3], att[3:])])
        return (self.p.get(obs, "load_position"), rot, self.p.get(obs, "load_velocity"),
                self.p.get(obs, "load_angular_velocity"))

    def mass_properties(self, obs: np.ndarray, offsets_box: list[np.ndarray]
                        ) -> tuple[float, np.ndarray]:
        """Guessed assembly mass and inertia about the box centre, box frame."""
        size = self.p.get(obs, "load_size")
        m_load = CTB_DENSITY * float(np.prod(size))
        model = self.p.model
        inertia = box_inertia(size, m_load)
        for r in offsets_box:
            inertia = inertia + model.inertia_matrix + model.mass * (dot(r, r) * np.eye(3)
                                                                     - np.outer(r, r))
        return m_load + model.mass * len(offsets_box), inertia

    def wrench(self, obs: np.ndarray, offsets_box: list[np.ndarray]) -> np.ndarray:
        """Desired [F; M] on the assembly about the box centre, world frame (transport /
        placement blocks: ``waypoint``, ``target_position``, ``target_attitude``)."""
        pos, rot, _, _ = self.load_frame(obs)
        way = self.p.get(obs, "waypoint")
        target = self.p.get(obs, "target_position")
        if vec_norm(target - way) > 1e-6:  # crossing: follow the module axis
            e = np.array([0.0, pos[1], pos[2]])
            v_d = np.array([np.sign(way[0]) * min(self.speed, abs(way[0]) * 0.5 + 0.05), 0.0, 0.0])
            return self.pd_wrench(obs, offsets_box, e, v_d, -matrix_log(rot))
        return self.pd_wrench(obs, offsets_box, -target, np.zeros(3),
                              matvec(rot, self.p.get(obs, "target_attitude")))

    def pd_wrench(self, obs: np.ndarray, offsets_box: list[np.ndarray], e: np.ndarray,
                  v_d: np.ndarray, rv_world: np.ndarray, speed: float | None = None
                  ) -> np.ndarray:
        """Saturated PD: position error ``e`` (load minus reference), velocity reference
        ``v_d``, attitude error rotation vector ``rv_world`` (to the reference)."""
        _, rot, vel, rate = self.load_frame(obs)
        mass, inertia_box = self.mass_properties(obs, offsets_box)
        demand = saturate(self.kx / self.kv * e, self.speed if speed is None else speed)
        acc = -self.kv * (vel - v_d + demand)
        inertia = matmul(matmul(rot, inertia_box), rot.T)
        alpha = self.kr * rv_world - self.kw * rate
        torque = matvec(inertia, alpha) + cross(rate, matvec(inertia, rate))
        return np.concatenate([mass * acc, torque])

    def share(self, obs: np.ndarray, wrench: np.ndarray, n: int) -> np.ndarray:
        """This robot's decentralised share of ``wrench``: body [f; m] (see module doc)."""
        own = self.p.get(obs, "grasp_offset")
        _, rot_l, _, _ = self.load_frame(obs)
        f = wrench[:3] / n
        m = wrench[3:] / n - cross(matvec(rot_l, own), f)
        rt = self.p.own_state(obs).rotation.T
        return np.concatenate([matvec(rt, f), matvec(rt, m)])

    @staticmethod
    def grasp_matrix(obs_rot: np.ndarray, offset_world: np.ndarray) -> np.ndarray:
        """Map of a robot's body wrench to the assembly wrench about the box centre."""
        g = np.zeros((6, 6))
        g[:3, :3] = obs_rot
        g[3:, 3:] = obs_rot
        g[3:, :3] = matmul(skew(offset_world), obs_rot)
        return g


class DecentralisedTransportPolicy(ScriptedPolicy):
    """Each robot applies its share of the load wrench from its own observation only."""

    modes = ("wrench", "rotor")

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.controller = LoadController(self)

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """One robot's share ``F / n``, ``M / n - r_i x F / n`` in its body frame."""
        n = max(1, int(round(float(self.get(obs, "attached_count")[0]))))
        own = self.get(obs, "grasp_offset")
        # the others are at the formation's mirror faces: only n and own lever are used
        offsets = formation_guess(own, n)
        w = self.controller.wrench(obs, offsets)
        return self.wrench_action(self.controller.share(obs, w, n))


class CentralisedTransportPolicy(ScriptedPolicy):
    """One planner: the weighted minimum-norm split of the load wrench over all robots."""

    modes = ("wrench", "rotor")

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.controller = LoadController(self)

    def act_all(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions of every robot from all observations."""
        agents = sorted(observations)
        obs = {a: np.asarray(vector_of(observations[a]), dtype=float) for a in agents}
        first = obs[agents[0]]
        offsets = [self.get(obs[a], "grasp_offset") for a in agents]
        w = self.controller.wrench(first, offsets)
        _, rot_l, _, _ = self.controller.load_frame(first)
        cols = []
        for a, off in zip(agents, offsets, strict=True):
            g = LoadController.grasp_matrix(self.own_state(obs[a]).rotation, matvec(rot_l, off))
            cols.append(g * self._scale[None, :])
        big = np.concatenate(cols, axis=1)
        act = min_norm_solve(big, w)  # pinv(big) @ w, without LAPACK
        out = {}
        for i, a in enumerate(agents):
            a_i = act[6 * i: 6 * i + 6]
            out[a] = (self.wrench_action(a_i * self._scale)).astype(np.float32)
        return out

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """Single-robot use: the whole wrench on this robot."""
        return self.act_all({"robot_0": obs})["robot_0"]


def formation_guess(own: np.ndarray, n: int) -> list[np.ndarray]:
    """Offsets of an n-robot formation for the inertia guess: own lever and its mirror
    images (fore/aft, then top/bottom), the layout of the transport tasks."""
    out = [own]
    if n >= 2:
        out.append(-own)
    if n >= 3:
        d = vec_norm(own)
        out += [np.array([0.0, 0.0, d]), np.array([0.0, 0.0, -d])][: n - 2]
    return out
