"""Every metric on hand-made episode logs whose answers are worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kfdqn.errors import UnreadableFileError
from kfdqn.metrics import episodes as ep
from kfdqn.metrics.aggregate import curve_band, spread
from kfdqn.metrics.log import (
    MetricsLogError,
    NoSuccessSignalError,
    load_metrics,
    successes_of,
)
from kfdqn.metrics.presets import CARTPOLE_V0, MOUNTAINCAR_V0, ROBOT, spec_for
from kfdqn.metrics.summary import evaluation_figures, over_seeds, training_figures


def make_log(returns, successes=None, step_time=1.0):
    """A log in metrics.jsonl's shape; episode i ends at wall_time (i+1)*step_time."""
    log, steps = [], 0
    for index, value in enumerate(returns):
        steps += 10
        log.append({
            "episode": index, "return": float(value), "length": 10,
            "success": None if successes is None else bool(successes[index]),
            "stage": "train", "env_steps": steps, "loss": None, "knowledge_loss": None,
            "m": None, "wall_time": (index + 1) * step_time,
        })
    return log


# --- moving average -----------------------------------------------------------------

def test_moving_average_expands_over_the_first_episodes_then_slides():
    assert ep.moving_average([2, 4, 6, 8], window=2).tolist() == [2, 3, 5, 7]
    assert ep.moving_average([3, 6, 9, 12], window=3).tolist() == [3, 4.5, 6, 9]


def test_moving_average_without_partial_starts_at_first_full_window():
    assert ep.moving_average([3, 6, 9, 12], window=3, partial=False).tolist() == [6, 9]
    assert ep.moving_average([1, 2], window=5, partial=False).tolist() == []


def test_moving_average_window_50_on_a_step():
    # 50 episodes of 0 then 50 of 100: at episode index 74 the window 25..74 holds 25
    # zeros and 25 hundreds.
    averages = ep.moving_average([0] * 50 + [100] * 50, window=50)
    assert averages[49] == 0 and averages[74] == 50 and averages[99] == 100


# --- CartPole figures ----------------------------------------------------------------

def test_episodes_to_cumulative_return_counts_episodes_and_none_when_never():
    log = make_log([100, 150, 200, 50])
    assert ep.episodes_to_cumulative_return(log, 250) == 2    # 100+150 reaches 250 exactly
    assert ep.episodes_to_cumulative_return(log, 251) == 3
    assert ep.episodes_to_cumulative_return(log, 501) is None
    assert ep.episodes_to_cumulative_return(make_log([200] * 250), 50_000) == 250


def test_mad_against_a_bar_with_the_expanding_start():
    # window 2, returns 200,100,200: averages 200,150,150 -> |200-a| = 0,50,50 -> 100/3.
    log = make_log([200, 100, 200])
    assert ep.mad(log, bar=200, window=2) == pytest.approx(100 / 3)
    assert ep.mad(make_log([200] * 60), bar=200) == 0.0
    assert ep.mad([], bar=200) is None


def test_total_and_mean_return():
    log = make_log([1, 2, 3.5])
    assert ep.total_return(log) == 6.5
    assert ep.mean_return(log) == pytest.approx(6.5 / 3)
    assert ep.total_return([]) == 0.0 and ep.mean_return([]) is None


def test_share_at_max_return():
    assert ep.share_at_return(make_log([200, 199, 200, 50]), 200) == 0.5


def test_cartpole_bands_split_at_100_and_200():
    shares = ep.return_bands([200, 200, 150, 100, 99.0, 10], CARTPOLE_V0.bands)
    assert shares == pytest.approx({"<100": 2 / 6, "100–199": 2 / 6, "=200": 2 / 6})


def test_mountaincar_bands_put_minus_200_apart():
    shares = ep.return_bands([-200, -199, -150, -120, -100, -90], MOUNTAINCAR_V0.bands)
    assert shares == pytest.approx(
        {"=-200": 1 / 6, "-199…-151": 1 / 6, "-150…-101": 2 / 6, "≥-100": 2 / 6})


def test_bands_on_no_returns_are_zero():
    assert ep.return_bands([], CARTPOLE_V0.bands) == {"<100": 0, "100–199": 0, "=200": 0}


# --- success figures ----------------------------------------------------------------

def test_episodes_to_n_successes():
    log = make_log([0] * 6, successes=[False, True, False, True, True, False])
    assert ep.episodes_to_successes(log, 1) == 2
    assert ep.episodes_to_successes(log, 3) == 5
    assert ep.episodes_to_successes(log, 4) is None


