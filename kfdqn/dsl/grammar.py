"""Finding the grammar text: package data of an installed kfdqn, or the repo's grammar/.

pyproject.toml ships the top-level `grammar/` folder as the package `kfdqn._grammar`, so
an installed wheel reads `kfr.lark` through importlib.resources from any working
directory. Running from a source checkout (no install), the file is read from the
repository's `grammar/` folder next to the `kfdqn` package.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

GRAMMAR_FILE = "kfr.lark"


@lru_cache(maxsize=1)
def grammar_text() -> str:
    try:
        return resources.files("kfdqn._grammar").joinpath(GRAMMAR_FILE).read_text("utf-8")
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        pass
    repo_copy = Path(__file__).resolve().parents[2] / "grammar" / GRAMMAR_FILE
    return repo_copy.read_text("utf-8")


RESERVED = frozenset(
    {"not", "very", "somewhat", "and", "or", "then", "with", "is", "if", "rule", "default"}
)
"""Words that cannot name anything: the grammar reads them as keywords where a name
could also stand (after IS, after IF, in a term block)."""
