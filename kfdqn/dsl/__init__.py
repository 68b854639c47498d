"""The .kfr knowledge language: syntax tree, parser, printer and checks. Imports no torch.

    loads(text, filename)      -> KnowledgeFile        (DiagnosticsError on any error)
    parse(text, filename)      -> (tree | None, diagnostics)   (never raises for bad input)
    load_file(path, spaces)    -> KnowledgeFile        (UnreadableFileError / DiagnosticsError)
    dumps(tree)                -> canonical text, comments kept

`parse` returns the tree whenever the text parsed (even when the semantic checks found
errors; check the diagnostics), and None on a syntax error.

The parser (and so lark) and the checks are imported on first use, deliberately: a
module that needs only the syntax tree (`kfdqn.dsl.ast`) imports this package too, and
should not pay for them.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from kfdqn.dsl import allow, printer
from kfdqn.dsl.ast import KnowledgeFile, Span
from kfdqn.dsl.binding import EnvSpaces, check_spaces
from kfdqn.dsl.diagnostics import Diagnostic, has_errors, summary
from kfdqn.dsl.source import KFR005, DecodeFailure, decode
from kfdqn.errors import DiagnosticsError, UnreadableFileError

__all__ = [
    "Diagnostic",
    "EnvSpaces",
    "KnowledgeFile",
    "check_spaces_of",
    "check_text",
    "dumps",
    "header_env",
    "load_file",
    "loads",
    "parse",
    "raise_on_errors",
    "read_source",
]


def parse(
    text: str, filename: str = "<string>", spaces: EnvSpaces | None = None
) -> tuple[KnowledgeFile | None, list[Diagnostic]]:
    """Syntax and semantic checks (and env checks when `spaces` is given), sorted by
    position. Never raises for bad input."""
    from kfdqn.dsl.analysis import check
    from kfdqn.dsl.parser import parse_syntax

    tree, diagnostics = parse_syntax(text, filename)
    if tree is not None:
        diagnostics = diagnostics + check(tree, filename)
        if spaces is not None:
            diagnostics += check_spaces(tree, spaces, filename)
    return tree, apply_allowances(diagnostics, text, filename)


def apply_allowances(
    diagnostics: list[Diagnostic], text: str, filename: str | None = None
) -> list[Diagnostic]:
    """The diagnostics without the warnings `text` switches off with `# kfr: allow`
    comments (file-wide or per line, see allow.py), in report order."""
    return allow.apply_allowances(diagnostics, text, filename)


def loads(text: str, filename: str = "<string>", spaces: EnvSpaces | None = None) -> KnowledgeFile:
    """The checked tree of `text`; raises DiagnosticsError when there are errors
    (warnings are allowed)."""
    tree, diagnostics = parse(text, filename, spaces)
    if tree is None or has_errors(diagnostics):
        raise DiagnosticsError(f"{filename}: {summary(diagnostics)}", diagnostics, {filename: text})
    return tree


MAX_RULE_FILE_BYTES = 64 * 1024 * 1024
"""The largest rule file read (a 10,000-rule file is about 1 MB): `lint /dev/zero` or a
runaway generated file must fail with a message, not exhaust memory."""

_NOT_REGULAR = ((stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
                (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def read_rule_bytes(path: Path) -> bytes:
    """The bytes of a rule file. Raises UnreadableFileError for a missing file, a
    directory, a file that is not a regular one (a pipe, a device: opened without
    blocking, so a pipe with no writer cannot hang us) or one over MAX_RULE_FILE_BYTES."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise UnreadableFileError(f"{path}: no such file", "check the path") from None
    except IsADirectoryError:
        raise UnreadableFileError(f"{path} is a directory, not a rule file") from None
    except OSError as error:
        raise UnreadableFileError(f"cannot read {path}: {error.strerror or error}") from None
    try:
        info = os.fstat(fd)
        mode = info.st_mode
        if stat.S_ISDIR(mode):
            raise UnreadableFileError(f"{path} is a directory, not a rule file")
        for test, kind in _NOT_REGULAR:
            if test(mode):
                raise UnreadableFileError(f"{path} is {kind}, not a rule file",
                                          hint="save the rules to a file and check that")
        too_big = UnreadableFileError(
            f"{path} is larger than {MAX_RULE_FILE_BYTES // (1024 * 1024)} MiB; not read",
            hint="rule files are text of at most a few MB")
        if info.st_size > MAX_RULE_FILE_BYTES:
            raise too_big
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_RULE_FILE_BYTES:  # counted as read: a file may grow meanwhile
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)
            size += len(chunk)
        raise too_big
    except OSError as error:
        raise UnreadableFileError(f"cannot read {path}: {error.strerror or error}") from None
    finally:
        os.close(fd)


