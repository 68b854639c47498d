"""Where `kfdqn export` and `kfdqn distill` put the rule text they write from a run:
stdout, `--out FILE`, or the user's own file with `--in-place`. One set of refusals
for both, so neither can overwrite a file the other would protect."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path

from kfdqn.errors import KfdqnError, UsageError
from kfdqn.rundir.knowledge import read_text_exact


def stdout_exact(text: str) -> None:
    """The text byte for byte (no newline translation)."""
    buffer = getattr(sys.stdout, "buffer", None)
    if buffer is None:
        sys.stdout.write(text)
        return
    sys.stdout.flush()
    buffer.write(text.encode("utf-8"))
    buffer.flush()


def same_file(a: Path, b: Path) -> bool:
    """True when `a` and `b` name one file (through symlinks and hard links too)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return a.resolve() == b.resolve()


def rule_text_destination(run_dir: Path, *, in_place: bool, out: Path | None,
                          user_file: Path | None, run_record: Path,
                          expected_texts: Sequence[str] | None, what: str) -> Path | None:
    """The file to write `what` ("the export", "the distilled file") to, or None for
    stdout. `--in-place` writes `user_file`, the file the run started from, only while
    it still holds one of `expected_texts` (the rules the run started from or its last
    export; None: no check), so edits made since are never overwritten. `--out` never
    names the run's own record of its rules (`run_record`) nor the user's file, which
    only `--in-place` replaces, keeping a backup."""
    if in_place:
        if user_file is None:
            raise UsageError(f"{run_dir} does not record the rule file it was started from",
                             hint=f"write {what} with --out FILE")
        if expected_texts is not None and read_text_exact(user_file) not in expected_texts:
            raise KfdqnError(f"{user_file} has changed since the run started; "
                             "refusing to overwrite it",
                             hint=f"write {what} with --out FILE and merge by hand")
        return user_file
    if out is None:
        return None
    if same_file(out, run_record):
        raise UsageError(f"{out} is the run's own record of its rules",
                         hint=f"write {what} somewhere else")
    if user_file is not None and same_file(out, user_file):
        raise UsageError(f"{out} is the rule file the run started from; --out does not "
                         "overwrite it",
                         hint="use --in-place, which keeps a backup, or another --out")
    return out
