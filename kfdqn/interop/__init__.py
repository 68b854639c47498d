"""FuzzyLite (`.fll`), MATLAB (`.fis`) and FCL (`.fcl`) models to and from `.kfr`.

    read_model(path)                 -> System      (ConversionError, UnreadableFileError)
    system_of_kfr(path | tree)       -> System      (a checked .kfr file)
    to_kfr(system, bindings, env)    -> (text, tree)
    write_model(system, fmt)         -> text

Only the Takagi–Sugeno subset that kfdqn computes exactly converts (see
`kfdqn.interop.model`); anything else is refused at its line with the construct named.
Nothing in a model file is ever run: every format is read by a parser of its own.
"""

from __future__ import annotations

from pathlib import Path

from kfdqn.dsl import ast, dumps, loads
from kfdqn.errors import UnreadableFileError, UsageError
from kfdqn.interop import fcl, fis, fll
from kfdqn.interop.model import ConversionError, System, system_from_tree, tree_from_system

FORMATS = ("fll", "fis", "fcl")
"""The model formats, by file extension."""

__all__ = ["FORMATS", "ConversionError", "System", "format_of", "read_model", "read_text",
           "system_of_tree", "to_kfr", "write_model"]


def format_of(path: Path, allow_kfr: bool = False) -> str:
    """The format a file's extension names; a usage error for any other."""
    ext = path.suffix.lower().lstrip(".")
    if ext in FORMATS or (allow_kfr and ext == "kfr"):
        return ext
    known = ", ".join(f".{f}" for f in (("kfr",) if allow_kfr else ()) + FORMATS)
    raise UsageError(f"{path}: unknown model format '{path.suffix or '(none)'}'",
                     hint=f"name a file ending in {known}")


def _module(fmt: str):
    return {"fll": fll, "fis": fis, "fcl": fcl}[fmt]


def read_text(text: str, fmt: str, filename: str) -> System:
    return _module(fmt).read(text, filename)


def read_model(path: Path) -> System:
    """Read a `.fll`, `.fis` or `.fcl` file (UTF-8, or Latin-1 as MATLAB writes)."""
    fmt = format_of(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise UnreadableFileError(f"{path} is a directory, not a model file") from None
    except FileNotFoundError:
        raise UnreadableFileError(f"{path}: no such file", "check the path") from None
    except OSError as error:
        raise UnreadableFileError(f"cannot read {path}: {error.strerror or error}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return read_text(text, fmt, str(path))


def system_of_tree(tree: ast.KnowledgeFile, filename: str) -> System:
    return system_from_tree(tree, filename)


def to_kfr(system: System, bindings: dict[str, ast.InputExpr] | None = None,
           env: str | None = None) -> tuple[str, ast.KnowledgeFile]:
    """The `.kfr` text (canonical layout) and tree of a system. The text is checked
    like any rule file; a conversion that would not lint clean of errors is a bug and
    raises DiagnosticsError."""
    tree = tree_from_system(system, bindings, env)
    text = dumps(tree)
    return text, loads(text, system.where.file + " (converted)")


def write_model(system: System, fmt: str) -> str:
    if fmt not in FORMATS:
        raise ConversionError(f"unknown model format '{fmt}'")
    return _module(fmt).write(system)