def read_source(path: str | Path) -> tuple[str | None, list[Diagnostic]]:
    """The text of a rule file (BOM dropped, CRLF kept), or None and a KFR005 diagnostic
    when its bytes are not UTF-8. Raises UnreadableFileError when it cannot be read."""

    data = read_rule_bytes(Path(path))
    try:
        return decode(data), []
    except DecodeFailure as bad:
        span = Span(bad.line, bad.column, bad.line, bad.column + 1, 0, 0)
        return None, [
            Diagnostic.make(
                KFR005,
                f"the file is not UTF-8 text (byte {bad.offset} cannot be decoded)",
                span,
                str(path),
                "save the file as UTF-8",
            )
        ]


def check_text(
    path: str | Path, spaces: EnvSpaces | None = None
) -> tuple[str | None, KnowledgeFile | None, list[Diagnostic]]:
    """Read and check one file: its text, its tree and its diagnostics. Raises only
    UnreadableFileError."""
    text, diagnostics = read_source(path)
    if text is None:
        return None, None, diagnostics
    tree, diagnostics = parse(text, str(path), spaces)
    return text, tree, diagnostics


def check_spaces_of(
    tree: KnowledgeFile, text: str, filename: str, spaces: EnvSpaces
) -> list[Diagnostic]:
    """The env checks of an already checked tree (what `parse` adds with `spaces`), so a
    caller that learns the env only from the checked file need not parse it twice."""
    return apply_allowances(check_spaces(tree, spaces, filename), text, filename)


def raise_on_errors(path: str | Path, text: str | None, tree: KnowledgeFile | None,
                    diagnostics: list[Diagnostic]) -> KnowledgeFile:
    """`tree`, or DiagnosticsError (exit 1) when the file did not parse or has errors."""
    if tree is None or has_errors(diagnostics):
        sources = {str(path): text} if text is not None else {}
        raise DiagnosticsError(f"{path}: {summary(diagnostics)}", diagnostics, sources)
    return tree


def load_file(path: str | Path, spaces: EnvSpaces | None = None) -> KnowledgeFile:
    """Read, check (against `spaces` too when given) and return the tree of a rule file.
    Raises UnreadableFileError (exit 2) or DiagnosticsError (exit 1)."""
    text, tree, diagnostics = check_text(path, spaces)
    return raise_on_errors(path, text, tree, diagnostics)


def header_env(path: str | Path) -> str | None:
    """The env id a rule file's `knowledge NAME for ENV` header names, or None. Reads
    only as far as the header (no checks): for picking the env before the one full
    check against that env's spaces. Raises UnreadableFileError."""
    from kfdqn.dsl.parser import header_env_id

    text, _ = read_source(path)
    return header_env_id(text) if text is not None else None


def named_env(path: str | Path) -> str | None:
    """The env a rule file's header names, or None. A file whose header names none is
    checked in full first: a broken file's diagnostics say more than "no env". Raises
    UnreadableFileError or DiagnosticsError."""
    named = header_env(path)
    if named is None:
        load_file(path)
    return named


def dumps(tree: KnowledgeFile) -> str:
    """The canonical text of a tree, comments kept, items in their order."""
    return printer.dumps(tree)