def test_success_rate_and_mean_success_return():
    log = make_log([-200, -120, -200, -100], successes=[False, True, False, True])
    assert ep.success_rate(log) == 0.5
    assert ep.mean_success_return(log) == -110
    assert ep.mean_success_return(make_log([-200], successes=[False])) is None


def test_success_from_return_threshold_when_the_log_has_none():
    log = make_log([200, 150, 200])
    assert successes_of(log, success_return=200).tolist() == [True, False, True]
    assert ep.success_rate(log, success_return=200) == pytest.approx(2 / 3)
    with pytest.raises(NoSuccessSignalError):
        successes_of(log)


def test_recorded_success_wins_over_the_return_threshold():
    log = make_log([200, 150], successes=[False, True])
    assert successes_of(log, success_return=200).tolist() == [False, True]


def test_normalised_ma_variance():
    # window 1: the curve is the returns; 0,10 normalise to 0,1 -> variance 0.25.
    assert ep.normalised_ma_variance(make_log([0, 10]), window=1) == pytest.approx(0.25)
    # 0,5,10 -> 0,.5,1 -> mean .5, variance (0.25+0+0.25)/3.
    assert ep.normalised_ma_variance(make_log([0, 5, 10]), window=1) == pytest.approx(1 / 6)
    # Scale-free: multiplying returns changes nothing.
    assert ep.normalised_ma_variance(make_log([0, -50, -100]), window=1) == pytest.approx(1 / 6)
    assert ep.normalised_ma_variance(make_log([7, 7, 7])) == 0.0


def test_success_rate_per_block_includes_a_short_last_block():
    log = make_log([0] * 5, successes=[True, False, True, True, False])
    assert ep.success_rate_per_block(log, window=2) == [0.5, 1.0, 0.0]


def test_windowed_success_rate_is_trailing():
    log = make_log([0] * 4, successes=[True, False, False, True])
    assert ep.windowed_success_rate(log, window=2).tolist() == [1.0, 0.5, 0.0, 0.5]


def test_first_reaching_75_percent_needs_a_full_window_and_gives_wall_time():
    # window 4: the first episode's success alone must not count as 100 %.
    flags = [True, False, False, True, True, True, False]
    log = make_log([0] * 7, successes=flags, step_time=2.5)
    # full windows end at index 3: [T,F,F,T]=.5, 4: [F,F,T,T]=.5, 5: [F,T,T,T]=.75
    assert ep.first_reaching_success_rate(log, 0.75, window=4) == (6, 15.0)
    assert ep.first_reaching_success_rate(log, 0.9, window=4) is None


def test_throughput_from_the_last_episode():
    log = make_log([1, 2, 3], step_time=2.0)   # 30 env steps in 6 s
    assert ep.run_throughput(log) == (30, 6.0, 5.0)
    assert ep.run_throughput([]) == (None, None, None)


# --- over seeds ---------------------------------------------------------------------

def test_spread_median_quartiles_and_missing():
    result = spread([1, 2, 3, 4, 5, None])
    assert (result.n, result.missing, result.median) == (5, 1, 3.0)
    assert (result.q1, result.q3, result.min, result.max) == (2.0, 4.0, 1.0, 5.0)
    assert spread([None, None]).median is None and spread([None, None]).missing == 2
    assert spread([2.0, 4.0]).median == 3.0


def test_curve_band_cuts_to_the_shortest_curve():
    band = curve_band([[0, 10, 20], [2, 12], [4, 14, 99]])
    assert band.n == 3
    assert band.median.tolist() == [2, 12] and band.q1.tolist() == [1, 11]


def test_over_seeds_counts_a_missing_key_as_missing():
    result = over_seeds([{"a": 1.0, "b": None}, {"a": 3.0, "b": 5.0}, {"a": 2.0}])
    assert result["a"]["median"] == 2.0 and result["a"]["n"] == 3
    assert result["b"] == {"n": 1, "missing": 2, "median": 5.0, "q1": 5.0, "q3": 5.0,
                           "min": 5.0, "max": 5.0}


# --- run and test figures -----------------------------------------------------------

