"""Pybullet tracking callback: load realisation, noise-free accuracy (mass < 0.5 %, inertia and
CoM offset < 2 %), CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters
from agents.estimation.excitation import ExcitationConfig, design_excitation
from agents.estimation.load_bodies import (
    UnrealisableLoad,
    draw_pybullet_loads,
    load_body_from_box,
    load_body_from_combined,
    pd_model_from_params,
    realisation_issues,
)
from agents.estimation.loads_paper import combine_robot_and_box, sample_ctb_box
from agents.estimation.params import InertialParams, parallel_axis
from agents.estimation.pybullet_study import weak_points_markdown
from agents.estimation.pybullet_tracking import PybulletTracking
from baselines.paper.fig8_estimate import main
from cobot_envs.robots.cobot import CobotModel

MODEL = CobotModel()
NOISE_FREE = (0.0,) * 6


def _recombine(model: CobotModel, centre: np.ndarray, com_offset: np.ndarray, mass: float,
               inertia: np.ndarray) -> InertialParams:
    """Robot + a load body (box frame aligned with the body axes) about the combined CoM."""
    c_l = np.asarray(centre) + np.asarray(com_offset)
    m = model.mass + mass
    p_off = mass * c_l / m
    j_s = parallel_axis(model.inertia_matrix, model.mass, -p_off) + parallel_axis(
        inertia, mass, c_l - p_off)
    return InertialParams(mass=m, com_offset=p_off, inertia_com=j_s)


@pytest.fixture(scope="module")
def excitation():  # noqa: ANN201
    """A J1 excitation design (T_f = 20 s, n = 3)."""
    return design_excitation(ExcitationConfig(seed=0, restarts=1)).trajectory


@pytest.fixture(scope="module")
def ctb_load() -> InertialParams:
    """Combined parameters of the robot holding a CTB-like box."""
    return combine_robot_and_box(MODEL, sample_ctb_box(MODEL, np.random.default_rng(5)))


def _errors(track: PybulletTracking, traj, load, seed: int = 0):  # noqa: ANN001, ANN202
    t, pose, wrench, sat = track(traj, MODEL, load, seed)
    res = estimate_inertial_parameters(t, pose, wrench, traj.period,
                                       EstimatorConfig(n_ref=3, n_end=10), truth=load)
    return res, (t, pose, wrench, sat)


def test_load_body_reproduces_the_combined_parameters(ctb_load: InertialParams) -> None:
    body = load_body_from_combined(MODEL, ctb_load)
    again = _recombine(MODEL, body.centre_in_body, np.asarray(body.spec.com_offset),
                       body.spec.mass, body.spec.inertia_matrix)
    assert again.mass == pytest.approx(ctb_load.mass, rel=1e-12)
    np.testing.assert_allclose(again.com_offset, ctb_load.com_offset, atol=1e-12)
    np.testing.assert_allclose(again.inertia_com, ctb_load.inertia_com, atol=1e-12)
    # the grasp point coincides with the gripper point
    np.testing.assert_allclose(body.centre_in_body + body.load_point, MODEL.gripper_point)
    box = sample_ctb_box(MODEL, np.random.default_rng(5))
    from_box = load_body_from_box(box)
    assert from_box.spec.mass == pytest.approx(box.mass)


def test_unrealisable_draws_are_detected_and_substituted() -> None:
    light = InertialParams(mass=MODEL.mass - 0.5, com_offset=np.zeros(3),
                           inertia_com=np.diag([0.2, 0.2, 0.2]))
    assert "not above the robot" in realisation_issues(MODEL, light)[0]
    with pytest.raises(UnrealisableLoad):
        load_body_from_combined(MODEL, light)
    # an off-centre CoM with a small inertia: J_l cannot be positive definite
    tight = InertialParams(mass=9.0, com_offset=[0.1, 0.0, 0.0],
                           inertia_com=np.diag([0.15, 0.15, 0.15]))
    assert any("positive definite" in s for s in realisation_issues(MODEL, tight))
    loads, info = draw_pybullet_loads(12, MODEL, np.random.default_rng(0))
    assert len(loads) == 12 and len(info["sources"]) == 12
    assert info["realisable_fraction"] < 0.2  # the paper's draws rarely fit the 6 kg robot
    assert all(not realisation_issues(MODEL, p) for p in loads)
    assert 0.0 < info["acceptance_rate"] < 1.0


@pytest.mark.slow
def test_noise_free_pd_run_meets_the_accuracy_targets(excitation, ctb_load) -> None:  # noqa: ANN001
    track = PybulletTracking("pd", cycles=3, sample_hz=50.0, pose_noise_std=NOISE_FREE)
    res, (t, pose, wrench, sat) = _errors(track, excitation, ctb_load)
    assert t.shape == (3000,) and pose.shape == (3000, 6) and wrench.shape == (3000, 6)
    assert 0.0 <= sat <= 1.0 and res.cycles_used == 2  # the first cycle is a transient
    e = res.errors
    assert e["mass_pct"] < 0.5 and e["inertia_pct"] < 2.0 and e["com_offset_pct"] < 2.0
    assert e["mass_pct"] < 0.05 and e["inertia_pct"] < 0.1 and e["com_offset_pct"] < 0.1
    info = track.last_info
    assert info["rms_position_m"] > 5e-3  # PD on the robot-only model tracks poorly ...
    # ... so the reference is not the executed motion: built from it, W is wrong
    x, _, _ = excitation.shifted(np.r_[track.start_position, 0, 0, 0]).evaluate(t)
    ref_res = estimate_inertial_parameters(t, x, wrench, excitation.period,
                                           EstimatorConfig(n_ref=3, n_end=10), truth=ctb_load)
    assert ref_res.errors is None or ref_res.errors["inertia_pct"] > 10 * e["inertia_pct"]


@pytest.mark.slow
def test_noise_free_nmpc_run_meets_the_accuracy_targets(excitation, ctb_load) -> None:  # noqa: ANN001
    track = PybulletTracking("nmpc", cycles=3, pose_noise_std=NOISE_FREE)
    res, _ = _errors(track, excitation, ctb_load)
    e = res.errors
    assert e["mass_pct"] < 0.5 and e["inertia_pct"] < 2.0 and e["com_offset_pct"] < 2.0
    assert e["mass_pct"] < 0.05 and e["inertia_pct"] < 0.1 and e["com_offset_pct"] < 0.1
    assert track.last_info["controller_model"] == "robot"
    assert track.last_info["fallbacks"] == 0


@pytest.mark.slow
def test_wrench_timing_matters(excitation, ctb_load) -> None:  # noqa: ANN001
    good, _ = _errors(PybulletTracking("pd", cycles=3, sample_hz=50.0, pose_noise_std=NOISE_FREE),
                      excitation, ctb_load)
    unshifted, _ = _errors(PybulletTracking("pd", cycles=3, sample_hz=50.0, pose_noise_std=NOISE_FREE,
                                            wrench_shift_substeps=0.0), excitation, ctb_load)
    instant, _ = _errors(PybulletTracking("pd", cycles=3, sample_hz=50.0, pose_noise_std=NOISE_FREE,
                                          wrench_window=False), excitation, ctb_load)
    g, u, i = good.errors, unshifted.errors, instant.errors
    assert g["inertia_pct"] < u["inertia_pct"] < i["inertia_pct"]
    # zero-order-hold sampling at the control instants: an order of magnitude worse
    assert i["com_offset_pct"] > 5 * g["com_offset_pct"]


@pytest.mark.slow
def test_noise_is_added_and_seeded(excitation, ctb_load) -> None:  # noqa: ANN001
    clean = PybulletTracking("pd", cycles=1, pose_noise_std=NOISE_FREE)(excitation, MODEL,
                                                                          ctb_load, 3)
    noisy = PybulletTracking("pd", cycles=1)
    a = noisy(excitation, MODEL, ctb_load, 3)
    b = noisy(excitation, MODEL, ctb_load, 3)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], clean[2])  # noise never reaches the controller
    std = np.std(a[1] - clean[1], axis=0)
    np.testing.assert_allclose(std, [0.05] * 3 + [0.03] * 3, rtol=0.1)


def test_pd_model_from_estimate_uses_combined_mass_and_inertia_about_pc(ctb_load) -> None:  # noqa: ANN001
    pd_model = pd_model_from_params(MODEL, ctb_load)
    assert pd_model.mass == pytest.approx(ctb_load.mass)
    np.testing.assert_allclose(pd_model.inertia_matrix, ctb_load.inertia_body)
    np.testing.assert_allclose(pd_model.actuation_matrix, MODEL.actuation_matrix)


def test_cli_pybullet_tracking(tmp_path: Path) -> None:
    out = tmp_path / "pd"
    status = main(["estimate", "--loads", "1", "--trajectories", "1", "--seed", "1",
                   "--out", str(out), "--restarts", "1", "--cycles", "3", "--period", "10",
                   "--sample-hz", "10", "--harmonics", "2", "--n-end", "4",
                   "--tracking", "pd", "--pose-noise", "0", "0"])
    data = json.loads((out / "results.json").read_text())
    assert status == 0 and data["settings"]["tracking"] == "pd"
    est = data["estimates"][0]
    assert est["tracking"]["controller"] == "pd" and est["errors"]["mass_pct"] < 0.5
    assert len(data["load_sources"]) == 1


def test_weak_points_markdown() -> None:
    row = {"scenario": "nominal", "cycles": 10, "noise": 1.0, "cycles_used": 9.0,
           "saturated_pct": 0.0, "median_mass_pct": 0.3, "median_inertia_pct": 2.0,
           "median_com_offset_pct": 3.0, "floor_pct": {"mass": 0.4, "inertia": 1.8,
                                                       "com_offset": 3.1},
           "mass_bias_kg": -0.01, "mass_bias_stderr_kg": 0.005}
    text = weak_points_markdown([row, {"scenario": "x", "cycles": 1, "noise": 2.0}])
    assert text.count("\n") == 3 and "| nominal | 10 | 1 | - | 0.0 % | 9 | 0.300 |" in text
    assert "no estimate" in text.splitlines()[-1]


@pytest.mark.slow
def test_refine_pass_flies_with_the_estimate(excitation, ctb_load) -> None:  # noqa: ANN001
    plain = PybulletTracking("pd", cycles=2, sample_hz=50.0, pose_noise_std=NOISE_FREE)
    plain(excitation, MODEL, ctb_load, 0)
    refined = PybulletTracking("pd", cycles=2, sample_hz=50.0, pose_noise_std=NOISE_FREE, refine_cycles=3)
    t, pose, wrench, _ = refined(excitation, MODEL, ctb_load, 0)
    info = refined.last_info
    assert info["controller_model"] == "estimated (refine pass)" and info["refine"]["used"]
    assert info["refine"]["errors"]["mass_pct"] < 0.5
    assert info["rms_position_m"] < 0.5 * plain.last_info["rms_position_m"]
    assert t.shape == (2000,) and pose.shape == wrench.shape == (2000, 6)


@pytest.mark.slow
def test_bench_estimate_rows() -> None:
    from baselines.bench.estimate import bench_estimate

    rows = bench_estimate(repeats=1, controllers=("pd",))
    names = [r["component"] for r in rows]
    assert names == ["excitation_design_j1", "estimate_processing", "tracking_pd_per_cycle",
                     "full_reproduction_25_pd", "full_reproduction_25_pd_2_workers"]
    assert all(r["wall_s"] > 0 for r in rows)
    assert [r["kind"] for r in rows].count("extrapolated") == 2
    assert rows[1]["wall_s"] < 5.0  # processing only, well under the 1 s target on a free core
