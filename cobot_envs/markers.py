"""Fiducial markers on cargo loads: the load manifest and the marker geometry.

Every cargo bag carries one square ArUco / AprilTag marker on each of its six
faces. The :class:`LoadManifest` maps each marker id to the load it sits on
(its identity) and to the marker's pose in that load's box frame, so one
detected marker gives both which load is seen and where the load is.

Marker frame (the one OpenCV's ``SOLVEPNP_IPPE_SQUARE`` returns): origin at the
centre of the black square, x to the right and y up as a viewer facing the
marker sees it, z out of the face (towards the viewer). The square's corners
in this frame, in OpenCV's detection order (top-left, top-right, bottom-right,
bottom-left), are :func:`marker_corners`.

This module is pure numpy. Only :func:`marker_texture` needs OpenCV
(``cv2.aruco`` draws the marker bits); it imports cv2 when called and names
the ``vision`` extra when cv2 is missing. ``import cobot_envs`` never imports
cv2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cobot_envs.geometry.linalg import matvec
from cobot_envs.validation import check_range

#: Marker dictionaries of ``cv2.aruco`` (same names): (bits per side, number of ids).
DICTIONARIES: dict[str, tuple[int, int]] = {
    "DICT_4X4_50": (4, 50), "DICT_4X4_100": (4, 100), "DICT_4X4_250": (4, 250),
    "DICT_4X4_1000": (4, 1000), "DICT_5X5_50": (5, 50), "DICT_5X5_100": (5, 100),
    "DICT_5X5_250": (5, 250), "DICT_5X5_1000": (5, 1000), "DICT_6X6_50": (6, 50),
    "DICT_6X6_100": (6, 100), "DICT_6X6_250": (6, 250), "DICT_6X6_1000": (6, 1000),
    "DICT_APRILTAG_16h5": (4, 30), "DICT_APRILTAG_25h9": (5, 35),
    "DICT_APRILTAG_36h10": (6, 2320), "DICT_APRILTAG_36h11": (6, 587),
}

#: The six faces of a box: name -> (outward normal axis, its sign, the "up" axis of the marker).
#: Side faces (x, y) have the marker upright along +z; the top and bottom faces along +x.
FACES: dict[str, tuple[int, float, int]] = {
    "+x": (0, 1.0, 2), "-x": (0, -1.0, 2), "+y": (1, 1.0, 2), "-y": (1, -1.0, 2),
    "+z": (2, 1.0, 0), "-z": (2, -1.0, 0),
}

_VISION_HINT = ("marker textures need OpenCV's aruco module: install the vision extra "
                "(pip install 'cobot-envs[vision]', i.e. opencv-python-headless>=4.8)")


@dataclass(frozen=True)
class MarkerConfig:
    """How markers are drawn on the loads.

    Attributes:
        dictionary: A ``cv2.aruco`` predefined dictionary name (:data:`DICTIONARIES`).
        face_fraction: Side of the marker quad (black square plus its white quiet
            zone) as a fraction of the face's shorter edge, in (0, 1].
        quiet_cells: Width of the white quiet zone around the black square, in cells.
        pixels_per_cell: Texture pixels per marker cell (texture resolution).
        standoff: Height of the marker quad above the face (m), against z-fighting.
    """

    dictionary: str = "DICT_4X4_50"
    face_fraction: float = 0.9
    quiet_cells: int = 1
    pixels_per_cell: int = 16
    standoff: float = 0.002

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"MarkerConfig.dictionary must be one of {sorted(DICTIONARIES)}, "
                             f"got {self.dictionary!r}")
        check_range("MarkerConfig.face_fraction", self.face_fraction, 1e-3, 1.0)
        check_range("MarkerConfig.quiet_cells", self.quiet_cells, 0, 10)
        check_range("MarkerConfig.pixels_per_cell", self.pixels_per_cell, 1, 256)
        check_range("MarkerConfig.standoff", self.standoff, 0.0, 0.05)

    @property
    def bits(self) -> int:
        """Data bits per side of a marker of the dictionary."""
        return DICTIONARIES[self.dictionary][0]

    @property
    def capacity(self) -> int:
        """Number of distinct ids in the dictionary."""
        return DICTIONARIES[self.dictionary][1]

    @property
    def cells(self) -> int:
        """Cells across the whole quad: bits, the black border and the quiet zone."""
        return self.bits + 2 + 2 * self.quiet_cells

    def black_fraction(self) -> float:
        """Side of the black square over the side of the quad."""
        return (self.bits + 2) / self.cells


@dataclass(frozen=True)
class MarkerEntry:
    """One marker of the manifest.

    Attributes:
        marker_id: Id in the dictionary.
        load: Identity of the load it sits on.
        face: Face name (:data:`FACES`).
        size: Side of the black square (m), what PnP needs.
        quad_size: Side of the drawn quad including the quiet zone (m).
        position: Marker centre in the load's box frame (m).
        rotation: Marker frame in the box frame (3x3, columns x, y, z of the marker).
    """

    marker_id: int
    load: str
    face: str
    size: float
    quad_size: float
    position: np.ndarray
    rotation: np.ndarray

    def box_from_marker(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the load's box frame in the marker frame: (R_mb, t_mb)."""
        r_bm = self.rotation
        return r_bm.T, -matvec(r_bm.T, np.asarray(self.position, dtype=float))


