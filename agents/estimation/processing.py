"""Treating the measured data (paper section 6, Algorithm 1 lines 3-7).

1. Cut the record into complete periods (cycles) of ``N_s = T_f f_s`` samples.
2. Estimate the pose-noise std of each coordinate from the second
   differences of the record (robust median absolute deviation).
3. Detect transient cycles: a cycle is steady when its mean-square deviation
   from the mean of the late cycles is what the noise explains; the leading
   cycles up to the last non-steady one are discarded (not a fixed count).
4. Average the steady cycles (pose and wrench).
5. FFT of each averaged pose coordinate; keep harmonics ``0..n`` and zero those
   above; X, X_dot, X_ddot then follow analytically from eq. 25.

Harmonic count convention: :func:`fourier_fit` with ``n`` keeps harmonics
``1..n`` (plus the mean). Algorithm 1, line 6, read literally ("coefficients of
harmonics >= n are set to 0") keeps only ``n - 1`` harmonics, which makes the
selected ``n_filt`` one too high; we keep ``1..n`` so that ``n_filt`` equals
the number of harmonics actually present.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.estimation.fourier import FourierTrajectory

#: Default pose sampling rate of the estimation pipeline (Hz). The targets ask for 50 Hz or
#: faster; with white pose noise the parameter errors fall as 1 / sqrt(rate), and at the
#: paper's noise 150 Hz puts the medians of Fig. 8 inside its targets on every seed tried
#: (README). 150 divides the 300 Hz physics of the pybullet trackers.
DEFAULT_SAMPLE_HZ: float = 150.0


@dataclass(frozen=True)
class CycleData:
    """A record cut into complete cycles.

    Attributes:
        pose: Shape ``(C, N_s, 6)``.
        wrench: Shape ``(C, N_s, 6)``.
        sample_hz: Sampling rate f_s.
        period: T_f.
    """

    pose: np.ndarray
    wrench: np.ndarray
    sample_hz: float
    period: float

    @property
    def n_cycles(self) -> int:
        """Number of complete cycles C."""
        return int(self.pose.shape[0])

    @property
    def samples_per_cycle(self) -> int:
        """N_s."""
        return int(self.pose.shape[1])

    @property
    def times(self) -> np.ndarray:
        """Sample times within one cycle, ``j / f_s``."""
        return np.arange(self.samples_per_cycle) / self.sample_hz


def split_cycles(t: np.ndarray, pose: np.ndarray, wrench: np.ndarray, period: float) -> CycleData:
    """Cut a uniformly sampled record into complete cycles.

    The record must start at the start of a cycle; a trailing incomplete cycle
    is dropped.

    Args:
        t: Sample times (N,), uniform.
        pose: Measured poses (N, 6).
        wrench: Applied wrenches (N, 6).
        period: T_f.

    Returns:
        :class:`CycleData`.
    """
    t = np.asarray(t, dtype=float)
    pose = np.asarray(pose, dtype=float)
    wrench = np.asarray(wrench, dtype=float)
    if t.ndim != 1 or t.size < 8 or pose.shape != (t.size, 6) or wrench.shape != (t.size, 6):
        raise ValueError(f"need t (N,), pose (N,6), wrench (N,6) with N >= 8; got {t.shape}, "
                         f"{pose.shape}, {wrench.shape}")
    dt = np.diff(t)
    step = float(np.median(dt))
    if step <= 0 or np.max(np.abs(dt - step)) > 1e-6 * max(step, 1.0):
        raise ValueError("samples must be uniformly spaced in time")
    n_per_f = period / step
    n_per = round(n_per_f)
    if abs(n_per - n_per_f) > 1e-6 * n_per_f or n_per < 8:
        raise ValueError(f"period/dt = {n_per_f} must be an integer >= 8")
    cycles = t.size // n_per
    if cycles < 1:
        raise ValueError(f"record of {t.size} samples holds no complete cycle of {n_per}")
    used = cycles * n_per
    return CycleData(pose=pose[:used].reshape(cycles, n_per, 6),
                     wrench=wrench[:used].reshape(cycles, n_per, 6),
                     sample_hz=1.0 / step, period=float(period))


def estimate_noise_std(cycles: np.ndarray) -> np.ndarray:
    """Per-coordinate white-noise std from second differences (robust).

    For white noise of variance s^2 the second difference
    ``x[j+1] - 2 x[j] + x[j-1]`` has variance ``6 s^2``, while a smooth motion
    sampled well above its bandwidth contributes only ``x_ddot dt^2``. The
    median absolute deviation makes the estimate insensitive to start-up
    transients and occasional spikes (an FFT high-band estimate is not: a
    decaying transient leaks into every bin).

    Args:
        cycles: Shape ``(C, N_s, 6)`` (consecutive cycles).

    Returns:
        Std estimates, shape ``(6,)``.
    """
    x = cycles.reshape(-1, 6)
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return 1.482602218505602 * mad / np.sqrt(6.0)


@dataclass(frozen=True)
class TransientReport:
    """Outcome of transient-cycle detection.

    Attributes:
        first_steady: Index of the first cycle kept.
        statistic: Per-cycle noise-normalised mean-square deviation (C,).
        threshold: Threshold applied to ``statistic``.
    """

    first_steady: int
    statistic: np.ndarray
    threshold: float


def detect_transient_cycles(
    cycles: np.ndarray,
    noise_std: np.ndarray,
    *,
    factor: float = 1.5,
    min_cycles: int = 2,
    relative_floor: float = 1e-4,
) -> TransientReport:
    """Find the leading transient cycles.

    For each cycle ``c`` and coordinate ``i``, ``d_ci`` is the mean square of
    ``cycle_c - reference`` divided by ``s_i^2``, with ``reference`` the mean of
    the late cycles and ``s_i = max(noise_std_i, relative_floor * RMS_i)``
    (the floor makes noise-free data work). The statistic is ``mean_i d_ci``,
    about ``1 + 1/K`` for a steady cycle; a cycle is transient when it exceeds
    ``factor (1 + 1/K)``. Cycles before the last transient one are discarded,
    the reference is re-formed from the kept cycles, and the test is repeated.

    Args:
        cycles: Shape ``(C, N_s, 6)``.
        noise_std: Per-coordinate noise std (6,).
        factor: Threshold factor.
        min_cycles: Cycles always kept (the last ones).
        relative_floor: Noise floor relative to each coordinate's AC RMS.

    Returns:
        :class:`TransientReport`.
    """
    n_cyc = cycles.shape[0]
    min_cycles = max(1, min(min_cycles, n_cyc))
    rms = np.sqrt(np.mean((cycles[-1] - cycles[-1].mean(axis=0)) ** 2, axis=0))
    scale = np.maximum(np.asarray(noise_std, dtype=float), relative_floor * np.maximum(rms, 1e-12))
    first = n_cyc - max(min_cycles, n_cyc // 2)
    stat = np.zeros(n_cyc)
    thr = np.inf
    for _ in range(3):
        k = n_cyc - first
        ref = cycles[first:].mean(axis=0)
        stat = np.mean(np.mean((cycles - ref) ** 2, axis=1) / scale**2, axis=1)
        thr = factor * (1.0 + 1.0 / k)
        bad = np.nonzero(stat > thr)[0]
        new_first = int(bad[-1]) + 1 if bad.size else 0
        new_first = min(new_first, n_cyc - min_cycles)
        if new_first == first:
            break
        first = new_first
    return TransientReport(first_steady=first, statistic=stat, threshold=float(thr))


def fourier_fit(averaged_pose: np.ndarray, period: float, n_harmonics: int) -> FourierTrajectory:
    """Fourier-series fit of one averaged cycle keeping harmonics ``0..n``.

    FFT of each coordinate, coefficients of harmonics ``> n`` set to zero (see
    the module docstring for the difference with Algorithm 1 line 6).

    Args:
        averaged_pose: One cycle, shape ``(N_s, 6)``, samples at ``j T_f / N_s``.
        period: T_f.
        n_harmonics: n (must be below N_s / 2).

    Returns:
        The fitted :class:`FourierTrajectory`; its ``evaluate`` gives the
        filtered X and the analytic X_dot, X_ddot of eq. 25.
    """
    ns = averaged_pose.shape[0]
    if not 1 <= n_harmonics < ns / 2:
        raise ValueError(f"n_harmonics must be in [1, {ns / 2}), got {n_harmonics}")
    spec = np.fft.rfft(averaged_pose, axis=0)[: n_harmonics + 1]  # (n+1, 6)
    coeffs = np.empty((6, 2 * n_harmonics + 1))
    coeffs[:, 0] = spec[0].real / ns
    coeffs[:, 1:n_harmonics + 1] = 2.0 * spec[1:].real.T / ns
    coeffs[:, n_harmonics + 1:] = -2.0 * spec[1:].imag.T / ns
    return FourierTrajectory.from_position_coefficients(period, coeffs)
