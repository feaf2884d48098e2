"""Data treatment and Algorithm 1 harmonic selection."""

from __future__ import annotations

import numpy as np
import pytest

from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters
from agents.estimation.processing import (
    detect_transient_cycles,
    estimate_noise_std,
    fourier_fit,
    split_cycles,
)
from agents.estimation.synthetic import synthetic_data

PERIOD = 20.0
PAPER_NOISE = (0.05, 0.05, 0.05, 0.03, 0.03, 0.03)


def test_fourier_fit_is_exact_for_band_limited_data(trajectory) -> None:  # noqa: ANN001
    t = np.arange(400) * PERIOD / 400
    x, xd, xdd = trajectory.evaluate(t)
    fit = fourier_fit(x, PERIOD, 3)
    fx, fxd, fxdd = fit.evaluate(t)
    np.testing.assert_allclose(fx, x, atol=1e-13)
    np.testing.assert_allclose(fxd, xd, atol=1e-13)
    np.testing.assert_allclose(fxdd, xdd, atol=1e-13)
    # Keeping n = 2 drops the third harmonic entirely (harmonics 1..n are kept).
    two = fourier_fit(x, PERIOD, 2)
    np.testing.assert_allclose(two.a, trajectory.a[:, :2], atol=1e-13)
    np.testing.assert_allclose(two.b, trajectory.b[:, :2], atol=1e-13)


def test_split_cycles_rejects_non_integer_period() -> None:
    t = np.arange(100) * 0.3
    with pytest.raises(ValueError, match="integer"):
        split_cycles(t, np.zeros((100, 6)), np.zeros((100, 6)), 1.0)


def test_noise_std_estimate(trajectory, load) -> None:  # noqa: ANN001
    data = synthetic_data(trajectory, load, cycles=4, sample_hz=50.0,
                          pose_noise_std=PAPER_NOISE, rng=np.random.default_rng(3))
    cyc = split_cycles(data.t, data.pose, data.wrench, PERIOD)
    np.testing.assert_allclose(estimate_noise_std(cyc.pose), PAPER_NOISE, rtol=0.05)


def test_transient_cycles_detected_with_noise(trajectory, load) -> None:  # noqa: ANN001
    data = synthetic_data(trajectory, load, cycles=10, sample_hz=50.0, pose_noise_std=PAPER_NOISE,
                          rng=np.random.default_rng(4), transient=(1.0, 10.0))
    cyc = split_cycles(data.t, data.pose, data.wrench, PERIOD)
    rep = detect_transient_cycles(cyc.pose, estimate_noise_std(cyc.pose))
    # Start-up error e^{-t/10}: RMS 0.3 m over cycle 0, 0.05 m over cycle 1, 0.007 m after.
    assert rep.first_steady == 2
    res = estimate_inertial_parameters(data.t, data.pose, data.wrench, PERIOD,
                                       EstimatorConfig(n_ref=3, n_end=6), truth=load)
    assert res.cycles_used == 8 and res.cycles_total == 10


def test_transient_cycles_detected_without_noise(trajectory, load) -> None:  # noqa: ANN001
    clean = synthetic_data(trajectory, load, cycles=6, sample_hz=25.0)
    cyc = split_cycles(clean.t, clean.pose, clean.wrench, PERIOD)
    assert detect_transient_cycles(cyc.pose, np.zeros(6)).first_steady == 0
    data = synthetic_data(trajectory, load, cycles=8, sample_hz=25.0, transient=(0.5, 5.0))
    cyc = split_cycles(data.t, data.pose, data.wrench, PERIOD)
    rep = detect_transient_cycles(cyc.pose, estimate_noise_std(cyc.pose))
    # Cycle c starts with error 0.5 e^{-4c} (RMS over the cycle about 0.35 of that):
    # 6e-5 m in cycle 2, 1e-6 m in cycle 3, against the noise-free floor of 1e-4 x the
    # smallest coordinate RMS (0.059 rad) = 5.9e-6.
    assert rep.first_steady == 3


def test_algorithm1_selects_true_harmonic_count(traj_factory, load) -> None:  # noqa: ANN001
    # Reference has 3 harmonics; the executed motion also carries harmonics 4 and 5.
    executed = traj_factory(7, n_harmonics=5, scale=0.02, high_scale=0.008)
    cfg = EstimatorConfig(n_ref=3, n_end=10, pose_noise_std=PAPER_NOISE)
    chosen = []
    for seed in range(3):
        data = synthetic_data(executed, load, cycles=10, sample_hz=50.0,
                              pose_noise_std=PAPER_NOISE, rng=np.random.default_rng(seed))
        res = estimate_inertial_parameters(data.t, data.pose, data.wrench, PERIOD, cfg)
        chosen.append(res.n_selected)
        r = res.residuals
        assert r[4] > r[5] and r[6] > r[5]
    assert chosen == [5, 5, 5]
