"""The legs of a run (``history.json``): running, then finished / stopped / killed."""

import json

import pytest

from baselines.train import legs


def test_a_killed_leg_is_marked_by_the_next_resume_at_the_checkpoint_resumed_from(tmp_path) -> None:
    legs.begin_leg(tmp_path, "cobot train a", 0, resume=False)
    legs.checkpoint_leg(tmp_path, 256, 1.5)
    legs.checkpoint_leg(tmp_path, 512, 3.0)
    (leg,) = legs.read_legs(tmp_path)
    assert leg["status"] == "running" and (leg["to_timesteps"], leg["wall_time_s"]) == (512, 3.0)
    # killed after writing checkpoint 768 but before recording it: the resume proves it
    history = legs.begin_leg(tmp_path, "cobot train a --resume", 768, resume=True)
    assert [(x["status"], x["from_timesteps"], x["to_timesteps"]) for x in history] == [
        ("killed", 0, 768), ("running", 768, 768)]
    assert legs.wall_before(history) == 3.0
    # the next one skipped an unreadable checkpoint and went back to 512
    legs.begin_leg(tmp_path, "cobot train a --resume", 512, resume=True, skipped=["model_1024_steps.zip"])
    done = legs.finish_leg(tmp_path, 1024, 2.0, 0.5, stopped=False)
    assert [x["status"] for x in done] == ["killed", "killed", "finished"]
    assert done[-1]["skipped_checkpoints"] == ["model_1024_steps.zip"]
    assert done[-1]["from_timesteps"] == 512 and done[-1]["success_rate"] == 0.5
    assert json.loads((tmp_path / legs.HISTORY).read_text()) == done
    with pytest.raises(RuntimeError, match="no running leg"):
        legs.finish_leg(tmp_path, 1024, 2.0, None, stopped=True)
    # a fresh run starts the history anew
    assert [x["status"] for x in legs.begin_leg(tmp_path, "cobot train b", 0, resume=False)] == ["running"]


def test_resume_drops_progress_rows_past_the_checkpoint_and_stray_temporaries(tmp_path) -> None:
    from cobot_envs import atomic

    progress = tmp_path / "progress.csv"
    for step in (128, 256, 384):
        atomic.append_csv_row(progress, [step, 1.0], header=["timesteps", "return"])
    stray = tmp_path / ".policy.json.abcd1234.tmp"
    stray.write_text("{")
    legs.begin_leg(tmp_path, "cobot train a", 0, resume=False, progress_until=0)
    assert stray.exists() and progress.read_text().count("\n") == 4  # a fresh run touches neither
    legs.begin_leg(tmp_path, "cobot train a --resume", 256, resume=True, progress_until=256)
    assert not stray.exists()
    assert progress.read_bytes() == b"timesteps,return\r\n128,1.0\r\n256,1.0\r\n"


def test_a_signal_asks_for_the_stop_and_the_next_check_takes_it() -> None:
    import os
    import signal

    before = signal.getsignal(signal.SIGTERM)
    reached = []
    with legs.stoppable() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        reached.append("after the signal")  # the signal does not interrupt the work under way
        assert stop.requested and not stop.stopped
        stop.check()
        reached.append("after the check")
    assert reached == ["after the signal"] and stop.stopped
    assert signal.getsignal(signal.SIGTERM) is before  # handlers restored
    with legs.stoppable() as again:
        again.check()  # nothing asked: goes on
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)  # a second one stops at once, no check needed
        reached.append("not reached")
    assert again.stopped and reached == ["after the signal"]
    with legs.stoppable() as calm:
        pass
    assert not calm.requested and not calm.stopped
