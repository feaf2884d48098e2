"""``cobot analyse TOOL``: the analysis tools of training runs and evaluations.

Each tool is a module of :mod:`baselines.analysis` with ``main(argv, prog)``; ``cobot analyse
TOOL --help`` prints its options. ``python -m baselines.analysis.TOOL`` runs the same code.
"""

from __future__ import annotations

import argparse
import importlib

#: ``cobot analyse`` tool name -> (module, one-line help).
TOOLS: dict[str, tuple[str, str]] = {
    "heldout": ("baselines.analysis.heldout",
                "score every checkpoint of a cobot train run on held-out seeds (heldout.csv)"),
    "curves": ("baselines.analysis.curves",
               "learning curves over seeds with 95 % intervals (progress.csv or heldout.csv)"),
    "paired": ("baselines.analysis.paired",
               "paired comparison of two cobot evaluate runs on the same seeds"),
    "rl-table": ("baselines.analysis.rl_table",
                 "the RL benchmark table of docs/rl_results.md from the runs of docs/rl_runs.json"),
    "marl-curve": ("baselines.analysis.marl_curve",
                   "the learning curve of one run from its progress.csv"),
    "nav-diagnosis": ("baselines.analysis.nav_diagnosis",
                      "why a navigation policy fails: arrivals, end positions, collisions"),
    "phase-diagnosis": ("baselines.analysis.phase_diagnosis",
                        "where a learned phased policy departs from the scripted one"),
}


def run(args: argparse.Namespace) -> int:
    """Hand the remaining arguments to the chosen tool's ``main``."""
    module = importlib.import_module(TOOLS[args.tool][0])
    return int(module.main(args.tool_args, prog=f"cobot analyse {args.tool}") or 0)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot analyse``."""
    p = sub.add_parser("analyse", help="analysis of runs: " + ", ".join(TOOLS),
                       description="\n".join(f"  {k:16} {h}" for k, (_, h) in TOOLS.items()),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tool", choices=list(TOOLS), help="the analysis tool")
    p.add_argument("tool_args", nargs=argparse.REMAINDER, help="the tool's own options (TOOL --help)")
    p.set_defaults(func=run)
