"""The perception study on a tiny budget (needs OpenCV)."""

from __future__ import annotations

import pytest

pytest.importorskip("cv2")

from agents.perception.study import format_tables, run_study, tracking_run  # noqa: E402


def test_study_tables_on_a_tiny_budget() -> None:
    tables = run_study(trials=2, resolutions=((320, 240),), ranges=(1.0,), angles=(30.0,),
                       n_decoys=2, tracking=False)
    (rng,), (ang,), (dec,) = tables["range"], tables["angle"], tables["decoys"]
    assert rng["detection_rate"] == 1.0 and rng["identification_rate"] == 1.0
    assert rng["marker_pos_mm_median"] < 30.0 and ang["marker_att_deg_median"] < 10.0
    assert dec["false_ids"] == 0 and dec["frames"] == 6
    assert [c["resolution"] for c in tables["cost"]] == ["64x48", "320x240"]
    assert "| range_m |" in format_tables(tables).replace("| resolution ", "")


def test_tracking_run_coasts_through_the_blackout_and_rejects_the_outlier() -> None:
    out = tracking_run(frames=24, resolution=(320, 240), gap=(12, 18), outlier_frame=8, drop=0.1)
    assert out["outlier_rejected"] is True
    assert out["final_status"] == "tracking" and "coasting" in out["statuses"]
    assert out["pos_err_mm_max_in_gap"] < 60.0


def test_media_frame_and_gif(tmp_path) -> None:  # noqa: ANN001 - pytest fixture
    pytest.importorskip("imageio")
    from agents.perception.media import save_frame, save_gif

    ids = save_frame(str(tmp_path / "f.png"), resolution=(320, 240))
    assert 1 in ids  # the target's -x marker (ids 0..5 are the target's)
    assert (tmp_path / "f.png").stat().st_size > 1000
    out = save_gif(str(tmp_path / "a.gif"), frames=3)
    assert out["frames"] == 3 and (tmp_path / "a.gif").stat().st_size > 1000
    assert out["final_status"] == "tracking"


def test_media_closed_loop_servo_gif(tmp_path) -> None:  # noqa: ANN001 - pytest fixture
    pytest.importorskip("imageio")
    from agents.perception.media import save_servo_gif

    out = save_servo_gif(str(tmp_path / "s.gif"), max_seconds=1.0)
    # 1 s per episode at 10 Hz, every 2nd camera frame: 5 frames each, the first shot at reset
    assert 8 <= out["frames"] <= 12 and (tmp_path / "s.gif").stat().st_size > 1000
    assert out["pos_err_mm_median"] is not None and out["pos_err_mm_median"] < 80
