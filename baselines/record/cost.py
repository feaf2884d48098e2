"""``cobot record TASK --cost PAIRS``: what recording costs, measured in pairs.

Each pair flies the same seeded episode prefix (``--steps`` control steps) twice in the
same env and process: once plain (policy and env only) and once recorded (the same
loop plus :func:`baselines.record.scene.capture` and the writers of ``--format``, into
a temporary file), the order alternating from pair to pair so drift in the machine's
load falls on both, after one untimed pair (compiled kernels, writers warm). Reported: the
median env-steps/s of each, the recording's cost per step, and each file's size per
simulated minute.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any


def _plain(env: Any, policy: Any, seed: int, steps: int) -> int:
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    k = 0
    while env.agents and k < steps:
        act, _ = policy.predict(obs)
        obs, *_ = env.step(act)
        k += 1
    return k


def measure_cost(entry: Any, formats: list[str], seed: int, steps: int, pairs: int) -> dict[str, Any]:
    """Env-steps/s without and with recording in ``formats`` (see the module doc)."""
    from baselines.record.formats import FORMATS, recorder
    from baselines.record.scene import fly
    from cobot_envs import registry

    env = registry.parallel_env(entry.task, **entry.config)
    policy = entry.spec.build(env)
    plain, recorded, sizes = [], [], {f: 0 for f in formats}
    done = 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(-1, pairs):  # pair -1 warms up (compiled kernels, writers), untimed
            for arm in (("plain", "recorded") if k % 2 == 0 else ("recorded", "plain")):
                t0 = time.perf_counter()
                if arm == "plain":
                    done = _plain(env, policy, seed, steps)
                    if k >= 0:
                        plain.append(done / (time.perf_counter() - t0))
                    continue
                paths = [Path(tmp) / f"run{FORMATS[f][0]}" for f in formats]
                writers = [recorder(f, p) for f, p in zip(formats, paths, strict=True)]
                done, _ = fly(env, policy, seed, writers, entry.spec.kind, entry.config, steps)
                if k >= 0:
                    recorded.append(done / (time.perf_counter() - t0))
                sizes = {f: p.stat().st_size for f, p in zip(formats, paths, strict=True)}
    minutes = done / env.config.control_hz / 60.0
    env.close()
    a, b = statistics.median(plain), statistics.median(recorded)
    return {"task": entry.task, "row": entry.row, "policy": entry.spec.kind, "formats": formats,
            "steps": done, "pairs": pairs, "control_hz": env.config.control_hz,
            "steps_per_s_plain": a, "steps_per_s_recorded": b,
            "recording_ms_per_step": 1000.0 * (1.0 / b - 1.0 / a),
            "mb_per_simulated_minute": {f: s / 1e6 / minutes for f, s in sizes.items()}}


def print_cost(result: dict[str, Any]) -> None:
    """The measurement as a few lines."""
    r = result
    print(f"{r['row']} ({r['policy']}), {r['steps']} steps at {r['control_hz']} Hz, {r['pairs']} pairs, "
          f"format {' + '.join(r['formats'])}")
    print(f"  env-steps/s without recording: {r['steps_per_s_plain']:.1f}")
    print(f"  env-steps/s with recording:    {r['steps_per_s_recorded']:.1f} "
          f"({r['steps_per_s_recorded'] / r['steps_per_s_plain']:.2f}x; "
          f"+{r['recording_ms_per_step']:.2f} ms per step)")
    for f, mb in r["mb_per_simulated_minute"].items():
        print(f"  {f}: {mb:.2f} MB per simulated minute")
