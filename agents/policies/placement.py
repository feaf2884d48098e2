"""Scripted placement: slow, precise carry into the slot, then back off along the face normal."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.policies.base import ScriptedPolicy
from agents.policies.transport import LoadController, formation_guess
from cobot_envs.geometry.linalg import matvec
from cobot_envs.robots.tracker import ReferenceSample


class PlacementPolicy(ScriptedPolicy):
    """Decentralised: each robot applies its share of the load wrench (as in
    :class:`~agents.policies.transport.DecentralisedTransportPolicy`) at a slow
    speed until the grippers open; then it retreats ``retreat`` metres along its
    face's outward normal and holds there.

    Args:
        env: The environment (slices and config only).
        speed: Load speed towards the slot (m/s).
        retreat: Retreat distance after the release (m).
    """

    modes = ("wrench", "rotor", "setpoint")

    def __init__(self, env: Any, speed: float = 0.08, retreat: float = 0.45) -> None:
        super().__init__(env)
        self.controller = LoadController(self, speed=speed)
        self.retreat = retreat

    def act(self, obs: np.ndarray, key: Any) -> np.ndarray:
        """Carry share while attached; retreat once released."""
        st = self.own_state(obs)
        if self.get(obs, "attached")[0] > 0.5:
            if self.mode == "setpoint":
                raise ValueError("PlacementPolicy carries in wrench or rotor mode")
            n = max(1, int(round(float(self.get(obs, "attached_count")[0]))))
            w = self.controller.wrench(obs, formation_guess(self.get(obs, "grasp_offset"), n))
            return self.wrench_action(self.controller.share(obs, w, n))
        mem = self.memory.setdefault(key, {})
        if "hold" not in mem:
            _, rot_l, _, _ = self.controller.load_frame(obs)
            offset = self.get(obs, "grasp_offset")
            axis = np.zeros(3)
            k = int(np.argmax(np.abs(offset)))
            axis[k] = np.sign(offset[k])
            mem["hold"] = (st.position + matvec(rot_l, axis) * self.retreat, st.quaternion.copy())
        pos, quat = mem["hold"]
        return self.track(st, ReferenceSample(tuple(pos.tolist()), quaternion=tuple(quat.tolist())))
