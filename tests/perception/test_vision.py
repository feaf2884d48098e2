"""Markers in camera images: an independent OpenCV detector, PnP accuracy, identification,
and markers leaving the dynamics alone. Skipped without OpenCV (the ``vision`` extra)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.loads import LoadSpec
from cobot_envs.markers import LoadManifest
from cobot_envs.world.camera import Intrinsics, look_at
from cobot_envs.world.sim import WorldConfig, ZeroGWorld

TARGET = np.array([5.0, 0.0, 0.0])


def test_import_cobot_envs_does_not_load_cv2() -> None:
    """Runs without OpenCV too: the core and the manifest never import it."""
    code = ("import sys, cobot_envs, cobot_envs.markers, cobot_envs.world.camera, "
            "agents.perception, agents.perception.tracker; "
            "bad = [m for m in ('cv2', 'torch', 'ray') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def _scene(decoy: bool = False) -> tuple[ZeroGWorld, LoadManifest, object, dict[str, int]]:
    from cobot_envs.world.markers_visual import MarkerVisuals  # needs cv2 to draw the textures

    world = ZeroGWorld(WorldConfig())
    spec = LoadSpec.ctb("ctb_1.0")
    ids = {"target": world.add_load(spec, TARGET)}
    sizes = [("target", spec.size)]
    if decoy:
        small = LoadSpec.ctb("ctb_0.5")
        ids["decoy"] = world.add_load(small, TARGET + np.array([0.2, 0.45, 0.3]))
        sizes.append(("decoy", small.size))
    manifest = LoadManifest(sizes, first_id=7)
    return world, manifest, MarkerVisuals(world, manifest, ids), ids


def test_independent_aruco_detector_finds_the_faced_marker_with_its_id() -> None:
    cv2 = pytest.importorskip("cv2")
    world, manifest, visuals, _ = _scene()
    eye, r_wc = look_at(TARGET - np.array([1.2, 0.0, 0.0]), TARGET)
    intr = Intrinsics(320, 240, 60.0)
    frame = visuals.capture(eye, r_wc, intr)
    # OpenCV straight, no code of the baseline
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    corners, ids, _ = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters()
                                              ).detectMarkers(frame.rgb)
    faced = next(e for e in manifest.markers_of("target") if e.face == "-x")
    assert ids is not None and ids.ravel().tolist() == [faced.marker_id] == [8]
    # its corners sit where the camera matrix projects the manifest's marker corners
    half = faced.size / 2
    corners_marker = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
    corners_box = corners_marker @ faced.rotation.T + faced.position
    expected = intr.project(frame.to_camera(TARGET + corners_box))
    assert np.abs(corners[0].reshape(4, 2) - expected).max() < 1.5
    # the segmentation counts the marker's pixels as the load
    col, row = np.round(expected.mean(axis=0)).astype(int)
    assert frame.segmentation[row, col] == world.load_ids[0]
    world.close()


@pytest.mark.parametrize("angle", [0.0, 30.0])
def test_pnp_pose_error_at_one_metre_is_within_bounds(angle: float) -> None:
    pytest.importorskip("cv2")
    from agents.perception.markers import MarkerPerception

    world, manifest, visuals, ids = _scene()
    intr = Intrinsics(640, 480, 60.0)
    perception = MarkerPerception(manifest, intr)
    faced = next(e for e in manifest.markers_of("target") if e.face == "-x")
    centre = TARGET + faced.position
    direction = Rotation.from_euler("z", angle, degrees=True).apply([-1.0, 0.0, 0.0])
    eye, r_wc = look_at(centre + 1.0 * direction, centre)
    frame = visuals.capture(eye, r_wc, intr)
    dets = [d for d in perception.detect(frame.rgb) if d.marker_id == faced.marker_id]
    assert len(dets) == 1 and dets[0].reprojection_error < 1.0
    measured = eye + r_wc @ dets[0].translation
    # bound: 2 cm at 1 m. The marker is about 70 px across and its rendered edges are
    # not anti-aliased, so its apparent size is quantised to about 1 px: up to 1.5 %
    # of the range along the optical axis (measured: 11 mm frontal, less at 30 deg);
    # across the axis the error is sub-millimetre.
    err = r_wc.T @ (measured - centre)
    assert abs(err[2]) < 0.02 and np.linalg.norm(err[:2]) < 0.003, err
    obs = perception.observe(frame)["target"]
    # box pose: the marker's attitude error moves the centre by its lever arm (0.25 m)
    assert np.linalg.norm(obs.position - TARGET) < 0.03
    assert Rotation.from_quat(obs.quaternion).magnitude() < np.radians(5.0)
    # its covariance is symmetric positive definite and covers the actual error
    # (chi-square 3 dof, 99.9 %: 16.3)
    cov = obs.covariance
    assert np.allclose(cov, cov.T) and np.linalg.eigvalsh(cov).min() > 0
    err = obs.position - TARGET
    assert err @ np.linalg.solve(cov[:3, :3], err) < 16.3
    world.close()


def test_target_is_identified_among_decoys() -> None:
    pytest.importorskip("cv2")
    from agents.perception.markers import MarkerPerception

    world, manifest, visuals, ids = _scene(decoy=True)
    intr = Intrinsics(640, 480, 60.0)
    perception = MarkerPerception(manifest, intr)
    eye, r_wc = look_at(TARGET + np.array([-1.5, -0.3, 0.1]), TARGET + np.array([0.0, 0.2, 0.15]))
    observations = perception.observe(visuals.capture(eye, r_wc, intr))
    assert set(observations) == {"target", "decoy"}
    for name, obs in observations.items():
        truth = world.load_state(ids[name])
        assert np.linalg.norm(obs.position - truth.position) < 0.05, name
    assert perception.identify(observations, "target") is observations["target"]
    with pytest.raises(ValueError, match="unknown target load"):
        perception.identify(observations, "nothing")
    world.close()


def test_markers_leave_the_dynamics_bitwise_unchanged() -> None:
    pytest.importorskip("cv2")
    from cobot_envs.world.markers_visual import MarkerVisuals

    def rollout(with_markers: bool) -> np.ndarray:
        world = ZeroGWorld(WorldConfig())
        a = world.add_load(LoadSpec.ctb("ctb_1.0"), TARGET, linear_velocity=(-0.4, 0.05, 0.0),
                           angular_velocity_body=(0.3, 0.5, -0.2))
        b = world.add_load(LoadSpec.ctb("ctb_0.5"), TARGET - np.array([1.0, 0.0, 0.0]))
        visuals = None
        if with_markers:
            manifest = LoadManifest([("a", LoadSpec.ctb("ctb_1.0").size),
                                     ("b", LoadSpec.ctb("ctb_0.5").size)])
            visuals = MarkerVisuals(world, manifest, {"a": a, "b": b})
        for _ in range(60):  # 2.5 s: the loads collide
            world.step(10)
            if visuals is not None:
                visuals.sync()
        states = world.body_states([a, b], "load")
        contacts = len(world.contacts())
        world.close()
        return np.concatenate([np.concatenate(s, axis=None) for s in states] + [[contacts]])

    assert rollout(False).tobytes() == rollout(True).tobytes()
