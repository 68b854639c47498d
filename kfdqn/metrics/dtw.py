"""Trajectory similarity by dynamic time warping (paper section 5.1 / 5.5.4).

The paper compares a driven trajectory with "the line connecting the target points"
by its DTW value (smaller = closer). This module fixes what that number is:

- **DTW definition** — the classic *symmetric1* recursion with Euclidean local cost:
  `D[i, j] = ||a_i - b_j|| + min(D[i-1, j], D[i, j-1], D[i-1, j-1])`, `D[0, 0] =
  ||a_0 - b_0||`; the distance is `D[n-1, m-1]`, the sum of point distances along the
  best warping path, in metres. (dtw-python's default *symmetric2* counts diagonal
  steps twice, and dtaidistance returns sqrt of a sum of squares: neither is this.)
- **Reference** — the polyline from the trajectory's first point (or a given start)
  through the target points in order, **resampled by arc length to as many evenly
  spaced points as the trajectory has** (both ends included), so both series have the
  same sampling density whatever the number of targets.
- **Normalisation** — raw DTW grows with the number of samples, so `trajectory_dtw`
  also reports `normalized = distance / (n + m)` (metres per warping step, n = m here),
  which is comparable across episodes of different lengths.

Exact, numpy only; the recursion runs along anti-diagonals, whose cells are
independent, so each diagonal is one vectorised step and every cell does the same
arithmetic as the plain double loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DTWResult", "dtw_distance", "reference_polyline", "trajectory_dtw"]


def _as_points(name: str, points) -> np.ndarray:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty (N, D) array of points, got shape "
                         f"{np.shape(points)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} holds NaN or infinite coordinates")
    return array


def dtw_distance(a_ND, b_MD) -> float:
    """Exact symmetric1 DTW with Euclidean local cost between two point series
    ((N, D) and (M, D); a 1-D input is read as N scalar points)."""
    a_ND = _as_points("a", a_ND)
    b_MD = _as_points("b", b_MD)
    if a_ND.shape[1] != b_MD.shape[1]:
        raise ValueError(f"points differ in dimension: {a_ND.shape[1]} vs {b_MD.shape[1]}")
    n, m = len(a_ND), len(b_MD)
    cost_NM = np.sqrt(((a_ND[:, None, :] - b_MD[None, :, :]) ** 2).sum(axis=-1))
    # acc has a border row/column of +inf so the recursion needs no bounds checks;
    # acc[i + 1, j + 1] is D[i, j].
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for diagonal in range(n + m - 1):  # cells (i, j) with i + j == diagonal
        i = np.arange(max(0, diagonal - m + 1), min(n - 1, diagonal) + 1)
        j = diagonal - i
        best = np.minimum(np.minimum(acc[i, j + 1], acc[i + 1, j]), acc[i, j])
        acc[i + 1, j + 1] = cost_NM[i, j] + best
    return float(acc[n, m])


def reference_polyline(start, targets, n_points: int) -> np.ndarray:
    """(n_points, D) points evenly spaced by arc length along start -> targets[0] ->
    targets[1] -> ..., both ends included. A zero-length polyline gives n_points
    copies of its point."""
    if n_points < 1:
        raise ValueError("n_points must be >= 1")
    start = _as_points("start", np.atleast_2d(np.asarray(start, dtype=np.float64)))
    targets = _as_points("targets", np.atleast_2d(np.asarray(targets, dtype=np.float64)))
    vertices_KD = np.vstack([start[:1], targets])
    segment_K = np.linalg.norm(np.diff(vertices_KD, axis=0), axis=1)
    along_K = np.concatenate([[0.0], np.cumsum(segment_K)])
    total = along_K[-1]
    if n_points == 1:
        return vertices_KD[:1].copy()
    if total == 0.0:
        return np.repeat(vertices_KD[:1], n_points, axis=0)
    wanted_P = np.linspace(0.0, total, n_points)
    return np.stack([np.interp(wanted_P, along_K, vertices_KD[:, d])
                     for d in range(vertices_KD.shape[1])], axis=1)


@dataclass(frozen=True)
class DTWResult:
    distance: float
    """Raw symmetric1 DTW, m (sum of point distances along the best warping path)."""
    normalized: float
    """distance / (n + m), m."""
    n: int
    """Points in the trajectory."""
    m: int
    """Points in the resampled reference (equal to n)."""


def trajectory_dtw(trajectory, targets, start=None) -> DTWResult:
    """DTW between a driven path and the straight segments through its target points.

    `trajectory` is (T, 2) or wider (x, y first; extra columns such as yaw, as in the
    robot envs' `info["trajectory"]`, are ignored). `targets` is one (x, y) or a (K, 2)
    sequence visited in order; `start` defaults to the trajectory's first point.
    """
    path_T2 = _as_points("trajectory", trajectory)
    if path_T2.shape[1] < 2:
        raise ValueError("trajectory needs x and y columns")
    path_T2 = path_T2[:, :2]
    targets_K2 = np.atleast_2d(np.asarray(targets, dtype=np.float64))[:, :2]
    origin = path_T2[0] if start is None else np.asarray(start, dtype=np.float64)[:2]
    reference_T2 = reference_polyline(origin, targets_K2, len(path_T2))
    distance = dtw_distance(path_T2, reference_T2)
    n = m = len(path_T2)
    return DTWResult(distance, distance / (n + m), n, m)
