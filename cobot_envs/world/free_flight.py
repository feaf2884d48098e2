"""The exact free-flight substep: bodies free of contacts and attachments advanced by RK4.

pybullet's integrator is first order; with ``WorldConfig.exact_free_flight`` every
body that is free over a substep (no contact in it, no attachment) is put back to
its pre-step state advanced by :func:`cobot_envs.robots.dynamics.free_flight_step`
instead (the accuracy figures are in :mod:`cobot_envs.world.sim`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.robots.dynamics import free_flight_step
from cobot_envs.world.bodies import Body


class WorldFreeFlight:
    """The exact free-flight substep of a :class:`~cobot_envs.world.sim.ZeroGWorld`."""

    dt: float
    _client: int | None
    _bodies: dict[int, Body]
    _constraints: dict[int, tuple[int, int]]

    def _snapshot_free(self) -> dict[int, tuple[Body, tuple[Any, ...]]]:
        cid = self._client
        held = {self._bodies[i].uid for pair in self._constraints.values() for i in pair}
        snap = {}
        for body in self._bodies.values():
            if body.kind != "wall" and body.uid not in held:
                pos, orn = pb.getBasePositionAndOrientation(body.uid, physicsClientId=cid)
                vel, omega = pb.getBaseVelocity(body.uid, physicsClientId=cid)
                snap[body.uid] = (body, (pos, orn, vel, omega))
        return snap

    def _exact_step(self, body: Body, snap: tuple[Any, ...],
                    wrench_world: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Put ``body`` at its pre-step state ``snap`` (principal frame) advanced by
        :func:`~cobot_envs.robots.dynamics.free_flight_step` over one substep."""
        pos, orn, vel, omega_w = (np.asarray(x, dtype=float) for x in snap)
        assert body.moments is not None
        force = wrench_world[0] if wrench_world is not None else np.zeros(3)
        torque_w = wrench_world[1] if wrench_world is not None else np.zeros(3)
        p1, q1, v1, w1 = free_flight_step(pos, orn, vel, omega_w, body.moments, body.mass, force,
                                          torque_w, self.dt)
        cid = self._client
        pb.resetBasePositionAndOrientation(body.uid, p1.tolist(), q1.tolist(), physicsClientId=cid)
        pb.resetBaseVelocity(body.uid, v1.tolist(), w1.tolist(), physicsClientId=cid)
