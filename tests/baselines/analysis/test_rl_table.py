"""``cobot analyse rl-table`` (:mod:`baselines.analysis.rl_table`, :mod:`baselines.analysis.rl_runs`): the
benchmark table from synthetic run directories and evaluation files (nothing trained or evaluated)."""

import json
import math
from dataclasses import asdict

import pytest

from baselines.analysis import rl_runs, rl_table
from baselines.evaluate.episode import EpisodeResult
from baselines.evaluate.report import summarise, wilson_interval
from baselines.evaluate.store import weights_digest
from baselines.train.records import PROGRESS_COLUMNS

T_975_2 = 4.302652729911275  # Student t, 0.975 quantile, 2 degrees of freedom


def episodes(row, task, seed, wins, collisions, n):
    """``n`` episodes from ``seed`` on: the first ``wins`` won, the last ``collisions`` with a
    robot collision (as cobot evaluate writes them)."""
    out = []
    for i in range(n):
        out.append(EpisodeResult(seed + i, i < wins, 1, int(i < wins), 5.0, 50, 1.0, 0.5,
                                 float(i >= n - collisions), float(i >= n - collisions), 0.0, 10.0,
                                 "" if i < wins else "timeout", ""))
    return {"summary": {**summarise(row, task, out), "policy": "learned", "status": "ok"},
            "episodes": [asdict(r) for r in out], "config": {}}


def make_run(path, task="navigation", algo="mappo", seed=0, frames=1_000_000, robots=4,
             wall=3600.0, status="finished", progress=True):
    path.mkdir(parents=True)
    steps = {"env_steps": frames, "robot_steps": frames * robots}
    (path / "manifest.json").write_text(json.dumps({"task": task, "algo": algo, "seed": seed,
                                                    **steps, "wall_time_s": wall}))
    (path / "policy.json").write_text(json.dumps({"task": task, **steps}))
    (path / "policy.safetensors").write_bytes(f"weights {path.name}".encode())
    (path / "history.json").write_text(json.dumps([{"command": "cobot train", "status": status}]))
    if progress:
        rows = [[str(k * 4000 * robots), str(k * 4000), str(k), "8", "", "", str(0.1 * k), "",
                 "0.5", ""] for k in range(1, 6)]
        (path / "progress.csv").write_text("\n".join(",".join(r) for r in [PROGRESS_COLUMNS, *rows]))
    return path


def score(run, group, wins, collisions, digest=None):
    """Keep a held-out evaluation of ``run`` where rl-table looks for it."""
    folder = rl_runs.eval_folder(run, group)
    folder.mkdir(parents=True)
    cell = episodes(group.row, group.task, group.seed, wins, collisions, group.episodes)
    (folder / "evaluation.json").write_text(json.dumps({"results": [cell]}))
    (folder / rl_runs.SCORED).write_text(json.dumps({
        "weights_sha256": digest or weights_digest(run / "policy.safetensors"), "env": list(group.env)}))


def write_spec(path, groups):
    path.write_text(json.dumps({"about": "test", "groups": groups}))
    return path


DOC_HEAD = "# RL results\n\nintro\n\n## Benchmark table (issue 25)\n\n"
DOC_TAIL = "\n\n## older section\n\nkept | as | is\n"


@pytest.fixture
def doc(tmp_path):
    path = tmp_path / "docs" / "rl_results.md"
    path.parent.mkdir()
    path.write_text(f"{DOC_HEAD}{rl_table.BEGIN}\nold table\n{rl_table.END}{DOC_TAIL}")
    return path


def nav_group(runs, **extra):
    return {"label": "navigation, 4 robots", "row": "navigation", "algorithm": "MAPPO",
            "runs": [str(r) for r in runs], **extra}


