"""The paper's metrics (section 5.1) over one run's per-episode log.

Conventions, used the same everywhere:
- "episodes until X" is a count (1-based): the number of training episodes finished when
  X first holds; `None` when X never holds within the log.
- The moving average over `window` episodes is trailing. For the first `window - 1`
  episodes it is the mean of the episodes so far (an expanding window), so the curve has
  one point per episode like the paper's plots; `moving_average(..., partial=False)`
  drops those points instead.
- A windowed success rate used as a *threshold* (episodes until 75 %) only counts full
  windows, otherwise one lucky first episode would read as 100 %.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kfdqn.metrics.log import EpisodeLog, returns_of, successes_of


def moving_average(values: Sequence[float] | np.ndarray, window: int = 50,
                   partial: bool = True) -> np.ndarray:
    """Trailing mean over `window` values. With `partial`, point i < window-1 is the mean
    of values[0..i]; without, the result starts at the first full window."""
    if window < 1:
        raise ValueError("window must be at least 1")
    values_N = np.asarray(values, dtype=np.float64)
    if values_N.size == 0:
        return values_N
    cumsum = np.concatenate([[0.0], np.cumsum(values_N)])
    ends = np.arange(1, values_N.size + 1)
    starts = np.maximum(0, ends - window)
    means_N = (cumsum[ends] - cumsum[starts]) / (ends - starts)
    return means_N if partial else means_N[window - 1:]


def total_return(log: EpisodeLog) -> float:
    """Sum of all training episode returns."""
    return float(returns_of(log).sum())


def mean_return(log: EpisodeLog) -> float | None:
    """Mean episode return; None for an empty log."""
    returns = returns_of(log)
    return float(returns.mean()) if returns.size else None


def episodes_to_cumulative_return(log: EpisodeLog, bar: float) -> int | None:
    """Episodes until the cumulative return first reaches `bar` (>=); None if never.
    (CartPole: bar 50,000, at best 250 episodes of 200.)"""
    cumulative = np.cumsum(returns_of(log))
    reached = np.nonzero(cumulative >= bar)[0]
    return int(reached[0]) + 1 if reached.size else None


def mad(log: EpisodeLog, bar: float, window: int = 50) -> float | None:
    """Mean absolute deviation of the `window`-episode moving average from `bar`, over
    all episodes (the first window-1 use the expanding mean, see the module doc)."""
    averages = moving_average(returns_of(log), window)
    return float(np.abs(bar - averages).mean()) if averages.size else None


def share_at_return(log: EpisodeLog, target: float) -> float | None:
    """Share of episodes whose return is at least `target` (CartPole: the max, 200)."""
    returns = returns_of(log)
    return float((returns >= target).mean()) if returns.size else None


@dataclass(frozen=True)
class Band:
    """A return band `low <= return < high` (use ±inf for open ends)."""

    label: str
    low: float
    high: float

    def holds(self, returns: np.ndarray) -> np.ndarray:
        return (returns >= self.low) & (returns < self.high)


def return_bands(returns: Sequence[float] | np.ndarray, bands: Sequence[Band]
                 ) -> dict[str, float]:
    """Share of episodes in each band, keyed by label (bands need not cover every return;
    the shares then add up to less than 1)."""
    returns_N = np.asarray(returns, dtype=np.float64)
    if returns_N.size == 0:
        return {band.label: 0.0 for band in bands}
    return {band.label: float(band.holds(returns_N).mean()) for band in bands}


def episodes_to_successes(log: EpisodeLog, count: int,
                          success_return: float | None = None) -> int | None:
    """Episodes until the `count`-th successful episode; None if fewer succeed.
    (MountainCar: 250 successes.)"""
    if count < 1:
        raise ValueError("count must be at least 1")
    cumulative = np.cumsum(successes_of(log, success_return))
    reached = np.nonzero(cumulative >= count)[0]
    return int(reached[0]) + 1 if reached.size else None


def success_rate(log: EpisodeLog, success_return: float | None = None) -> float | None:
    """Share of successful episodes; None for an empty log."""
    flags = successes_of(log, success_return)
    return float(flags.mean()) if flags.size else None


def mean_success_return(log: EpisodeLog, success_return: float | None = None
                        ) -> float | None:
    """Mean return of the successful episodes; None when none succeeded."""
    flags = successes_of(log, success_return)
    if not flags.any():
        return None
    return float(returns_of(log)[flags].mean())


def normalised_ma_variance(log: EpisodeLog, window: int = 50) -> float | None:
    """Population variance of the `window`-episode moving average after min–max
    normalisation to [0, 1] (the paper's MountainCar stability figure). A flat curve
    has variance 0."""
    averages = moving_average(returns_of(log), window)
    if averages.size == 0:
        return None
    span = averages.max() - averages.min()
    if span == 0:
        return 0.0
    normalised = (averages - averages.min()) / span
    return float(normalised.var())


def windowed_success_rate(log: EpisodeLog, window: int = 50, partial: bool = True,
                          success_return: float | None = None) -> np.ndarray:
    """Trailing success rate over `window` episodes, one point per episode (expanding
    for the first window-1 with `partial`, dropped without)."""
    flags = successes_of(log, success_return).astype(np.float64)
    return moving_average(flags, window, partial=partial)


def success_rate_per_block(log: EpisodeLog, window: int = 50,
                           success_return: float | None = None) -> list[float]:
    """Success rate of each block of `window` consecutive episodes (0–49, 50–99, …); a
    last, shorter block is included."""
    flags = successes_of(log, success_return)
    return [float(flags[start:start + window].mean())
            for start in range(0, flags.size, window)]


def first_reaching_success_rate(log: EpisodeLog, rate: float = 0.75, window: int = 50,
                                success_return: float | None = None
                                ) -> tuple[int, float | None] | None:
    """(episodes, wall_time) when the trailing success rate over a *full* window first
    reaches `rate`; wall_time is that episode's `wall_time` (None if not logged). None
    if the rate is never reached."""
    rates = windowed_success_rate(log, window, partial=False, success_return=success_return)
    reached = np.nonzero(rates >= rate - 1e-12)[0]
    if not reached.size:
        return None
    index = int(reached[0]) + window - 1
    wall_time = log[index].get("wall_time")
    return index + 1, (float(wall_time) if wall_time is not None else None)


def run_throughput(log: EpisodeLog) -> tuple[int | None, float | None, float | None]:
    """(env steps, wall seconds, env steps per second) of the logged run, from the last
    episode's cumulative `env_steps` and `wall_time`."""
    if not log:
        return None, None, None
    last = log[-1]
    steps = last.get("env_steps")
    seconds = last.get("wall_time")
    rate = steps / seconds if steps is not None and seconds else None
    return steps, seconds, rate
