"""Robot cameras: pinhole intrinsics, and RGB, depth and segmentation frames on demand.

Camera frame (OpenCV's, what PnP solvers use): origin at the optical centre,
x to the right of the image, y down, z along the optical axis. A camera's pose
is ``(position, R_wc)``: its centre in the world and the rotation taking
camera-frame vectors to world vectors (columns: right, down, forward).

Intrinsics. Frames come from pybullet's tiny renderer with
``computeProjectionMatrixFOV(fov, width / height, near, far)``: ``fov`` is the
*vertical* field of view, pixels are square, so

    fy = (height / 2) / tan(fov / 2),   fx = fy,
    cx = width / 2,   cy = height / 2 - 1,

in OpenCV pixel coordinates (pixel centres at integers, row 0 at the top). The
principal point is where the tiny renderer samples the optical axis: it
rasterises at integer coordinates bottom-up and flips the rows, hence the
``- 1``. ``tests/perception/test_camera.py`` checks the matrix by projecting
known points and finding them in rendered images (within 0.25 px).

Nothing is drawn until :meth:`RobotCamera.capture` (or :func:`capture`) is
called: an environment without cameras pays nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from cobot_envs.geometry.linalg import matmul, matvec, vec_norm
from cobot_envs.validation import check_range, check_vector
from cobot_envs.world.render import body_camera_frame
from cobot_envs.world.sim import ZeroGWorld


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera matching pybullet's projection.

    Attributes:
        width: Image width (pixels).
        height: Image height (pixels).
        fov: Vertical field of view (degrees).
        near: Near clipping distance (m).
        far: Far clipping distance (m); depth saturates there.
    """

    width: int = 640
    height: int = 480
    fov: float = 60.0
    near: float = 0.05
    far: float = 8.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"Intrinsics.{name} must be an int, got {value!r}")
            check_range(f"Intrinsics.{name}", value, 8, 4096)
        check_range("Intrinsics.fov", self.fov, 1.0, 170.0)
        check_range("Intrinsics.near", self.near, 1e-3, 10.0)
        check_range("Intrinsics.far", self.far, self.near * 1.01, 1e4)

    @property
    def fy(self) -> float:
        """Vertical focal length (pixels)."""
        return (self.height / 2.0) / math.tan(math.radians(self.fov) / 2.0)

    @property
    def fx(self) -> float:
        """Horizontal focal length (pixels): square pixels, so ``fy``."""
        return self.fy

    @property
    def cx(self) -> float:
        """Principal point, column (pixels)."""
        return self.width / 2.0

    @property
    def cy(self) -> float:
        """Principal point, row (pixels)."""
        return self.height / 2.0 - 1.0

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K (what ``cv2.solvePnP`` takes)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """Lens distortion coefficients (5,): zero, the renderer is an ideal pinhole."""
        return np.zeros(5)

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) of camera-frame points (n, 3) in front of the camera.

        Raises:
            ValueError: A point is not in front of the camera (z <= 0).
        """
        p = np.atleast_2d(np.asarray(points_camera, dtype=float))
        if p.shape[-1] != 3:
            raise ValueError(f"points_camera must have shape (n, 3), got {p.shape}")
        if np.any(p[:, 2] <= 0):
            raise ValueError("points_camera must lie in front of the camera (z > 0)")
        return np.column_stack([self.fx * p[:, 0] / p[:, 2] + self.cx,
                                self.fy * p[:, 1] / p[:, 2] + self.cy])


@dataclass(frozen=True)
class CameraMount:
    """Where a camera sits on a robot (body frame).

    Attributes:
        position: Optical centre in the body frame (m).
        axis: Optical axis in the body frame (unit after normalisation).
        up: A body direction that appears upward in the image (not along ``axis``).
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        pos = check_vector("CameraMount.position", self.position, 3)
        axis = check_vector("CameraMount.axis", self.axis, 3)
        up = check_vector("CameraMount.up", self.up, 3)
        if vec_norm(axis) < 1e-9:
            raise ValueError("CameraMount.axis must be a non-zero vector")
        if vec_norm(np.cross(axis, up)) < 1e-6 * vec_norm(axis) * vec_norm(up):
            raise ValueError(f"CameraMount.up {up.tolist()} must not be parallel to axis "
                             f"{axis.tolist()}")
        for name, v in (("position", pos), ("axis", axis / vec_norm(axis)), ("up", up)):
            object.__setattr__(self, name, tuple(float(x) for x in v))

    @staticmethod
    def gripper(gripper_point: Sequence[float], gripper_axis: Sequence[float]) -> CameraMount:
        """The envs' camera: at the gripper point, looking out along the gripper axis, body z up."""
        return CameraMount(tuple(gripper_point), tuple(gripper_axis), (0.0, 0.0, 1.0))


