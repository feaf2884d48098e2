"""``cobot analyse TOOL``: every tool is reachable from the ``cobot`` command line."""

import importlib
import inspect
import json

import pytest

from baselines.analysis.command import TOOLS
from baselines.cli import main as cobot


@pytest.mark.parametrize("tool", list(TOOLS))
def test_every_tool_takes_argv_and_prog(tool):
    main = importlib.import_module(TOOLS[tool][0]).main
    assert list(inspect.signature(main).parameters) == ["argv", "prog"]


@pytest.mark.parametrize("tool", list(TOOLS))
def test_tool_help_is_named_after_the_subcommand(tool, capsys):
    with pytest.raises(SystemExit) as exc:
        cobot(["analyse", tool, "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: cobot analyse {tool} ")


def _evaluation(path, successes):
    path.mkdir()
    eps = [{"seed": i, "success": s} for i, s in enumerate(successes)]
    (path / "evaluation.json").write_text(json.dumps({"results": [
        {"summary": {"row": "nav"}, "episodes": eps}]}))
    return str(path / "evaluation.json")


def test_paired_through_cobot_analyse(tmp_path, capsys):
    a = _evaluation(tmp_path / "a", [1, 1, 0, 0])
    b = _evaluation(tmp_path / "b", [1, 0, 1, 1])
    direct = tmp_path / "direct.txt"
    assert cobot(["analyse", "paired", "--row", "nav", "--base", a, "--other", b,
                  "--metrics"]) == 0
    out = capsys.readouterr().out
    from baselines.analysis import paired

    paired.main(["--row", "nav", "--base", a, "--other", b, "--metrics"])
    direct.write_text(capsys.readouterr().out)
    assert out == direct.read_text()  # the same table as the module's own main
    assert "| b | 4 | 50.00% | 75.00% | 2 | 1 | 1.000 |" in out


def test_an_unknown_tool_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        cobot(["analyse", "nope"])
    assert exc.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err
