"""Atomic file writes: every file kfdqn writes (rule files, checkpoints, metrics, results,
plots) goes through here.

Data is written to a temporary file in the target's own directory, flushed to disk, and
moved over the target with `os.replace`, so a reader — or a run killed with `kill -9` —
sees either the old file or the whole new one, never half of it. A file that already
exists keeps its permission bits (a user's rule file stays as they set it); a new one
gets the usual permissions under the umask (mkstemp alone would make it owner-only).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any


def _umask() -> int:
    # os.umask can only be read by setting it; put it straight back.
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_open(path: Path | str, mode: str = "wb", encoding: str | None = None,
                newline: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary sibling of `path` for writing; on a clean exit it replaces
    `path`, on an exception it is removed and `path` is left as it was."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, encoding=encoding, newline=newline) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        try:
            wanted = path.stat().st_mode & 0o7777
        except FileNotFoundError:
            wanted = 0o666 & ~_umask()
        os.chmod(tmp, wanted)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def atomic_write_text(path: Path | str, text: str) -> None:
    """UTF-8, line ends exactly as in `text` (no translation)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path | str, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")
