"""Learned actors and their rollouts are bitwise reproducible across BLAS thread counts
and kernel choices.

Each case runs in a fresh subprocess, since OpenBLAS reads ``OPENBLAS_NUM_THREADS`` and
``OPENBLAS_CORETYPE`` once, when numpy loads. ``OPENBLAS_CORETYPE=Prescott`` makes
numpy's OpenBLAS use its oldest x86-64 kernels (no FMA, other blocking), which round
``x @ w.T`` differently from the kernel picked for this CPU: the probe below checks that
the environment really changes BLAS's bits, so the actor's equality is not vacuous.
The whole rollout (environment and actor) is equal too: the simulator and the tasks take
their products from :mod:`cobot_envs.geometry.linalg`, not BLAS
(``tests/test_blas_kernels.py`` checks every golden case the same way).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

ACTOR = """
import hashlib, numpy as np
from agents.policies.learned import LearnedPolicy, shipped_weights
rng = np.random.default_rng(0)
h = hashlib.sha256()
for name in ("navigation-1", "navigation", "grasp", "approach"):
    pol = LearnedPolicy(shipped_weights(name))
    x = rng.normal(0.0, 3.0, (64, pol.observation_dim))
    h.update(pol._forward(x).tobytes())
    h.update(pol._forward(x[0]).tobytes())
w = rng.normal(size=(64, 31)); v = rng.normal(size=(5, 31))
print(h.hexdigest(), hashlib.sha256((v @ w.T).tobytes()).hexdigest())
"""

ROLLOUT = """
import hashlib, numpy as np, cobot_envs
from agents.policies.learned import LearnedPolicy, shipped_weights
env = cobot_envs.parallel_env("navigation", n_robots=1, action_mode="setpoint", control_hz=10,
                              tracker_hz=10, max_seconds=15)
pol = LearnedPolicy(shipped_weights("navigation-1"))
obs, _ = env.reset(seed=3)
h = hashlib.sha256()
while env.agents:
    act, _ = pol.predict(obs)
    obs, *_ = env.step(act)
    h.update(obs["robot_0"].tobytes())
print(h.hexdigest())
"""


def run(code: str, **env: str) -> list[str]:
    base = {k: v for k, v in os.environ.items() if not k.startswith("OPENBLAS_")}
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, check=True,
                         capture_output=True, text=True, cwd=os.getcwd(), timeout=300)
    return out.stdout.split()


CONFIGS = [{"OPENBLAS_NUM_THREADS": "1"}, {"OPENBLAS_NUM_THREADS": "2"},
           {"OPENBLAS_NUM_THREADS": "1", "OPENBLAS_CORETYPE": "Prescott"}]
x86 = pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"),
                         reason="OPENBLAS_CORETYPE names x86-64 kernels")


@pytest.mark.slow
@x86
def test_actor_outputs_are_bitwise_equal_across_blas_settings() -> None:
    results = [run(ACTOR, **c) for c in CONFIGS]
    assert len({r[0] for r in results}) == 1, results  # the actor: one digest
    # ... while BLAS itself rounds differently with the other kernel (the probe is live)
    assert results[0][1] != results[2][1], "OPENBLAS_CORETYPE had no effect on matmul"


@pytest.mark.slow
@x86
def test_learned_rollout_is_bitwise_equal_across_blas_settings() -> None:
    results = [run(ROLLOUT, **c) for c in CONFIGS]
    assert len({r[0] for r in results}) == 1, results
