"""Observation layouts: named blocks of a flat vector, and the blocks every task shares.

An :class:`ObsLayout` names the blocks of a task's observation; consumers index
observations only through its slices, compiled writers only through its
:meth:`~ObsLayout.offsets` (packs, :mod:`cobot_envs.tasks.packs`). Every task starts
with the robot's own state (:data:`OWN_STATE_BLOCKS`, written by the compiled
:func:`own_state_rows`) and ends with its ``k`` nearest neighbours
(:func:`neighbours_into`) and the time left (:func:`tail_blocks`).
``tests/test_kernels.py`` and ``tests/tasks/`` compare the compiled rows with numpy
references written in the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba import njit

from cobot_envs.tasks.packs import indices

if TYPE_CHECKING:
    from cobot_envs.tasks.frame_geometry import RobotArrays, WallGeometry

#: Entries per neighbour in a ``neighbors`` block: rel. position (3), rel. velocity (3), valid.
NEIGHBOUR_SIZE = 7
#: Entries per neighbour in a ``neighbor_course`` block (:func:`course_into`): closing speed,
#: time and distance of the closest approach.
COURSE_SIZE = 3


class ObsLayout:
    """An ordered list of named observation blocks: ``name -> slice`` of a flat vector.

    Consumers (policies, wrappers) index observations only through
    :attr:`slices` (no magic indices); :meth:`table` renders the docstring table.
    """

    def __init__(self, blocks: Sequence[tuple[str, int, str]]) -> None:
        self.blocks = tuple((str(n), int(s), str(d)) for n, s, d in blocks)
        names = [b[0] for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate observation block names: {names}")
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size, _ in self.blocks:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start
        self._offsets: dict[type, np.ndarray] = {}

    def offsets(self, at: type[NamedTuple]) -> np.ndarray:
        """The starts of the blocks named by the fields of the NamedTuple class ``at``, in
        its field order, as the int64 pack a compiled kernel reads (``pack[indices(at).f]``,
        :func:`~cobot_envs.tasks.packs.indices`): no literal offsets in kernels. A
        field with a default (e.g. ``-1``) may be absent from the layout. Computed once per
        class."""
        if at in self._offsets:
            return self._offsets[at]
        defaults: dict[str, Any] = at._field_defaults
        starts = []
        for name in at._fields:
            if name in self.slices:
                starts.append(self.slices[name].start)
            elif name in defaults:
                starts.append(int(defaults[name]))
            else:
                raise ValueError(f"{at.__name__} needs the observation block {name!r}; "
                                 f"the layout has {list(self.slices)}")
        self._offsets[at] = np.array(starts, dtype=np.int64)
        return self._offsets[at]

    def split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The named views of one observation vector (or a batch, last axis)."""
        return {name: obs[..., sl] for name, sl in self.slices.items()}

    def table(self) -> str:
        """A Markdown table of the blocks (for docs)."""
        rows = ["| slice | name | size | meaning |", "|---|---|---|---|"]
        for name, size, doc in self.blocks:
            sl = self.slices[name]
            rows.append(f"| {sl.start}:{sl.stop} | {name} | {size} | {doc} |")
        return "\n".join(rows)


#: The robot's own state, first block of every task's observation.
OWN_STATE_BLOCKS: tuple[tuple[str, int, str], ...] = (
    ("position", 3, "own position, world frame (m)"),
    ("velocity", 3, "own linear velocity, world frame (m/s)"),
    ("attitude", 6, "first two columns of own rotation matrix R (world <- body)"),
    ("angular_velocity", 3, "own body rates (rad/s)"),
    ("wall", 4, "vector to the nearest wall point, world frame (m), and its distance"),
)


class OwnStateAt(NamedTuple):
    """Starts of the own-state blocks (:data:`OWN_STATE_BLOCKS`)."""

    position: int
    velocity: int
    attitude: int
    angular_velocity: int
    wall: int


#: Entry names of the own-state pack :func:`own_state_rows` reads.
OWN = indices(OwnStateAt)
_OWN_LAYOUT = ObsLayout(OWN_STATE_BLOCKS)  # the layout of :func:`own_state`


def tail_blocks(k: int) -> list[tuple[str, int, str]]:
    """The blocks every task ends with: ``k`` nearest neighbours and the time left."""
    return [("neighbors", NEIGHBOUR_SIZE * k, "k nearest robots: rel. position, rel. velocity, valid"),
            ("time_left", 1, "fraction of the episode time left")]


