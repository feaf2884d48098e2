"""The overview picture of an episode: the station from outside, its near walls cut away.

:class:`OverviewRenderer` draws a :class:`~cobot_envs.world.snapshot.SceneSpec` at a
:class:`~cobot_envs.world.snapshot.SceneState` with pybullet's tiny (software) renderer
in DIRECT clients of its own, a copy of the scene holding visual shapes only: the
simulation's client is never read or written, so drawing cannot change a rollout, and
a recorded episode draws the same pictures without the simulator.

The camera (:func:`overview_camera`) looks at the station from the starboard side
(-Y) and above (+Z), a little from aft, with a narrow field of view (close to an
orthographic overview). The walls between it and the interior, the starboard rack
and the overhead rack (:data:`CUT_WALLS`), are left out; their edges are drawn as
lines. The camera frames the episode's region of interest along the station's axis
(:func:`focus_range`: the bodies and goals at the first frame, widened to keep every
body in view). :mod:`cobot_envs.world.overlay` draws the labels, trails, goals, slots,
hatch, caption and camera panels on top.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.world import overlay
from cobot_envs.world.render import camera_matrices, project
from cobot_envs.world.snapshot import SceneSpec, SceneState, Solid

#: Station boxes between the overview camera and the interior: not drawn (their edges are).
CUT_WALLS: tuple[str, ...] = ("rack_starboard", "rack_overhead")
#: Camera elevation above the horizontal and azimuth from the -Y axis towards -X (deg).
ELEVATION, AZIMUTH = 42.0, 12.0
#: Vertical field of view of the overview camera (deg).
FOV = 20.0
#: Least span (m) along X the camera frames, and the margin around the bodies (m).
MIN_SPAN, MARGIN = 4.0, 0.7
#: Sky colour behind the station (RGB).
BACKGROUND = (28, 32, 40)


def focus_range(spec: SceneSpec, state: SceneState) -> tuple[float, float]:
    """The X range the camera frames for a state: its bodies and markers plus
    :data:`MARGIN`, at least :data:`MIN_SPAN` wide, within the station's length."""
    xs = [float(x) for x in np.asarray(state.positions)[:, 0]]
    xs += [m.position[0] for m in state.markers]
    lo_x, hi_x = spec.interior[0][0], spec.interior[1][0]
    if not xs:
        return lo_x, hi_x
    lo, hi = min(xs) - MARGIN, max(xs) + MARGIN
    if hi - lo < MIN_SPAN:
        mid = (lo + hi) / 2
        lo, hi = mid - MIN_SPAN / 2, mid + MIN_SPAN / 2
    return max(lo, lo_x - 0.1), min(hi, hi_x + 0.1)


