"""Exact DTW against a plain double-loop oracle, and the reference resampling rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kfdqn.metrics.dtw import dtw_distance, reference_polyline, trajectory_dtw


def loop_dtw(a, b) -> float:
    """The textbook O(nm) recursion, written as plainly as possible."""
    n, m = len(a), len(b)
    inf = float("inf")
    d = [[inf] * (m + 1) for _ in range(n + 1)]
    d[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost = math.dist(a[i - 1], b[j - 1])
            d[i][j] = cost + min(d[i - 1][j], d[i][j - 1], d[i - 1][j - 1])
    return d[n][m]


@pytest.mark.parametrize("seed", range(12))
def test_matches_the_loop_oracle_on_random_paths(seed):
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 25)), int(rng.integers(1, 25))
    a = rng.normal(size=(n, 2)).cumsum(axis=0)
    b = rng.normal(size=(m, 2)).cumsum(axis=0)
    expected = loop_dtw(a.tolist(), b.tolist())
    assert dtw_distance(a, b) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert dtw_distance(b, a) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_known_small_cases():
    assert dtw_distance([[0, 0]], [[3, 4]]) == 5.0
    assert dtw_distance([[0, 0], [1, 0]], [[0, 0], [1, 0]]) == 0.0
    # 1-D series: a repeated sample warps onto one point for free.
    assert dtw_distance([0.0, 1.0, 1.0, 2.0], [0.0, 1.0, 2.0]) == 0.0
    # symmetric1 counts a diagonal step once: (0,0)-(0,0) then (1,0)-(2,0) costs 1.
    assert dtw_distance([[0, 0], [1, 0]], [[0, 0], [2, 0]]) == 1.0


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        dtw_distance(np.zeros((0, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        dtw_distance(np.zeros((2, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError):
        dtw_distance([[0.0, float("nan")]], [[0.0, 0.0]])


def test_reference_is_resampled_evenly_by_arc_length_through_the_targets():
    # An L of length 7 (3 along x, then 4 along y).
    ref = reference_polyline([0, 0], [[3, 0], [3, 4]], 8)  # spacing 1, hits the corner
    np.testing.assert_allclose(ref, [[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2],
                                     [3, 3], [3, 4]], atol=1e-12)
    ref = reference_polyline([0, 0], [[3, 0], [3, 4]], 6)  # spacing 1.4, cuts it
    np.testing.assert_allclose(ref, [[0, 0], [1.4, 0], [2.8, 0], [3, 1.2], [3, 2.6],
                                     [3, 4]], atol=1e-12)
    np.testing.assert_allclose(reference_polyline([1, 1], [[1, 1]], 4), np.ones((4, 2)))


def test_straight_drive_scores_zero_and_a_detour_scores_more():
    straight = np.column_stack([np.linspace(0, 2, 21), np.zeros(21), np.zeros(21)])
    result = trajectory_dtw(straight, (2.0, 0.0))
    assert result.distance == pytest.approx(0.0, abs=1e-12)
    assert result.n == result.m == 21
    bend = straight.copy()
    bend[:, 1] = 0.3 * np.sin(np.linspace(0, np.pi, 21))
    detour = trajectory_dtw(bend, (2.0, 0.0))
    assert detour.distance > 0.5
    assert detour.normalized == pytest.approx(detour.distance / 42)
