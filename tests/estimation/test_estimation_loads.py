"""Load distributions: the paper's sampler and CTB-like boxes."""

from __future__ import annotations

import numpy as np
import pytest

from agents.estimation.loads_paper import (
    CTB_TYPES,
    PaperLoadDistribution,
    PaperLoadSampler,
    combine_robot_and_box,
    sample_ctb_box,
    sample_ctb_loads,
    sample_paper_loads,
)
from cobot_envs.robots.cobot import CobotModel


@pytest.mark.slow
def test_paper_sampler_acceptance_rate_matches_products_reading() -> None:
    sampler = PaperLoadSampler(rng=np.random.default_rng(0))
    loads = [sampler.sample() for _ in range(1500)]
    # Products of inertia read as tensor entries -0.06: about 76 % of draws rejected.
    assert 0.22 < sampler.acceptance_rate < 0.265
    assert all(p.is_physical for p in loads)
    masses = np.array([p.mass for p in loads])
    assert abs(masses.mean() - 8.8) < 0.2
    off = np.array([p.inertia_com[0, 1] for p in loads])
    assert off.mean() < -0.05  # tensor entries are negative


def test_entries_reading_is_almost_never_physical() -> None:
    sampler = PaperLoadSampler(PaperLoadDistribution(off_diagonal="entries"),
                               np.random.default_rng(1))
    physical = sum(sampler.propose().is_physical for _ in range(4000))
    assert physical / 4000 < 0.01  # about 0.3 %


def test_sample_paper_loads_is_seeded() -> None:
    a, ra = sample_paper_loads(3, np.random.default_rng(5))
    b, rb = sample_paper_loads(3, np.random.default_rng(5))
    assert ra == rb and all(np.array_equal(x.pi, y.pi) for x, y in zip(a, b, strict=True))


def test_bad_distribution_raises() -> None:
    with pytest.raises(ValueError, match="off_diagonal"):
        PaperLoadDistribution(off_diagonal="negated")


def test_ctb_box_combination_is_physical_and_consistent() -> None:
    model = CobotModel()
    rng = np.random.default_rng(2)
    box = sample_ctb_box(model, rng, ctb_type="1.0")
    assert box.mass <= CTB_TYPES["1.0"][1]
    half = np.asarray(box.size) / 2
    assert np.all(np.abs(box.com_offset) <= half)
    combined = combine_robot_and_box(model, box)
    assert combined.is_physical
    assert combined.mass == pytest.approx(model.mass + box.mass)
    # The box hangs off the gripper (body -Y): the combined CoM moves that way.
    assert combined.com_offset[1] < -model.radius * box.mass / combined.mass
    # Robot + box inertia about the robot CoM is the sum of both about that point.
    cb = box.centre_in_body + box.com_offset
    j_box_at_pc = box.inertia + box.mass * (cb @ cb * np.eye(3) - np.outer(cb, cb))
    np.testing.assert_allclose(combined.inertia_body, model.inertia_matrix + j_box_at_pc,
                               atol=1e-12)
    loads = sample_ctb_loads(5, model, rng)
    assert all(p.is_physical for p in loads)
