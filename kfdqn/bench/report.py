"""results.json, results.md and the PNG figures of a bench."""

from __future__ import annotations

import os
import platform
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from kfdqn.atomic import atomic_write_json, atomic_write_text
from kfdqn.bench.collect import RunRecord
from kfdqn.bench.plan import ABLATIONS
from kfdqn.metrics import plots
from kfdqn.metrics.log import has_success_signal, returns_of, successes_of
from kfdqn.metrics.presets import MetricSpec
from kfdqn.version import __version__

# Figure key → (column title, kind). Kinds: "int", "num", "share", "s" (seconds).
TRAINING_COLUMNS: dict[str, tuple[str, str]] = {
    "episodes_to_return_bar": ("episodes to Σreturn {cumulative_return_bar:,.0f}", "int"),
    "episodes_to_successes": ("episodes to {success_count} successes", "int"),
    "episodes_to_success_rate": ("episodes to {success_rate_target:.0%} success", "int"),
    "seconds_to_success_rate": ("seconds to {success_rate_target:.0%} success", "s"),
    "mad": ("MAD vs {mad_bar:g}", "num"),
    "normalised_ma_variance": ("var of normalised MA", "num"),
    "total_return": ("total return", "num"),
    "mean_return": ("mean return", "num"),
    "share_at_max_return": ("share at {max_return:g}", "share"),
    "success_rate": ("success rate", "share"),
    "mean_success_return": ("mean return of successes", "num"),
}
TEST_COLUMNS: dict[str, tuple[str, str]] = {
    "test_mean_return": ("mean return", "num"),
    "test_success_rate": ("success rate", "share"),
    "test_mean_success_return": ("mean return of successes", "num"),
    "test_share_kfdqn_higher": ("KFDQN higher on the same episode", "share"),
}
THROUGHPUT_COLUMNS: dict[str, tuple[str, str]] = {
    "wall_time": ("wall time per run", "s"),
    "env_steps": ("env steps per run", "int"),
    "env_steps_per_s": ("env steps/s", "num"),
}


def versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for package in ("kfdqn", "torch", "gymnasium", "numpy", "pybullet", "ray"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            if package == "kfdqn":
                found[package] = __version__
    return found


def machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "cpu_model": _cpu_model(),
    }


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _format(value: float | None, kind: str) -> str:
    if value is None:
        return "–"
    if kind == "share":
        return f"{value:.1%}"
    if kind == "int":
        return f"{value:,.0f}" if float(value).is_integer() else f"{value:,.1f}"
    if kind == "s":
        return f"{value:,.1f} s"
    magnitude = abs(value)
    if magnitude >= 1000:
        return f"{value:,.0f}"
    if magnitude >= 10:
        return f"{value:.1f}"
    return f"{value:.4g}"


def _cell(stats: dict | None, kind: str) -> str:
    """`median [q1–q3]`, plus `(k/n)` when some seeds have no value."""
    if not stats or stats["n"] == 0:
        missing = stats["missing"] if stats else 0
        return f"never (0/{missing})" if missing else "–"
    text = _format(stats["median"], kind)
    if stats["n"] > 1:
        text += f" [{_format(stats['q1'], kind)}–{_format(stats['q3'], kind)}]"
    if stats["missing"]:
        text += f" ({stats['n']}/{stats['n'] + stats['missing']})"
    return text


def _range_cell(stats: dict | None, kind: str) -> str:
    if not stats or stats["n"] == 0:
        return "–"
    return f"{_format(stats['min'], kind)} … {_format(stats['max'], kind)}"


def _table(labels: Sequence[str], aggregated: dict, columns: dict[str, tuple[str, str]],
           spec: MetricSpec, cell=_cell) -> list[str]:
    used = [key for key in columns
            if any(key in aggregated[label]["figures"] for label in labels)]
    if not used:
        return []
    titles = [columns[key][0].format(**vars(spec)) for key in used]
    lines = ["| algorithm | seeds | " + " | ".join(titles) + " |",
             "|---|---|" + "---|" * len(used)]
    for label in labels:
        row = aggregated[label]
        cells = [cell(row["figures"].get(key), columns[key][1]) for key in used]
        lines.append(f"| {label} | {len(row['seeds'])} | " + " | ".join(cells) + " |")
    return lines