def load_identity(index: int) -> str:
    """The manifest identity of a task's ``index``-th load (``load_0``, ``load_1`` ...)."""
    return f"load_{index}"


def marker_corners(size: float) -> np.ndarray:
    """The black square's corners in the marker frame (4, 3): TL, TR, BR, BL (OpenCV order)."""
    h = size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def face_frame(face: str) -> np.ndarray:
    """Marker frame of a box face in the box frame (3x3: columns right, up, outward normal)."""
    if face not in FACES:
        raise ValueError(f"face must be one of {list(FACES)}, got {face!r}")
    axis, sign, up_axis = FACES[face]
    normal = np.zeros(3)
    normal[axis] = sign
    up = np.zeros(3)
    up[up_axis] = 1.0
    right = np.cross(up, normal)
    return np.column_stack([right, up, normal])


class LoadManifest:
    """Marker id -> (load identity, marker pose on the load), for a set of loads.

    Ids are given out in order, six per load (one per face, in :data:`FACES`
    order), starting at ``first_id``.

    Args:
        loads: ``(identity, box size (x, y, z) in m)`` of each load.
        config: Marker settings.
        first_id: First marker id given out.

    Raises:
        ValueError: Duplicate identities, a bad size, or more markers than the
            dictionary holds.
    """

    def __init__(self, loads: Sequence[tuple[str, Sequence[float]]],
                 config: MarkerConfig | None = None, first_id: int = 0) -> None:
        self.config = config or MarkerConfig()
        names = [name for name, _ in loads]
        if len(set(names)) != len(names):
            raise ValueError(f"LoadManifest load identities must be unique, got {names}")
        last = first_id + len(FACES) * len(loads)
        if first_id < 0 or last > self.config.capacity:
            raise ValueError(f"LoadManifest needs marker ids {first_id}..{last - 1} but "
                             f"{self.config.dictionary} holds ids 0..{self.config.capacity - 1}; "
                             "use fewer loads or a larger dictionary")
        self.entries: dict[int, MarkerEntry] = {}
        self.sizes: dict[str, np.ndarray] = {}
        mid = first_id
        for name, size in loads:
            box = np.asarray(size, dtype=float)
            if box.shape != (3,) or not np.all(np.isfinite(box)) or np.any(box <= 0):
                raise ValueError(f"LoadManifest size of load {name!r} must be 3 positive "
                                 f"lengths, got {size!r}")
            self.sizes[name] = box
            for face, (axis, sign, _) in FACES.items():
                rot = face_frame(face)
                edges = [box[i] for i in range(3) if i != axis]
                quad = self.config.face_fraction * min(edges)
                pos = np.zeros(3)
                pos[axis] = sign * (box[axis] / 2.0 + self.config.standoff)
                self.entries[mid] = MarkerEntry(mid, name, face, quad * self.config.black_fraction(),
                                                quad, pos, rot)
                mid += 1

    @property
    def loads(self) -> list[str]:
        """Load identities, in manifest order."""
        return list(self.sizes)

    def __contains__(self, marker_id: object) -> bool:
        return marker_id in self.entries

    def entry(self, marker_id: int) -> MarkerEntry:
        """The manifest entry of ``marker_id``.

        Raises:
            ValueError: The id belongs to no load of the manifest.
        """
        found = self.entries.get(int(marker_id))
        if found is None:
            ids = sorted(self.entries)
            raise ValueError(f"marker id {marker_id} is not in the manifest (ids {ids[0]}..{ids[-1]})")
        return found

    def markers_of(self, load: str) -> list[MarkerEntry]:
        """The six markers of ``load`` in :data:`FACES` order."""
        if load not in self.sizes:
            raise ValueError(f"unknown load {load!r}; manifest loads: {self.loads}")
        return [e for e in self.entries.values() if e.load == load]


