"""The recording formats stay optional: neither the core nor the CLI imports them."""

from __future__ import annotations

import subprocess
import sys

import pytest

RECORDING = ("mcap", "mcap_ros2", "rerun", "rerun_bindings", "rosbags")


def _loaded(code: str) -> list[str]:
    check = (f"import sys; {code}; "
             f"print(','.join(m for m in {RECORDING!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", check], check=True, capture_output=True, text=True)
    return [m for m in out.stdout.strip().split(",") if m]


@pytest.mark.slow
def test_core_import_and_a_rendered_env_pull_no_recording_package() -> None:
    assert _loaded("import cobot_envs") == []
    assert _loaded("import cobot_envs; e = cobot_envs.parallel_env('navigation', "
                   "render_mode='rgb_array', render_width=64, render_height=36); "
                   "e.reset(seed=0); e.render(); e.close()") == []


@pytest.mark.slow
def test_the_cli_loads_them_only_for_a_recording() -> None:
    assert _loaded("from baselines.cli import build_parser; build_parser()") == []
    assert _loaded("import baselines.record.scene, baselines.record.replay") == []
