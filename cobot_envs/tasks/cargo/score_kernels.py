"""Compiled scores of the cargo tasks that see a load (approach, grasp).

Each score kernel takes its weights as the pack of a NamedTuple built from the task's
config by field name (:func:`~cobot_envs.tasks.packs.pack_fields`);
``tests/tasks/test_cargo_observations.py`` checks each against a numpy reference
written in the test.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cobot_envs.tasks.packs import indices
from cobot_envs.tasks.phases import Tolerance, within_jit


class ApproachWeights(NamedTuple):
    """The approach score's success tolerance and reward weights: each field the
    ``ApproachConfig`` field of the same name (``ApproachConfig.weights``)."""

    success_tolerance: float
    success_angle: float
    success_speed: float
    angle_weight: float
    view_reward: float
    energy_weight: float
    collision_penalty: float
    precision_weight: float
    precision_scale: float


class GraspWeights(NamedTuple):
    """The grasp score's reach and reward weights: each field the ``GraspConfig`` field of
    the same name (``GraspConfig.weights``)."""

    reach: float
    attach_bonus: float
    impulse_weight: float
    energy_weight: float


#: Entry names of the packs the kernels here read.
AW, GW = indices(ApproachWeights), indices(GraspWeights)


@njit(cache=True)
def approach_scores(err: np.ndarray, speed: np.ndarray, angle: np.ndarray, seen: np.ndarray,
                    prev_err: np.ndarray, prev_angle: np.ndarray, energy: np.ndarray,
                    collision: np.ndarray, w: np.ndarray, rewards: np.ndarray
                    ) -> tuple[bool, float, float, float, float]:
    """The approach task's per-robot rewards without the terminal bonus into ``rewards``
    (its Rewards section), from the D2 errors, speeds, gripper angles, views, last
    step's errors and angles, energies and collision costs.

    Returns:
        Whether every robot is within the success tolerance (:func:`within`) with the
        load in view, and the largest error, speed and angle and the share of robots
        seeing the load.
    """
    success = Tolerance(w[AW.success_tolerance], w[AW.success_angle], w[AW.success_speed],
                        np.inf)
    ok = True
    e_max, s_max, a_max, seen_sum = -np.inf, -np.inf, -np.inf, 0.0
    for i in range(err.shape[0]):
        v = 1.0 if seen[i] else 0.0
        r = ((prev_err[i] - err[i]) + w[AW.angle_weight] * (prev_angle[i] - angle[i])
             + w[AW.view_reward] * v - w[AW.energy_weight] * energy[i]
             - w[AW.collision_penalty] * collision[i])
        if w[AW.precision_weight]:
            kk = 1.0 / w[AW.precision_scale]
            r = r + w[AW.precision_weight] * (math.exp(-kk * err[i]) - math.exp(-kk * prev_err[i]))
        rewards[i] = r
        ok = ok and within_jit(err[i], angle[i], speed[i], 0.0, success) and seen[i]
        e_max, s_max, a_max = max(e_max, err[i]), max(s_max, speed[i]), max(a_max, angle[i])
        seen_sum += v
    return ok, e_max, s_max, a_max, seen_sum / err.shape[0]


@njit(cache=True)
def grasp_scores(dist: np.ndarray, speed: np.ndarray, angle: np.ndarray,
                 attached: np.ndarray, newly: np.ndarray, step_impulse: np.ndarray,
                 impulse_before: np.ndarray, prev: np.ndarray, energy: np.ndarray,
                 w: np.ndarray, rewards: np.ndarray
                 ) -> tuple[bool, float, float, float, float, float]:
    """The grasp task's per-robot rewards without the terminal bonus into ``rewards``
    (its Rewards section): progress of the gripper distances ``dist`` from ``prev``
    while not ``attached``, ``attach_bonus`` where ``newly`` attached, minus
    ``impulse_weight`` per N s of this step's contact impulse and the energy.

    Returns:
        Whether an unattached gripper is farther than ``reach``, and the largest
        distance, speed, angle, the share attached and the largest contact impulse
        before the grasp (``impulse_before``).
    """
    far = False
    d_max, s_max, a_max, i_max, share = -np.inf, -np.inf, -np.inf, -np.inf, 0.0
    for i in range(dist.shape[0]):
        free = 0.0 if attached[i] else 1.0
        rewards[i] = (((prev[i] - dist[i]) * free + w[GW.attach_bonus] * newly[i])
                      - w[GW.impulse_weight] * step_impulse[i] - w[GW.energy_weight] * energy[i])
        far = far or (not attached[i] and dist[i] > w[GW.reach])
        d_max, s_max, a_max = max(d_max, dist[i]), max(s_max, speed[i]), max(a_max, angle[i])
        i_max = max(i_max, impulse_before[i])
        share += 1.0 - free
    return far, d_max, s_max, a_max, share / dist.shape[0], i_max
