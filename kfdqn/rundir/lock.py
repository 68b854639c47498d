"""One process per run directory: an fcntl lock on `RUN/.kfdqn.lock`.

Two `train` processes on the same `--out` used to both succeed, one silently losing its
run (and two `--resume`s interleaved their episodes into one metrics.jsonl). The lock is
an exclusive `flock` on a file inside the run directory, holding the holder's pid so the
second process can say who has it. The kernel drops a `flock` when its holder dies, so a
run killed with `kill -9` leaves a stale file but no stale lock, and its `--resume` just
takes the lock over. A finished run removes the file.
"""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from kfdqn.errors import UsageError
from kfdqn.rundir import LOCK_NAME


class RunDirLockedError(UsageError):
    """Another process trains in that run directory right now (exit 2)."""


def _holder_pid(fd: int) -> int | None:
    """The pid the holder wrote into the lock file; it writes it right after taking the
    lock, so a reader that comes in between waits a moment for it."""
    for _ in range(20):
        try:
            text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            return None
        if text.isdigit():
            return int(text)
        time.sleep(0.02)
    return None


def _create_dir(run_dir: Path) -> Path | None:
    """Make `run_dir` (and its parents) if missing; the outermost folder this call
    created, or None."""
    if run_dir.is_dir():
        return None
    top = run_dir
    while not top.parent.exists() and top.parent != top:
        top = top.parent
    try:
        run_dir.mkdir(parents=True)
    except FileExistsError:
        if run_dir.is_dir():  # another process made it just now
            return None
        raise UsageError(f"cannot use {run_dir} as a run directory: it is a file, or a "
                         "file stands in its path", hint="pick another --out") from None
    except NotADirectoryError:
        raise UsageError(f"cannot create run directory {run_dir}: a file stands in its path",
                         hint="pick another --out") from None
    except OSError as error:
        raise UsageError(f"cannot create run directory {run_dir}: "
                         f"{error.strerror or error}",
                         hint="pick an --out in a folder you can write to") from None
    return top


@contextmanager
def run_dir_lock(run_dir: Path) -> Iterator[None]:
    """Hold the run directory's lock for the body (creating the directory if needed).
    Raises RunDirLockedError, naming the holder's pid, when another process holds it.
    A directory this call created and that is still empty at the end (the run stopped
    on bad input before writing anything) is removed again."""
    run_dir = Path(run_dir)
    created = _create_dir(run_dir)
    path = run_dir / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as error:
            raise UsageError(f"cannot write in run directory {run_dir}: "
                             f"{error.strerror or error}",
                             hint="pick an --out in a folder you can write to") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder_pid(fd)
            os.close(fd)
            who = f"pid {holder}" if holder is not None else "another process"
            raise RunDirLockedError(
                f"{run_dir} is in use: another kfdqn process ({who}) is training in it",
                hint="wait for it to finish, or pick another --out") from None
        # A holder that finishes unlinks the file; if we opened it just before that, we
        # locked a file no longer at `path`, and must try again on the current one.
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield
    finally:
        # Unlink while still holding the lock (see the inode check above), then release.
        with suppress(OSError):
            path.unlink()
        os.close(fd)
        if created is not None:
            _remove_empty(run_dir, created)


def _remove_empty(run_dir: Path, top: Path) -> None:
    """Remove `run_dir` and its parents up to `top` while they are empty (rmdir fails on
    a folder that holds anything, so nothing written is ever removed)."""
    folder = run_dir
    while True:
        try:
            folder.rmdir()
        except OSError:
            return
        if folder == top:
            return
        folder = folder.parent
