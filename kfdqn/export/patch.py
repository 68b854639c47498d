"""Span patches: replace a few regions of a text and leave every other character alone."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Patch:
    """Replace `text[start:end]` with `replacement` (start == end inserts)."""

    start: int
    end: int
    replacement: str


def apply_patches(text: str, patches: Iterable[Patch]) -> str:
    """`text` with every patch applied. Patches may come in any order; inserts at the same
    offset keep their given order. Overlapping patches are a bug and raise ValueError."""
    ordered = sorted(enumerate(patches), key=lambda ip: (ip[1].start, ip[1].end, ip[0]))
    out: list[str] = []
    position = 0
    for _, patch in ordered:
        if patch.start < position or patch.end < patch.start or patch.end > len(text):
            raise ValueError(f"overlapping or out-of-range patch {patch}")
        out.append(text[position:patch.start])
        out.append(patch.replacement)
        position = patch.end
    out.append(text[position:])
    return "".join(out)
