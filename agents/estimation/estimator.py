"""Inertial parameter estimation from a tracked excitation (Algorithm 1, eq. 21-30).

:func:`estimate_inertial_parameters` takes the *measured* (noisy) pose and the
applied wrench, never the reference trajectory: cycles are cut, transient
cycles detected and dropped, steady cycles averaged, and for each harmonic
count ``n`` in ``n_ref..n_end`` the pose is filtered to harmonics ``1..n``,
differentiated analytically (eq. 25), the regressor built (eq. 18, 22) and the
least-squares problem (eq. 21, 24) solved through the QR factorisation of ``W``
(never forming ``(W^T W)^-1``).
The ``n`` with the least residual norm (eq. 28) is kept.

Output checks
-------------
* Identifiability: the singular values of the column-scaled ``W`` (numerical
  rank) and the linearised standard deviation of each parameter (pose noise
  through the regressor, plus the residual-based LS covariance) are compared
  with nominal parameter scales; parameters that cannot be determined are
  named in ``unidentifiable`` and no numbers are returned for the estimate.
* Physical consistency: ``m > 0``, ``J_s`` positive definite and
  triangle-consistent; otherwise ``physical`` is False with the reasons.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from agents.estimation.covariance import (
    parameter_covariance,
    percent_error_samples,
    physical_covariance,
)
from agents.estimation.params import PI_NAMES, InertialParams, inertia_to_vector
from agents.estimation.processing import (
    detect_transient_cycles,
    estimate_noise_std,
    fourier_fit,
    split_cycles,
)
from agents.estimation.regressor import (
    solve_least_squares,
    stack_regressor,
    stack_wrench,
    thin_svd,
)


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of Algorithm 1 and of the output checks.

    Attributes:
        n_ref: Harmonics of the reference trajectory (start of the search).
        n_end: Last harmonic count tried (``n_end >= n_ref``).
        pose_noise_std: Known pose-noise std (6,) for the error floor; None
            estimates it from the data's spectrum.
        wrench_noise_std: Wrench-noise std (6,) for the error floor (0 = none).
        transient_factor: Threshold factor of transient detection.
        min_cycles: Cycles always kept.
        parameter_scales: Nominal magnitudes of the ten entries of pi used to
            judge identifiability (kg, kg m, kg m^2).
        rank_rtol: Relative singular-value threshold of the scaled ``W``.
        max_relative_std: A parameter whose linearised std exceeds this
            fraction of its scale is unidentifiable.
        floor_draws: Gaussian draws used to turn the error floor into
            percent-error medians.
        seed: Seed of those draws.
    """

    n_ref: int = 3
    n_end: int = 10
    pose_noise_std: tuple[float, ...] | None = None
    wrench_noise_std: tuple[float, ...] = (0.0,) * 6
    transient_factor: float = 1.5
    min_cycles: int = 2
    parameter_scales: tuple[float, ...] = (10.0, 1.0, 1.0, 1.0) + (0.2,) * 6
    rank_rtol: float = 1e-8
    max_relative_std: float = 0.5
    floor_draws: int = 4000
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n_ref < 1 or self.n_end < self.n_ref:
            raise ValueError(f"EstimatorConfig needs 1 <= n_ref <= n_end, got n_ref={self.n_ref}, "
                             f"n_end={self.n_end}")
        if len(self.parameter_scales) != 10 or min(self.parameter_scales) <= 0:
            raise ValueError("EstimatorConfig.parameter_scales must be 10 positive numbers")
        if self.pose_noise_std is not None and len(self.pose_noise_std) != 6:
            raise ValueError("EstimatorConfig.pose_noise_std must have 6 entries")
        if len(self.wrench_noise_std) != 6:
            raise ValueError("EstimatorConfig.wrench_noise_std must have 6 entries")
        if self.transient_factor <= 1.0:
            raise ValueError(f"EstimatorConfig.transient_factor must be > 1, got "
                             f"{self.transient_factor}")


