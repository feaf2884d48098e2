"""``baselines.bench.ab --pool``: paired ratios pooled from earlier runs' outputs."""

import json

import pytest

from baselines.bench.ab import pool


def test_pool_medians_and_interval(tmp_path) -> None:
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("| table |\n" + json.dumps({"nav-1": {"old": [100.0, 100.0], "new": [90.0, 95.0]}}))
    b.write_text(json.dumps({"nav-1": {"old": [100.0], "new": [110.0]},
                             "unload-4": {"old": [50.0], "new": [40.0]}}))
    rows = {line.split(" | ")[0].strip("| "): line for line in pool([a, b]).splitlines()[2:]}
    assert "| 3 | 0.950 |" in rows["nav-1"]  # ratios 0.90, 0.95, 1.10
    assert "| 1 | 0.800 | [0.800, 0.800] |" in rows["unload-4"]
    assert "| 4 | 0.925 |" in rows["all rows"]
    lo, hi = (float(x) for x in rows["nav-1"].split("[")[1].rstrip("] |").split(", "))
    assert 0.90 <= lo <= 0.95 <= hi <= 1.10


def test_pool_refuses_a_file_without_rates(tmp_path) -> None:
    f = tmp_path / "x.txt"
    f.write_text("no json here\n")
    with pytest.raises(ValueError, match="no JSON line"):
        pool([f])