def test_three_seeds_mean_t_interval_and_a_failed_seed_listed(tmp_path, doc):
    runs = [make_run(tmp_path / f"m{k}", seed=k, frames=1_000_000 + k * 500_000, wall=3600.0 * (k + 1))
            for k in range(3)]
    spec = write_spec(tmp_path / "spec.json", [nav_group(runs)])
    group = rl_runs.load_spec(spec)[0]
    assert (group.episodes, group.seed, group.task, group.algorithm) == (200, 20000, "navigation", "mappo")
    for run, wins, coll in zip(runs, (180, 160, 0), (2, 4, 200), strict=True):  # seed 2 failed
        score(run, group, wins, coll)
    block = rl_table.build(spec, doc, tmp_path / "docs" / "fig")
    rates = [0.9, 0.8, 0.0]
    mean = sum(rates) / 3
    sd = math.sqrt(sum((r - mean) ** 2 for r in rates) / 2)
    half = T_975_2 * sd / math.sqrt(3)
    line = next(x for x in block.splitlines() if x.startswith("| navigation, 4 robots"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:3] == ["navigation, 4 robots (`navigation`)", "MAPPO", "3"]
    assert mean - half < 0  # clipped: a rate's interval stays in [0, 100] %
    assert mean + half > 1  # and at 100 %
    assert cells[3] == "**56.7 %** [0.0, 100.0] (Student t)"
    assert cells[4] == "s0 90.0 %, s1 80.0 %, s2 0.0 %"  # the failed seed is listed and in the mean
    coll_mean = (0.01 + 0.02 + 1.0) / 3
    assert cells[5] == f"{100 * coll_mean:.1f} % (s0 1.0 %, s1 2.0 %, s2 100.0 %)"
    assert cells[6] == "s0 1.00M, s1 1.50M, s2 2.00M"
    assert cells[7] == "s0 4.00M, s1 6.00M, s2 8.00M"
    assert cells[8] == "s0 60 min, s1 2.0 h, s2 3.0 h"
    assert cells[9] == "200 (seeds 20000-20199)"
    assert cells[10] == ("[success](fig/navigation_4_robots_mappo_success.png), "
                         "[collisions](fig/navigation_4_robots_mappo_collision_episodes.png)")
    for metric in rl_table.CURVE_METRICS:
        assert (tmp_path / "docs" / "fig" / f"navigation_4_robots_mappo_{metric}.png").stat().st_size > 0
    assert "not scored" not in block  # every seed was
    text = doc.read_text()
    assert text == f"{DOC_HEAD}{rl_table.BEGIN}\n{block}\n{rl_table.END}{DOC_TAIL}"  # the rest untouched
    assert "old table" not in text
    rl_table.build(spec, doc, tmp_path / "docs" / "fig")
    assert doc.read_text() == text  # regenerating gives the same file


def test_one_seed_gets_its_wilson_interval_and_unscored_runs_are_reported(tmp_path, doc):
    one = make_run(tmp_path / "t0", task="transport", algo="masac", robots=2, status="killed",
                   progress=False)
    spec = write_spec(tmp_path / "spec.json", [
        {"label": "transport", "row": "transport-centralised", "algorithm": "masac",
         "runs": [str(one), str(tmp_path / "never_ran")], "env": ["max_seconds=60"]}])
    group = rl_runs.load_spec(spec)[0]
    assert group.episodes == 100  # the default of a transport row
    score(one, group, 37, 5)
    block = rl_table.build(spec, doc, tmp_path / "fig")
    lo, hi = wilson_interval(37, 100)
    cells = [c.strip() for c in block.splitlines()[2].strip("|").split("|")]
    assert cells[2] == "1 of 2"
    assert cells[3] == f"**37.0 %** [{100 * lo:.1f}, {100 * hi:.1f}] (Wilson over episodes, 1 seed)"
    assert cells[4] == "s0 37.0 %, run 2 not scored"
    assert cells[5] == "5.0 % (s0 5.0 %)"  # collisions of the scored seeds
    assert cells[6] == "s0 1.00M" and cells[8] == "s0 60 min"  # what the manifests say
    assert cells[10] == "-"  # no progress.csv: no curve
    assert f"- transport / MASAC, run 2 (`{tmp_path / 'never_ran'}`): not scored: no run directory" in block
    assert f"- transport / MASAC, s0 (`{one}`): last training leg killed (history.json)" in block
    assert "- transport / MASAC: scored with `--env max_seconds=60`" in block


def test_stale_or_missing_evaluations_are_not_used(tmp_path, doc):
    runs = [make_run(tmp_path / f"m{k}", seed=k, progress=False) for k in range(3)]
    group = rl_runs.load_spec(write_spec(tmp_path / "spec.json", [nav_group(runs)]))[0]
    score(runs[0], group, 100, 0)
    score(runs[1], group, 100, 0)
    (runs[1] / "policy.safetensors").write_bytes(b"trained on")  # the run went on after its score
    seeds = [rl_runs.read_run(r, group) for r in runs]
    assert seeds[0].summary["success_rate"] == 0.5 and seeds[0].problem == ""
    assert seeds[1].summary is None and "changed since" in seeds[1].problem
    assert seeds[2].summary is None and seeds[2].problem.startswith("not evaluated")
    assert rl_table.headline(seeds, "success_rate") == (0.5, *wilson_interval(100, 200), "Wilson")
    assert rl_table.headline(seeds, "collision_episode_rate") == (0.0, 0.0, 0.0, "")
    crashed = tmp_path / "crashed"
    crashed.mkdir()  # a run that died before its first checkpoint
    assert rl_runs.read_run(crashed, group).problem.startswith("no readable manifest.json")
    (runs[2] / "policy.json").unlink()
    assert rl_runs.read_run(runs[2], group).problem == "no policy.json"
    other = rl_runs.load_spec(write_spec(tmp_path / "s2.json", [nav_group(runs, env=["x=1"])]))[0]
    assert "the spec says ['x=1']" in rl_runs.read_run(runs[0], other).problem


def test_evaluate_scores_what_is_missing_and_keeps_it_in_the_run(tmp_path, doc, monkeypatch):
    runs = [make_run(tmp_path / f"m{k}", seed=k, progress=False) for k in range(2)]
    spec = write_spec(tmp_path / "spec.json", [nav_group(runs, episodes=250, seed=30000)])
    group = rl_runs.load_spec(spec)[0]
    score(runs[0], group, 125, 0)
    calls = []

    def fake_evaluate(weights, row, n, seed, env, workers, out):
        calls.append((weights, row, n, seed, env, workers, out))
        out.mkdir(parents=True)
        cell = episodes(row, "navigation", seed, 200, 10, n)
        (out / "evaluation.json").write_text(json.dumps({"results": [cell]}))
        return cell

    monkeypatch.setattr(rl_runs, "evaluate_learned", fake_evaluate)
    block = rl_table.build(spec, doc, tmp_path / "fig", evaluate=True, workers=2)
    folder = runs[1] / "heldout_eval" / "navigation_seed30000_250ep"
    assert calls == [(runs[1], "navigation", 250, 30000, [], 2, folder)]  # only the unscored run
    scored = json.loads((folder / rl_runs.SCORED).read_text())
    assert scored == {"weights_sha256": weights_digest(runs[1] / "policy.safetensors"), "env": [],
                      "env_steps": 1_000_000, "robot_steps": 4_000_000}
    assert "s0 50.0 %, s1 80.0 %" in block and "250 (seeds 30000-30249)" in block
    rl_table.build(spec, doc, tmp_path / "fig", evaluate=True)
    assert len(calls) == 1  # kept in the run: not scored again


@pytest.mark.parametrize(("group", "match"), [
    ({"episodes": 100}, r"groups\[0\] \('navigation, 4 robots'\)\.episodes: 100 is too few"),
    ({"row": "flying"}, r"groups\[0\] \('navigation, 4 robots'\)\.row: 'flying' is not an evaluator row"),
    ({"seed": 10000}, r"\.seed: seeds 10000\.\.10199 leave the held-out band"),
    ({"runs": []}, r"\.runs: expected a non-empty list"),
    ({"algo": "mappo"}, r"unknown field\(s\) \['algo'\]"),
    ({"env": ["n_robots=2"]}, r"\.env: n_robots is fixed by the row"),
    ({"env": ["oops"]}, r"\.env 'oops': expected FIELD=VALUE"),
    ({"label": ""}, r"groups\[0\]\.label: expected a non-empty string"),
])
def test_a_bad_spec_names_the_group_and_field(tmp_path, group, match):
    spec = write_spec(tmp_path / "spec.json", [{**nav_group([tmp_path / "r"]), **group}])
    with pytest.raises(ValueError, match=match):
        rl_runs.load_spec(spec)


def test_spec_level_errors_and_a_run_of_another_algorithm(tmp_path, doc):
    (tmp_path / "empty.json").write_text('{"groups": []}')
    with pytest.raises(ValueError, match="at least one group"):
        rl_runs.load_spec(tmp_path / "empty.json")
    twice = write_spec(tmp_path / "twice.json", [nav_group([tmp_path / "a"]), nav_group([tmp_path / "b"])])
    with pytest.raises(ValueError, match="have the same label and algorithm"):
        rl_runs.load_spec(twice)
    run = make_run(tmp_path / "i0", algo="ippo")
    spec = write_spec(tmp_path / "spec.json", [nav_group([run])])
    with pytest.raises(ValueError, match=r"group 'navigation, 4 robots / MAPPO': .* is a navigation "
                                         r"ippo run, the group wants navigation mappo"):
        rl_table.build(spec, doc, tmp_path / "fig")
    assert "old table" in doc.read_text()  # nothing written


def test_the_markers_must_be_there(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(f"# title\n{rl_table.END}\n{rl_table.BEGIN}\n")
    spec = write_spec(tmp_path / "spec.json", [nav_group([tmp_path / "r"])])
    with pytest.raises(ValueError, match="expected one <!-- rl-table:begin --> line"):
        rl_table.build(spec, doc, tmp_path / "fig")


def test_cobot_analyse_rl_table(tmp_path, doc, capsys):
    from baselines.cli import main as cobot

    run = make_run(tmp_path / "m0", progress=False)
    spec = write_spec(tmp_path / "spec.json", [nav_group([run])])
    assert cobot(["analyse", "rl-table", str(spec), "--doc", str(doc), "--figures",
                  str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert "| navigation, 4 robots (`navigation`) | MAPPO | 0 of 1 | no seed scored |" in out
    assert f"wrote {doc}" in out and "not evaluated (cobot analyse rl-table --evaluate)" in doc.read_text()


def test_a_curriculum_run_counts_every_stage(tmp_path, doc):
    first = make_run(tmp_path / "arrive", frames=1_300_000, wall=1300.0, status="killed")
    # its legs: the second stage started from its checkpoint at 1.2M env steps (4.8M robot steps)
    (first / "history.json").write_text(json.dumps([
        {"command": "a", "from_timesteps": 0, "to_timesteps": 2_400_000, "wall_time_s": 600.0,
         "status": "killed"},
        {"command": "a --resume", "from_timesteps": 2_400_000, "to_timesteps": 4_800_000,
         "wall_time_s": 590.0, "status": "killed"}]))
    final = make_run(tmp_path / "hold", frames=2_000_000, wall=2000.0)
    manifest = json.loads((final / "manifest.json").read_text())
    manifest["init_from"] = {"run": str(first), "checkpoint": "checkpoint_1200000.pt",
                             "frames": 1_200_000}
    (final / "manifest.json").write_text(json.dumps(manifest))
    group = rl_runs.load_spec(write_spec(tmp_path / "spec.json", [nav_group([final])]))[0]
    seed = rl_runs.read_run(final, group)
    assert (seed.env_steps, seed.robot_steps, seed.wall_time_s) == (3_200_000, 12_800_000, 3190.0)
    assert seed.stages == (str(first), str(final))
    score(final, group, 180, 4)
    block = rl_table.build(tmp_path / "spec.json", doc, tmp_path / "fig")
    cells = [c.strip() for c in block.splitlines()[2].strip("|").split("|")]
    assert cells[6] == "s0 3.20M" and cells[8] == "s0 53 min"
    assert f"curriculum stages `{first}` -> `{final}`" in block
    # a source that never reached the checkpoint the stage names is an error, not a sum
    manifest["init_from"]["frames"] = 1_500_000
    (final / "manifest.json").write_text(json.dumps(manifest))
    assert "do not reach the checkpoint at 1500000 env steps" in rl_runs.read_run(final, group).problem


def test_a_rate_interval_over_seeds_stays_within_0_and_1():
    from types import SimpleNamespace

    from baselines.analysis.paired import mean_interval

    rates = [0.98, 0.97, 1.0]  # the t interval alone reaches past 100 %
    m, lo, hi = mean_interval(rates)
    assert hi > 1.0
    seeds = [SimpleNamespace(summary={"success_rate": r, "collision_episode_rate": 1 - r})
             for r in rates]
    assert rl_table.headline(seeds, "success_rate") == (m, lo, 1.0, "t")
    cm, clo, chi, how = rl_table.headline(seeds, "collision_episode_rate")
    assert (clo, how) == (0.0, "t") and abs(cm - (1 - m)) < 1e-12 and abs(chi - (1 - lo)) < 1e-12
