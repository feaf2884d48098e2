"""A recorded episode as a Rerun recording (``.rrd``, ``rerun-sdk``, the ``rerun`` extra).

Entities (world frame right-handed, Z up, metres; timelines ``sim_time`` (simulated
seconds) and ``step``):

* ``world/station/walls``, ``world/station/slots``, ``world/station/hatch``,
  ``world/station/interior`` (static): the station's boxes, its cargo slots, the hatch
  opening and the interior's edges;
* ``world/<body>`` (``robot_i``, ``load_j``): a ``Transform3D`` per step (its body or
  box frame; sent as one column batch when the file is closed), its parts static below it
  (``world/<body>/parts``: the robot's cylinder, the load's box and markers);
* ``world/trails/<robot>``: the robot's positions over the last
  :data:`cobot_envs.envs.render_view.TRAIL_SECONDS`, :data:`TRAIL_STEP` apart;
* ``world/goals``, ``world/targets``: goals and load targets (logged when they change);
* ``world/<robot>/camera``: the camera (static pinhole under its mount) and, per frame,
  its image, depth (when the robots observe it) and the loads it sees (boxes);
* ``metrics/<robot>``: one series per number, the reward and each numeric ``info`` entry
  (named by a static ``SeriesLines``), from step 1, sent as one column batch at the end;
  ``status``: the caption and labels as text (when they change).
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from baselines.record.scene import Episode, Step
from cobot_envs.envs.render_view import TRAIL_SECONDS
from cobot_envs.world.snapshot import HATCH_COLOUR, TARGET_COLOUR, Solid, palette

#: Trail points are kept this far apart in simulated time (s).
TRAIL_STEP = 0.1


def _numeric(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _rgba8(rgba: Any) -> list[int]:
    c = list(rgba)
    return [int(round(x * 255)) for x in c] if all(isinstance(x, float) for x in c) else c


def _log_solids(rec: Any, rr: Any, path: str, parts: tuple[Solid, ...]) -> None:
    boxes = [p for p in parts if p.geometry == "box"]
    cylinders = [p for p in parts if p.geometry == "cylinder"]
    if boxes:
        rec.log(f"{path}/boxes", rr.Boxes3D(
            centers=[p.position for p in boxes], sizes=[p.size for p in boxes],
            quaternions=[rr.Quaternion(xyzw=p.quaternion) for p in boxes],
            colors=[_rgba8(p.rgba) for p in boxes], fill_mode="solid"), static=True)
    if cylinders:
        rec.log(f"{path}/cylinders", rr.Cylinders3D(
            lengths=[p.size[2] for p in cylinders], radii=[p.size[0] / 2 for p in cylinders],
            centers=[p.position for p in cylinders],
            quaternions=[rr.Quaternion(xyzw=p.quaternion) for p in cylinders],
            colors=[_rgba8(p.rgba) for p in cylinders], fill_mode="solid"), static=True)


class RerunWriter:
    """Writes one episode to an ``.rrd`` file (see the module doc).

    Args:
        path: The ``.rrd`` file to write.
    """

    def __init__(self, path: str | Path) -> None:
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # large batches: a chunk carries its schema, so small ones multiply the file size
        batches = rr.ChunkBatcherConfig(flush_tick=10.0, flush_num_bytes=8 << 20, flush_num_rows=4096)
        self.rec = rr.RecordingStream("cobot_envs", recording_id=str(self.path.stem),
                                      batcher_config=batches)
        self.rec.save(str(self.path))
        self._episode: Episode | None = None
        self._trail: deque[tuple[float, np.ndarray]] = deque()
        self._camera_times: list[float] = []
        self._series: dict[str, list[str]] = {}
        self._shown: Any = None  # the goals, caption and labels last logged
        self._index: list[tuple[int, float]] = []  # (step, time) of every step
        self._poses: list[tuple[np.ndarray, np.ndarray]] = []
        self._metrics: dict[str, list[tuple[int, float, list[float]]]] = {}
        self._open = True

    def begin(self, episode: Episode) -> None:
        """The static scene: station, slots, hatch, bodies' parts, cameras."""
        rr, rec = self.rr, self.rec
        self._episode = episode
        spec = episode.spec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_solids(rec, rr, "world/station/walls", spec.walls)
        rec.log("world/station/slots", rr.Boxes3D(
            centers=[p for _, p in spec.slots], sizes=[(0.4, 0.02, 0.4)] * len(spec.slots),
            labels=[n for n, _ in spec.slots], colors=[(105, 112, 125)] * len(spec.slots)),
            static=True)
        hx, hw, hh = spec.hatch
        rec.log("world/station/hatch", rr.LineStrips3D(
            [[(hx, -hw / 2, -hh / 2), (hx, hw / 2, -hh / 2), (hx, hw / 2, hh / 2),
              (hx, -hw / 2, hh / 2), (hx, -hw / 2, -hh / 2)]], colors=[HATCH_COLOUR]), static=True)
        lo, hi = spec.interior
        rec.log("world/station/interior", rr.Boxes3D(
            mins=[lo], sizes=[tuple(h - lo_ for h, lo_ in zip(hi, lo, strict=True))],
            colors=[(150, 160, 175)]), static=True)
        for body in spec.bodies:
            _log_solids(rec, rr, f"world/{body.name}/parts", body.parts)
        cam = spec.camera
        if cam is not None:
            for agent in episode.agents:
                path = f"world/{agent}/camera"
                rec.log(path, rr.Transform3D(translation=cam.position,
                                             quaternion=rr.Quaternion(xyzw=cam.quaternion)),
                        static=True)
                rec.log(path, rr.Pinhole(fov_y=float(np.radians(cam.fov)),
                                         aspect_ratio=cam.width / cam.height,
                                         width=cam.width, height=cam.height,
                                         camera_xyz=rr.ViewCoordinates.RDF), static=True)

    def write(self, step: Step) -> None:
        """One step's poses, trails, goals, camera frames, scalars and status."""
        rr, rec = self.rr, self.rec
        ep = self._episode
        assert ep is not None, "begin() first"
        s = step.scene
        rec.set_time("sim_time", duration=float(s.time))
        rec.set_time("step", sequence=int(step.index))
        # poses and metrics go in as columns at close(); the rest is logged now
        self._index.append((int(step.index), float(s.time)))
        self._poses.append((np.array(s.positions, float), np.array(s.quaternions, float)))
        n = len(ep.agents)
        if not self._trail or s.time >= self._trail[-1][0] + TRAIL_STEP - 1e-9:
            self._trail.append((s.time, np.asarray(s.positions[:n], float).copy()))
            while self._trail[0][0] < s.time - TRAIL_SECONDS - 1e-9:
                self._trail.popleft()
            pts = np.stack([p for _, p in self._trail])
            for i, agent in enumerate(ep.agents):
                rec.log(f"world/trails/{agent}", rr.LineStrips3D([pts[:, i]], colors=[palette(i)],
                                                                 radii=[0.01]))
        rings = [m for m in s.markers if m.shape == "ring"]
        squares = [m for m in s.markers if m.shape != "ring"]
        changed = (s.markers, s.caption, s.labels) != self._shown
        self._shown = (s.markers, s.caption, s.labels)
        if changed and rings:
            rec.log("world/goals", rr.Points3D([m.position for m in rings],
                                               colors=[m.colour for m in rings],
                                               radii=[m.radius for m in rings]))
        if changed and squares:
            rec.log("world/targets", rr.Boxes3D(centers=[m.position for m in squares],
                                                half_sizes=[(m.radius, 0.01, m.radius) for m in squares],
                                                colors=[TARGET_COLOUR] * len(squares)))
        for i, frame in enumerate(step.cameras):
            if i < len(self._camera_times) and self._camera_times[i] == frame.time:
                continue
            self._camera_times[i:i + 1] = [frame.time]
            path = f"world/{ep.agents[i]}/camera"
            rec.log(f"{path}/image", rr.Image(np.asarray(frame.rgb, np.uint8)))
            if "depth" in ep.spec.camera.images:  # type: ignore[union-attr]
                rec.log(f"{path}/depth", rr.DepthImage(np.asarray(frame.depth, np.float32), meter=1.0))
            boxes = step.detections[i] if i < len(step.detections) else ()
            rec.log(f"{path}/image/detections", rr.Boxes2D(
                mins=[d.box[:2] for d in boxes] or np.zeros((0, 2)),
                sizes=[(d.box[2] - d.box[0], d.box[3] - d.box[1]) for d in boxes] or np.zeros((0, 2)),
                labels=[d.label for d in boxes], colors=[TARGET_COLOUR] * len(boxes)))
        for i, agent in enumerate(ep.agents):
            info = step.infos.get(agent, {})
            if agent not in self._series:  # the series: reward, then numeric infos
                if not info:
                    continue  # none before the first step
                self._series[agent] = ["reward"] + [k for k, v in info.items() if _numeric(v)]
                rec.log(f"metrics/{agent}", rr.SeriesLines(names=self._series[agent]), static=True)
            names = self._series[agent]
            values = [float(step.rewards[i])] + [float(info[k]) if _numeric(info.get(k)) else np.nan
                                                 for k in names[1:]]
            self._metrics.setdefault(agent, []).append((int(step.index), float(s.time), values))
        if changed:
            rec.log("status", rr.TextDocument(f"{s.caption}\n" + "\n".join(s.labels)))

    def _send_columns(self) -> None:
        """Every body's poses and every robot's metrics, one column batch each."""
        rr, rec, ep = self.rr, self.rec, self._episode
        if ep is None or not self._index:
            return
        steps, times = (np.array(c) for c in zip(*self._index, strict=True))
        pos = np.stack([p for p, _ in self._poses])
        quat = np.stack([q for _, q in self._poses])
        for b, name in enumerate(ep.body_names):
            rec.send_columns(f"world/{name}", indexes=[rr.TimeColumn("step", sequence=steps),
                                                       rr.TimeColumn("sim_time", duration=times)],
                             columns=rr.Transform3D.columns(translation=pos[:, b],
                                                            quaternion=quat[:, b]))
        for agent, rows in self._metrics.items():
            rec.send_columns(f"metrics/{agent}",
                             indexes=[rr.TimeColumn("step", sequence=[r[0] for r in rows]),
                                      rr.TimeColumn("sim_time", duration=[r[1] for r in rows])],
                             columns=rr.Scalars.columns(scalars=np.array([r[2] for r in rows])))

    def close(self) -> None:
        """Send the columns, flush and close the ``.rrd`` (safe to call twice)."""
        if self._open:
            self._send_columns()
            self.rec.flush()
            self.rec.disconnect()
            self._open = False
