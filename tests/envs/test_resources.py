"""Resources: no pybullet client outlives its env; memory stays flat over resets."""

import gc
import os

import numpy as np
import pybullet as pb
import pytest

import cobot_envs

SLOW = os.environ.get("COBOT_SLOW") == "1"


def _rss_mb() -> float:
    with open(f"/proc/{os.getpid()}/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.slow
def test_create_close_cycles_leave_no_client_connected() -> None:
    clients = set()
    for k in range(200):
        env = cobot_envs.parallel_env("navigation", n_robots=1)
        env.reset(seed=k)
        clients.add(env.world.client)
        if k % 2:
            env.close()  # and the other half just dropped: __del__ closes them
        del env
    gc.collect()
    for cid in clients:
        assert not pb.getConnectionInfo(physicsClientId=cid)["isConnected"], cid


def test_reset_reuses_no_stale_client() -> None:
    env = cobot_envs.parallel_env("grasp")
    env.reset(seed=0)
    first = env.world.client
    env.reset(seed=1)
    assert not pb.getConnectionInfo(physicsClientId=first)["isConnected"] or \
        env.world.client == first
    env.close()


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_memory_is_flat_over_steps_and_resets() -> None:
    steps, resets = (100_000, 1_000) if SLOW else (6_000, 120)
    env = cobot_envs.parallel_env("navigation", n_robots=1)
    rng = np.random.default_rng(0)
    per = steps // resets
    for seed in range(20):  # warm-up: allocator pools, caches
        env.reset(seed=seed)
        for _ in range(per):
            env.step({"robot_0": rng.uniform(-1, 1, 6)})
    gc.collect()
    before = _rss_mb()
    for seed in range(resets):
        env.reset(seed=seed)
        for _ in range(per):
            if not env.agents:
                break
            env.step({"robot_0": rng.uniform(-1, 1, 6)})
    gc.collect()
    growth = _rss_mb() - before
    env.close()
    assert growth < (20.0 if SLOW else 5.0), f"RSS grew {growth:.1f} MB"
