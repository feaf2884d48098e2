"""The README's main job: the tour is flown through the hatch without touching a wall."""

import json

import pytest

from baselines.cli import build_parser, main


def test_cli_lists_subcommands() -> None:
    text = build_parser().format_help()
    for name in ("fly", "bench"):
        assert name in text


@pytest.mark.slow
def test_fly_tour_reaches_every_waypoint(tmp_path) -> None:
    assert main(["fly", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000
    assert summary["wall_contact_steps"] == 0
    assert summary["peak_rotor_command"] <= 1.0
    assert len(summary["arrivals"]) == summary["waypoints"] - 1
    for a in summary["arrivals"]:
        assert a["pos_err_m"] < 5e-3 and a["att_err_deg"] < 0.5
