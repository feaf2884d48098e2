"""Excitation design (eq. 25-27): rest-to-rest, bounds, objectives."""

from __future__ import annotations

import numpy as np
import pytest

from agents.estimation.covariance import trajectory_covariance
from agents.estimation.excitation import (
    ExcitationBounds,
    ExcitationConfig,
    default_nominal_load,
    design_excitation,
    trajectory_cond,
)
from agents.estimation.fourier import FourierTrajectory, rest_to_rest_coefficients
from cobot_envs.robots.cobot import CobotModel

BOUNDS = ExcitationBounds.for_model(CobotModel())


def _small(objective: str, seed: int = 0) -> ExcitationConfig:
    return ExcitationConfig(period=20.0, n_harmonics=3, objective=objective, grid=30,
                            check_grid=500, restarts=1, maxiter=40, seed=seed)


def test_rest_to_rest_parameterisation_is_exact() -> None:
    free = np.random.default_rng(0).normal(size=(6, 2, 3))
    traj = FourierTrajectory(12.0, *rest_to_rest_coefficients(12.0, free))
    x, v, a = traj.evaluate(np.array([0.0, 12.0]))
    for q in (x, v, a):
        assert np.max(np.abs(q)) < 1e-12


def test_bounds_follow_the_model() -> None:
    model = CobotModel()
    b = ExcitationBounds.for_model(model, system_mass=10.0, system_inertia=0.4, margin=0.5)
    assert b.velocity[0] == pytest.approx(model.max_speed / np.sqrt(3))
    assert b.velocity[3] == pytest.approx(model.max_rate / np.sqrt(3))
    assert b.acceleration[0] == pytest.approx(0.5 * model.force_ball_radius / (np.sqrt(3) * 10))
    assert b.acceleration[3] == pytest.approx(0.5 * model.torque_ball_radius / (np.sqrt(3) * 0.4))
    with pytest.raises(ValueError, match="pose"):
        ExcitationBounds(velocity=(1.0,) * 6, acceleration=(1.0,) * 6, pose=(0.1,) * 5)


@pytest.mark.slow
@pytest.mark.parametrize("objective", ["j1", "a_optimal"])
def test_design_satisfies_rest_to_rest_and_bounds(objective: str) -> None:
    design = design_excitation(_small(objective), BOUNDS)
    traj = design.trajectory
    assert traj.rest_violation() < 1e-12
    t = np.linspace(0.0, traj.period, 20001)
    limits = (BOUNDS.pose, BOUNDS.velocity, BOUNDS.acceleration)
    for q, lim in zip(traj.evaluate(t), limits, strict=True):
        assert np.all(np.abs(q) <= np.asarray(lim) * (1 + 1e-9))
    # It uses the space: some bound is active (within 2 %).
    assert design.bound_ratio > 0.98
    assert np.isfinite(design.cond_w) and design.cond_w == pytest.approx(
        trajectory_cond(traj, samples=30), rel=1e-9)


@pytest.mark.slow
def test_covariance_objective_beats_j1_on_its_own_criterion() -> None:
    nominal = default_nominal_load()
    traces = {}
    for objective in ("j1", "a_optimal"):
        traj = design_excitation(_small(objective), BOUNDS).trajectory
        cov = trajectory_covariance(traj, nominal.pi, (0.05,) * 3 + (0.03,) * 3, 50.0, 10)
        scales = np.array([8.8] + [8.8 * 0.08] * 3 + [0.11] * 6)
        traces[objective] = float(np.trace(cov / np.outer(scales, scales)))
    assert traces["a_optimal"] < traces["j1"]


def test_bad_config_raises() -> None:
    with pytest.raises(ValueError, match="objective"):
        ExcitationConfig(objective="e_optimal")
    with pytest.raises(ValueError, match="n_harmonics"):
        ExcitationConfig(n_harmonics=1)