def marker_texture(config: MarkerConfig, marker_ids: Sequence[int]) -> np.ndarray:
    """An RGB atlas (H, W, 3) uint8 of the markers, one square cell each, left to right.

    Each cell is ``config.cells * config.pixels_per_cell`` pixels wide: the
    marker drawn by ``cv2.aruco.generateImageMarker`` inside its white quiet
    zone. :func:`quad_mesh` maps cell ``k`` onto the ``k``-th quad.

    Raises:
        ImportError: OpenCV (the ``vision`` extra) is not installed.
    """
    try:
        import cv2  # noqa: PLC0415 - optional dependency, only for drawing markers
    except ImportError as exc:
        raise ImportError(_VISION_HINT) from exc
    if not hasattr(cv2, "aruco"):
        raise ImportError(_VISION_HINT)
    ppc, quiet = config.pixels_per_cell, config.quiet_cells
    side = config.cells * ppc
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, config.dictionary))
    atlas = np.full((side, side * len(marker_ids)), 255, dtype=np.uint8)
    inner = (config.bits + 2) * ppc
    for k, mid in enumerate(marker_ids):
        img = cv2.aruco.generateImageMarker(dictionary, int(mid), inner)
        x0 = k * side + quiet * ppc
        atlas[quiet * ppc:quiet * ppc + inner, x0:x0 + inner] = img
    return np.repeat(atlas[:, :, None], 3, axis=2)


def quad_mesh(entries: Sequence[MarkerEntry]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One mesh of the markers' quads in the box frame, UV-mapped onto :func:`marker_texture`.

    Returns:
        vertices (4n, 3), triangle indices (6n,), texture coordinates (4n, 2)
        and normals (4n, 3). Texture v runs bottom-up (OpenGL), as pybullet's
        renderers read it.
    """
    n = len(entries)
    verts, uvs, norms, idx = [], [], [], []
    for k, e in enumerate(entries):
        h = e.quad_size / 2.0
        right, up, normal = e.rotation[:, 0], e.rotation[:, 1], e.rotation[:, 2]
        # TL, TR, BR, BL as a viewer facing the marker sees them
        for sx, sy in ((-1, 1), (1, 1), (1, -1), (-1, -1)):
            verts.append(e.position + h * (sx * right + sy * up))
            norms.append(normal)
        u0, u1 = k / n, (k + 1) / n
        uvs += [(u0, 1.0), (u1, 1.0), (u1, 0.0), (u0, 0.0)]
        b = 4 * k
        idx += [b, b + 2, b + 1, b, b + 3, b + 2]
    return (np.asarray(verts), np.asarray(idx, dtype=np.int64), np.asarray(uvs, dtype=float),
            np.asarray(norms))
