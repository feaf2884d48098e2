"""Tables and files of ``cobot evaluate``: the Markdown table, CSV, JSON.

One summary dict per (row, policy) cell (see :func:`summarise`
plus ``policy``, ``status``, ``interface``, ``target`` ...). Cells that did not
run (``no weights``, ``weights mismatch``) keep their status and NaN metrics;
NaN becomes ``null`` in the JSON and an empty field in the CSV.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate.episode import EpisodeResult
from baselines.evaluate.plan import Entry, interface_label, targets
from cobot_envs import atomic

#: CSV columns (one line per row and policy).
COLUMNS: tuple[str, ...] = (
    "row", "policy", "status", "interface", "episodes", "units", "success_rate", "ci95_low",
    "ci95_high", "time_to_goal_mean", "min_separation", "collisions_mean",
    "collision_episode_rate", "peak_impulse_max", "energy_mean", "target",
    "target_collision_episodes", "target_met",
    "same_as", "weights", "wall_seconds", "cpu_seconds")

#: Markdown / console columns: (header, formatter of a summary).
_HEAD = ("row", "policy", "interface", "episodes", "success [95 % CI]", "time to goal (s)",
         "min sep. (m)", "collisions / ep.", "episodes with collision", "peak impulse (N s)",
         "energy (J)", "target")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)  # exact at the bounds
    return lo, hi


def summarise(name: str, task: str, results: list[EpisodeResult]) -> dict[str, Any]:
    """Row of the evaluation table."""
    units = sum(r.units for r in results)
    done = sum(r.units_done for r in results)
    lo, hi = wilson_interval(done, units)
    times = [r.time for r in results if r.success]
    seps = [r.min_separation for r in results if r.min_separation < 1e3]
    return {"row": name, "task": task, "episodes": len(results), "units": units,
            "success_rate": done / units if units else 0.0, "ci95_low": lo, "ci95_high": hi,
            "episode_success_rate": float(np.mean([r.success for r in results])),
            "time_to_goal_mean": float(np.mean(times)) if times else float("nan"),
            "min_separation": float(min(seps)) if seps else float("nan"),
            "collisions_mean": float(np.mean([r.collisions for r in results])),
            "robot_collisions_total": float(sum(r.robot_collisions for r in results)),
            "collision_episode_rate": float(np.mean([r.robot_collisions > 0 for r in results])),
            "peak_impulse_max": float(max(r.peak_impulse for r in results)),
            "energy_mean": float(np.mean([r.energy for r in results])),
            "target": targets(name, "scripted")[0],
            "failures": sorted({r.failure or r.truncation for r in results if not r.success})}


def _num(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _pct(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{100 * v:.1f} %"


def _cells(s: dict[str, Any]) -> list[str]:
    row = s["row"] + (f" (= {s['same_as']})" if s.get("same_as") else "")
    head = [row, s.get("policy", "-"), s.get("interface", "-")]
    if s.get("status", "ok") != "ok":
        return head + ["0", s["status"]] + ["-"] * 6 + [_target(s)]
    sep = s.get("min_separation", math.nan)
    sep = math.nan if isinstance(sep, float) and sep >= 1e3 else sep  # one robot: none
    return head + [
        str(s["episodes"]) + (f" ({s['units']} loads)" if s["units"] != s["episodes"] else ""),
        f"{_pct(s['success_rate'])} [{_pct(s['ci95_low'])}, {_pct(s['ci95_high'])}]",
        _num(s["time_to_goal_mean"]), _num(sep), _num(s["collisions_mean"]),
        _pct(s.get("collision_episode_rate")), _num(s["peak_impulse_max"]),
        _num(s["energy_mean"]), _target(s)]


def _target(s: dict[str, Any]) -> str:
    t = s.get("target")
    if t is None:
        return "-"
    text = f">= {100 * t:.0f} %"
    if s.get("target_collision_episodes") is not None:
        text += f", collisions in <= {100 * s['target_collision_episodes']:.0f} %"
    met = s.get("target_met")
    return text + ("" if met is None else (" met" if met else " missed"))


def markdown(rows: list[dict[str, Any]], header: str = "") -> str:
    """The evaluation table in Markdown (one line per row and policy)."""
    lines = [header] if header else []
    lines += ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def clean(obj: Any) -> Any:
    """JSON-ready copy: NaN/inf -> None, numpy scalars -> Python numbers, tuples -> lists."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _csv_value(v: Any) -> Any:
    if isinstance(v, float) and math.isnan(v):
        return ""
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True)
    return "" if v is None else v


