"""All applicable figures of one run (training log) or one test, as a flat dict, and the
same figures over seeds.

Keys are stable names used by results.json, results.md and the plots. A figure that
does not apply to the env is absent; one that applies but was never reached is None.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from kfdqn.metrics import episodes as ep
from kfdqn.metrics.aggregate import spread
from kfdqn.metrics.log import EpisodeLog, has_success_signal, returns_of, successes_of
from kfdqn.metrics.presets import MetricSpec


def _uses_success(log: EpisodeLog, spec: MetricSpec) -> bool:
    return has_success_signal(log) or spec.success_return is not None


def _success_is_max_return(spec: MetricSpec) -> bool:
    """CartPole: success *is* the max return, so the mean return of successes says
    nothing and is left out."""
    return spec.max_return is not None and spec.success_return == spec.max_return


def training_figures(log: EpisodeLog, spec: MetricSpec) -> dict[str, Any]:
    """The paper's training figures for one run."""
    figures: dict[str, Any] = {
        "episodes": len(log),
        "total_return": ep.total_return(log),
        "mean_return": ep.mean_return(log),
        "normalised_ma_variance": ep.normalised_ma_variance(log, spec.window),
    }
    if spec.cumulative_return_bar is not None:
        figures["episodes_to_return_bar"] = ep.episodes_to_cumulative_return(
            log, spec.cumulative_return_bar)
    if spec.mad_bar is not None:
        figures["mad"] = ep.mad(log, spec.mad_bar, spec.window)
    if spec.max_return is not None:
        figures["share_at_max_return"] = ep.share_at_return(log, spec.max_return)
    if spec.bands:
        for label, share in ep.return_bands(returns_of(log), spec.bands).items():
            figures[f"band {label}"] = share
    if _uses_success(log, spec) and log:
        sr = spec.success_return
        figures["success_rate"] = ep.success_rate(log, sr)
        if not _success_is_max_return(spec):
            figures["mean_success_return"] = ep.mean_success_return(log, sr)
        if spec.success_count is not None:
            figures["episodes_to_successes"] = ep.episodes_to_successes(
                log, spec.success_count, sr)
        if spec.success_rate_target is not None:
            reached = ep.first_reaching_success_rate(
                log, spec.success_rate_target, spec.window, sr)
            figures["episodes_to_success_rate"] = reached[0] if reached else None
            if reached is None or reached[1] is not None:
                # the rules alone log no wall time: reached, but after no measured time
                figures["seconds_to_success_rate"] = reached[1] if reached else None
    steps, seconds, rate = ep.run_throughput(log)
    figures["env_steps"] = steps
    figures["wall_time"] = seconds
    figures["env_steps_per_s"] = rate
    return figures


def evaluation_figures(episodes: EpisodeLog, spec: MetricSpec) -> dict[str, Any]:
    """Figures of greedy test episodes (dicts with `return`, `length`, `success`)."""
    returns = returns_of(episodes)
    figures: dict[str, Any] = {
        "test_episodes": len(episodes),
        "test_mean_return": float(returns.mean()) if returns.size else None,
        "test_std_return": float(returns.std()) if returns.size else None,
    }
    if _uses_success(episodes, spec) and episodes:
        flags = successes_of(episodes, spec.success_return)
        figures["test_success_rate"] = float(flags.mean())
        if not _success_is_max_return(spec):
            figures["test_mean_success_return"] = (
                float(returns[flags].mean()) if flags.any() else None)
    if spec.bands:
        for label, share in ep.return_bands(returns, spec.bands).items():
            figures[f"test band {label}"] = share
    return figures


def over_seeds(per_seed: Sequence[dict[str, Any]]) -> dict[str, dict]:
    """For each figure key present in any seed, its spread over the seeds (a seed that
    lacks the key counts as missing)."""
    keys: list[str] = []
    for figures in per_seed:
        keys.extend(k for k in figures if k not in keys)
    return {key: spread([figures.get(key) for figures in per_seed]).to_dict()
            for key in keys}
