"""The paper's figures as PNG files (matplotlib, Agg backend, imported here only).

Every function takes plain data keyed by algorithm name — per-seed curves or per-seed
values — draws one figure, writes it atomically (temp file + os.replace) and returns the
path. Curves show the per-episode median over seeds with the interquartile range as a
band; per-algorithm figures show the median as a bar, the min–max range as a whisker
and every seed as a dot, so a reader sees the spread, never one run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from kfdqn.atomic import atomic_open
from kfdqn.metrics.aggregate import curve_band, spread
from kfdqn.metrics.episodes import moving_average


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_open(path) as handle:
            figure.savefig(handle, format="png", dpi=110, bbox_inches="tight")
    finally:
        _pyplot().close(figure)
    return path


def plot_curves(curves_by_algo: Mapping[str, Sequence[Sequence[float]]], path: Path, *,
                title: str, ylabel: str, hline: float | None = None,
                xlabel: str = "episode") -> Path:
    """Median over seeds per episode with the quartile band, one line per algorithm."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(7.5, 4.2))
    for algo, curves in curves_by_algo.items():
        band = curve_band(curves)
        if band.n == 0:
            continue
        x = np.arange(1, band.median.size + 1)
        (line,) = axes.plot(x, band.median, label=f"{algo} (n={band.n})", linewidth=1.4)
        if band.n > 1:
            axes.fill_between(x, band.q1, band.q3, color=line.get_color(), alpha=0.2,
                              linewidth=0)
    if hline is not None:
        axes.axhline(hline, color="grey", linestyle="--", linewidth=0.8)
    axes.set_title(title)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3)
    if curves_by_algo:
        axes.legend(fontsize=8)
    return _save(figure, path)


def plot_moving_average(returns_by_algo: Mapping[str, Sequence[Sequence[float]]], path: Path,
                        *, window: int = 50, title: str = "Moving-average return",
                        hline: float | None = None) -> Path:
    """Paper Figs. 8, 19 (and 12, 13, 21, 22 for ablations): the `window`-episode moving
    average of the training return, median and quartiles over seeds."""
    curves = {algo: [moving_average(r, window) for r in runs]
              for algo, runs in returns_by_algo.items()}
    return plot_curves(curves, path, title=f"{title} ({window}-episode moving average)",
                       ylabel="return", hline=hline)


def plot_values(values_by_algo: Mapping[str, Sequence[float | None]], path: Path, *,
                title: str, ylabel: str, note_missing: str = "not reached") -> Path:
    """One figure per algorithm over seeds (Figs. 7, 9, 10, 18): bar = median, whisker =
    min–max, dots = seeds. Seeds without a value are counted under the bar."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(max(4.0, 1.2 * len(values_by_algo) + 2), 4.2))
    names = list(values_by_algo)
    tick_labels = []
    for index, algo in enumerate(names):
        values = values_by_algo[algo]
        stats = spread(values)
        present = [v for v in values if v is not None]
        if stats.median is not None:
            axes.bar(index, stats.median, color=f"C{index % 10}", alpha=0.6, width=0.6)
            axes.errorbar(index, stats.median,
                          yerr=[[stats.median - stats.min], [stats.max - stats.median]],
                          color="black", capsize=4, linewidth=1)
            jitter = np.linspace(-0.12, 0.12, len(present)) if len(present) > 1 else [0.0]
            axes.scatter(index + np.asarray(jitter), present, color="black", s=10, zorder=3)
        missing = f"\n({stats.missing}/{len(values)} {note_missing})" if stats.missing else ""
        tick_labels.append(algo + missing)
    axes.set_xticks(range(len(names)))
    axes.set_xticklabels(tick_labels, rotation=20, ha="right", fontsize=8)
    axes.set_title(title)
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3, axis="y")
    return _save(figure, path)


def plot_bands(shares_by_algo: Mapping[str, Mapping[str, Sequence[float]]], path: Path, *,
               title: str = "Return bands") -> Path:
    """Figs. 11, 20, 23: share of episodes per return band, stacked, the *mean* over
    seeds (means of shares still add up to one; medians would not)."""
    plt = _pyplot()
    names = list(shares_by_algo)
    labels: list[str] = []
    for shares in shares_by_algo.values():
        labels.extend(label for label in shares if label not in labels)
    figure, axes = plt.subplots(figsize=(max(4.0, 1.2 * len(names) + 2), 4.2))
    bottoms = np.zeros(len(names))
    for band_index, label in enumerate(labels):
        heights = np.asarray([np.mean(shares_by_algo[a].get(label, [0.0]) or [0.0])
                              for a in names])
        axes.bar(range(len(names)), heights, bottom=bottoms, label=label, width=0.6,
                 color=f"C{band_index % 10}")
        for x, (height, bottom) in enumerate(zip(heights, bottoms, strict=True)):
            if height >= 0.06:
                axes.text(x, bottom + height / 2, f"{height:.0%}", ha="center",
                          va="center", fontsize=7)
        bottoms += heights
    axes.set_xticks(range(len(names)))
    axes.set_xticklabels(names, rotation=20, ha="right")
    axes.set_ylim(0, 1.0)
    axes.set_ylabel("share of episodes (mean over seeds)")
    axes.set_title(title)
    if labels:
        axes.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return _save(figure, path)


def plot_success_rate(success_by_algo: Mapping[str, Sequence[Sequence[bool]]], path: Path, *,
                      window: int = 50, target: float | None = None,
                      title: str = "Success rate") -> Path:
    """Fig. 26: the success rate over the last `window` episodes, median and quartiles
    over seeds."""
    curves = {algo: [moving_average(np.asarray(s, dtype=np.float64), window) for s in runs]
              for algo, runs in success_by_algo.items()}
    return plot_curves(curves, path, title=f"{title} (last {window} episodes)",
                       ylabel="success rate", hline=target)