@dataclass
class EstimationResult:
    """Everything Algorithm 1 produces, plus diagnostics.

    Attributes:
        pi_hat: Estimated pi (eq. 19), or None when unidentifiable.
        params: Physical parameters (m, p_off, J_c, J_s), or None.
        cond_w: Condition number of W at the selected n.
        n_selected: Selected harmonic count n_filt.
        residual_norm: ||b - W pi_hat|| at n_filt (eq. 28).
        residuals: Residual norm for every n tried.
        cycles_total: Complete cycles in the record.
        cycles_used: Steady cycles averaged.
        transient_statistic: Per-cycle transient statistic.
        noise_std: Pose-noise std used for the floor (6,).
        estimated_noise_std: Pose-noise std estimated from the data (6,).
        singular_values: Singular values of the column-scaled W.
        unidentifiable: Names of parameters that cannot be determined.
        physical: True when the estimate is physically possible.
        consistency_issues: Reasons when ``physical`` is False.
        cov_pi: Linearised covariance of pi_hat (pose + wrench noise).
        std_pi: Its square-root diagonal.
        floor_percent: Median percent errors implied by ``cov_pi``.
        errors: Percent and absolute errors when the truth is given.
        wall_time_s: Processing wall time.
    """

    pi_hat: np.ndarray | None
    params: InertialParams | None
    cond_w: float
    n_selected: int
    residual_norm: float
    residuals: dict[int, float]
    cycles_total: int
    cycles_used: int
    transient_statistic: np.ndarray
    noise_std: np.ndarray
    estimated_noise_std: np.ndarray
    singular_values: np.ndarray
    unidentifiable: tuple[str, ...]
    physical: bool
    consistency_issues: tuple[str, ...]
    cov_pi: np.ndarray
    std_pi: np.ndarray
    floor_percent: dict[str, float] = field(default_factory=dict)
    errors: dict[str, float] | None = None
    wall_time_s: float = 0.0

    @property
    def identifiable(self) -> bool:
        """True when every parameter could be determined."""
        return not self.unidentifiable

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly summary."""
        return {
            "pi_hat": None if self.pi_hat is None else self.pi_hat.tolist(),
            "params": None if self.params is None else self.params.as_dict(),
            "cond_w": self.cond_w,
            "n_selected": self.n_selected,
            "residual_norm": self.residual_norm,
            "residuals": {str(k): v for k, v in self.residuals.items()},
            "cycles_total": self.cycles_total,
            "cycles_used": self.cycles_used,
            "noise_std": self.noise_std.tolist(),
            "estimated_noise_std": self.estimated_noise_std.tolist(),
            "unidentifiable": list(self.unidentifiable),
            "physical": self.physical,
            "consistency_issues": list(self.consistency_issues),
            "std_pi": self.std_pi.tolist(),
            "floor_percent": self.floor_percent,
            "errors": self.errors,
            "wall_time_s": self.wall_time_s,
        }


def percent_errors(truth: InertialParams, estimate: InertialParams) -> dict[str, float]:
    """Percent norm errors of eq. 29-30 and the matching absolute errors.

    Mass: ``|m_hat - m|``; inertia: 2-norm over the six entries of ``J_c``
    (also reported for ``J_s``); CoM offset: 2-norm of ``p_off_hat - p_off``.
    Each percentage divides by the norm of the true value. Signed mass error is
    included to expose bias.

    Args:
        truth: True parameters.
        estimate: Estimated parameters.

    Returns:
        Dict of floats (kg, m, kg m^2 and %).
    """
    jc_t, jc_e = inertia_to_vector(truth.inertia_body), inertia_to_vector(estimate.inertia_body)
    js_t, js_e = inertia_to_vector(truth.inertia_com), inertia_to_vector(estimate.inertia_com)
    d_off = float(np.linalg.norm(estimate.com_offset - truth.com_offset))
    d_m = estimate.mass - truth.mass
    return {
        "mass_abs": abs(d_m),
        "mass_signed": d_m,
        "mass_pct": 100.0 * abs(d_m) / abs(truth.mass),
        "inertia_abs": float(np.linalg.norm(jc_e - jc_t)),
        "inertia_pct": 100.0 * float(np.linalg.norm(jc_e - jc_t) / np.linalg.norm(jc_t)),
        "inertia_com_abs": float(np.linalg.norm(js_e - js_t)),
        "inertia_com_pct": 100.0 * float(np.linalg.norm(js_e - js_t) / np.linalg.norm(js_t)),
        "com_offset_abs": d_off,
        "com_offset_pct": 100.0 * d_off / max(float(np.linalg.norm(truth.com_offset)), 1e-12),
    }


def _unidentifiable(
    w: np.ndarray, residual: float, cov_pi: np.ndarray, config: EstimatorConfig
) -> tuple[tuple[str, ...], np.ndarray]:
    scales = np.asarray(config.parameter_scales)
    ws = w * scales
    _, s, vt = thin_svd(ws)
    bad = np.zeros(10, dtype=bool)
    null = s <= config.rank_rtol * s[0]
    if np.any(null):
        bad |= np.linalg.norm(vt[null], axis=0) > 1e-3
    ok_s = s[~null]
    if ok_s.size == 10:
        # Residual-based LS covariance: sigma^2 (Ws^T Ws)^-1 via the SVD of Ws.
        dof = max(w.shape[0] - 10, 1)
        sigma2 = residual**2 / dof
        var_ls = sigma2 * np.sum((vt.T / s) ** 2, axis=1)
        bad |= np.sqrt(var_ls) > config.max_relative_std
    with np.errstate(invalid="ignore"):
        std_floor = np.sqrt(np.clip(np.diag(cov_pi), 0.0, None))
    bad |= ~np.isfinite(std_floor) | (std_floor > config.max_relative_std * scales)
    return tuple(name for name, b in zip(PI_NAMES, bad, strict=True) if b), s


def estimate_inertial_parameters(
    t: np.ndarray,
    pose: np.ndarray,
    wrench: np.ndarray,
    period: float,
    config: EstimatorConfig | None = None,
    truth: InertialParams | None = None,
) -> EstimationResult:
    """Algorithm 1 on a measured record.

    Args:
        t: Uniform sample times (N,), starting at the start of a cycle.
        pose: Measured pose X (N, 6), Euler angles unwrapped.
        wrench: Applied body wrench [F; M] about P_c (N, 6).
        period: Excitation period T_f.
        config: :class:`EstimatorConfig` (defaults if None).
        truth: True parameters, to fill ``errors``.

    Returns:
        :class:`EstimationResult`.
    """
    cfg = config or EstimatorConfig()
    start = time.perf_counter()
    data = split_cycles(t, pose, wrench, period)
    noise_est = estimate_noise_std(data.pose)
    report = detect_transient_cycles(data.pose, noise_est, factor=cfg.transient_factor,
                                     min_cycles=cfg.min_cycles)
    steady = slice(report.first_steady, None)
    used = data.n_cycles - report.first_steady
    x_avg = data.pose[steady].mean(axis=0)
    b = stack_wrench(data.wrench[steady].mean(axis=0))
    times = data.times
    n_end = min(cfg.n_end, (data.samples_per_cycle - 1) // 2)
    if n_end < cfg.n_ref:
        raise ValueError(f"n_ref={cfg.n_ref} needs more than {2 * cfg.n_ref} samples per cycle")

    residuals: dict[int, float] = {}
    fits = {}
    for n in range(cfg.n_ref, n_end + 1):
        kin = fourier_fit(x_avg, period, n).evaluate(times)
        w = stack_regressor(*kin)
        pi_n, residuals[n] = solve_least_squares(w, b)  # eq. 24, 28
        fits[n] = (kin, w, pi_n)
    best = min(residuals.values())
    tol = best * 1e-9 + 1e-12 * max(float(np.linalg.norm(b)), 1e-300)
    n_sel = min(n for n, r in residuals.items() if r <= best + tol)
    kin, w, pi_hat = fits[n_sel]

    noise = noise_est if cfg.pose_noise_std is None else np.asarray(cfg.pose_noise_std, float)
    pi_lin = pi_hat if pi_hat[0] != 0 else np.asarray(cfg.parameter_scales)
    cov_pi = parameter_covariance(times, period, n_sel, *kin, pi=pi_lin, pose_noise_std=noise,
                                  averaged_samples=used * data.samples_per_cycle,
                                  wrench_noise_std=np.asarray(cfg.wrench_noise_std),
                                  cycles=used)
    unident, sing = _unidentifiable(w, residuals[n_sel], cov_pi, cfg)
    s_raw = thin_svd(w)[1]
    cond_w = float(s_raw[0] / s_raw[-1]) if s_raw[-1] > 0 else float("inf")

    params: InertialParams | None = None
    issues: tuple[str, ...] = ()
    floor: dict[str, float] = {}
    errors = None
    pi_out: np.ndarray | None = None
    if not unident:
        pi_out = pi_hat
        params = InertialParams.from_pi(pi_hat)
        issues = params.consistency_issues()
        ref = truth if truth is not None else params
        cov_phys = physical_covariance(ref.pi, cov_pi)
        draws = percent_error_samples(ref.mass, ref.com_offset, inertia_to_vector(ref.inertia_body),
                                      cov_phys, cfg.floor_draws, np.random.default_rng(cfg.seed))
        floor = {k: float(np.median(v)) for k, v in draws.items()}
        if truth is not None:
            errors = percent_errors(truth, params)
    else:
        issues = ("no estimate: unidentifiable parameters " + ", ".join(unident),)
    return EstimationResult(
        pi_hat=pi_out, params=params, cond_w=cond_w, n_selected=n_sel,
        residual_norm=residuals[n_sel], residuals=residuals, cycles_total=data.n_cycles,
        cycles_used=used, transient_statistic=report.statistic, noise_std=noise,
        estimated_noise_std=noise_est, singular_values=sing, unidentifiable=unident,
        physical=not issues, consistency_issues=issues, cov_pi=cov_pi,
        std_pi=np.sqrt(np.clip(np.diag(cov_pi), 0.0, None)), floor_percent=floor, errors=errors,
        wall_time_s=time.perf_counter() - start,
    )