def _band_table(labels, aggregated, spec: MetricSpec, prefix: str) -> list[str]:
    keys = [f"{prefix}band {band.label}" for band in spec.bands]
    if not spec.bands or not any(k in aggregated[lab]["figures"] for lab in labels for k in keys):
        return []
    lines = ["| algorithm | " + " | ".join(b.label for b in spec.bands) + " |",
             "|---|" + "---|" * len(spec.bands)]
    for label in labels:
        figures = aggregated[label]["figures"]
        lines.append(f"| {label} | " + " | ".join(
            _cell(figures.get(key), "share") for key in keys) + " |")
    return lines


def write_plots(out_dir: Path, groups: dict[str, list[RunRecord]], spec: MetricSpec,
                env_id: str) -> list[Path]:
    """Every figure that applies to this env and these runs; returns the paths."""
    finished = {label: [r for r in runs if r.log] for label, runs in groups.items()}
    finished = {label: runs for label, runs in finished.items() if runs}
    main = {label: runs for label, runs in finished.items()
            if not any(label.endswith(f"-{a}") for a in ABLATIONS)}
    written: list[Path] = []
    if not finished:
        return written
    returns = {label: [returns_of(r.log) for r in runs] for label, runs in main.items()}
    written.append(plots.plot_moving_average(
        returns, out_dir / "moving_average.png", window=spec.window,
        title=f"{env_id}: training return", hline=spec.max_return))

    def values(key: str, runs_by_label=main) -> dict[str, list]:
        return {label: [r.figures.get(key) for r in runs]
                for label, runs in runs_by_label.items()}

    if spec.cumulative_return_bar is not None:
        written.append(plots.plot_values(
            values("episodes_to_return_bar"), out_dir / "efficiency.png",
            title=f"{env_id}: episodes until Σreturn ≥ {spec.cumulative_return_bar:,.0f}",
            ylabel="episodes"))
    elif spec.success_count is not None:
        written.append(plots.plot_values(
            values("episodes_to_successes"), out_dir / "efficiency.png",
            title=f"{env_id}: episodes until {spec.success_count} successes",
            ylabel="episodes"))
    elif spec.success_rate_target is not None:
        written.append(plots.plot_values(
            values("episodes_to_success_rate"), out_dir / "efficiency.png",
            title=f"{env_id}: episodes until {spec.success_rate_target:.0%} success "
                  f"over {spec.window} episodes", ylabel="episodes"))
    if spec.mad_bar is not None:
        written.append(plots.plot_values(
            values("mad"), out_dir / "mad.png",
            title=f"{env_id}: MAD of the {spec.window}-episode average vs {spec.mad_bar:g}",
            ylabel="MAD"))
    written.append(plots.plot_values(values("total_return"), out_dir / "total_return.png",
                                     title=f"{env_id}: total training return",
                                     ylabel="total return"))
    if spec.bands:
        shares = {label: {band.label: [r.figures.get(f"band {band.label}", 0.0) for r in runs]
                          for band in spec.bands} for label, runs in main.items()}
        written.append(plots.plot_bands(shares, out_dir / "return_bands.png",
                                        title=f"{env_id}: training return bands"))
        tested = {label: runs for label, runs in main.items()
                  if all(r.test_episodes for r in runs)}
        if tested:
            shares = {label: {band.label: [r.figures.get(f"test band {band.label}", 0.0)
                                           for r in runs] for band in spec.bands}
                      for label, runs in tested.items()}
            written.append(plots.plot_bands(shares, out_dir / "test_return_bands.png",
                                            title=f"{env_id}: test return bands"))
    # Only runs whose log tells success: on an env that defines none (Acrobot), the
    # rules alone may still report one (their episodes end by termination) while the
    # learners' logs do not.
    flags = {label: [successes_of(r.log, spec.success_return) for r in runs
                     if spec.success_return is not None or has_success_signal(r.log)]
             for label, runs in main.items()}
    flags = {label: runs for label, runs in flags.items() if runs}
    if flags:
        written.append(plots.plot_success_rate(
            flags, out_dir / "success_rate.png", window=spec.window,
            target=spec.success_rate_target, title=f"{env_id}: training success rate"))
    for ablation in ABLATIONS:
        label = f"kfdqn-{ablation}"
        if label not in finished:
            continue
        chosen = {name: finished[name] for name in ("kfdqn", label, "dqn") if name in finished}
        curves = {name: [returns_of(r.log) for r in runs] for name, runs in chosen.items()}
        written.append(plots.plot_moving_average(
            curves, out_dir / f"ablation_{ablation}.png", window=spec.window,
            title=f"{env_id}: KFDQN without {ablation.removeprefix('no-').upper()}",
            hline=spec.max_return))
    return written