def optical_frame(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """R_wc (columns right, down, forward) of a camera looking along ``forward`` with ``up``
    upward in the image (pybullet's ``computeViewMatrix`` convention)."""
    fwd = np.asarray(forward, dtype=float)
    fwd = fwd / vec_norm(fwd)
    right = np.cross(fwd, np.asarray(up, dtype=float))
    norm = vec_norm(right)
    if norm < 1e-9:
        raise ValueError("camera up direction must not be parallel to the optical axis")
    right /= norm
    return np.column_stack([right, np.cross(fwd, right), fwd])


def look_at(eye: Sequence[float], target: Sequence[float],
            up: Sequence[float] = (0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """Pose ``(position, R_wc)`` of a camera at ``eye`` looking at ``target``."""
    p = check_vector("eye", eye, 3)
    t = check_vector("target", target, 3)
    return p, optical_frame(t - p, np.asarray(up, dtype=float))


@dataclass
class CameraFrame:
    """One camera image with everything needed to interpret it.

    Attributes:
        rgb: (H, W, 3) uint8 colour image.
        depth: (H, W) float32 metric depth along the optical axis (m).
        segmentation: (H, W) int32 world body id seen at each pixel (robots, loads,
            with a load's markers counted as the load); -1 for anything else
            (background, station walls).
        position: Camera centre in the world (m).
        rotation: R_wc, camera frame to world (3x3).
        intrinsics: The camera's intrinsics.
        time: World time of the frame (s).
    """

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    intrinsics: Intrinsics
    time: float

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (n, 3) in the camera frame."""
        return matmul(np.atleast_2d(np.asarray(points_world, dtype=float)) - self.position, self.rotation)


def segmentation_lookup(world: ZeroGWorld, extra: Mapping[int, int] | None = None) -> dict[int, int]:
    """pybullet body unique id -> world id for the world's robots and loads (plus ``extra``,
    e.g. marker quads -> their load)."""
    table = {world.body_uid(w): w for w in world.robot_ids + world.load_ids}
    table.update(extra or {})
    return table


def capture(world: ZeroGWorld, position: Sequence[float], rotation: np.ndarray,
            intrinsics: Intrinsics | None = None,
            uid_to_world: Mapping[int, int] | None = None) -> CameraFrame:
    """Render the world from a camera at ``position`` with orientation R_wc ``rotation``.

    Args:
        world: The world (its bodies need visual shapes: ``WorldConfig.visuals``).
        position: Camera centre (m, world).
        rotation: R_wc (3x3), camera frame to world.
        intrinsics: Image size and field of view (default :class:`Intrinsics`).
        uid_to_world: Segmentation map (default :func:`segmentation_lookup` of ``world``).
    """
    intr = intrinsics or Intrinsics()
    rot = np.asarray(rotation, dtype=float)
    if rot.shape != (3, 3):
        raise ValueError(f"rotation must be a 3x3 matrix R_wc, got shape {rot.shape}")
    pos = check_vector("camera position", position, 3)
    # the camera frame's z is the optical axis and -y points up in the image
    rgb, depth, seg = body_camera_frame(world.client, pos, rot, (0.0, 0.0, 1.0), (0.0, -1.0, 0.0),
                                        intr.width, intr.height, intr.fov, intr.near, intr.far)
    table = segmentation_lookup(world) if uid_to_world is None else uid_to_world
    size = max(int(seg.max()), max(table, default=0)) + 2
    lut = np.full(size, -1, dtype=np.int32)
    for uid, wid in table.items():
        lut[uid + 1] = wid
    return CameraFrame(rgb, depth, lut[seg + 1], pos, rot, intr, world.time)


@dataclass
class RobotCamera:
    """A camera fixed to a robot, drawn only when asked, at most at ``rate_hz``.

    Attributes:
        world: The world.
        robot: World id of the robot carrying the camera.
        intrinsics: Image size and field of view.
        mount: Pose of the camera on the robot. The default is the body origin looking
            along body -Y; the envs' camera is ``CameraMount.gripper(model.gripper_point,
            model.gripper_axis)``.
        rate_hz: Camera rate; :meth:`capture_if_due` returns a frame at most this often.
        uid_to_world: Extra segmentation entries (marker quads -> load ids).
    """

    world: ZeroGWorld
    robot: int
    intrinsics: Intrinsics = field(default_factory=Intrinsics)
    mount: CameraMount = field(default_factory=CameraMount)
    rate_hz: float = 10.0
    uid_to_world: Mapping[int, int] = field(default_factory=dict)
    _last: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        check_range("RobotCamera.rate_hz", self.rate_hz, 1e-3, 1e4)
        if self.robot not in self.world.robot_ids:
            raise ValueError(f"RobotCamera.robot {self.robot} is not a robot of the world "
                             f"(robot ids {self.world.robot_ids})")

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera ``(position, R_wc)`` from the robot's current true pose."""
        state = self.world.robot_state(self.robot)
        r_wb = state.rotation
        position = state.position + matvec(r_wb, np.asarray(self.mount.position))
        return position, optical_frame(matvec(r_wb, np.asarray(self.mount.axis)),
                                       matvec(r_wb, np.asarray(self.mount.up)))

    def capture(self) -> CameraFrame:
        """Render the camera's view now."""
        position, rotation = self.pose()
        table = segmentation_lookup(self.world, self.uid_to_world)
        self._last = self.world.time
        return capture(self.world, position, rotation, self.intrinsics, table)

    def capture_if_due(self) -> CameraFrame | None:
        """A frame if ``1 / rate_hz`` has passed since the last one (or none was taken)."""
        if self._last is not None and self.world.time - self._last < 1.0 / self.rate_hz - 1e-9:
            return None
        return self.capture()
