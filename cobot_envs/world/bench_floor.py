"""The bare-engine *floor* of the benchmarks: pybullet without the world around it.

``cobot bench envs`` and ``cobot bench world`` (:mod:`baselines.bench`) time the
simulator next to the least pybullet itself must do for the same bodies. That
loop calls pybullet directly, so it lives here, in :mod:`cobot_envs.world`, the
only package that imports pybullet; the benchmarks call these functions on a
world's (or an env's) own bodies.

* :func:`body_uids`: the pybullet ids of a world's bodies (the floor drives the
  very same bodies);
* :func:`floor_substep`: body-frame force and torque on each body, one
  ``stepSimulation`` and one contact query, ``substeps`` times;
* :func:`read_states`: one bare pose + twist read per body, flat;
* :func:`floor_rate`: the floor loop (substeps, then the state reads) timed over a
  list of per-step wrenches.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import pybullet as pb

from cobot_envs.world.sim import ZeroGWorld

_ORIGIN = (0.0, 0.0, 0.0)

#: One body's ``(force, torque)`` in its body frame, as lists.
Wrench = tuple[list[float], list[float]]


def body_uids(world: ZeroGWorld, ids: Sequence[int]) -> list[int]:
    """The pybullet body ids of the world bodies ``ids`` (robots or loads), in order."""
    return [world.body_uid(i) for i in ids]


def floor_substep(client: int, uids: Sequence[int], wrenches: Sequence[Wrench],
                  substeps: int = 1) -> None:
    """Bare-engine physics substeps: body-frame force and torque on each body, step,
    contacts, ``substeps`` times.

    The fastest bare way to do what the world does per substep: pybullet rotates
    the ``LINK_FRAME`` wrench itself (the force acts at the base origin, which the
    world puts at the centre of mass), the engine's functions bound once, no Python
    beyond the loop.

    Args:
        client: pybullet client id.
        uids: pybullet body ids.
        wrenches: ``(force, torque)`` per body, body frame, as lists.
        substeps: Physics substeps with these wrenches.
    """
    force, torque, link = pb.applyExternalForce, pb.applyExternalTorque, pb.LINK_FRAME
    simulate, contact_points = pb.stepSimulation, pb.getContactPoints
    plan = [(uid, f, t) for uid, (f, t) in zip(uids, wrenches, strict=True)]
    for _ in range(substeps):
        for uid, f, t in plan:
            force(uid, -1, f, _ORIGIN, link, physicsClientId=client)
            torque(uid, -1, t, link, physicsClientId=client)
        simulate(physicsClientId=client)
        contact_points(physicsClientId=client)


def read_states(client: int, uids: Sequence[int]) -> list[float]:
    """Position, quaternion, linear and angular velocity of each body (13 floats a body,
    flat, pybullet's frames), one bare ``getBasePositionAndOrientation`` and
    ``getBaseVelocity`` call per body."""
    pose, twist = pb.getBasePositionAndOrientation, pb.getBaseVelocity
    flat: list[float] = []
    for uid in uids:
        (p, o), (v, om) = pose(uid, physicsClientId=client), twist(uid, physicsClientId=client)
        flat += p
        flat += o
        flat += v
        flat += om
    return flat


def floor_rate(client: int, robots: Sequence[int], bodies: Sequence[int],
               wrenches: Sequence[Sequence[Wrench]], substeps: int) -> float:
    """Steps per second of the floor: per step, :func:`floor_substep` with that step's
    wrenches on ``robots``, then one bare state read per body of ``bodies``.

    Args:
        client: pybullet client id.
        robots: Body ids the wrenches act on.
        bodies: Body ids read after each step (robots, then loads).
        wrenches: One list of per-robot wrenches per timed step (drawn before the clock).
        substeps: Physics substeps per step.
    """
    pose, twist = pb.getBasePositionAndOrientation, pb.getBaseVelocity
    t0 = time.perf_counter()
    for wrench in wrenches:
        floor_substep(client, robots, wrench, substeps)
        for uid in bodies:
            pose(uid, physicsClientId=client)
            twist(uid, physicsClientId=client)
    return len(wrenches) / (time.perf_counter() - t0)
