"""Figures over several seeds: median, quartiles, min, max and how many seeds gave one.

A per-seed value may be None ("never reached the bar"); those seeds are left out of the
statistics and counted in `missing`, so a table can say "reached in 7 of 10 seeds"
instead of inventing a number for the others. Quartiles use numpy's default linear
interpolation between order statistics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Spread:
    """A figure over seeds: `n` seeds gave a value, `missing` gave None."""

    n: int
    missing: int
    median: float | None
    q1: float | None
    q3: float | None
    min: float | None
    max: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def spread(values: Sequence[float | None]) -> Spread:
    present = np.asarray([v for v in values if v is not None], dtype=np.float64)
    missing = len(values) - present.size
    if present.size == 0:
        return Spread(0, missing, None, None, None, None, None)
    q1, median, q3 = np.percentile(present, [25, 50, 75])
    return Spread(int(present.size), missing, float(median), float(q1), float(q3),
                  float(present.min()), float(present.max()))


@dataclass(frozen=True)
class CurveBand:
    """Per-episode median and quartiles of several seeds' curves, cut to the shortest."""

    median: np.ndarray
    q1: np.ndarray
    q3: np.ndarray
    n: int


def curve_band(curves: Sequence[Sequence[float] | np.ndarray]) -> CurveBand:
    curves = [np.asarray(curve, dtype=np.float64) for curve in curves if len(curve)]
    if not curves:
        empty = np.zeros(0)
        return CurveBand(empty, empty, empty, 0)
    length = min(curve.size for curve in curves)
    stacked_SN = np.stack([curve[:length] for curve in curves])
    q1, median, q3 = np.percentile(stacked_SN, [25, 50, 75], axis=0)
    return CurveBand(median, q1, q3, len(curves))
