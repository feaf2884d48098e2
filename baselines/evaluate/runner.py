"""Running an evaluation plan: seeded episode chunks and traced episodes over a process pool.

Every job is plain data (task, env config, :class:`PolicySpec`, seeds), so
it runs the same in this process (``workers=1``) or in a ``spawn`` pool;
each process keeps one env and policy per (config, policy) and reuses it
across the chunks it gets. Episodes are seeded one by one (``env.reset(seed=s)``,
policy reset, random policy reseeded from the episode seed), so results do not
depend on the number of workers or on the chunking. Jobs run longest first
(each row's ``cost_hint``: :class:`cobot_envs.registry.EvalRow`); a tqdm bar advances
by job cost (its ETA holds) and counts episodes.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate.episode import run_episode
from baselines.evaluate.plan import Entry, PolicySpec, declaration


@dataclass(frozen=True)
class VideoSpec:
    """Video of a traced episode: frame size, capture/playback rate, frame cap (time lapse)."""

    width: int = 640
    height: int = 360
    fps: float = 5.0
    max_frames: int = 60


@dataclass
class Trace:
    """Positions over one episode (for the trajectory plot) and, optionally, video frames."""

    row: str
    task: str
    policy: str
    seed: int
    time: list[float] = field(default_factory=list)
    robots: list[np.ndarray] = field(default_factory=list)  # per step: (n, 3)
    loads: list[np.ndarray] = field(default_factory=list)  # per step: (m, 3)
    goals: np.ndarray | None = None
    goal_label: str = ""
    success: bool = False
    frames: list[np.ndarray] = field(default_factory=list)
    sim_seconds: float = 0.0
    error: str = ""
    recordings: list[str] = field(default_factory=list)  # bag / .rrd paths (--record)

    def log(self, env: Any) -> None:
        """Append the true positions of robots and loads (``on_step`` callback)."""
        world, task = env.world, env.task
        if self.goals is None:
            self.goals, self.goal_label = goal_points(task)
        self.time.append(float(world.time))
        self.robots.append(np.array([world.robot_state(r).position for r in task.robot_ids]))
        self.loads.append(np.array([world.load_state(i).position for i in task.load_ids])
                          .reshape(-1, 3))


def goal_points(task: Any) -> tuple[np.ndarray, str]:
    """Goal positions of a reset task and what they are (empty when the load is the target)."""
    if hasattr(task, "goal_position"):
        return np.asarray(task.goal_position, float).reshape(-1, 3), "robot goals"
    if hasattr(task, "jobs"):
        return np.array([j.slot for j in task.jobs], float).reshape(-1, 3), "load slots"
    if hasattr(task, "target_position"):
        return np.asarray(task.target_position, float).reshape(-1, 3), "load target"
    return np.zeros((0, 3)), ""


_CACHE: dict[str, tuple[Any, Any]] = {}


def _env_and_policy(task: str, config: dict[str, Any], spec: PolicySpec) -> tuple[Any, Any]:
    from cobot_envs import registry

    key = json.dumps([task, config, asdict(spec)], sort_keys=True)
    if key not in _CACHE:
        env = registry.parallel_env(task, **config)
        _CACHE[key] = (env, spec.build(env))
    return _CACHE[key]


def _episodes_job(job: dict[str, Any]) -> dict[str, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    env, policy = _env_and_policy(job["task"], job["config"], job["spec"])
    results = [run_episode(env, policy, s, job["task"]) for s in job["seeds"]]
    return {"results": results, "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0}


def _trace_job(job: dict[str, Any]) -> dict[str, Any]:
    from baselines.paper import demo

    spec: PolicySpec = job["spec"]
    trace = Trace(job["row"], job["task"], spec.kind, job["seed"])
    video: VideoSpec | None = job["video"]
    recorders = []
    if job.get("record"):  # cobot evaluate --record: the traced episode as bag / .rrd
        from baselines.record.formats import FORMATS, recorder

        base = Path(job["record"]["dir"]) / f"{job['task']}_{spec.kind}_seed{job['seed']}"
        for fmt in job["record"]["formats"]:
            path = base.with_suffix(FORMATS[fmt][0])
            recorders.append(recorder(fmt, path))
            trace.recordings.append(str(path))
    size = {} if video is None else {"width": video.width, "height": video.height}
    frames, info = demo.record(job["task"], job["seed"], fps=video.fps if video else 10.0,
                               make_policy=spec.build, on_step=trace.log,
                               max_frames=video.max_frames if video else None,
                               render=video is not None, recorders=recorders,
                               policy_name=spec.kind, **size,
                               **job["config"])
    if video is not None:
        if len(frames) > video.max_frames:  # time lapse: evenly spaced frames
            idx = np.linspace(0, len(frames) - 1, video.max_frames).round().astype(int)
            frames = [frames[i] for i in idx]
        trace.frames = frames
    trace.success = bool(info.get("success"))
    trace.sim_seconds = float(info.get("time", 0.0))
    return {"trace": trace}


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job (``kind`` ``episodes`` or ``trace``); errors come back as text."""
    try:
        out = _episodes_job(job) if job["kind"] == "episodes" else _trace_job(job)
    except Exception as exc:  # noqa: BLE001 - one broken cell must not lose the others
        out = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
    return {**out, "id": job["id"]}


