"""Marker-based load perception: detection, pose by PnP, identification (OpenCV).

Pipeline of one camera frame:

1. ``cv2.aruco.ArucoDetector`` finds the markers' corners (sub-pixel refined);
   ids not in the :class:`~cobot_envs.markers.LoadManifest` are dropped.
2. ``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` gives each marker's pose in the
   camera frame from its four corners, the manifest's marker size and the
   camera's :class:`~cobot_envs.world.camera.Intrinsics` (K).
3. Each marker's pose on its load (manifest) turns it into the load's box-frame
   pose; when several markers of one load are seen, PnP on all their corners
   (Levenberg-Marquardt from the best marker's pose) fuses them. The camera pose
   puts the result in the world frame.
4. :meth:`MarkerPerception.identify` picks the target load among the others
   (decoys) by the identity the markers encode.

Needs the ``vision`` extra (``opencv-python-headless``); importing this module
without it raises an ImportError that says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from cobot_envs.markers import LoadManifest, marker_corners
from cobot_envs.world.camera import CameraFrame, Intrinsics

try:
    import cv2
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("agents.perception.markers needs OpenCV: install the vision extra "
                      "(pip install 'cobot-envs[vision]')") from exc


@dataclass(frozen=True)
class MarkerDetection:
    """One detected marker of the manifest.

    Attributes:
        marker_id: Marker id.
        corners: (4, 2) image corners, TL, TR, BR, BL (pixels).
        rotation: R_cm, marker frame to camera frame (3x3).
        translation: Marker centre in the camera frame (m).
        reprojection_error: RMS corner reprojection error of the PnP pose (pixels).
    """

    marker_id: int
    corners: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    reprojection_error: float


@dataclass(frozen=True)
class LoadObservation:
    """A load's box-frame pose measured from its markers.

    Attributes:
        load: Load identity (manifest).
        position: Box centre in the world (m).
        quaternion: Box attitude in the world (x, y, z, w).
        marker_ids: Ids of the markers that gave it.
        distance: Camera to box centre (m).
        covariance: (6, 6) first-order covariance of [position, attitude error]
            (world frame; attitude as a left rotation vector) from the corners'
            pixel noise: ``pixel_std^2 (J^T J)^-1`` with J the PnP Jacobian, plus
            ``covariance_floor``. It is
            large along the line of sight and, for a single marker seen head-on,
            for the out-of-plane attitude.
        time: Time of the frame (s).
    """

    load: str
    position: np.ndarray
    quaternion: np.ndarray
    marker_ids: tuple[int, ...]
    distance: float
    covariance: np.ndarray
    time: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        """R_wb of the box (3x3)."""
        return Rotation.from_quat(self.quaternion).as_matrix()


@dataclass
class MarkerPerception:
    """Detects the manifest's markers in RGB frames and turns them into load poses.

    Attributes:
        manifest: Marker ids, sizes and poses on the loads.
        intrinsics: The camera's intrinsics (K).
        max_reprojection_error: Marker poses whose RMS reprojection error exceeds
            this (pixels) are dropped (close up, the renderer's texture sampling leaves
            about 2 px on a 300 px marker).
        pixel_std: Corner noise (pixels) of the observation covariance. The
            renderer's hard edges quantise corners to about half a pixel, with
            errors correlated across the corners of a view (a marker looks a
            pixel too small or too large), hence a full pixel.
        covariance_floor: Standard deviations (m, rad) added to every
            observation's position and attitude variances, for what the corner
            model leaves out (with several markers it alone gives ~1 mm, 0.2 deg
            while rendered views err by a few mm).
        unknown_ids: Count of detected ids that are not in the manifest.
    """

    manifest: LoadManifest
    intrinsics: Intrinsics
    max_reprojection_error: float = 3.0
    pixel_std: float = 1.0
    covariance_floor: tuple[float, float] = (0.003, 0.01)
    unknown_ids: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not self.max_reprojection_error > 0:
            raise ValueError("MarkerPerception.max_reprojection_error must be > 0, got "
                             f"{self.max_reprojection_error}")
        if not self.pixel_std > 0 or min(self.covariance_floor) < 0:
            raise ValueError("MarkerPerception.pixel_std must be > 0 and covariance_floor >= 0, got "
                             f"{self.pixel_std}, {self.covariance_floor}")
        name = self.manifest.config.dictionary
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        self._k = self.intrinsics.matrix
        self._dist = self.intrinsics.distortion

    def detect(self, rgb: np.ndarray) -> list[MarkerDetection]:
        """The manifest's markers in an (H, W, 3) uint8 image, each with its PnP pose."""
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"rgb must be an (H, W, 3) uint8 image, got {img.shape} {img.dtype}")
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        out: list[MarkerDetection] = []
        if ids is None:
            return out
        for c, mid in zip(corners, ids.ravel()):
            if int(mid) not in self.manifest:
                self.unknown_ids += 1
                continue
            entry = self.manifest.entry(int(mid))
            obj = marker_corners(entry.size)
            img_pts = c.reshape(4, 2).astype(np.float64)
            ok, rvec, tvec = cv2.solvePnP(obj, img_pts, self._k, self._dist,
                                          flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if ok and not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
                # IPPE_SQUARE answers NaN (with ok) for an exactly fronto-parallel square,
                # which a renderer produces: fall back to the iterative solver
                ok, rvec, tvec = cv2.solvePnP(obj, img_pts, self._k, self._dist,
                                              flags=cv2.SOLVEPNP_ITERATIVE)
            if not ok or not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
                continue
            proj, _ = cv2.projectPoints(obj, rvec, tvec, self._k, self._dist)
            err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - img_pts) ** 2, axis=1))))
            if err > self.max_reprojection_error:
                continue
            out.append(MarkerDetection(int(mid), img_pts, cv2.Rodrigues(rvec)[0], tvec.ravel(), err))
        return out

    def load_poses(self, detections: Sequence[MarkerDetection], camera_position: np.ndarray,
                   camera_rotation: np.ndarray, time: float = 0.0) -> dict[str, LoadObservation]:
        """Box-frame world poses of the loads seen, one per load (its markers fused).

        Args:
            detections: Output of :meth:`detect`.
            camera_position: Camera centre in the world (m).
            camera_rotation: R_wc of the camera.
            time: Frame time recorded in the observations.
        """
        p_wc = np.asarray(camera_position, dtype=float)
        r_wc = np.asarray(camera_rotation, dtype=float)
        per_load: dict[str, list[MarkerDetection]] = {}
        for det in detections:
            per_load.setdefault(self.manifest.entry(det.marker_id).load, []).append(det)
        out: dict[str, LoadObservation] = {}
        for load, dets in per_load.items():
            r_cb, t_cb, obj = self._box_pose(dets)
            position = p_wc + r_wc @ t_cb
            quat = Rotation.from_matrix(r_wc @ r_cb).as_quat()
            cov = self._covariance(obj, r_cb, t_cb, r_wc)
            out[load] = LoadObservation(load, position, quat, tuple(d.marker_id for d in dets),
                                        float(np.linalg.norm(t_cb)), cov, time)
        return out

    def _box_pose(self, dets: Sequence[MarkerDetection]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Box pose in the camera (R_cb, t_cb) from one load's markers, and the box-frame
        corners used: the best marker's IPPE pose moved to the box centre, refined by
        Levenberg-Marquardt PnP on the corners of all its markers when it has several."""
        best = min(dets, key=lambda d: d.reprojection_error)
        r_mb, t_mb = self.manifest.entry(best.marker_id).box_from_marker()
        r_cb, t_cb = best.rotation @ r_mb, best.rotation @ t_mb + best.translation
        obj, img = [], []
        for det in dets:
            entry = self.manifest.entry(det.marker_id)
            obj.append(marker_corners(entry.size) @ entry.rotation.T + entry.position)
            img.append(det.corners)
        points = np.concatenate(obj)
        if len(dets) == 1:
            return r_cb, t_cb, points
        rvec, tvec = cv2.Rodrigues(r_cb)[0], t_cb.reshape(3, 1).copy()
        ok, rvec, tvec = cv2.solvePnP(points, np.concatenate(img), self._k, self._dist,
                                      rvec, tvec, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok or not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            return r_cb, t_cb, points  # the refinement failed: keep the best marker's pose
        return cv2.Rodrigues(rvec)[0], tvec.ravel(), points

    def _covariance(self, points: np.ndarray, r_cb: np.ndarray, t_cb: np.ndarray,
                    r_wc: np.ndarray) -> np.ndarray:
        """World-frame covariance of [position, attitude] (see :class:`LoadObservation`)."""
        rvec = cv2.Rodrigues(r_cb)[0]
        _, jac = cv2.projectPoints(points, rvec, t_cb.reshape(3, 1), self._k, self._dist)
        j = jac[:, :6]  # d(pixels) / d(rvec, tvec)
        cov_rt = self.pixel_std ** 2 * np.linalg.pinv(j.T @ j)
        # rotation-vector perturbation -> left (camera-frame) attitude error: SO(3) left Jacobian
        phi = rvec.ravel()
        theta = float(np.linalg.norm(phi))
        hat = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
        jl = np.eye(3)
        if theta > 1e-9:
            jl = (jl + (1 - np.cos(theta)) / theta ** 2 * hat
                  + (theta - np.sin(theta)) / theta ** 3 * hat @ hat)
        m = np.zeros((6, 6))  # [position_w, attitude_w] = m @ [rvec, tvec]
        m[0:3, 3:6] = r_wc
        m[3:6, 0:3] = r_wc @ jl
        floor = np.repeat(np.square(self.covariance_floor), 3)
        return m @ cov_rt @ m.T + np.diag(floor)

    def observe(self, frame: CameraFrame) -> dict[str, LoadObservation]:
        """:meth:`detect` then :meth:`load_poses` on a camera frame."""
        return self.load_poses(self.detect(frame.rgb), frame.position, frame.rotation, frame.time)

    def identify(self, observations: dict[str, LoadObservation], target: str) -> LoadObservation | None:
        """The target load's observation among all loads seen (decoys ignored), or None."""
        if target not in self.manifest.sizes:
            raise ValueError(f"unknown target load {target!r}; manifest loads: {self.manifest.loads}")
        return observations.get(target)


def draw_detections(rgb: np.ndarray, detections: Sequence[MarkerDetection], intrinsics: Intrinsics,
                    axis_length: float = 0.08) -> np.ndarray:
    """A copy of ``rgb`` with the detected markers outlined, their ids and their pose axes drawn."""
    bgr = cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR)
    if detections:
        corners = [d.corners.reshape(1, 4, 2).astype(np.float32) for d in detections]
        ids = np.array([[d.marker_id] for d in detections], dtype=np.int32)
        cv2.aruco.drawDetectedMarkers(bgr, corners, ids)
        for d in detections:
            cv2.drawFrameAxes(bgr, intrinsics.matrix, intrinsics.distortion,
                              cv2.Rodrigues(d.rotation)[0], d.translation, axis_length, 2)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
