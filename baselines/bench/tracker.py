"""Per-step cost of the pose tracker, for ``cobot bench control`` (:mod:`baselines.bench.control`).

Times, per robot and control step, (a) the PD + feedback linearisation +
SO(3) law (:meth:`PoseTracker.wrench`, pure Python floats), (b) the
allocation (:func:`cobot_envs.robots.allocation.allocate`) and (c) the whole
:meth:`PoseTracker.step` (law + allocation + output record), each call timed
on its own with ``perf_counter_ns`` over varied states and references.
Target: (c) under 50 us per robot and control step.
"""

from __future__ import annotations

import math
import time

import numpy as np

from agents.control.reference import MinJerkPose
from agents.control.studies import random_initial_state
from cobot_envs.robots.allocation import allocate
from cobot_envs.robots.tracker import PoseTracker


def _stats(ns: list[int]) -> dict[str, float]:
    a = np.asarray(ns, dtype=float) / 1000.0
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95))}


def bench_tracker(n: int = 5000, seed: int = 0, warmup: int = 200) -> dict[str, object]:
    """Microseconds per control step (median and p95) of the tracker pieces.

    Returns:
        ``{"pd_so3_us": {...}, "allocation_us": {...}, "step_us": {...}, "n": n}``
        where ``step_us`` is PD + SO(3) + allocation (``PoseTracker.step``).
    """
    rng = np.random.default_rng(seed)
    tracker = PoseTracker()
    model = tracker.model
    states = [random_initial_state(rng, max_speed=0.3) for _ in range(64)]
    ref_path = MinJerkPose((0, 0, 0), (0, 0, 0, 1), (2.0, 1.0, -0.5),
                           (0.0, 0.0, math.sin(1.0), math.cos(1.0)), model=model)
    refs = [ref_path.sample(t) for t in np.linspace(0.0, ref_path.duration, 64)]
    wrenches = [tracker.wrench(s, r)[0] for s, r in zip(states, refs, strict=True)]
    perf = time.perf_counter_ns
    for i in range(warmup):
        tracker.step(states[i % 64], refs[i % 64])
    law, alloc, step = [], [], []
    for i in range(n):
        s, r, w = states[i % 64], refs[(i * 7) % 64], wrenches[i % 64]
        t0 = perf()
        tracker.wrench(s, r)
        t1 = perf()
        allocate(model, w)
        t2 = perf()
        tracker.step(s, r)
        t3 = perf()
        law.append(t1 - t0)
        alloc.append(t2 - t1)
        step.append(t3 - t2)
    return {"n": n, "pd_so3_us": _stats(law), "allocation_us": _stats(alloc),
            "step_us": _stats(step)}


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(bench_tracker(), indent=2))
