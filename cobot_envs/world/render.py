"""Rendering of a :class:`ZeroGWorld` (pybullet is imported only in ``cobot_envs/world/``).

* :func:`render_rgb`: headless ``rgb_array`` frame with pybullet's tiny
  (software) renderer from the world's own DIRECT client.
* :func:`render_scene`: the same frame from a camera that follows the robots
  (:func:`follow_camera`: it frames their bounding box), with goal and target
  markers and robot labels drawn onto the image (:func:`project`,
  :func:`draw_ring`, :func:`draw_square`, :func:`draw_text`). Markers and labels are
  pixels, not bodies: nothing is added to the simulation, so drawing never changes
  a rollout.
* :func:`body_camera`: the view of a camera fixed to a robot (optional
  per-robot ``rgb`` / ``depth`` observations); :func:`body_camera_frame` adds
  the segmentation mask (``cobot_envs.world.camera`` builds on it).
* :class:`GuiViewer`: the ``human`` mode, a pybullet GUI client that mirrors
  every body of the world's client (shapes and colours read once, poses
  copied at each frame); the simulation itself stays in DIRECT.

All functions take the world's pybullet *client id*, so they never touch the
world's internals.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.geometry.linalg import matmul, matvec

_NEAR, _FAR = 0.05, 30.0


def camera_matrices(eye: Sequence[float], target: Sequence[float], up: Sequence[float], fov: float,
                    aspect: float) -> tuple[Any, Any]:
    """pybullet's view and projection matrices (column-major, 16 floats each) of a camera at
    ``eye`` looking at ``target`` (vertical field of view ``fov`` deg; width / height ``aspect``)."""
    view = pb.computeViewMatrix(list(eye), list(target), list(up))
    proj = pb.computeProjectionMatrixFOV(fov=fov, aspect=aspect, nearVal=_NEAR, farVal=_FAR)
    return view, proj


def render_rgb(client: int, width: int = 320, height: int = 240,
               eye: Sequence[float] = (4.0, 0.0, 0.6), target: Sequence[float] = (8.0, 0.0, 0.0),
               up: Sequence[float] = (0.0, 0.0, 1.0), fov: float = 75.0) -> np.ndarray:
    """An RGB frame (height, width, 3) uint8 of the world seen from ``eye`` looking at ``target``.

    The station is closed, so the camera should be placed inside it (a chase
    camera): :func:`follow_camera` puts it behind the robots' bounding box.
    """
    view, proj = camera_matrices(eye, target, up, fov, width / height)
    _, _, rgba, _, _ = pb.getCameraImage(width, height, viewMatrix=view, projectionMatrix=proj,
                                         renderer=pb.ER_TINY_RENDERER, shadow=0,
                                         physicsClientId=client)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


#: Colours of robot 0, 1, ... (labels and their goal rings), cycled.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (23, 190, 207),
    (227, 119, 194), (188, 189, 34), (140, 86, 75), (31, 119, 180), (127, 127, 127))
#: Colour of load targets (slots, placement and transport goals).
TARGET_COLOUR = (255, 215, 0)

# 3 x 5 pixel digits, rows top to bottom ("1" = ink)
_DIGITS = {
    "0": ("111", "101", "101", "101", "111"), "1": ("010", "110", "010", "010", "111"),
    "2": ("111", "001", "111", "100", "111"), "3": ("111", "001", "111", "001", "111"),
    "4": ("101", "101", "111", "001", "001"), "5": ("111", "100", "111", "001", "111"),
    "6": ("111", "100", "111", "101", "111"), "7": ("111", "001", "010", "010", "010"),
    "8": ("111", "101", "111", "101", "111"), "9": ("111", "101", "111", "001", "111"),
}


@dataclass(frozen=True)
class Marker:
    """A goal or target drawn onto a frame (pixels only, never a body).

    Attributes:
        position: World position (m).
        colour: RGB, 0-255.
        shape: ``"ring"`` (a robot's goal) or ``"square"`` (a load's target).
        radius: World radius (m) the marker is drawn at (its size shrinks with depth).
    """

    position: tuple[float, float, float]
    colour: tuple[int, int, int]
    shape: str = "ring"
    radius: float = 0.2


def follow_camera(points: np.ndarray, lo: Sequence[float], hi: Sequence[float], fov: float = 75.0,
                  direction: int = 1) -> tuple[list[float], list[float], float]:
    """A chase camera framing the bounding box of ``points`` (n, 3): behind it along the
    station's axis (looking along +X for ``direction`` 1, -X for -1), a little above and
    aside, far enough back that the box's cross-section fits the field of view, kept
    inside the box ``lo``..``hi`` (the station is closed: the camera must be inside it).
    Where the box stops the camera short of that distance, the field of view widens
    (up to 110 deg) so that the cross-section still fits.

    Returns:
        ``(eye, target, fov)``: the field of view (deg, vertical) to render with.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    lo_b, hi_b = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if not len(pts):
        pts = ((lo_b + hi_b) / 2)[None]
    p_lo, p_hi = pts.min(axis=0), pts.max(axis=0)
    centre = (p_lo + p_hi) / 2
    half = 0.5 * max(p_hi[1] - p_lo[1], p_hi[2] - p_lo[2]) + 0.35  # + a body's size
    back = max(1.2, half / np.tan(np.radians(fov) / 2) + 0.4)
    if direction not in (1, -1):
        raise ValueError(f"direction must be 1 or -1, got {direction!r}")
    start = p_lo[0] - back if direction == 1 else p_hi[0] + back
    eye = np.clip(np.array([start, centre[1] + 0.3, centre[2] + 0.45]), lo_b, hi_b)
    target = centre.copy()
    ahead = eye[0] + direction * 1.0  # always look down the module, never sideways
    target[0] = max(target[0], ahead) if direction == 1 else min(target[0], ahead)
    room = (p_lo[0] - eye[0]) if direction == 1 else (eye[0] - p_hi[0])  # how far back it got
    if room < back:
        fov = max(fov, min(110.0, 2.0 * float(np.degrees(np.arctan(half / max(room, 0.3))))))
    return eye.tolist(), target.tolist(), fov