def test_cartpole_training_figures():
    log = make_log([200] * 250 + [100] * 50)
    figures = training_figures(log, spec_for("CartPole-v0"))
    assert figures["episodes_to_return_bar"] == 250
    assert figures["total_return"] == 55_000
    assert figures["share_at_max_return"] == pytest.approx(250 / 300)
    assert figures["success_rate"] == pytest.approx(250 / 300)
    assert figures["band =200"] == pytest.approx(250 / 300)
    assert figures["band 100–199"] == pytest.approx(50 / 300)
    # averages: 200 for 250 episodes, then the window slides down to 100 over 50.
    expected_mad = np.mean([200 - (200 * (50 - k) + 100 * k) / 50 for k in range(1, 51)])
    assert figures["mad"] == pytest.approx(expected_mad * 50 / 300)
    assert figures["env_steps"] == 3000 and figures["env_steps_per_s"] == 10.0
    assert "episodes_to_successes" not in figures
    # success is the max return here: the mean return of successes would always be 200
    assert "mean_success_return" not in figures


def test_mountaincar_training_figures_use_recorded_success():
    log = make_log([-200, -150, -100], successes=[False, True, True])
    figures = training_figures(log, MOUNTAINCAR_V0)
    assert figures["success_rate"] == pytest.approx(2 / 3)
    assert figures["mean_success_return"] == -125
    assert figures["episodes_to_successes"] is None    # 250 successes never reached
    assert "mad" not in figures


def test_robot_figures_report_episodes_and_seconds_to_75_percent():
    flags = [False] * 20 + [True] * 60
    log = make_log([0] * 80, successes=flags, step_time=3.0)
    figures = training_figures(log, ROBOT)
    # the window of 50 ending at index i >= 49 holds i-19 successes: 37/50 at i = 56,
    # 38/50 = .76 first at i = 57, i.e. after 58 episodes, at wall time 58 * 3 s.
    assert figures["episodes_to_success_rate"] == 58
    assert figures["seconds_to_success_rate"] == 174.0


def test_a_log_without_wall_times_has_no_seconds_figure_rather_than_never():
    # the rules alone (`knowledge` in a bench) log no wall time
    log = [dict(row, wall_time=None) for row in make_log([0] * 60, successes=[True] * 60)]
    figures = training_figures(log, ROBOT)
    assert figures["episodes_to_success_rate"] == 50
    assert "seconds_to_success_rate" not in figures
    never = training_figures(make_log([0] * 60, successes=[False] * 60), ROBOT)
    assert never["seconds_to_success_rate"] is None  # measured, and never reached


def test_generic_env_without_success_skips_success_figures():
    figures = training_figures(make_log([1, 2, 3]), spec_for("Acrobot-v1"))
    assert figures["total_return"] == 6 and "success_rate" not in figures


def test_evaluation_figures():
    episodes = [{"return": -110.0, "length": 110, "success": True},
                {"return": -200.0, "length": 200, "success": False},
                {"return": -90.0, "length": 90, "success": True},
                {"return": -120.0, "length": 120, "success": True}]
    figures = evaluation_figures(episodes, MOUNTAINCAR_V0)
    assert figures["test_episodes"] == 4
    assert figures["test_mean_return"] == -130
    assert figures["test_success_rate"] == 0.75
    assert figures["test_mean_success_return"] == pytest.approx(-320 / 3)
    assert figures["test band =-200"] == 0.25 and figures["test band ≥-100"] == 0.25


# --- loading metrics.jsonl ----------------------------------------------------------

def test_load_metrics_round_trips_and_drops_a_torn_last_line(tmp_path):
    log = make_log([1, 2])
    path = tmp_path / "metrics.jsonl"
    text = "".join(json.dumps(e) + "\n" for e in log)
    path.write_text(text + '{"episode": 2, "ret', encoding="utf-8")
    assert load_metrics(path) == log


def test_load_metrics_names_the_bad_line(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text('{"episode": 0, "return": 1}\nnot json\n{"return": 2}\n')
    with pytest.raises(MetricsLogError, match=r"metrics.jsonl:2:"):
        load_metrics(path)
    path.write_text('{"episode": 0}\n')
    with pytest.raises(MetricsLogError, match=r"metrics.jsonl:1:1: .*'return'"):
        load_metrics(path)


def test_load_metrics_missing_file(tmp_path):
    with pytest.raises(UnreadableFileError):
        load_metrics(tmp_path / "nope.jsonl")


def test_nan_free_on_single_episode():
    figures = training_figures(make_log([200]), CARTPOLE_V0)
    assert all(not (isinstance(v, float) and math.isnan(v)) for v in figures.values())