def write_outputs(out: Path, payload: dict[str, Any]) -> list[Path]:
    """``evaluation.json`` (summaries and every episode), ``.md`` and ``.csv`` in ``out``, each
    written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [r["summary"] for r in payload["results"]]
    paths = [out / "evaluation.json", out / "evaluation.md", out / "evaluation.csv"]
    atomic.write_json(paths[0], clean(payload), indent=1)
    notes = "".join(f"- {n}\n" for n in payload.get("notes", []))
    atomic.write_text(paths[1], markdown(rows, f"# {payload.get('command', 'cobot evaluate')}\n")
                      + ("\n" + notes if notes else ""))
    table = io.StringIO()
    writer = csv.DictWriter(table, fieldnames=list(COLUMNS), extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: _csv_value(r.get(c)) for c in COLUMNS})
    atomic.write_text(paths[2], table.getvalue())
    return paths


def cell_summary(entry: Entry, results: list[Any] | None, seconds: float = 0.0) -> dict[str, Any]:
    """Table row of one (row, policy) cell: :func:`summarise` plus policy,
    status, interface, target (and whether it is met), wall seconds of its episodes (summed
    over the chunks; ``cpu_seconds`` is added by :func:`collect_cells`)."""
    if results:
        s = summarise(entry.row, entry.task, results)
    else:
        nan = float("nan")
        s = {"row": entry.row, "task": entry.task, "episodes": 0, "units": 0,
             **dict.fromkeys(("success_rate", "ci95_low", "ci95_high", "episode_success_rate",
                              "time_to_goal_mean", "min_separation", "collisions_mean",
                              "robot_collisions_total", "collision_episode_rate",
                              "peak_impulse_max", "energy_mean"), nan), "failures": []}
    s.update(policy=entry.policy, status=entry.status, interface=interface_label(entry.interface),
             interface_config=entry.interface, weights=entry.weights, same_as=entry.same_as,
             wall_seconds=seconds)
    target, max_coll = targets(entry.row, entry.policy)
    s["target"], s["target_collision_episodes"] = target, max_coll
    s["target_met"] = None
    if target is not None and results:
        s["target_met"] = bool(s["success_rate"] >= target and (
            max_coll is None or s["collision_episode_rate"] <= max_coll))
    return s


def collect_cells(entries: list[Entry], outputs: list[dict[str, Any]]) -> tuple[
        list[dict[str, Any]], list[Any], list[str]]:
    """Cells ``{"summary", "episodes", "config"}`` in plan order (``same_as`` cells copy
    their source's episodes), the traces, and the errors of failed trace jobs."""
    results: dict[str, list[Any]] = defaultdict(list)
    seconds: dict[str, float] = defaultdict(float)
    cpu: dict[str, float] = defaultdict(float)
    traces, trace_errors = [], []
    for out in outputs:
        if str(out["id"]).startswith("trace:"):
            if "error" in out:
                trace_errors.append(f"{out['id']}: {out['error']}")
            else:
                traces.append(out["trace"])
        elif "error" in out:
            for e in entries:
                if e.key == out["id"] and e.status == "ok":
                    e.status = f"error: {out['error']}"
        else:
            results[out["id"]] += out["results"]
            seconds[out["id"]] += out["seconds"]
            cpu[out["id"]] += out["cpu_seconds"]
    by_run = {e.run_key(): e for e in entries if e.runnable}
    cells = []
    for e in entries:
        src = by_run.get(e.run_key(), e) if e.same_as else e
        if src.status != "ok":
            e.status = src.status
        rs = sorted(results.get(src.key, []), key=lambda r: r.seed) if e.status == "ok" else []
        summary = cell_summary(e, rs, 0.0 if e.same_as else seconds[src.key])
        summary["cpu_seconds"] = 0.0 if e.same_as else cpu[src.key]
        cells.append({"summary": summary, "episodes": [r.__dict__ for r in rs],
                      "config": e.config})
    return cells, traces, trace_errors
