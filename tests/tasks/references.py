"""Independent numpy references of the tasks' compiled per-frame rules, shared by the task
tests (written from the rules' docstrings, not from the kernels)."""

from __future__ import annotations

import math

import numpy as np

from cobot_envs.tasks import frame_geometry, routes


def own_state(m: frame_geometry.RobotArrays, walls: frame_geometry.WallGeometry) -> np.ndarray:
    """The own-state blocks: position, velocity, R[:, 0], R[:, 1], rates, wall vector and
    distance."""
    vec, wd = walls.nearest(m.position)
    att = m.rotation[:, :, :2].transpose(0, 2, 1).reshape(m.n, 6)
    return np.concatenate([m.position, m.velocity, att, m.angular_velocity, vec, wd[:, None]],
                          axis=1)


def route(p: np.ndarray, g: np.ndarray, r: routes.RouteParams) -> np.ndarray:
    """The hatch route rule (the docstring of ``routes.route_into``)."""
    through, side = r.clear_length + 0.25, 1.0 if g[0] > r.hatch_x else -1.0
    gap = (p[0] - r.hatch_x) * side
    if gap >= 0.0:
        if gap < r.clear_length and abs(p[1]) < r.hatch_width / 2 and \
                abs(p[2]) < r.hatch_height / 2:
            return np.array([r.hatch_x + side * through, p[1], p[2]])
        return np.array(g, dtype=float)
    if -gap < r.margin and math.hypot(p[1], p[2]) < r.lateral_tol:
        return np.array([r.hatch_x + side * through, 0.0, 0.0])
    return np.array([r.hatch_x - side * (r.margin - 0.15), 0.0, 0.0])


def neighbours(m: frame_geometry.RobotArrays, k: int) -> np.ndarray:
    """``k`` nearest others of each robot (stable by index): rel. position, rel. velocity,
    1; zero-padded."""
    out = np.zeros((m.n, 7 * k))
    for i in range(m.n):
        d = np.linalg.norm(m.position - m.position[i], axis=1)
        d[i] = np.inf
        for s, j in enumerate(np.argsort(d, kind="stable")[:min(k, m.n - 1)]):
            out[i, 7 * s:7 * s + 7] = np.r_[m.position[j] - m.position[i],
                                            m.velocity[j] - m.velocity[i], 1.0]
    return out
