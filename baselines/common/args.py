"""Argument types and the parser class shared by every ``cobot`` sub-command.

Counts, rates and seeds are checked as they are parsed, so a bad value stops the
command before any work with one line that names the option and its allowed range
(``cobot estimate: error: argument --loads: must be an integer >= 1, got 0``), exit
status 2. ``--help`` shows every default (:class:`HelpFormatter`).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from collections.abc import Callable
from typing import Any, NoReturn


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """``--help`` with each option's default, and descriptions printed as written."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` that shows defaults in ``--help`` and reports a bad argument in
    one line (no usage block): ``PROG: error: MESSAGE (see PROG --help)``, exit status 2."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def error(self, message: str) -> NoReturn:
        """Print one line and exit with status 2."""
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def int_at_least(lo: int) -> Callable[[str], int]:
    """Argument type: an integer ``>= lo``."""

    def parse(text: str) -> int:
        value = _integer(text)
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {value}")
        return value

    parse.__name__ = f"integer >= {lo}"  # argparse names the type in some messages
    return parse


#: Argument types: counts (>= 1), optional counts (>= 0) and seeds (>= 0).
positive_int = int_at_least(1)
non_negative_int = int_at_least(0)
seed_int = int_at_least(0)


def positive_float(text: str) -> float:
    """Argument type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """Argument type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def cli_value(text: str) -> Any:
    """A command-line value: JSON when it parses (number, bool, null, list, dict), else text."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def field_values(items: list[str] | None, flag: str = "--env") -> dict[str, Any]:
    """``FIELD=VALUE`` items (``--env``) as a dict, values by :func:`cli_value`; a malformed
    item raises ``ValueError`` naming the flag and the item."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{flag} {item!r}: expected FIELD=VALUE")
        out[key] = cli_value(value)
    return out


def command_line(parser: argparse.ArgumentParser, args: argparse.Namespace, prog: str,
                 leave_out: tuple[str, ...] = ()) -> str:
    """The command that reproduces ``args`` under ``parser``: ``prog``, then every argument
    whose value is not its default, in the parser's order (the parser's defaults, nothing
    repeated here); ``leave_out``: destinations that do not change a result (output only)."""
    parts = prog.split()
    for action in parser._actions:  # noqa: SLF001 - argparse lists its actions nowhere else
        if isinstance(action, argparse._HelpAction) or action.dest in leave_out:  # noqa: SLF001
            continue
        value = getattr(args, action.dest, action.default)
        if value is None or value == action.default:
            continue
        values = [str(v) for v in (value if isinstance(value, list) else [value])]
        if not action.option_strings:
            parts += values
            continue
        flag = max(action.option_strings, key=len)
        if action.nargs == 0:  # a switch
            parts.append(flag)
        elif isinstance(action, argparse._AppendAction):  # noqa: SLF001
            for v in values:
                parts += [flag, v]
        else:
            parts += [flag, *values]
    return shlex.join(parts)
