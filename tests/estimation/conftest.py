"""Shared fixtures of the estimation tests."""

from __future__ import annotations

import numpy as np
import pytest

from agents.estimation.fourier import FourierTrajectory, rest_to_rest_coefficients
from agents.estimation.params import InertialParams

PERIOD = 20.0
PAPER_NOISE = (0.05, 0.05, 0.05, 0.03, 0.03, 0.03)


def make_trajectory(seed: int, n_harmonics: int = 3, scale: float = 0.02,
                    high_scale: float | None = None, n_low: int = 3,
                    rotate: tuple[bool, bool, bool] = (True, True, True)) -> FourierTrajectory:
    """Random rest-to-rest trajectory; harmonics above ``n_low`` get ``high_scale``."""
    rng = np.random.default_rng(seed)
    free = rng.normal(0.0, scale, (6, 2, n_harmonics - 1))
    if high_scale is not None and n_harmonics > n_low:
        free[:, :, n_low - 1:] = rng.normal(0.0, high_scale, (6, 2, n_harmonics - n_low))
    for axis, on in enumerate(rotate):
        if not on:
            free[3 + axis] = 0.0
    return FourierTrajectory(PERIOD, *rest_to_rest_coefficients(PERIOD, free))


@pytest.fixture
def traj_factory():  # noqa: ANN201 - returns the factory function
    """The :func:`make_trajectory` factory."""
    return make_trajectory


@pytest.fixture
def load() -> InertialParams:
    """A physical combined load with all ten parameters non-zero."""
    j = np.array([[0.20, -0.05, -0.06], [-0.05, 0.18, -0.055], [-0.06, -0.055, 0.16]])
    return InertialParams(mass=9.0, com_offset=[0.05, -0.07, 0.03], inertia_com=j)


@pytest.fixture
def trajectory() -> FourierTrajectory:
    """A generic three-harmonic excitation."""
    return make_trajectory(1)