def episode_jobs(entries: list[Entry], workers: int) -> list[dict[str, Any]]:
    """Seed chunks of every runnable cell (a few per worker, for balance and the bar)."""
    jobs = []
    for e in entries:
        if not e.runnable:
            continue
        size = max(1, min(10, -(-len(e.seeds) // (4 * max(1, workers)))))
        for k in range(0, len(e.seeds), size):
            jobs.append({"kind": "episodes", "id": e.key, "task": e.task, "config": e.config,
                         "spec": e.spec, "seeds": e.seeds[k:k + size], "row": e.row})
    return jobs


def trace_jobs(entries: list[Entry], seed: int, video: VideoSpec | None) -> list[dict[str, Any]]:
    """One traced scripted episode per task (with the video) and the learned one where it runs.

    The row of a task is its first row with usable learned weights, else its first row.
    """
    by_task: dict[str, list[Entry]] = {}
    for e in entries:
        by_task.setdefault(e.task, []).append(e)
    jobs = []
    for task, cells in by_task.items():
        learned = [e for e in cells if e.policy == "learned" and e.status == "ok"]
        row = learned[0].row if learned else cells[0].row
        for e in cells:
            if e.row != row or e.status != "ok" or e.policy == "random":
                continue
            jobs.append({"kind": "trace", "id": f"trace:{task}/{e.policy}", "task": task,
                         "row": row, "config": e.config, "spec": e.spec, "seed": seed,
                         "video": video if e.policy == "scripted" else None})
    return jobs


def _cost(job: dict[str, Any]) -> float:
    hint = declaration(job["row"]).cost_hint
    if job["kind"] == "trace":
        return hint * 1.5
    return hint * len(job["seeds"]) * (1.0 if job["spec"].kind == "scripted" else 0.5)


def execute(jobs: list[dict[str, Any]], workers: int, progress: bool = True,
            verbose: bool = False,
            on_done: Callable[[dict[str, Any], dict[str, Any]], None] | None = None
            ) -> list[dict[str, Any]]:
    """Run the jobs (longest first) on ``workers`` processes; returns their outputs.
    ``on_done(job, output)`` hears of each job as it finishes (in this process), e.g.
    :meth:`baselines.evaluate.store.CellStore.record`."""
    from tqdm import tqdm

    jobs = sorted(jobs, key=_cost, reverse=True)
    total = sum(len(j["seeds"]) if j["kind"] == "episodes" else 1 for j in jobs)
    # the bar advances by each job's estimated cost, so its rate and ETA hold although
    # the longest jobs run first; the postfix counts episodes
    bar = tqdm(total=sum(_cost(j) for j in jobs), desc="cobot evaluate", disable=not progress,
               dynamic_ncols=True, bar_format="{l_bar}{bar}| [{elapsed}<{remaining}{postfix}]")
    outputs = []
    count = [0]
    bar.set_postfix_str(f"0/{total} episodes")

    def done(job: dict[str, Any], out: dict[str, Any]) -> None:
        outputs.append(out)
        if on_done is not None:
            on_done(job, out)
        count[0] += len(job["seeds"]) if job["kind"] == "episodes" else 1
        bar.set_postfix_str(f"{count[0]}/{total} episodes", refresh=False)
        bar.update(_cost(job))
        if verbose and "results" in out:
            for r in out["results"]:
                state = "ok" if r.success else "FAIL " + (r.failure or r.truncation)
                bar.write(f"  {job['id']} seed {r.seed}: {state} t={r.time:.1f}s")
        if "error" in out:
            bar.write(f"  {job['id']}: {out['error']}")

    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            done(job, run_job(job))
    else:
        import multiprocessing as mp

        by_id = {i: j for i, j in enumerate(jobs)}
        tagged = [{**j, "id": (i, j["id"])} for i, j in by_id.items()]
        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for out in pool.imap_unordered(run_job, tagged):
                i, ident = out["id"]
                done(by_id[i], {**out, "id": ident})
    bar.close()
    return outputs
