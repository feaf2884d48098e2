"""Files written whole or not at all: a temporary name in the same directory, fsync, rename.

Every file the suite writes for later reading (checkpoints, exported weights and their
manifests, ``progress.csv``, ``history.json``, evaluation tables and cells, figures) goes
through :func:`atomic_path` or one of the helpers built on it. The writer fills
``.<name>.<random>.tmp`` beside the target (same directory, hence same file system; hidden,
and ending in ``.tmp`` so that no ``*.json`` or ``*.zip`` glob takes it), the file is
fsynced, ``os.replace`` puts it at its name in one step, and the directory is fsynced so
the rename itself survives a power cut. A process killed at any
point leaves either the old file or the new one, never a torn one; at worst a stray
temporary, which :func:`remove_temporaries` deletes (``--resume`` calls it).

Files that grow (``progress.csv``, ``heldout.csv``) grow by :func:`append_csv_row`, which
rewrites the whole file atomically, so a reader never sees a torn last line.

Test hook: ``COBOT_ATOMIC_ABORT=N`` (or ``N:TEXT``) makes the ``N``-th atomic write of the
process (counting only targets whose name contains ``TEXT``) stop half-way: the temporary
is cut to half its bytes and the process kills itself with SIGKILL before the rename,
exactly what a kill during the write leaves on disk. Only tests set it.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: Environment variable of the test hook (see the module docstring).
ABORT_ENV = "COBOT_ATOMIC_ABORT"
#: Names of the temporaries :func:`atomic_path` creates (a leading dot, then ``.tmp``).
TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp$")

_UMASK = os.umask(0)
os.umask(_UMASK)
_writes: dict[str, int] = {}


def _abort_here(target: Path) -> bool:
    """Whether the test hook asks this write to stop half-way."""
    spec = os.environ.get(ABORT_ENV, "")
    if not spec:
        return False
    count, _, text = spec.partition(":")
    if text not in target.name:
        return False
    _writes[text] = _writes.get(text, 0) + 1
    return _writes[text] == int(count)


def fsync_directory(directory: Path) -> None:
    """Flush a directory's entries (a rename in it) to disk; a no-op where unsupported."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to; on leaving the block it is
    fsynced and renamed to ``path`` (the directory fsynced too). An exception inside the
    block removes the temporary and leaves ``path`` as it was.

    The temporary ends in ``.tmp``: writers that pick a format by the name's suffix need
    it given (matplotlib ``format=``, Pillow ``format=``, ``numpy.savez`` on an open file).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if _abort_here(path):
            size = tmp.stat().st_size
            with open(tmp, "r+b") as fh:
                fh.truncate(size // 2)
                fh.flush()
                os.fsync(fh.fileno())
            os.kill(os.getpid(), signal.SIGKILL)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp's 0600 -> what open() would have made
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_directory(path.parent)


def save_figure(fig: Any, path: str | Path, **savefig: Any) -> Path:
    """``fig.savefig`` (matplotlib) to ``path`` atomically, in the format its suffix names (the
    temporary's own suffix is ``.tmp``); ``savefig``: more options (``dpi``, ...)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:] or None, **savefig)
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given: no translation) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any, **dumps: Any) -> Path:
    """``json.dumps(obj, **dumps)`` to ``path`` atomically."""
    return write_text(path, json.dumps(obj, **dumps))


def complete_text(path: str | Path) -> str:
    """The text of ``path`` up to its last newline ("" when missing): a line without its
    newline (what a file written in place by older code could end with) is dropped."""
    p = Path(path)
    if not p.is_file():
        return ""
    text = p.read_bytes().decode("utf-8", errors="replace")
    end = text.rfind("\n")
    return text[:end + 1] if end >= 0 else ""


def _csv_line(row: Any) -> str:
    buf = io.StringIO()
    csv.writer(buf).writerow(row)  # csv's own quoting and "\r\n" line ends
    return buf.getvalue()


def append_csv_row(path: str | Path, row: list[Any] | tuple[Any, ...],
                   header: list[str] | tuple[str, ...] | None = None) -> Path:
    """Add one CSV row to ``path`` (``header`` first when the file is empty or missing) by
    rewriting the file atomically: a kill leaves the file with or without the row."""
    text = complete_text(path)
    if not text and header is not None:
        text = _csv_line(header)
    return write_text(path, text + _csv_line(row))


def trim_csv(path: str | Path, limit: float) -> int:
    """Keep the header and the rows of ``path`` whose first column (a step count) is at most
    ``limit`` (a resumed run drops the rows of the steps it trains again); a torn last line
    goes too. Rewritten atomically; returns the rows dropped (0: file untouched)."""
    text = complete_text(path)
    if not text:
        return 0
    lines = text.splitlines(keepends=True)
    keep = [lines[0]]
    for line in lines[1:]:
        first = next(csv.reader([line]), [""])
        try:
            if float(first[0]) <= limit:
                keep.append(line)
        except (ValueError, IndexError):
            continue
    dropped = len(lines) - len(keep)
    if dropped or Path(path).stat().st_size != len(text.encode("utf-8")):
        write_text(path, "".join(keep))
    return dropped


def remove_temporaries(directory: str | Path) -> list[Path]:
    """Delete the temporaries that killed writers left under ``directory`` (recursively);
    returns them. Call it only when no other process writes there."""
    found = [p for p in Path(directory).rglob(".*") if p.is_file() and TEMPORARY.match(p.name)]
    for p in found:
        p.unlink(missing_ok=True)
    return found
