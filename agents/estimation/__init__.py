"""Inertial parameter estimation of a grasped load (paper section 6, Algorithm 1).

Modules:
    euler: Z-Y-X Euler kinematics (R, body rates and their derivatives).
    params: InertialParams, pi of eq. 19, parallel axis (eq. 16), consistency.
    regressor: gamma of eq. 18, W and b of eq. 22-23.
    fourier: Fourier-series trajectories of eq. 25, rest-to-rest coefficients.
    synthetic: Exact data from eq. 14-15.
    covariance: Linearised covariance of pi-hat under pose/wrench noise.
    excitation: Excitation design (eq. 26-27; J1, A- and D-optimal).
    processing: Cycle cutting, transient detection, averaging, FFT fit.
    estimator: Algorithm 1 with harmonic selection and output checks.
    loads_paper: Paper load distribution sampler and CTB-like boxes.
    study: Loads x trajectories study with a pluggable tracking callback.
    pybullet_tracking: Tracking callback flying the loaded robot in the pybullet world
        (NMPC or PD + SO(3)), load bodies realising combined parameters.
    pybullet_study: Model-based control with the estimate; weak-points table.
"""

from agents.estimation.estimator import (
    EstimationResult,
    EstimatorConfig,
    estimate_inertial_parameters,
    percent_errors,
)
from agents.estimation.excitation import (
    ExcitationBounds,
    ExcitationConfig,
    ExcitationDesign,
    design_excitation,
)
from agents.estimation.fourier import FourierTrajectory
from agents.estimation.load_bodies import draw_pybullet_loads
from agents.estimation.params import InertialParams
from agents.estimation.pybullet_tracking import PybulletTracking
from agents.estimation.study import PerfectTracking, run_estimation_study, summarise

__all__ = [
    "EstimationResult",
    "EstimatorConfig",
    "ExcitationBounds",
    "ExcitationConfig",
    "ExcitationDesign",
    "FourierTrajectory",
    "InertialParams",
    "PerfectTracking",
    "PybulletTracking",
    "design_excitation",
    "draw_pybullet_loads",
    "estimate_inertial_parameters",
    "percent_errors",
    "run_estimation_study",
    "summarise",
]
