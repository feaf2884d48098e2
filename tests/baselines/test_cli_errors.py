"""One-line CLI errors (exit status 2, no traceback), defaults in --help, optional extras."""

import importlib.util

import pytest

from baselines.cli import build_parser, main


def one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if not line.startswith("pybullet build time")]
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize("value", ["0", "-3"])
def test_estimate_rejects_non_positive_loads_up_front(capsys, tmp_path, value: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["estimate", "--loads", value, "--out", str(tmp_path / "e")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"cobot estimate: error: argument --loads: must be an integer >= 1, got "
                   f"{value} (see cobot estimate --help)")
    assert not (tmp_path / "e").exists()  # nothing ran


@pytest.mark.parametrize("argv, option", [
    (["train", "navigation", "--n-envs", "0"], "--n-envs"),
    (["train", "navigation", "--timesteps", "-5"], "--timesteps"),
    (["train", "navigation", "--eval-episodes", "0"], "--eval-episodes"),
    (["train", "navigation", "--seed", "-1"], "--seed"),
    (["evaluate", "--episodes", "0"], "--episodes"),
    (["evaluate", "--workers", "-2"], "--workers"),
    (["demo", "grasp", "--fps", "0"], "--fps"),
    (["fly", "--control-hz", "0"], "--control-hz"),
    (["approach", "--d2", "-0.1"], "--d2"),
    (["bench", "world", "--steps", "0"], "--steps"),
])
def test_counts_are_checked_as_they_are_parsed(capsys, argv: list[str], option: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert f"argument {option}: must be" in line and ">" in line


def test_config_error_is_one_line_naming_the_field(capsys, tmp_path) -> None:
    line = one_line_error(capsys, ["train", "navigation", "--env", "safe_separation=-1",
                                   "--out", str(tmp_path / "r")])
    assert line == ("cobot train: error: NavigationConfig.safe_separation must be in "
                    "[0.0, 10.0], got -1")
    assert not (tmp_path / "r").exists()


def test_debug_shows_the_traceback(tmp_path) -> None:
    with pytest.raises(ValueError, match="safe_separation"):
        main(["--debug", "train", "navigation", "--env", "safe_separation=-1",
              "--out", str(tmp_path / "r")])


def test_help_shows_defaults() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")  # noqa: SLF001
    text = " ".join(sub.choices["train"].format_help().split())
    assert "(default: 10)" in text and "(default: 8)" in text
    # an option of both configs whose defaults differ shows each backend's
    assert "(default: sb3, rllib: 200000; benchmarl: 200000 env steps (x robots))" in text
    assert "(default: 5)" in sub.choices["estimate"].format_help()


def test_mp4_without_imageio_fails_before_any_work(capsys, monkeypatch, tmp_path) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name.startswith("imageio") else real(name, *a))
    import baselines.paper.demo as demo

    monkeypatch.setattr(demo, "record", lambda *a, **k: pytest.fail("simulated before checking"))
    line = one_line_error(capsys, ["demo", "grasp", "--out", str(tmp_path / "x.mp4")])
    assert "'imageio'" in line and "pip install" in line and ".[dev]" in line


def test_training_without_torch_names_the_extra(capsys, monkeypatch, tmp_path) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "torch" else real(name, *a))
    line = one_line_error(capsys, ["train", "navigation", "--out", str(tmp_path / "r")])
    assert "'torch'" in line and ".[train]" in line
    assert not (tmp_path / "r").exists()


def test_nmpc_tracking_without_casadi_names_the_extra(capsys, monkeypatch, tmp_path) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "casadi" else real(name, *a))
    line = one_line_error(capsys, ["estimate", "--tracking", "nmpc", "--out", str(tmp_path)])
    assert "'casadi'" in line and ".[mpc]" in line


def test_rllib_backend_without_ray_names_the_extra(capsys, monkeypatch, tmp_path) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ray" else real(name, *a))
    line = one_line_error(capsys, ["train", "navigation", "--backend", "rllib",
                                   "--out", str(tmp_path / "r")])
    assert "'ray'" in line and ".[rllib]" in line


@pytest.mark.parametrize("item, message", [
    ("bogus=1", "unknown NavigationConfig field(s) ['bogus']"),
    ("n_robots=2", "--env n_robots: the rows fix the robot count"),
    ("finish_at_goal", "--env 'finish_at_goal': expected FIELD=VALUE"),
])
def test_evaluate_env_override_errors_name_the_field(capsys, tmp_path, item, message) -> None:
    err = one_line_error(capsys, ["evaluate", "--tasks", "navigation-1", "--policy", "scripted",
                                  "--episodes", "1", "--env", item, "--out", str(tmp_path)])
    assert message in err
