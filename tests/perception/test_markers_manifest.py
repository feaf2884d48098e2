"""Load manifest and marker geometry (pure numpy; no OpenCV)."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_envs.markers import (
    FACES,
    LoadManifest,
    MarkerConfig,
    face_frame,
    marker_corners,
    marker_texture,
    quad_mesh,
)


def test_manifest_gives_six_markers_per_load_on_the_faces() -> None:
    size = (0.502, 0.425, 0.248)
    man = LoadManifest([("a", size), ("b", (0.4, 0.3, 0.2))], first_id=3)
    assert sorted(man.entries) == list(range(3, 15))
    assert [e.load for e in man.markers_of("b")] == ["b"] * 6
    for e in man.markers_of("a"):
        axis, sign, _ = FACES[e.face]
        # the marker centre sits on its face, just outside the box
        assert e.position[axis] == pytest.approx(sign * (size[axis] / 2 + man.config.standoff))
        assert np.allclose(e.rotation[:, 2] * sign, np.eye(3)[axis])
        assert np.linalg.det(e.rotation) == pytest.approx(1.0)
        # quad fits the face; black square = 6/8 of the quad for 4x4 markers with 1 quiet cell
        others = [size[i] for i in range(3) if i != axis]
        assert e.quad_size <= min(others)
        assert e.size == pytest.approx(e.quad_size * 6 / 8)
        r_mb, t_mb = e.box_from_marker()
        assert np.allclose(r_mb @ e.position + t_mb, 0.0)


def test_manifest_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="unique"):
        LoadManifest([("a", (1, 1, 1)), ("a", (1, 1, 1))])
    with pytest.raises(ValueError, match="DICT_4X4_50 holds ids 0..49"):
        LoadManifest([(f"l{i}", (1, 1, 1)) for i in range(9)])
    with pytest.raises(ValueError, match="MarkerConfig.dictionary"):
        MarkerConfig(dictionary="DICT_9X9")
    with pytest.raises(ValueError, match="not in the manifest"):
        LoadManifest([("a", (1, 1, 1))]).entry(40)
    with pytest.raises(ValueError, match="size of load 'a'"):
        LoadManifest([("a", (1, -1, 1))])


def test_quad_mesh_corners_match_the_marker_frame_and_the_texture_cells() -> None:
    man = LoadManifest([("a", (0.5, 0.4, 0.3))])
    entries = man.markers_of("a")
    verts, idx, uvs, normals = quad_mesh(entries)
    assert verts.shape == (24, 3) and idx.shape == (36,) and uvs.shape == (24, 2)
    for k, e in enumerate(entries):
        quad = marker_corners(e.quad_size) @ e.rotation.T + e.position
        assert np.allclose(verts[4 * k:4 * k + 4], quad)
        assert np.allclose(normals[4 * k], e.rotation[:, 2])
        # cell k of the atlas, v bottom-up: TL vertex at (k/6, 1)
        assert np.allclose(uvs[4 * k], [k / 6, 1.0])
    # faces: right x up = outward normal
    for face in FACES:
        r = face_frame(face)
        assert np.allclose(np.cross(r[:, 0], r[:, 1]), r[:, 2])


def test_marker_texture_without_opencv_names_the_vision_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 -> ImportError
    with pytest.raises(ImportError, match=r"vision extra"):
        marker_texture(MarkerConfig(), [0, 1])


def test_marker_texture_draws_the_markers_opencv_reads_back() -> None:
    cv2 = pytest.importorskip("cv2")
    cfg = MarkerConfig()
    atlas = marker_texture(cfg, [3, 17])
    side = cfg.cells * cfg.pixels_per_cell
    assert atlas.shape == (side, 2 * side, 3) and atlas.dtype == np.uint8
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    padded = cv2.copyMakeBorder(atlas, 20, 20, 20, 20, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    _, ids, _ = cv2.aruco.ArucoDetector(dictionary).detectMarkers(padded)
    assert sorted(ids.ravel().tolist()) == [3, 17]
