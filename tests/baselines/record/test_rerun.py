"""Rerun recordings of ``cobot record --format rerun``: read back with Rerun's own reader, every
body's trajectory found on the ``sim_time`` timeline."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rerun")

from rerun.chunk import RrdReader  # noqa: E402

import cobot_envs  # noqa: E402
from agents.policies.registry import make_scripted  # noqa: E402
from baselines.record.rerun_log import RerunWriter  # noqa: E402
from baselines.record.scene import fly  # noqa: E402


def _columns(path) -> dict[str, dict[str, list]]:
    """entity -> column -> values of every non-static row (chunks concatenated, by step)."""
    rows: dict[str, list[tuple[int, dict]]] = {}
    static: set[str] = set()
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        names = [n for n in batch.schema.names if n != "sim_time" and n != "log_time"]
        data = {n: batch.column(n).to_pylist() for n in names}
        for r in range(chunk.num_rows):
            rows.setdefault(chunk.entity_path, []).append(
                (data["step"][r], {n: data[n][r] for n in names}))
    out = {}
    for entity, items in rows.items():
        items.sort(key=lambda x: x[0])
        out[entity] = {n: [row[n] for _, row in items] for n in items[0][1]}
    out["__static__"] = {"entities": sorted(static)}
    return out


def test_the_rrd_holds_every_bodys_trajectory_and_the_metrics(tmp_path) -> None:
    config = {"action_mode": "wrench", "n_robots": 2, "n_loads": 2}
    env = cobot_envs.parallel_env("unload", **config)
    poses = []
    path = tmp_path / "unload.rrd"
    k, _ = fly(env, make_scripted("unload", env), 1, [RerunWriter(path)], "scripted", config, 15,
               on_step=lambda e, i: poses.append(np.concatenate(
                   [e.frame.robots.position] + [s.position[None] for s in e.frame.loads])))
    env.close()
    cols = _columns(path)
    names = ["robot_0", "robot_1", "load_0", "load_1"]
    for b, name in enumerate(names):
        column = cols[f"/world/{name}"]
        assert column["step"] == list(range(k + 1))
        got = np.array([t[0] for t in column["Transform3D:translation"]])
        want = np.array([p[b] for p in poses])
        assert np.allclose(got, want, rtol=0, atol=1e-6)  # Rerun keeps float32
        assert got.std(axis=0).sum() > 0 or name.startswith("load")  # robots move
    static = cols["__static__"]["entities"]
    for entity in ("/world/station/walls/boxes", "/world/station/slots", "/world/station/hatch",
                   "/world/robot_0/parts/cylinders", "/world/load_1/parts/boxes"):
        assert entity in static, entity
    metrics = cols["/metrics/robot_0"]
    assert metrics["step"] == list(range(1, k + 1))  # from the first step's info on
    series = np.array(metrics["Scalars:scalars"])
    assert series.shape[1] > 10 and not np.isnan(series).any()  # the reward and every info number
    trail = cols["/world/trails/robot_1"]["step"]
    assert trail == list(range(0, k + 1, 3))  # a point every 0.1 s at 30 Hz
    assert cols["/status"]["TextDocument:text"][0][0].startswith("unload | loads stowed 0/2")
