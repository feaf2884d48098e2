"""``cobot bench world``: physics steps per second of :class:`ZeroGWorld` next to the bare floor.

With 1, 4 and 16 robots, the world's ``step`` is timed next to a bare pybullet
floor loop (:func:`cobot_envs.world.bench_floor.floor_substep`) measured in the
same run on the same bodies: one ``stepSimulation`` plus the same force
applications per step, nothing else. Interleaved, best of ``repeats``.
"""

from __future__ import annotations

import time

import numpy as np

from cobot_envs.robots.cobot import CobotModel
from cobot_envs.world.bench_floor import body_uids, floor_substep
from cobot_envs.world.sim import WorldConfig, ZeroGWorld


def _robot_grid(n: int) -> list[list[float]]:
    xs = np.linspace(0.8, 7.2, max(1, (n + 3) // 4))
    pts = []
    for x in xs:
        for y, z in ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
            pts.append([float(x), y, z])
    return pts[:n]


def bench_world(n_robots: int, steps: int = 2000, repeats: int = 3) -> dict[str, float]:
    """Steps per second of the world and of a bare floor loop, same bodies, same run."""
    model = CobotModel()
    world = ZeroGWorld(WorldConfig())
    rng = np.random.default_rng(0)
    ids = [world.add_robot(model, p) for p in _robot_grid(n_robots)]
    commands = [rng.uniform(-0.01, 0.01, 6) for _ in ids]
    for rid, u in zip(ids, commands, strict=True):
        world.set_rotor_commands(rid, u)
    cid = world.client
    uids = body_uids(world, ids)  # the floor drives the same bodies
    wrench = [model.actuation_matrix @ u for u in commands]

    wrenches = [(w[:3].tolist(), w[3:].tolist()) for w in wrench]

    def floor() -> None:
        floor_substep(cid, uids, wrenches)

    best_world, best_floor = 0.0, 0.0
    for _ in range(repeats):  # interleaved, best of N: robust on a noisy shared machine
        t0 = time.perf_counter()
        for _ in range(steps):
            floor()
        best_floor = max(best_floor, steps / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        world.step(steps)
        best_world = max(best_world, steps / (time.perf_counter() - t0))
    world.close()
    return {"robots": n_robots, "world_steps_per_s": best_world,
            "floor_steps_per_s": best_floor, "ratio": best_world / best_floor}
