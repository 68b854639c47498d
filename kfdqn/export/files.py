"""Writing an exported file without ever losing the user's: a temporary file in the same
directory moved into place (`os.replace`), and for `--in-place` a backup first.

A backup never overwrites an earlier one: the first is `FILE.bak`, later ones
`FILE.bak.1`, `FILE.bak.2`, … (a second `--in-place` used to replace FILE.bak with the
first export, losing the original). A symlink is written through, and a read-only file
is refused (kfdqn.atomic)."""

from __future__ import annotations

from pathlib import Path

from kfdqn.atomic import (
    ReadOnlyFileError,
    atomic_write_bytes,
    atomic_write_new,
    check_writable,
    write_target,
)
from kfdqn.errors import KfdqnError


class WriteError(KfdqnError):
    """The exported file cannot be written where asked. Exit code 2."""

    exit_code = 2


def backup_path(path: Path) -> Path:
    """The first backup name of `path` (`FILE.bak`)."""
    return path.with_name(path.name + ".bak")


def backup_names(path: Path):
    """`FILE.bak`, then `FILE.bak.1`, `FILE.bak.2`, …"""
    yield backup_path(path)
    n = 1
    while True:
        yield path.with_name(f"{path.name}.bak.{n}")
        n += 1


def write_backup(path: Path) -> Path:
    """Copy `path` to the first free backup name beside it, never over an existing one
    (atomic_write_new refuses a taken name, so two writers cannot pick the same)."""
    data = path.read_bytes()
    for candidate in backup_names(path):
        try:
            atomic_write_new(candidate, data)
        except FileExistsError:
            continue
        return candidate
    raise AssertionError("unreachable: backup_names never ends")


def write_atomic(path: Path, text: str, backup: bool = False) -> Path | None:
    """Write `text` (UTF-8, line ends as given) to `path` atomically. With `backup`, the
    current file is first copied to `PATH.bak` (atomically too); return that path."""
    path = write_target(Path(path))
    if path.is_dir():
        raise WriteError(f"{path} is a directory", hint="name a file to write")
    if not path.parent.is_dir():
        raise WriteError(f"cannot write {path}: the directory {path.parent} does not exist")
    saved = None
    try:
        if backup and path.exists():
            check_writable(path)  # before the backup: a refused write leaves no copy
            saved = write_backup(path)
        atomic_write_bytes(path, text.encode("utf-8"))
    except ReadOnlyFileError:
        raise
    except OSError as error:
        raise WriteError(f"cannot write {path}: {error.strerror or error}",
                         hint="the original file was left as it was") from None
    return saved