def course_block(k: int) -> tuple[str, int, str]:
    """The opt-in block of :func:`course_into` for ``k`` neighbours (a task appends it after
    :func:`tail_blocks`, so the blocks before it keep their offsets)."""
    return ("neighbor_course", COURSE_SIZE * k,
            "k nearest robots, same order: closing speed (m/s), time (s, up to the horizon) "
            "and distance (m) of the closest approach at constant velocities")


def own_state(robots: RobotArrays, walls: WallGeometry) -> np.ndarray:
    """The own-state blocks (:data:`OWN_STATE_BLOCKS`) of every robot, (n, 19): what a new
    task's observation starts with (the compiled :func:`own_state_rows` on a layout of
    just those blocks)."""
    wall_vec, wall_dist = robots.walls(walls)
    out = np.empty((robots.position.shape[0], _OWN_LAYOUT.size))
    own_state_rows(robots.position, robots.velocity, robots.rotation, robots.angular_velocity,
                   wall_vec, wall_dist, _OWN_LAYOUT.offsets(OwnStateAt), out)
    return out


@njit(cache=True)
def neighbours_into(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int, i: int,
                    out: np.ndarray) -> None:
    """Robot ``i``'s block of :func:`nearest_neighbours` into ``out`` (7 k, zeroed)."""
    order = np.argsort(dist[i], kind="mergesort")  # stable; self (inf) sorts last
    for s in range(min(k, dist.shape[0] - 1)):
        j = order[s]
        b = NEIGHBOUR_SIZE * s
        for a in range(3):
            out[b + a] = rel[i, j, a]
            out[b + 3 + a] = vel[j, a] - vel[i, a]
        out[b + 6] = 1.0


@njit(cache=True)
def course_into(nb: np.ndarray, k: int, horizon: float, out: np.ndarray) -> None:
    """Collision-course features of the ``k`` neighbours of a ``neighbors`` block ``nb``
    (:func:`neighbours_into`) into ``out`` (3 k, zeroed; padded neighbours stay 0): with
    ``r``, ``v`` the neighbour's relative position and velocity, the closing speed
    ``-r.v / |r|``, the time of the closest approach ``t = clip(-r.v / |v|^2, 0, horizon)``
    and its distance ``|r + v t|`` (the current distance when the two move apart)."""
    for s in range(k):
        b = NEIGHBOUR_SIZE * s
        if nb[b + 6] == 0.0:
            continue
        rr, rv, vv = 0.0, 0.0, 0.0
        for a in range(3):
            rr += nb[b + a] * nb[b + a]
            rv += nb[b + a] * nb[b + 3 + a]
            vv += nb[b + 3 + a] * nb[b + 3 + a]
        d = np.sqrt(rr)
        t = 0.0
        if vv > 0.0:
            t = min(max(-rv / vv, 0.0), horizon)
        c2 = 0.0
        for a in range(3):
            x = nb[b + a] + nb[b + 3 + a] * t
            c2 += x * x
        o = COURSE_SIZE * s
        out[o] = -rv / d if d > 0.0 else 0.0
        out[o + 1] = t
        out[o + 2] = np.sqrt(c2)


@njit(cache=True)
def nearest_neighbours(rel: np.ndarray, dist: np.ndarray, vel: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` nearest other robots of each robot, nearest first (ties by index):
    ``[rel position (3), rel velocity (3), 1]`` each, zero-padded; shape (n, 7 k)."""
    n = dist.shape[0]
    out = np.zeros((n, NEIGHBOUR_SIZE * k))
    for i in range(n):
        neighbours_into(rel, dist, vel, k, i, out[i])
    return out


@njit(cache=True)
def own_state_rows(pos: np.ndarray, vel: np.ndarray, rot: np.ndarray, rate: np.ndarray,
                   wall_vec: np.ndarray, wall_dist: np.ndarray, at: np.ndarray,
                   out: np.ndarray) -> None:
    """The own-state blocks of each robot into ``out`` at the starts ``at`` (a pack of
    :class:`OwnStateAt`, or of a layout NamedTuple that begins with its fields):
    position, velocity, the first two columns of R, body rates, vector and distance to
    the nearest wall."""
    p, v, r, w, d = (at[OWN.position], at[OWN.velocity], at[OWN.attitude],
                     at[OWN.angular_velocity], at[OWN.wall])
    for i in range(pos.shape[0]):
        for a in range(3):
            out[i, p + a] = pos[i, a]
            out[i, v + a] = vel[i, a]
            out[i, r + a] = rot[i, a, 0]
            out[i, r + 3 + a] = rot[i, a, 1]
            out[i, w + a] = rate[i, a]
            out[i, d + a] = wall_vec[i, a]
        out[i, d + 3] = wall_dist[i]
