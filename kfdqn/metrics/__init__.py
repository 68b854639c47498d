"""The paper's metrics (section 5.1) over per-episode logs, aggregation over seeds, plots.

`kfdqn.metrics.episodes` holds pure functions over one run's log (a list of dicts as in
metrics.jsonl, see `kfdqn.metrics.log`); `aggregate` turns per-seed values into median,
quartiles, min and max; `presets` says which figures apply to which env; `summary`
bundles them; `plots` draws them (matplotlib, imported there only).
"""

from kfdqn.metrics.aggregate import CurveBand, Spread, curve_band, spread
from kfdqn.metrics.episodes import (
    Band,
    episodes_to_cumulative_return,
    episodes_to_successes,
    first_reaching_success_rate,
    mad,
    mean_return,
    mean_success_return,
    moving_average,
    normalised_ma_variance,
    return_bands,
    share_at_return,
    success_rate,
    success_rate_per_block,
    total_return,
    windowed_success_rate,
)
from kfdqn.metrics.log import load_metrics, returns_of, successes_of
from kfdqn.metrics.presets import MetricSpec, spec_for

__all__ = [
    "Band", "CurveBand", "MetricSpec", "Spread", "curve_band", "episodes_to_cumulative_return",
    "episodes_to_successes", "first_reaching_success_rate", "load_metrics", "mad",
    "mean_return", "mean_success_return", "moving_average", "normalised_ma_variance",
    "return_bands", "returns_of", "share_at_return", "spec_for", "spread", "success_rate",
    "success_rate_per_block", "successes_of", "total_return", "windowed_success_rate",
]