def project(view: Sequence[float], proj: Sequence[float], width: int, height: int,
            points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (n, 2: column, row) and eye-space depth (n,) of world ``points``
    (n, 3) through pybullet's column-major view and projection matrices; a point behind
    the camera has depth <= 0."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    v = np.asarray(view, dtype=float).reshape(4, 4, order="F")
    p = np.asarray(proj, dtype=float).reshape(4, 4, order="F")
    clip = matmul(matmul(p, v), np.c_[pts, np.ones(len(pts))].T).T
    w = clip[:, 3]
    safe = np.where(np.abs(w) > 1e-9, w, 1e-9)
    col = (clip[:, 0] / safe + 1.0) * 0.5 * width
    row = (1.0 - clip[:, 1] / safe) * 0.5 * height
    return np.c_[col, row], w


def _blend(img: np.ndarray, mask: np.ndarray, colour: Sequence[int]) -> None:
    img[mask] = np.asarray(colour, dtype=np.uint8)


def draw_ring(img: np.ndarray, col: float, row: float, radius: float, colour: Sequence[int],
              thickness: float = 2.0) -> None:
    """Draw a ring (a goal) centred at pixel (``col``, ``row``) into ``img`` (h, w, 3) in place."""
    h, w = img.shape[:2]
    yy, xx = np.ogrid[:h, :w]
    d = np.sqrt((xx - col) ** 2 + (yy - row) ** 2)
    _blend(img, np.abs(d - radius) <= thickness / 2, colour)
    _blend(img, d <= max(1.0, thickness / 2), colour)  # its centre


def draw_square(img: np.ndarray, col: float, row: float, half: float, colour: Sequence[int],
                thickness: float = 2.0) -> None:
    """Draw a square outline (a load target) centred at (``col``, ``row``) in place."""
    h, w = img.shape[:2]
    yy, xx = np.ogrid[:h, :w]
    d = np.maximum(np.abs(xx - col), np.abs(yy - row))
    _blend(img, np.abs(d - half) <= thickness / 2, colour)


def draw_text(img: np.ndarray, col: float, row: float, text: str, colour: Sequence[int],
              scale: int = 2) -> None:
    """Draw the digits ``text`` (a 3 x 5 pixel font at ``scale``) on a black box whose
    top-left corner is at (``col``, ``row``), in place; clipped at the frame's edges."""
    bad = [c for c in text if c not in _DIGITS]
    if bad:
        raise ValueError(f"draw_text draws digits only, got {text!r}")
    h, w = img.shape[:2]
    c0, r0 = int(round(col)), int(round(row))
    box_w, box_h = (4 * len(text) + 1) * scale, 7 * scale
    img[max(r0, 0):max(min(r0 + box_h, h), 0), max(c0, 0):max(min(c0 + box_w, w), 0)] = 0
    ink = np.asarray(colour, dtype=np.uint8)
    for k, ch in enumerate(text):
        for i, line in enumerate(_DIGITS[ch]):
            for j, bit in enumerate(line):
                if bit == "1":
                    r, c = r0 + (i + 1) * scale, c0 + (4 * k + j + 1) * scale
                    img[max(r, 0):max(min(r + scale, h), 0), max(c, 0):max(min(c + scale, w), 0)] = ink


def render_scene(client: int, width: int, height: int, robots: np.ndarray,
                 markers: Sequence[Marker] = (), frame_points: np.ndarray | None = None,
                 box: tuple[Sequence[float], Sequence[float]] = ((0.15, -0.85, -0.85),
                                                                 (11.85, 0.85, 0.85)),
                 fov: float = 75.0, direction: int = 1) -> np.ndarray:
    """An ``rgb_array`` frame that follows the robots, shows the markers and labels each
    robot with its index (in :data:`PALETTE`, the colour of its goal ring).

    Args:
        client: pybullet client id.
        width, height: Frame size (pixels).
        robots: Robot positions (n, 3).
        markers: Goals and targets to draw (behind-the-camera ones are skipped).
        frame_points: Points the camera frames (default: the robots).
        box: The camera stays inside this box (the station's interior).
        fov: Vertical field of view (deg; widened where the station is too short to
            frame the robots, :func:`follow_camera`).
        direction: Look along +X (1) or -X (-1) (:func:`follow_camera`).
    """
    robots = np.asarray(robots, dtype=float).reshape(-1, 3)
    pts = robots if frame_points is None else np.asarray(frame_points, dtype=float).reshape(-1, 3)
    eye, target, fov = follow_camera(pts, box[0], box[1], fov, direction)
    img = render_rgb(client, width, height, eye=eye, target=target, fov=fov)
    view, proj = camera_matrices(eye, target, (0.0, 0.0, 1.0), fov, width / height)
    focal = 0.5 * height / np.tan(np.radians(fov) / 2)  # pixels per metre at depth 1 m
    thick = max(1.0, height / 120)
    if markers:
        pix, depth = project(view, proj, width, height, np.array([m.position for m in markers]))
        for m, (c, r), z in zip(markers, pix, depth, strict=True):
            if z <= _NEAR:
                continue
            size = float(np.clip(focal * m.radius / z, 3.0, height / 6))
            if m.shape == "square":
                draw_square(img, c, r, size, m.colour, thick)
            else:
                draw_ring(img, c, r, size, m.colour, thick)
    if len(robots):
        scale = max(1, height // 120)
        pix, depth = project(view, proj, width, height, robots + np.array([0.0, 0.0, 0.25]))
        for i, ((c, r), z) in enumerate(zip(pix, depth, strict=True)):
            if z > _NEAR:
                draw_text(img, c - 2 * scale * len(str(i)), r - 7 * scale, str(i),
                          PALETTE[i % len(PALETTE)], scale)
    return img



def body_camera(client: int, position: Sequence[float], rotation: np.ndarray,
                axis_body: Sequence[float], up_body: Sequence[float] = (0.0, 0.0, 1.0),
                width: int = 64, height: int = 48, fov: float = 90.0, near: float = 0.05,
                far: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """RGB (h, w, 3) uint8 and metric depth (h, w) float32 from a body-fixed camera."""
    rgb, depth, _ = body_camera_frame(client, position, rotation, axis_body, up_body, width,
                                      height, fov, near, far)
    return rgb, depth


def body_camera_frame(client: int, position: Sequence[float], rotation: np.ndarray,
                      axis_body: Sequence[float], up_body: Sequence[float] = (0.0, 0.0, 1.0),
                      width: int = 64, height: int = 48, fov: float = 90.0, near: float = 0.05,
                      far: float = 5.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`body_camera` plus pybullet's segmentation mask (h, w) int32 of body unique ids
    (-1 where no body is seen); the intrinsics are :class:`cobot_envs.world.camera.Intrinsics`.

    Depth is metric along the optical axis (z of the camera), not the range.
    """
    rot = np.asarray(rotation, dtype=float)
    eye = np.asarray(position, dtype=float)
    fwd = matvec(rot, np.asarray(axis_body, dtype=float))
    up = matvec(rot, np.asarray(up_body, dtype=float))
    view = pb.computeViewMatrix(eye.tolist(), (eye + fwd).tolist(), up.tolist())
    proj = pb.computeProjectionMatrixFOV(fov=fov, aspect=width / height, nearVal=near,
                                         farVal=far)
    _, _, rgba, depth_buf, seg = pb.getCameraImage(width, height, viewMatrix=view,
                                                   projectionMatrix=proj,
                                                   renderer=pb.ER_TINY_RENDERER, shadow=0,
                                                   physicsClientId=client)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()
    zb = np.asarray(depth_buf, dtype=np.float64).reshape(height, width)
    depth = (far * near / (far - (far - near) * zb)).astype(np.float32)
    return rgb, depth, np.asarray(seg, dtype=np.int32).reshape(height, width)


def display_available() -> bool:
    """True when a GUI window can be opened (an X/Wayland display, or not Linux)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class GuiViewer:
    """A pybullet GUI client mirroring the bodies of a DIRECT client (``human`` mode)."""

    def __init__(self) -> None:
        if not display_available():
            raise RuntimeError("render_mode='human' needs a display (DISPLAY is not set); "
                               "use render_mode='rgb_array' on headless machines")
        self.gui = pb.connect(pb.GUI)
        if self.gui < 0:
            raise RuntimeError("pybullet could not open a GUI client")
        pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=self.gui)
        self._source: int | None = None
        self._mirror: dict[int, int] = {}
        self._count = 0

    def _build(self, source: int) -> None:
        pb.resetSimulation(physicsClientId=self.gui)
        self._mirror.clear()
        for i in range(pb.getNumBodies(physicsClientId=source)):
            uid = pb.getBodyUniqueId(i, physicsClientId=source)
            shapes = pb.getVisualShapeData(uid, physicsClientId=source)
            if not shapes:
                continue
            shape = shapes[0]
            geom, dims, rgba = shape[2], shape[3], shape[7]
            if geom == pb.GEOM_BOX:
                vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[d / 2 for d in dims],
                                           rgbaColor=rgba, physicsClientId=self.gui)
            elif geom == pb.GEOM_CYLINDER:
                vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=dims[1], length=dims[0],
                                           rgbaColor=rgba, physicsClientId=self.gui)
            else:
                vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=max(dims[0], 0.05),
                                           rgbaColor=rgba, physicsClientId=self.gui)
            self._mirror[uid] = pb.createMultiBody(0.0, -1, vis, physicsClientId=self.gui)
        self._source = source
        self._count = pb.getNumBodies(physicsClientId=source)

    def show(self, source: int) -> None:
        """Copy the poses of ``source``'s bodies into the GUI (rebuilds after a reset)."""
        if source != self._source or pb.getNumBodies(physicsClientId=source) != self._count:
            self._build(source)
        for uid, mid in self._mirror.items():
            pos, orn = pb.getBasePositionAndOrientation(uid, physicsClientId=source)
            pb.resetBasePositionAndOrientation(mid, pos, orn, physicsClientId=self.gui)

    def invalidate(self) -> None:
        """Rebuild the mirror at the next :meth:`show` (call after the world is rebuilt)."""
        self._source = None

    def close(self) -> None:
        """Disconnect the GUI client."""
        if self.gui >= 0:
            try:
                pb.disconnect(physicsClientId=self.gui)
            except pb.error:
                pass
            self.gui = -1
