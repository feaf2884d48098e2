"""Atomic writes (:mod:`cobot_envs.atomic`): whole or nothing, also when the writer is killed."""

import csv
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from cobot_envs import atomic

ROOT = Path(__file__).resolve().parents[1]


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if atomic.TEMPORARY.match(p.name))


def test_write_replaces_whole_with_open_modes_and_no_temporaries(tmp_path) -> None:
    path = tmp_path / "sub" / "manifest.json"
    atomic.write_json(path, {"a": 1}, indent=2)
    atomic.write_json(path, {"a": 2, "b": [1.5, float("nan")]})
    assert path.read_text() == '{"a": 2, "b": [1.5, NaN]}'
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask  # not mkstemp's 0600
    assert _leftovers(path.parent) == []


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path) -> None:
    path = tmp_path / "table.csv"
    atomic.write_text(path, "old\n")
    with pytest.raises(RuntimeError, match="writer broke"), atomic.atomic_path(path) as tmp:
        assert tmp.parent == path.parent and tmp.name.startswith(".table.csv.")
        assert tmp.suffix == ".tmp" and list(tmp_path.glob("*.csv")) == [path]  # no glob takes it
        tmp.write_text("half")
        raise RuntimeError("writer broke")
    assert path.read_text() == "old\n"
    assert _leftovers(tmp_path) == []


def _write_in_child(path: Path, spec: str, count: int) -> subprocess.CompletedProcess:
    code = ("import sys; from pathlib import Path; from cobot_envs import atomic\n"
            f"for k in range({count}):\n"
            f"    atomic.write_text(Path({str(path)!r}), f'version {{k}} ' + 'x' * 10000)\n"
            "print('done')")
    env = {**os.environ, atomic.ABORT_ENV: spec, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=60)


def test_the_abort_hook_kills_half_way_and_the_old_file_survives(tmp_path) -> None:
    path = tmp_path / "model_1024_steps.zip"
    done = _write_in_child(path, "3:model_", 5)  # the third write is cut half-way
    assert done.returncode == -signal.SIGKILL and "done" not in done.stdout
    assert path.read_text() == "version 1 " + "x" * 10000  # the second write, whole
    (left,) = _leftovers(tmp_path)
    assert (tmp_path / left).stat().st_size == len("version 2 " + "x" * 10000) // 2
    assert atomic.remove_temporaries(tmp_path) == [tmp_path / left]
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    # the hook counts only targets whose name holds the text: no write here matches
    assert _write_in_child(tmp_path / "other.json", "1:model_", 2).returncode == 0


def test_csv_rows_added_whole_and_a_torn_last_line_dropped(tmp_path) -> None:
    path = tmp_path / "progress.csv"
    for step in (128, 256, 384):
        atomic.append_csv_row(path, [step, "", 0.5], header=("timesteps", "return", "x"))
    rows = list(csv.reader(path.open(newline="")))
    assert rows == [["timesteps", "return", "x"], ["128", "", "0.5"], ["256", "", "0.5"],
                    ["384", "", "0.5"]]
    assert path.read_bytes().count(b"\r\n") == 4  # csv's line ends, as csv.writer writes them
    with open(path, "ab") as fh:  # what a kill during an in-place append leaves
        fh.write(b"512,1.")
    assert atomic.complete_text(path).endswith("384,,0.5\r\n")
    atomic.append_csv_row(path, [512, 2.0, 0.5])  # the torn line goes, the row is added
    assert [r[0] for r in csv.reader(path.open(newline=""))] == ["timesteps", "128", "256", "384",
                                                                 "512"]
    assert atomic.trim_csv(path, 256) == 2  # a resume from 256 drops the later rows
    assert [r[0] for r in csv.reader(path.open(newline=""))] == ["timesteps", "128", "256"]
    assert atomic.trim_csv(path, 256) == 0
    assert atomic.trim_csv(tmp_path / "missing.csv", 0) == 0
