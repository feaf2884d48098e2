"""Rendering of a :class:`ZeroGWorld` (pybullet is imported only in ``cobot_envs/world/``).

* :func:`render_rgb`: a headless RGB frame with pybullet's tiny (software)
  renderer from a client (e.g. the world's own DIRECT client), seen from any eye;
  :func:`camera_matrices` and :func:`project` (world points to pixels) go with it.
  The envs' ``rgb_array`` overview is :mod:`cobot_envs.world.overview`.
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
    """An RGB frame (height, width, 3) uint8 of the world seen from ``eye`` looking at
    ``target`` (the station is closed: from outside, its walls hide the interior)."""
    view, proj = camera_matrices(eye, target, up, fov, width / height)
    _, _, rgba, _, _ = pb.getCameraImage(width, height, viewMatrix=view, projectionMatrix=proj,
                                         renderer=pb.ER_TINY_RENDERER, shadow=0,
                                         physicsClientId=client)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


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
    return np.column_stack([col, row]), w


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
