"""Finished work of ``cobot evaluate``, kept in ``OUT/cells/`` so that ``--resume`` runs only the rest.

Every job that finishes (a chunk of seeded episodes, or a traced episode) is written at once,
atomically (:mod:`cobot_envs.atomic`), under a key of everything its result depends on: the
row and task, the policy (kind, scripted variant, random seed and, for learned policies, the
SHA-256 of the weights file, not its path), the cell's env config and the episode seed
(traces: the video settings too). Episodes are seeded one by one, so a stored episode is
the episode a fresh run would fly; ``cobot evaluate --resume OUT`` takes every stored one
whose key matches and runs the others, and the tables come out as an uninterrupted run's
(the cells' ``wall_seconds`` / ``cpu_seconds`` are the stored episodes' shares of their
chunks plus the new ones'). A kill loses at most the jobs in flight. Without ``--resume``
the store starts empty.

Files: ``cells/<row>__<policy>__<key>.json`` (``{"identity", "episodes": {seed: result}}``,
each result with its ``seconds`` and ``cpu_seconds``) and ``cells/trace__<task>__<policy>__<key>.npz``
(the trace's arrays and a JSON ``meta``; read with ``allow_pickle=False``).
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import zipfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate.episode import EpisodeResult
from baselines.evaluate.runner import Trace
from cobot_envs import atomic

#: Folder of the stored jobs inside ``--out``.
STORE = "cells"

_DIGESTS: dict[tuple[str, int, int], str] = {}


def weights_digest(path: str | Path) -> str:
    """SHA-256 (hex) of a weights file (cached per path, size and modification time)."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        with open(p, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def identity(job: dict[str, Any]) -> dict[str, Any]:
    """What a job's results depend on, seeds aside (JSON-ready; weights by digest)."""
    spec = asdict(job["spec"])
    if spec.get("weights"):
        spec["weights"] = "sha256:" + weights_digest(spec["weights"])
    out = {"kind": job["kind"], "row": job["row"], "task": job["task"], "config": job["config"],
           "policy": spec}
    if job["kind"] == "trace":
        out["seed"] = job["seed"]
        out["video"] = asdict(job["video"]) if job["video"] is not None else None
    return out


def _name(ident: dict[str, Any]) -> str:
    key = hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:16]
    label = ident["task"] if ident["kind"] == "trace" else ident["row"]
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{label}__{ident['policy']['kind']}")
    return f"trace__{stem}__{key}.npz" if ident["kind"] == "trace" else f"{stem}__{key}.json"


class CellStore:
    """The stored jobs of one ``--out`` folder.

    Args:
        out: The evaluation's output folder.
        resume: Keep what is stored (``--resume``); otherwise start the store empty.
    """

    def __init__(self, out: Path, resume: bool) -> None:
        self.dir = Path(out) / STORE
        if not resume and self.dir.exists():
            shutil.rmtree(self.dir)
        if resume and self.dir.is_dir():
            atomic.remove_temporaries(self.dir)
        self.reused_episodes = 0
        self.reused_traces = 0

    def _episodes(self, path: Path) -> dict[str, Any]:
        """The stored episodes of a cell file ({} when missing or unreadable: run again)."""
        try:
            return dict(json.loads(path.read_text())["episodes"])
        except (OSError, ValueError, KeyError, TypeError):
            return {}

    def split(self, jobs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """``jobs`` less their stored seeds (a job left without seeds goes), and the stored
        results as job outputs (what :func:`baselines.evaluate.runner.execute` returns)."""
        todo, outputs = [], []
        for job in jobs:
            path = self.dir / _name(identity(job))
            if job["kind"] == "trace":
                # a recorded episode flies again: its bag / .rrd is not in the store
                trace = load_trace(path) if path.is_file() and not job.get("record") else None
                if trace is None:
                    todo.append(job)
                else:
                    outputs.append({"trace": trace, "id": job["id"]})
                    self.reused_traces += 1
                continue
            stored = self._episodes(path)
            have = [s for s in job["seeds"] if str(s) in stored]
            if have:
                rows = [stored[str(s)] for s in have]
                outputs.append({"id": job["id"],
                                "results": [EpisodeResult(**r["result"]) for r in rows],
                                "seconds": sum(r["seconds"] for r in rows),
                                "cpu_seconds": sum(r["cpu_seconds"] for r in rows)})
                self.reused_episodes += len(have)
            rest = [s for s in job["seeds"] if str(s) not in stored]
            if rest:
                todo.append({**job, "seeds": rest})
        return todo, outputs

    def record(self, job: dict[str, Any], out: dict[str, Any]) -> None:
        """Store a finished job's output at once (atomically); failed jobs are not stored."""
        if "error" in out:
            return
        ident = identity(job)
        path = self.dir / _name(ident)
        if job["kind"] == "trace":
            save_trace(path, out["trace"])
            return
        stored = self._episodes(path)
        n = max(1, len(out["results"]))
        for r in out["results"]:
            stored[str(r.seed)] = {"result": asdict(r), "seconds": out["seconds"] / n,
                                   "cpu_seconds": out["cpu_seconds"] / n}
        atomic.write_json(path, {"identity": ident, "episodes": stored})


_TRACE_ARRAYS = ("time", "robots", "loads", "frames")


def save_trace(path: Path, trace: Any) -> None:
    """A :class:`baselines.evaluate.runner.Trace` as an ``.npz`` (arrays + JSON meta)."""
    meta = {k: getattr(trace, k) for k in ("row", "task", "policy", "seed", "goal_label",
                                            "success", "sim_seconds", "error")}
    meta["has_goals"] = trace.goals is not None
    arrays = {"time": np.asarray(trace.time, float),
              "robots": np.asarray(trace.robots, float).reshape(len(trace.robots), -1, 3),
              "loads": np.asarray(trace.loads, float).reshape(len(trace.loads), -1, 3),
              "frames": np.asarray(trace.frames, np.uint8) if trace.frames else
              np.zeros((0, 0, 0, 3), np.uint8),
              "goals": np.asarray(trace.goals if trace.goals is not None else np.zeros((0, 3)), float),
              "meta": np.array(json.dumps(meta))}
    with atomic.atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def load_trace(path: Path) -> Any:
    """The trace :func:`save_trace` wrote (None when the file does not read back)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in (*_TRACE_ARRAYS, "goals")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    trace = Trace(meta["row"], meta["task"], meta["policy"], int(meta["seed"]))
    trace.time = [float(t) for t in arrays["time"]]
    trace.robots = list(arrays["robots"])
    trace.loads = list(arrays["loads"])
    trace.frames = list(arrays["frames"])
    trace.goals = arrays["goals"] if meta["has_goals"] else None
    trace.goal_label, trace.success = meta["goal_label"], bool(meta["success"])
    trace.sim_seconds, trace.error = float(meta["sim_seconds"]), meta["error"]
    return trace
