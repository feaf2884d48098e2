"""Packs: the NamedTuples of offsets and parameters the compiled task kernels read, as arrays.

Observation writers take the starts of their blocks from the task's
:class:`~cobot_envs.tasks.layout.ObsLayout` (:meth:`~cobot_envs.tasks.layout.ObsLayout.offsets`),
route rules and scores their parameters and weights from a config. Both are declared
as NamedTuples and handed to the kernels packed in small arrays (a NamedTuple
argument costs several microseconds of dispatch per call, an array a fraction of
that): a kernel reads field ``f`` of a pack of ``T`` as ``pack[indices(T).f]``, the
index a compile-time constant. A parameter pack is built by field name
(:func:`pack_fields`), never by position.
"""

from __future__ import annotations

from typing import Any, NamedTuple, TypeVar

import numpy as np

_T = TypeVar("_T")


def indices(cls: type[_T]) -> _T:
    """The NamedTuple class ``cls`` filled with its fields' positions: how a kernel names
    the entries of a pack of ``cls`` (``pack[indices(cls).field]``)."""
    return cls(*range(len(cls._fields)))  # type: ignore[attr-defined]


def pack(values: tuple[float, ...]) -> np.ndarray:
    """A NamedTuple of floats (parameters) as the float64 array a kernel reads."""
    return np.array(values, dtype=float)


def pack_fields(cls: type[NamedTuple], source: Any, **given: float) -> np.ndarray:
    """The :func:`pack` of ``cls`` with each field read by its name: from ``given`` when
    named there, else the attribute of the same name of ``source`` (a config).

    Raises:
        ValueError: ``source`` has no attribute for a field not in ``given``, or ``given``
            names a field ``cls`` does not have.
    """
    fields: tuple[str, ...] = cls._fields
    unknown = sorted(set(given) - set(fields))
    if unknown:
        raise ValueError(f"{cls.__name__} has no field(s) {unknown}; its fields are {list(fields)}")
    values = []
    for name in fields:
        if name in given:
            values.append(float(given[name]))
        elif hasattr(source, name):
            values.append(float(getattr(source, name)))
        else:
            raise ValueError(f"{cls.__name__}.{name}: {type(source).__name__} has no field "
                             f"{name!r} and none was given")
    return pack(cls(*values))
