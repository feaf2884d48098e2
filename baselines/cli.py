"""The ``cobot`` command line: one sub-command per module in :data:`COMMANDS`.

Each module exposes ``add_parser(subparsers)`` which registers its sub-command
and sets ``func`` to a callable taking the parsed arguments. Modules are
imported only when the CLI starts, so ``import cobot_envs`` stays light.

A bad argument or config value (``ValueError``), a missing optional package
(:class:`baselines.common.extras.MissingExtra`) or a refused run directory ends the
command with one line ``cobot COMMAND: error: ...`` and exit status 2; ``cobot
--debug COMMAND ...`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from baselines.common.args import Parser
from baselines.common.extras import MissingExtra

#: Modules that provide sub-commands, in ``cobot --help`` order.
COMMANDS: tuple[str, ...] = (
    "baselines.paper.fly",
    "baselines.paper.fig6_approach",
    "baselines.paper.fig8_estimate",
    "baselines.evaluate.command",
    "baselines.train.command",
    "baselines.paper.demo",
    "baselines.analysis.command",
    "baselines.bench",
    "baselines.record.command",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command."""
    parser = Parser(prog="cobot", description="Space CoBot fleet simulation, baselines and benchmarks.")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error instead of its one-line message")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # not written yet in this checkout
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``cobot`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # recorded in manifests
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if args.debug:
        return int(args.func(args) or 0)
    prog = f"cobot {args.command}"
    try:
        result = args.func(args)
    except (ValueError, MissingExtra, FileExistsError) as exc:
        message = str(exc).strip().splitlines() or [type(exc).__name__]
        sys.stderr.write(f"{prog}: error: {' '.join(m.strip() for m in message)}\n")
        return 2
    except SystemExit as exc:  # raised with a message by the commands' own checks
        if isinstance(exc.code, str):
            text = exc.code.removeprefix(f"{prog}: ")
            sys.stderr.write(f"{prog}: error: {text}\n")
            return 2
        raise
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
