"""Load bodies for the pybullet tracking study: combined parameters -> a pybullet box
(and :func:`pd_model_from_params`, the PD controller's model of robot + load).

The paper's loads give *combined* robot + load parameters ``(m, p_off, J_s)``.
Subtracting the robot (mass ``m_r``, inertia ``J_r`` about ``P_c``) gives the
load's mass ``m_l = m - m_r``, CoM ``c_l = m p_off / m_l`` (body frame, from
``P_c``) and inertia about its CoM
``J_l = J_s - J_r - m_r S(p_off) - m_l S(c_l - p_off)`` with
``S(d) = (d'd) I - d d'``. The load is realisable when ``m_l > 0``, ``J_l`` is
positive definite and triangle-consistent, and ``|c_l| <= max_reach``. The
body is a box centred on ``c_l`` (zero CoM offset in its frame, axes along the
body axes), of cube size matching ``tr(J_l)`` (collision geometry only; the
robot-load pair does not collide once attached and there are no walls).

With the paper's distribution this almost never holds for the 6 kg
Space CoBot (the shares and their reasons: docs/estimation.md#load-distributions),
mostly because ``J_s`` (diagonal 0.15 kg m^2) is smaller than what the robot alone
contributes about ``P_s`` once ``p_off`` is about 0.1 m (``m_r |p_off|^2`` plus
the load's own parallel-axis term ``m_r^2 |p_off|^2 / m_l``). The pybullet
study therefore replaces each unrealisable draw by a CTB-like box of random
packing whose mass is the draw's load mass ``m - m_r`` when that is at least
0.5 kg (:func:`draw_pybullet_loads`), and records which loads were replaced.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from agents.estimation.loads_paper import (
    BoxLoad,
    PaperLoadDistribution,
    PaperLoadSampler,
    combine_robot_and_box,
    sample_ctb_box,
)
from agents.estimation.params import InertialParams, consistency_issues, parallel_axis
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel


class UnrealisableLoad(ValueError):
    """Combined parameters that no load held by this robot can produce."""


@dataclass(frozen=True)
class LoadBody:
    """A load body for ``world.add_load`` / ``world.attach``.

    Attributes:
        spec: The :class:`LoadSpec` (box frame at its centre, axes = robot body axes).
        centre_in_body: Box centre in the robot body frame (m).
        load_point: The box point (box frame) attached to the gripper point.
    """

    spec: LoadSpec
    centre_in_body: np.ndarray
    load_point: np.ndarray


def split_combined(model: CobotModel, params: InertialParams
                   ) -> tuple[float, np.ndarray, np.ndarray]:
    """Load mass, load CoM (body frame, from ``P_c``) and load inertia about its CoM.

    Args:
        model: The robot.
        params: Combined robot + load parameters.

    Returns:
        ``(m_l, c_l, J_l)``; not checked for physical consistency.
    """
    m_l = params.mass - model.mass
    if m_l <= 0.0:
        return m_l, np.full(3, np.nan), np.full((3, 3), np.nan)
    c_l = params.mass * params.com_offset / m_l
    j_robot = parallel_axis(model.inertia_matrix, model.mass, -params.com_offset)
    j_l = params.inertia_com - j_robot - parallel_axis(np.zeros((3, 3)), m_l,
                                                       c_l - params.com_offset)
    return float(m_l), c_l, 0.5 * (j_l + j_l.T)


def realisation_issues(model: CobotModel, params: InertialParams,
                       max_reach: float = 1.0) -> tuple[str, ...]:
    """Why ``params`` cannot be robot ``model`` + a load (empty if it can).

    Args:
        model: The robot.
        params: Combined parameters.
        max_reach: Largest distance (m) of the load CoM from the robot CoM.
    """
    m_l, c_l, j_l = split_combined(model, params)
    if m_l <= 0.0:
        return (f"combined mass {params.mass:.4g} kg is not above the robot's "
                f"{model.mass:.4g} kg",)
    issues = list(consistency_issues(m_l, j_l))
    reach = float(np.linalg.norm(c_l))
    if reach > max_reach:
        issues.append(f"load CoM {reach:.3f} m from the robot CoM (max_reach {max_reach} m)")
    return tuple(f"load: {s}" for s in issues)


def load_body_from_combined(model: CobotModel, params: InertialParams,
                            max_reach: float = 1.0, name: str = "load") -> LoadBody:
    """The load body that makes robot + load have exactly ``params`` (see module doc).

    Raises:
        UnrealisableLoad: With the reasons, when no such load exists.
    """
    issues = realisation_issues(model, params, max_reach)
    if issues:
        raise UnrealisableLoad("; ".join(issues))
    m_l, c_l, j_l = split_combined(model, params)
    side = float(np.clip(math.sqrt(2.0 * np.trace(j_l) / m_l), 0.05, 0.8))
    spec = LoadSpec(size=(side, side, side), mass=m_l, com_offset=(0.0, 0.0, 0.0),
                    inertia=tuple(map(tuple, j_l)), name=name)
    centre = np.asarray(c_l, dtype=float)
    return LoadBody(spec, centre, np.asarray(model.gripper_point, float) - centre)


def load_body_from_box(box: BoxLoad, name: str = "ctb") -> LoadBody:
    """:class:`LoadBody` of a :class:`BoxLoad` (its own geometry and grasp point)."""
    spec = LoadSpec(size=box.size, mass=box.mass, com_offset=tuple(box.com_offset),
                    inertia=tuple(map(tuple, box.inertia)), name=name)
    return LoadBody(spec, np.asarray(box.centre_in_body, float), np.asarray(box.load_point, float))


def draw_pybullet_loads(
    count: int,
    model: CobotModel,
    rng: np.random.Generator,
    distribution: str = "paper",
    ctb_type: str = "0.5",
    min_substitute_mass: float = 0.5,
) -> tuple[list[InertialParams], dict[str, object]]:
    """Combined parameters of loads that a pybullet world can hold.

    ``"paper"``: draws of the paper distribution (physical, see
    :class:`PaperLoadSampler`); a draw that no load can realise
    (:func:`realisation_issues`) is replaced by a CTB-like box of random
    packing whose mass is the draw's ``m - m_r`` when that is at least
    ``min_substitute_mass`` (otherwise a box of the CTB's own random mass).
    ``"ctb"``: CTB-like boxes (:func:`sample_ctb_box`).

    Returns:
        ``(loads, info)``; ``info`` has ``acceptance_rate`` (paper sampler),
        ``sources`` (per load ``"paper"`` or ``"ctb_substitute"``/``"ctb"``),
        ``realisable_fraction`` and the first reason of each replacement.
    """
    if distribution not in ("paper", "ctb"):
        raise ValueError(f"distribution must be 'paper' or 'ctb', got {distribution!r}")
    loads: list[InertialParams] = []
    sources: list[str] = []
    reasons: list[str] = []
    if distribution == "ctb":
        for _ in range(count):
            loads.append(combine_robot_and_box(model, sample_ctb_box(model, rng,
                                                                     ctb_type=ctb_type)))
            sources.append("ctb")
        return loads, {"acceptance_rate": 1.0, "sources": sources, "realisable_fraction": 1.0,
                       "replacement_reasons": reasons}
    sampler = PaperLoadSampler(PaperLoadDistribution(), rng)
    for _ in range(count):
        draw = sampler.sample()
        issues = realisation_issues(model, draw)
        if not issues:
            loads.append(draw)
            sources.append("paper")
            continue
        m_l = draw.mass - model.mass
        box = sample_ctb_box(model, rng, ctb_type=ctb_type,
                             total_mass=m_l if m_l >= min_substitute_mass else None)
        loads.append(combine_robot_and_box(model, box))
        sources.append("ctb_substitute")
        reasons.append(issues[0])
    return loads, {"acceptance_rate": sampler.acceptance_rate, "sources": sources,
                   "realisable_fraction": sources.count("paper") / max(count, 1),
                   "replacement_reasons": reasons}


# ------------------------------------------------------------------ references


def pd_model_from_params(model: CobotModel, params: InertialParams) -> CobotModel:
    """A :class:`CobotModel` with the combined mass and the inertia ``J_c`` about ``P_c``.

    PD + SO(3) (eq. 8-10) has no CoM-offset term: it applies ``F = m R^T p``
    and the eq. 10 moment about the body origin ``P_c``. The natural use of an
    estimate is therefore the combined mass and ``J_c`` (the inertia about the
    point the torques are computed about, eq. 16); the coupling terms
    ``m p_off x a`` (torque needed to accelerate an off-centre CoM) and
    ``m (w_dot x p_off + w x (w x p_off))`` (force to swing it) are left to the
    feedback. NMPC uses the full model (``NmpcModel.from_estimate``).
    """
    return dataclasses.replace(model, mass=float(params.mass),
                               inertia=tuple(map(tuple, params.inertia_body)))
