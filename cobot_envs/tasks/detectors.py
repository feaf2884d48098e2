"""Load detectors: where the cargo tasks' load observation comes from (``config.load_detector``).

A :class:`LoadDetector` turns a :class:`Frame` into the
:data:`cobot_envs.tasks.cargo.load_geometry.DETECTION_BLOCKS` rows of every robot and which
robots see the load. Two are registered:

* ``abstract`` (:class:`AbstractDetector`, the default): the true relative pose inside
  the detector's range and field of view, with Gaussian noise
  (:class:`cobot_envs.tasks.cargo.load_geometry.DetectorConfig`);
* ``markers``: ``agents.perception.detector:MarkerLoadDetector``, a camera per robot,
  ArUco detection, PnP, identification and a Kalman tracker (needs OpenCV, the
  ``vision`` extra). It is named here as a string and imported only when selected, so
  ``cobot_envs`` never imports ``agents`` or ``cv2``.

Both fill the same rows, so a policy trained on one runs on the other. A detector from
elsewhere registers with :func:`register_detector` (``"module:Class"`` or the class).

A task with several loads, one per robot (``unload``), needs a :class:`LoadEstimator`
(:func:`make_estimator`): each robot is given its target load and reads back its own
world-frame estimate of it (``markers`` is one).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.base import Frame
from cobot_envs.tasks.cargo import load_geometry
from cobot_envs.tasks.frame_geometry import RobotArrays
from cobot_envs.world.sim import ZeroGWorld

if TYPE_CHECKING:
    from cobot_envs.world.markers_visual import MarkerVisuals


@runtime_checkable
class LoadDetector(Protocol):
    """What a cargo task asks of its load detector.

    Attributes:
        needs_markers: The env must draw the loads' fiducial markers for it.
    """

    needs_markers: bool

    def reset(self, world: ZeroGWorld, robot_ids: list[int], load_ids: list[int],
              model: CobotModel, rng: np.random.Generator) -> None:
        """A new episode (the task's robots and loads, its random stream)."""

    def attach_markers(self, markers: MarkerVisuals | None) -> None:
        """The episode's marker quads (after :meth:`reset`)."""

    def rows(self, frame: Frame, points_box: np.ndarray, normals_box: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """``(seen (n,) bool, rows (n, DETECTION_LAYOUT.size))`` of load 0 at ``frame``
        (``points_box`` / ``normals_box``: each robot's grasp point and face normal)."""


@runtime_checkable
class LoadEstimator(LoadDetector, Protocol):
    """A load detector whose robots each track a target of their own (several loads)."""

    def set_targets(self, targets: list[int]) -> None:
        """The load index each robot looks for (-1: none)."""

    def estimates(self, frame: Frame) -> list[BodyState | None]:
        """Each robot's world-frame estimate of its target at ``frame`` (None: none)."""


class AbstractDetector:
    """Range, field of view and noise on the true pose (the tasks' historic detector).

    Args:
        config: Range, field of view and noise.
    """

    needs_markers = False

    def __init__(self, config: load_geometry.DetectorConfig) -> None:
        self.config = config
        self.model: CobotModel | None = None
        self.rng: np.random.Generator | None = None

    def reset(self, world: ZeroGWorld, robot_ids: list[int], load_ids: list[int],
              model: CobotModel, rng: np.random.Generator) -> None:
        """Keep the model and the task's random stream (the noise draws come from it)."""
        self.model, self.rng = model, rng

    def attach_markers(self, markers: MarkerVisuals | None) -> None:
        """Markers are not read."""

    def visible(self, r: RobotArrays, load: BodyState) -> np.ndarray:
        """Which robots see the load's centre (:func:`cobot_envs.tasks.cargo.load_geometry.visible`)."""
        assert self.model is not None, "reset() first"
        return load_geometry.visible(r, self.model, load.position, self.config)

    def rows(self, frame: Frame, points_box: np.ndarray, normals_box: np.ndarray,
             seen: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`LoadDetector.rows` (``seen``: already known visibility)."""
        assert self.model is not None and self.rng is not None, "reset() first"
        m, load = frame.measured, frame.loads[0]
        if seen is None:
            seen = self.visible(m, load)
        return seen, load_geometry.load_observation(m, self.model, load, points_box, normals_box, seen,
                                            self.config, self.rng)


def estimate_rows(frame: Frame, model: CobotModel, estimates: list[BodyState | None],
                  points_box: np.ndarray, normals_box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of robots that each hold their own load estimate (world frame; None: no
    estimate, the rows read 0), relative to their measured state, without added noise."""
    m = frame.measured
    out = np.zeros((m.n, load_geometry.DETECTION_LAYOUT.size))
    seen = np.array([e is not None for e in estimates], dtype=np.bool_)
    for i, est in enumerate(estimates):
        if est is None:
            continue
        one = RobotArrays(m.position[i:i + 1], m.quaternion[i:i + 1], m.rotation[i:i + 1],
                          m.velocity[i:i + 1], m.angular_velocity[i:i + 1])
        out[i] = load_geometry.load_observation(one, model, est, points_box[i:i + 1],
                                        normals_box[i:i + 1], seen[i:i + 1], None,
                                        np.random.default_rng(0))[0]
    return seen, out


#: Detector name -> ``"module:Class"`` (or the class); ``abstract`` is built in.
DETECTORS: dict[str, Any] = {"markers": "agents.perception.detector:MarkerLoadDetector"}


def register_detector(name: str, target: Any) -> None:
    """Make ``load_detector=name`` build ``target`` (a class, or ``"module:Class"`` imported
    when first selected). The class is called with the task's config."""
    if not isinstance(name, str) or not name or name == "abstract":
        raise ValueError(f"detector name must be a non-empty string other than 'abstract', got {name!r}")
    if isinstance(target, str) and target.count(":") != 1:
        raise ValueError(f"detector target must be 'module:Class', got {target!r}")
    DETECTORS[name] = target


def make_detector(name: str, config: Any) -> LoadDetector:
    """The detector ``name`` built for a task config (``abstract``: from ``config.detector``).

    Raises:
        ValueError: Unknown name.
        ImportError: The detector's module (or OpenCV, for ``markers``) is not installed.
    """
    if name == "abstract":
        return AbstractDetector(config.detector)
    if name not in DETECTORS:
        raise ValueError(f"load_detector must be one of {['abstract', *sorted(DETECTORS)]}, "
                         f"got {name!r}")
    target = DETECTORS[name]
    if isinstance(target, str):
        module, _, attr = target.partition(":")
        try:
            target = getattr(importlib.import_module(module), attr)
        except ImportError as exc:
            raise ImportError(f"load_detector={name!r} needs {module} and its dependencies "
                              f"({exc}); for 'markers' install the vision extra: "
                              "pip install -e '.[vision]'") from exc
    detector = target(config)
    if not isinstance(detector, LoadDetector):
        raise ValueError(f"load_detector {name!r} built a {type(detector).__name__}, which is "
                         "not a LoadDetector (needs_markers, reset, attach_markers, rows)")
    return detector


def make_estimator(name: str, config: Any) -> LoadEstimator:
    """The detector ``name`` (:func:`make_detector`) for a task with one target per robot.

    Raises:
        ValueError: ``abstract`` or a detector without per-robot targets.
    """
    if name == "abstract":
        raise ValueError("make_estimator: 'abstract' has no per-robot targets; pick a "
                         f"registered detector, one of {sorted(DETECTORS)}")
    detector = make_detector(name, config)
    if not isinstance(detector, LoadEstimator):
        raise ValueError(f"load_detector {name!r} built a {type(detector).__name__}, which has "
                         "no per-robot targets (set_targets, estimates): not usable here")
    return detector
