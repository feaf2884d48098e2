"""Command-line options generated from config dataclasses: each option's name, default,
choices, argument type and help are declared once, on its config field.

A field declared with :func:`option` becomes the option ``--field-name``. :func:`add_options`
adds the options of several configs to one parser (fields that share a name are one option:
its default is theirs when they agree, else a :class:`PerConfig` that ``--help`` shows and
that leaves each config's own default in force), :func:`config_kwargs` turns parsed options
back into one config's keyword arguments, and :func:`check_fields` applies the declared
choices, types and multiples to a config built in Python (``__post_init__``), so both ways in
are checked by the same rules.

Field metadata (``help`` required, the rest optional):

* ``help``: the option's help; a field without it gets no option;
* ``choices``, ``metavar``, ``type``: an argument type of :mod:`baselines.common.args`
  (default: the default value's type; ``bool`` fields are switches);
* ``flag``: the option's name when it is not the field's (``MarlConfig.frames``: ``timesteps``);
* ``per_robot``: the option counts robot steps, the field env steps (option value / robots);
* ``multiple_of``: the value is a multiple of this other field's;
* ``via``: set by ``--VIA KEY=VALUE`` items rather than an option of its own.

A ``dict`` field gets ``--FIELD KEY=VALUE`` items that change keys of its default (nested
keys with dots: ``--ppo policy_kwargs.log_std_init=-2``).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any

from baselines.common.args import cli_value


def option(default: Any = MISSING, *, help: str, default_factory: Any = MISSING,  # noqa: A002
           **meta: Any) -> Any:
    """A dataclass field that is also a command-line option (``meta``: see the module)."""
    metadata = {"help": help, **meta}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def default_of(f: Field[Any]) -> Any:
    """The default value of field ``f`` (a fresh one for ``default_factory`` fields)."""
    return f.default_factory() if f.default_factory is not MISSING else f.default


def cli_fields(cls: type) -> list[Field[Any]]:
    """The fields of config class ``cls`` that are command-line options."""
    return [f for f in fields(cls) if "help" in f.metadata]


def dest_of(f: Field[Any]) -> str:
    """The parsed-arguments attribute of field ``f``'s option."""
    return str(f.metadata.get("via", f.metadata.get("flag", f.name)))


@dataclass(frozen=True)
class PerConfig:
    """Default of an option whose configs' defaults differ: each config keeps its own.

    Attributes:
        defaults: ``(label, value, per_robot)`` per config, in help order.
    """

    defaults: tuple[tuple[str, Any, bool], ...]

    def value(self, label: str) -> Any:
        """The default of the config labelled ``label``."""
        return next(v for lab, v, _ in self.defaults if lab == label)

    def __str__(self) -> str:
        return "; ".join(f"{lab}: {v}" + (" env steps (x robots)" if per else "")
                         for lab, v, per in self.defaults)


def add_options(parser: argparse.ArgumentParser, configs: dict[str, type],
                skip: tuple[str, ...] = ()) -> None:
    """Add the options of ``configs`` (label -> config class, in help order) to ``parser``,
    leaving out the fields named in ``skip``."""
    groups: dict[str, list[tuple[str, Field[Any]]]] = {}
    for label, cls in configs.items():
        for f in cli_fields(cls):
            if f.name not in skip:
                groups.setdefault(dest_of(f), []).append((label, f))
    for dest, members in groups.items():
        flag = "--" + dest.replace("_", "-")
        first = members[0][1]
        if "via" in first.metadata:
            keys = ", ".join(f"{f.name}={json.dumps(default_of(f))}" for _, f in members)
            labels = ", ".join(dict.fromkeys(lab for lab, _ in members))
            parser.add_argument(flag, action="append", metavar="KEY=VALUE",
                                help=f"{labels} setting (repeatable); KEY=default: {keys}")
            continue
        text = first.metadata["help"]  # the first config's words; each config's default
        default = default_of(first)
        meta = first.metadata
        if isinstance(default, dict):
            parser.add_argument(flag, action="append", metavar="KEY=VALUE", help=text)
        elif isinstance(default, bool):
            parser.add_argument(flag, action="store_true", help=text)
        else:
            values = [(lab, default_of(f), bool(f.metadata.get("per_robot"))) for lab, f in members]
            same = all(v == default and not per for _, v, per in values)
            parser.add_argument(flag, default=default if same else PerConfig(tuple(values)),
                                type=meta.get("type", str if default is None else type(default)),
                                choices=meta.get("choices"), metavar=meta.get("metavar"),
                                help=text)


