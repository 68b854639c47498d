"""Writing an exported file without ever losing the user's: a temporary file in the same
directory moved into place (`os.replace`), and for `--in-place` a backup first."""

from __future__ import annotations

from pathlib import Path

from kfdqn.atomic import atomic_write_bytes
from kfdqn.errors import KfdqnError


class WriteError(KfdqnError):
    """The exported file cannot be written where asked. Exit code 2."""

    exit_code = 2


def backup_path(path: Path) -> Path:
    return path.with_name(path.name + ".bak")


def write_atomic(path: Path, text: str, backup: bool = False) -> Path | None:
    """Write `text` (UTF-8, line ends as given) to `path` atomically. With `backup`, the
    current file is first copied to `PATH.bak` (atomically too); return that path."""
    path = Path(path)
    if path.is_dir():
        raise WriteError(f"{path} is a directory", hint="name a file to write")
    if not path.parent.is_dir():
        raise WriteError(f"cannot write {path}: the directory {path.parent} does not exist")
    saved = None
    try:
        if backup and path.exists():
            saved = backup_path(path)
            atomic_write_bytes(saved, path.read_bytes())
        atomic_write_bytes(path, text.encode("utf-8"))
    except OSError as error:
        raise WriteError(f"cannot write {path}: {error.strerror or error}",
                         hint="the original file was left as it was") from None
    return saved