def overview_camera(spec: SceneSpec, x_range: tuple[float, float], width: int, height: int,
                    top: int = 0) -> tuple[list[float], list[float], list[float], float]:
    """``(eye, target, up, fov)`` of the overview camera framing the station's cross-section
    over ``x_range``, centred in a ``width`` x ``height`` frame below its top ``top`` pixels
    (the caption bar; see the module doc)."""
    (_, ylo, zlo), (_, yhi, zhi) = spec.interior
    x0, x1 = x_range
    target = np.array([(x0 + x1) / 2, (ylo + yhi) / 2, (zlo + zhi) / 2])
    el, az = math.radians(ELEVATION), math.radians(AZIMUTH)
    back = np.array([-math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    up = np.array([0.0, 0.0, 1.0])
    cam_up = up - back * float(up @ back)
    cam_up /= np.linalg.norm(cam_up)
    cam_right = np.cross(-back, cam_up)
    corners = np.array([[x, y, z] for x in (x0, x1) for y in (ylo, yhi) for z in (zlo, zhi)])
    aspect = width / height
    centre = np.array([width / 2, (height + top) / 2])
    half = np.array([width / 2, (height - top) / 2]) * 0.94
    dist = 10.0
    for _ in range(5):  # perspective: refine the distance and the centring
        view, proj = camera_matrices(target + dist * back, target, up, FOV, aspect)
        pix, _ = project(view, proj, width, height, corners)
        lo, hi = pix.min(axis=0), pix.max(axis=0)
        metres = 2.0 * dist * math.tan(math.radians(FOV) / 2) / height  # per pixel at the target
        shift = (lo + hi) / 2 - centre
        target = target + metres * (shift[0] * cam_right - shift[1] * cam_up)
        dist *= max(1e-3, float(np.max((hi - lo) / 2 / half)))
    return (target + dist * back).tolist(), target.tolist(), up.tolist(), FOV


def _shape_args(parts: Sequence[Solid]) -> dict[str, Any]:
    """``createVisualShapeArray`` arguments of solids."""
    return dict(
        shapeTypes=[pb.GEOM_BOX if p.geometry == "box" else pb.GEOM_CYLINDER for p in parts],
        halfExtents=[[s / 2 for s in p.size] for p in parts],
        radii=[p.size[0] / 2 for p in parts], lengths=[p.size[2] for p in parts],
        rgbaColors=[list(p.rgba) for p in parts],
        visualFramePositions=[list(p.position) for p in parts],
        visualFrameOrientations=[list(p.quaternion) for p in parts])


def _connect() -> int:
    cid = pb.connect(pb.DIRECT)
    if cid < 0:
        raise RuntimeError("pybullet could not open a DIRECT client for rendering")
    return cid


def _image(cid: int, width: int, height: int, view: Any, proj: Any
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RGB, depth buffer and segmentation of a client's tiny-renderer image."""
    _, _, rgba, depth, seg = pb.getCameraImage(width, height, viewMatrix=view, projectionMatrix=proj,
                                               renderer=pb.ER_TINY_RENDERER, shadow=0,
                                               physicsClientId=cid)
    return (np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3],
            np.asarray(depth, dtype=np.float32).reshape(height, width),
            np.asarray(seg).reshape(height, width))


class OverviewRenderer:
    """Draws scenes in pybullet DIRECT clients of its own (see the module doc).

    The station's walls and the moving bodies live in two clients: the walls' image (with
    its depth buffer) is rendered once per camera and kept, each frame renders the bodies
    alone and takes each pixel from whichever is nearer, what one render of both would
    show (shading is per surface, without shadows), at a quarter of the cost.
    """

    def __init__(self) -> None:
        self._walls: int | None = None
        self._bodies: int | None = None
        self._spec: SceneSpec | None = None
        self._uids: list[int] = []
        self._background: tuple[Any, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    def _build(self, spec: SceneSpec) -> None:
        if self._walls is None:
            self._walls, self._bodies = _connect(), _connect()
        assert self._bodies is not None
        for cid in (self._walls, self._bodies):
            pb.resetSimulation(physicsClientId=cid)
        kept = [w for w in spec.walls if w.name not in CUT_WALLS]
        vis = pb.createVisualShapeArray(physicsClientId=self._walls, **_shape_args(kept))
        pb.createMultiBody(0.0, -1, vis, physicsClientId=self._walls)
        self._uids = []
        for body in spec.bodies:
            vis = pb.createVisualShapeArray(physicsClientId=self._bodies, **_shape_args(body.parts))
            self._uids.append(pb.createMultiBody(0.0, -1, vis, physicsClientId=self._bodies))
        self._spec, self._background = spec, None

    def render(self, spec: SceneSpec, state: SceneState, width: int, height: int,
               x_range: tuple[float, float],
               trails: Sequence[np.ndarray] = ()) -> np.ndarray:
        """The overview frame ((height, width, 3) uint8) of ``state``, with its overlays and,
        when the state has camera panels, those beside it.

        Args:
            spec: The scene.
            state: The step to draw.
            width, height: Frame size (pixels).
            x_range: The X range to frame (:func:`focus_range`).
            trails: Each robot's recent positions (m, oldest first).
        """
        if spec is not self._spec and spec != self._spec:
            self._build(spec)
        cid = self._bodies
        assert cid is not None and self._walls is not None
        pos, quat = np.asarray(state.positions, float), np.asarray(state.quaternions, float)
        for uid, p, q in zip(self._uids, pos, quat, strict=True):
            pb.resetBasePositionAndOrientation(uid, p.tolist(), q.tolist(), physicsClientId=cid)
        view_w = overlay.overview_width(width, height, state.panels)
        eye, target, up, fov = overview_camera(spec, x_range, view_w, height,
                                               overlay.bar_height(height))
        view, proj = camera_matrices(eye, target, up, fov, view_w / height)
        key = (tuple(view), tuple(proj), view_w, height)
        if self._background is None or self._background[0] != key:
            self._background = (key, _image(self._walls, view_w, height, view, proj))
        wall_rgb, wall_depth, wall_seg = self._background[1]
        rgb, depth, seg = _image(cid, view_w, height, view, proj)
        img = wall_rgb.copy()
        img[wall_seg < 0] = BACKGROUND
        front = (seg >= 0) & ((wall_seg < 0) | (depth < wall_depth))
        img[front] = rgb[front]
        img = overlay.draw(img, spec, state, view, proj, fov, trails)
        return overlay.with_panels(img, state.panels, width)

    def close(self) -> None:
        """Disconnect the renderer's clients (safe to call twice)."""
        for cid in (self._walls, self._bodies):
            if cid is not None:
                try:
                    pb.disconnect(physicsClientId=cid)
                except pb.error:
                    pass
        self._walls = self._bodies = None
        self._spec = self._background = None
