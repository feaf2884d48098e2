"""The ``cobot`` command line: one sub-command per module in :data:`COMMANDS`.

Each module exposes ``add_parser(subparsers)`` which registers its sub-command
and sets ``func`` to a callable taking the parsed arguments. Modules are
imported only when the CLI starts, so ``import cobot_envs`` stays light.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Modules that provide sub-commands, in ``cobot --help`` order.
COMMANDS: tuple[str, ...] = (
    "baselines.fly",
    "baselines.approach",
    "baselines.estimate",
    "baselines.evaluate",
    "baselines.train",
    "baselines.demo",
    "baselines.bench",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="cobot", description="Space CoBot fleet simulation, baselines and benchmarks.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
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
    result = args.func(args)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