def write_results(out_dir: Path, *, settings: dict[str, Any], spec: MetricSpec,
                  groups: dict[str, list[RunRecord]], aggregated: dict[str, dict],
                  plot_paths: Sequence[Path], wall_time: float) -> dict[str, Any]:
    """results.json (everything) and results.md (the tables a reader wants)."""
    results = {
        "settings": settings,
        "metric_spec": {k: v for k, v in vars(spec).items() if k != "bands"}
        | {"bands": [[b.label, b.low, b.high] for b in spec.bands]},
        "versions": versions(),
        "machine": machine(),
        "bench_wall_time": wall_time,
        "algorithms": aggregated,
        "runs": [_run_entry(r, label) for label, runs in groups.items() for r in runs],
        "plots": [p.name for p in plot_paths],
    }
    atomic_write_json(out_dir / "results.json", _json_safe(results))
    atomic_write_text(out_dir / "results.md", render_markdown(results, spec))
    return results


def _run_entry(record: RunRecord, label: str) -> dict[str, Any]:
    # The group's label, not job.label: a report may group runs under its own names
    # (benchmarks/tune_dqn.py puts a tuned DQN's runs under "dqn-tuned").
    return {"name": record.job.name, "label": label, "seed": record.job.seed,
            "test_seed": record.job.test_seed, "run_dir": record.job.run_dir,
            "status": record.status, "error": record.error, "figures": record.figures,
            "success_per_block": record.success_per_block}


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return value


def render_markdown(results: dict[str, Any], spec: MetricSpec) -> str:
    settings = results["settings"]
    aggregated = results["algorithms"]
    labels = list(aggregated)
    v = results["versions"]
    m = results["machine"]
    first_seed = settings.get("first_seed", 0)  # results.json written before it existed
    lines = [
        f"# Bench: {settings['env_id']}",
        "",
        f"Command: `{settings['command']}`",
        "",
        f"- seeds: {settings['seeds']} (training seeds {first_seed}…"
        f"{first_seed + settings['seeds'] - 1}; test seeds {settings['test_seed_offset']}"
        "+seed, never used in training)",
        f"- training episodes: {settings['episodes'] or 'config default'}; test episodes "
        f"per run: {settings['test_episodes']} (greedy)",
        f"- rules: {settings['rules'] or '–'}"
        + (f" (sha256 {settings['rules_sha256'][:12]}…)" if settings.get("rules_sha256") else ""),
        f"- config overrides: {', '.join(settings['overrides']) or 'none'}",
        f"- backend: {settings['backend']}, {settings['workers']} workers, "
        + ("seeds trained as populations (docs/population.md)"
           if settings.get("population") else "one run per process")
        + "; wall time of this "
        f"invocation {results['bench_wall_time']:,.0f} s (a resumed bench counts only its "
        "own session; per-run times are under Throughput)",
        "- versions: " + ", ".join(f"{k} {val}" for k, val in v.items()),
        f"- machine: {m['cpu_model'] or m['processor']}, {m['cpu_count']} CPUs, "
        f"{m['platform']}",
        "",
        "Cells are the median over seeds with the interquartile range in brackets; "
        "`(k/n)` means only k of n seeds reached the figure (the others never did within "
        f"the episodes). Moving averages use {spec.window} episodes, expanding over the "
        f"first {spec.window - 1}.",
        "",
    ]
    for title, body in (
        ("Training", _table(labels, aggregated, TRAINING_COLUMNS, spec)),
        ("Training, min … max over seeds", _table(labels, aggregated, TRAINING_COLUMNS, spec,
                                                  cell=_range_cell)),
        ("Training return bands (share of episodes)", _band_table(labels, aggregated, spec, "")),
        ("Test on unseen seeds", _table(labels, aggregated, TEST_COLUMNS, spec)),
        ("Test return bands", _band_table(labels, aggregated, spec, "test ")),
        ("Throughput", _table(labels, aggregated, THROUGHPUT_COLUMNS, spec)),
    ):
        if body:
            lines += [f"## {title}", "", *body, ""]
    failed = [r for r in results["runs"] if r["status"] != "done"]
    if failed:
        lines += ["## Runs that did not finish", ""]
        lines += [f"- {r['name']}: {r['status']}" + (f" — {r['error']}" if r["error"] else "")
                  for r in failed]
        lines += ["", "Rerun the same command to resume them.", ""]
    if results["plots"]:
        lines += ["## Figures", ""]
        lines += [f"![{name}]({name})" for name in results["plots"]]
        lines.append("")
    return "\n".join(lines)



