"""How learned numbers are written: exact float32 values, and the nearest linguistic term.

The knowledge module stores θ and the membership parameters as float32. A value is
written with the fewest digits that still read back (text → Python float → float32, the
path the parser and `compile_knowledge` take) to the very same float32, so an exported
file compiles to the learned module bit for bit wherever the value is stored directly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def to_float32(value: float) -> float:
    """`value` rounded to float32, as a Python float (what `compile_knowledge` stores)."""
    return float(np.float32(value))


def format_float32(value: float) -> str:
    """The shortest decimal text that reads back to float32(value).

    numpy prints a float32 with the fewest digits that identify it among float32s; the
    parser reads text as a float64 first, and the rare text that rounds differently on
    that path gets the float64 repr of the float32 value instead (exact, so it always
    reads back)."""
    if not math.isfinite(value):
        raise ValueError(f"cannot write the non-finite value {value!r}")
    f32 = np.float32(value)
    text = str(f32)
    if np.float32(float(text)) != f32:
        text = repr(float(f32))
    return text


def nearest_term(
    terms: Mapping[str, float], value: float, prefer: str | None = None
) -> str | None:
    """The term whose number is closest to `value` (None when there are no terms). On a
    tie, `prefer` (the term already written) wins, else the first declared."""
    best: str | None = None
    best_distance = math.inf
    for name, number in terms.items():
        distance = abs(number - value)
        if distance < best_distance:
            best, best_distance = name, distance
    if prefer is not None and prefer in terms and abs(terms[prefer] - value) == best_distance:
        return prefer
    return best