def override(base: dict[str, Any], items: list[str], flag: str) -> dict[str, Any]:
    """``base`` with ``KEY=VALUE`` items applied (values by :func:`cli_value`); ``a.b=v`` sets a
    nested key. An item without ``=`` or with an unknown top-level key raises ``ValueError``."""
    out = json.loads(json.dumps(base))
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--{flag} {item!r}: expected KEY=VALUE")
        path = key.split(".")
        if path[0] not in out:
            raise ValueError(f"--{flag} {key!r}: unknown key; known keys: {sorted(out)}")
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = cli_value(value)
    return out


def env_steps(flag: str, robot_steps: int, robots: int, per: int = 1, per_name: str = "") -> int:
    """Robot steps given on the command line as env steps (``robot_steps / robots``), which must
    come out a whole multiple of ``per`` (the field ``per_name``); else ``ValueError``."""
    unit = robots * per
    if robot_steps % unit:
        why = f" x {per_name}={per} env steps" if per_name else ""
        raise ValueError(f"--{flag.replace('_', '-')} {robot_steps}: counts robot steps; here it "
                         f"must be a multiple of {unit} ({robots} robots{why}), "
                         f"e.g. {max(1, robot_steps // unit) * unit}")
    return robot_steps // robots


def config_kwargs(args: argparse.Namespace, cls: type, robots: int = 1) -> dict[str, Any]:
    """Keyword arguments of config ``cls`` from parsed ``args``: options left at a
    :class:`PerConfig` default are left out (the config's own default applies), ``dict``
    fields get their default with the ``KEY=VALUE`` items applied, ``per_robot`` fields the
    option's robot steps as env steps (``robots`` per env)."""
    out: dict[str, Any] = {}
    own = cli_fields(cls)
    for via in dict.fromkeys(f.metadata["via"] for f in own if "via" in f.metadata):
        items = getattr(args, via, None) or []
        if items:
            base = {f.name: default_of(f) for f in own if f.metadata.get("via") == via}
            out.update(override(base, items, via))
    for f in own:
        if "via" in f.metadata:
            continue
        value = getattr(args, dest_of(f))
        if isinstance(value, PerConfig):
            continue
        if isinstance(default_of(f), dict):
            if value:
                out[f.name] = override(default_of(f), value, f.name)
            continue
        if f.metadata.get("per_robot"):
            other = f.metadata.get("multiple_of", "")
            per = int(out.get(other, default_of(next(g for g in own if g.name == other)))) \
                if other else 1
            value = env_steps(dest_of(f), int(value), robots, per, other)
        out[f.name] = value
    return out


def check_fields(config: Any) -> None:
    """Raise ``ValueError`` naming the field when a value of ``config`` breaks its declared
    ``choices``, argument ``type`` or ``multiple_of``."""
    name = type(config).__name__
    for f in fields(config):
        meta, value = f.metadata, getattr(config, f.name)
        if "choices" in meta and value not in meta["choices"]:
            raise ValueError(f"{name}.{f.name} must be one of {tuple(meta['choices'])}, "
                             f"got {value!r}")
        if "type" in meta and value is not None:
            if isinstance(value, bool) and meta["type"] is not bool:
                raise ValueError(f"{name}.{f.name} must be a number, got {value!r}")
            try:
                meta["type"](str(value))
            except (argparse.ArgumentTypeError, ValueError) as exc:
                raise ValueError(f"{name}.{f.name} {exc}") from None
        other = meta.get("multiple_of")
        if other and value % getattr(config, other):
            raise ValueError(f"{name}.{f.name}={value} must be a multiple of "
                             f"{other}={getattr(config, other)}")
