"""The recording formats of ``cobot record`` and ``cobot evaluate --record``: their writers and
the optional packages each needs (checked before any work)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: Recording formats: name -> (file suffix, the modules it needs).
FORMATS: dict[str, tuple[str, tuple[str, ...]]] = {"mcap": (".mcap", ("mcap", "mcap_ros2")),
                                                   "rerun": (".rrd", ("rerun",))}


def recorder(fmt: str, path: Path) -> Any:
    """The writer of format ``fmt`` (``mcap`` or ``rerun``) to ``path``."""
    if fmt == "mcap":
        from baselines.record.ros_bag import BagWriter

        return BagWriter(path)
    if fmt == "rerun":
        from baselines.record.rerun_log import RerunWriter

        return RerunWriter(path)
    raise ValueError(f"--format must be one of {list(FORMATS)}, got {fmt!r}")


def require_formats(purpose: str, formats: list[str]) -> None:
    """Stop early (:class:`MissingExtra`) when a format's package is missing."""
    from baselines.common.extras import require

    for fmt in formats:
        if fmt not in FORMATS:
            raise ValueError(f"--format must be one of {list(FORMATS)}, got {fmt!r}")
        require(f"{purpose} --format {fmt}", *FORMATS[fmt][1])
