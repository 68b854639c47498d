"""Tables, plots and raw data of the knowledge-quality suite (benchmarks/knowledge_quality.sh).

Reads the `kfdqn bench` run directories under --runs (`<env>/dqn/runs/dqn-seed*` and
`<env>/<quality>/runs/{kfdqn,knowledge}-seed*`) and writes under --out:

* `results.md` — per env and rule file, the rules alone, DQN and KFDQN: greedy test
  return, mean training return per episode (the area under the training curve over
  equal episodes), mean training return over the first S env steps (S: the fewest env
  steps any learner of that env took, so every learner is compared on the same budget),
  and the episode at which the training curve leaves the rules' level; medians with
  the interquartile range over seeds; then every target of issue 15, met or not;
* `summary.json` — every per-seed figure and the provenance (commit, versions, seeds);
* `<env>.png` and `<env>-steps.png` — training curves over episodes and over env steps;
* `raw/<env>/<quality>/<run>/` — each run's `metrics.jsonl.gz`, `test.json`,
  `config.toml`, `summary.json`, `rules.kfr`, `learned.kfr`, so every figure can be
  recomputed (`--from-raw` reads them back instead of the run directories).

    python benchmarks/knowledge_quality.py --runs runs/knowledge --out benchmarks/results/knowledge
    python benchmarks/knowledge_quality.py --from-raw --out benchmarks/results/knowledge
"""

from __future__ import annotations

import argparse
import gzip
import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pack_runs import pack_run  # benchmarks/pack_runs.py, beside this script

from kfdqn.atomic import atomic_write_text
from kfdqn.bench.collect import episodes_of_test
from kfdqn.bench.report import versions
from kfdqn.metrics.aggregate import curve_band, spread
from kfdqn.metrics.episodes import moving_average

QUALITIES = ("good", "partial", "coarse", "noisy", "wrong")
ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0", "LunarLander-v3", "robot-obstacle")
LEARNERS = ("knowledge", "dqn", "kfdqn")
ROW_NAMES = {"knowledge": "rules alone", "dqn": "DQN", "kfdqn": "KFDQN"}
WINDOW = 10
"""Episodes in the moving average of the curves and of 'leaves the rules' level'."""


@dataclass
class Run:
    """One seed of one learner: its training returns, env steps and test returns."""

    learner: str
    seed: int
    returns: np.ndarray
    env_steps: np.ndarray
    test_returns: list[float]
    source: Path
    figures: dict[str, float | None] = field(default_factory=dict)

    @property
    def test_return(self) -> float:
        return float(np.mean(self.test_returns))


def _read_run(run_dir: Path, learner: str) -> Run:
    """A run directory, or its committed raw copy (metrics.jsonl gzipped)."""
    plain = run_dir / "metrics.jsonl"
    if plain.exists():
        text = plain.read_text(encoding="utf-8")
    else:
        text = gzip.decompress((run_dir / "metrics.jsonl.gz").read_bytes()).decode("utf-8")
    records = [json.loads(line) for line in text.splitlines() if line.strip()]
    test = json.loads((run_dir / "test.json").read_text())
    returns = [float(e["return"]) for e in episodes_of_test(test["result"])]
    seed = int(run_dir.name.rsplit("seed", 1)[1])
    return Run(learner, seed, np.asarray([r["return"] for r in records], dtype=np.float64),
               np.asarray([r["env_steps"] for r in records], dtype=np.int64), returns, run_dir)


def _runs_of(root: Path, env: str, quality: str, learner: str) -> list[Run]:
    folder = root / env / ("dqn" if learner == "dqn" else quality)
    if (folder / "runs").is_dir():
        folder = folder / "runs"
    found = sorted(folder.glob(f"{learner}-seed*"),
                   key=lambda path: int(path.name.rsplit("seed", 1)[1]))
    return [_read_run(path, learner) for path in found
            if (path / "test.json").exists()]


def _mean_within_steps(run: Run, budget: int) -> float | None:
    """Mean return of the episodes that ended within the first `budget` env steps."""
    inside = run.returns[run.env_steps <= budget]
    return float(inside.mean()) if inside.size else None


def _leaves_rules_level(run: Run, rules_runs: list[Run]) -> int | None:
    """The first episode at which the run's WINDOW-episode moving average rises above
    the highest moving average the rules alone reached on the same seed; None if never."""
    rules = next((r for r in rules_runs if r.seed == run.seed), None)
    if rules is None:
        return None
    window = min(WINDOW, rules.returns.size, run.returns.size)  # short smoke runs
    level = float(moving_average(rules.returns, window, partial=False).max())
    above = np.nonzero(moving_average(run.returns, window, partial=False) > level)[0]
    return int(above[0]) + window - 1 if above.size else None


def _cell(values: list[float | None], digits: int = 1) -> str:
    stats = spread(values)
    if stats.median is None:
        return "–"
    missing = f" ({stats.n}/{stats.n + stats.missing})" if stats.missing else ""
    return f"{stats.median:,.{digits}f} [{stats.q1:,.{digits}f} … {stats.q3:,.{digits}f}]{missing}"


def _median(values: list[float | None]) -> float | None:
    return spread(values).median


def _iqr(values: list[float | None]) -> float:
    stats = spread(values)
    return 0.0 if stats.median is None else float(stats.q3 - stats.q1)


def analyse_file(root: Path, env: str, quality: str, dqn: list[Run]) -> dict[str, Any]:
    """The figures of one rule file: per learner, per seed."""
    runs = {"dqn": dqn, "kfdqn": _runs_of(root, env, quality, "kfdqn"),
            "knowledge": _runs_of(root, env, quality, "knowledge")}
    learners = [r for name in ("dqn", "kfdqn") for r in runs[name]]
    budget = int(min(r.env_steps[-1] for r in learners)) if learners else 0
    for name, group in runs.items():
        for run in group:
            run.figures = {
                "test_return": run.test_return,
                "mean_return": float(run.returns.mean()),
                "mean_return_within_budget": _mean_within_steps(run, budget),
                "env_steps": int(run.env_steps[-1]),
                "leaves_rules_level": (None if name == "knowledge"
                                       else _leaves_rules_level(run, runs["knowledge"])),
            }
    return {"budget": budget, "runs": runs}


def targets(env: str, quality: str, figures: dict[str, dict[str, list]]) -> list[tuple[str, bool]]:
    """Issue 15's targets for one file, each as (statement with figures, met)."""
    def med(learner: str, key: str) -> float | None:
        return _median(figures[learner][key])

    checks: list[tuple[str, bool]] = []
    test = {name: med(name, "test_return") for name in LEARNERS}
    if None in test.values():
        return [("a learner has no finished run", False)]
    best = max(("knowledge", "dqn"), key=lambda name: test[name])
    margin = max(_iqr(figures["kfdqn"]["test_return"]), _iqr(figures[best]["test_return"])) / 2
    checks.append((f"test {test['kfdqn']:,.1f} ≥ max(rules {test['knowledge']:,.1f}, DQN "
                   f"{test['dqn']:,.1f}) − margin {margin:,.1f} (half the larger IQR)",
                   test["kfdqn"] >= test[best] - margin))
    auc = {name: med(name, "mean_return") for name in ("dqn", "kfdqn")}
    checks.append((f"mean training return {auc['kfdqn']:,.1f} ≥ DQN's {auc['dqn']:,.1f}",
                   auc["kfdqn"] >= auc["dqn"]))
    if quality == "partial" and env == "CartPole-v1":
        checks.append((f"test {test['kfdqn']:,.1f} ≥ 450 within 300 episodes",
                       test["kfdqn"] >= 450))
    if quality == "wrong":
        gained = test["kfdqn"] - test["knowledge"]
        dqn_gained = test["dqn"] - test["knowledge"]
        checks.append((f"test gain over the rules {gained:,.1f} ≥ 0.9 × DQN's "
                       f"{dqn_gained:,.1f}", gained >= 0.9 * dqn_gained))
        leaves = med("kfdqn", "leaves_rules_level")
        reached = len([v for v in figures["kfdqn"]["leaves_rules_level"] if v is not None])
        total = len(figures["kfdqn"]["leaves_rules_level"])
        checks.append((f"training leaves the rules' level by episode "
                       f"{'never' if leaves is None else f'{leaves:.0f}'} (median; {reached}/"
                       f"{total} seeds) ≤ 100", leaves is not None and leaves <= 100
                       and reached == total))
    return checks


def _figures_of(analysis: dict[str, Any]) -> dict[str, dict[str, list]]:
    keys = ("test_return", "mean_return", "mean_return_within_budget", "env_steps",
            "leaves_rules_level")
    return {name: {key: [run.figures[key] for run in group] for key in keys}
            | {"seeds": [run.seed for run in group]}
            for name, group in analysis["runs"].items()}


def overview_rows(env: str, analyses: dict[str, dict[str, Any]]) -> list[str]:
    """One overview row per rule file: the test medians of the three, the mean training
    returns of DQN and KFDQN, and how many of the file's targets are met."""
    rows = []
    for quality, analysis in analyses.items():
        figures = _figures_of(analysis)
        checks = targets(env, quality, figures)
        test = {name: _median(figures[name]["test_return"]) for name in LEARNERS}
        auc = {name: _median(figures[name]["mean_return"]) for name in ("dqn", "kfdqn")}
        cells = [f"{value:,.1f}" if value is not None else "–"
                 for value in (*test.values(), *auc.values())]
        rows.append(f"| {env} | {quality} | " + " | ".join(cells)
                    + f" | {sum(ok for _, ok in checks)} of {len(checks)} |")
    return rows


def render_env(env: str, analyses: dict[str, dict[str, Any]]) -> tuple[list[str], int, int]:
    """Markdown for one env; returns (lines, targets met, targets checked)."""
    lines = [f"## {env}", "", f"![{env}: training curves]({env}.png) "
             f"![{env}: over env steps]({env}-steps.png)", ""]
    met = checked = 0
    for quality, analysis in analyses.items():
        figures = _figures_of(analysis)
        seeds = sorted(set(figures["kfdqn"]["seeds"]))
        lines += [f"### {env} · {quality} (`benchmarks/knowledge/{env}/{quality}.kfr`)", "",
                  f"Seeds {', '.join(map(str, seeds))}; equal env steps: the first "
                  f"{analysis['budget']:,} steps of each learner.", "",
                  "| | test return | mean training return (equal episodes) | mean training "
                  "return (equal env steps) | env steps | leaves the rules' level at episode |",
                  "|---|---|---|---|---|---|"]
        for name in LEARNERS:
            f = figures[name]
            within = ("(does not learn)" if name == "knowledge"
                      else _cell(f["mean_return_within_budget"]))
            leaves = "–" if name == "knowledge" else _cell(f["leaves_rules_level"], 0)
            lines.append(f"| {ROW_NAMES[name]} | {_cell(f['test_return'])} | "
                         f"{_cell(f['mean_return'])} | {within} | {_cell(f['env_steps'], 0)} | "
                         f"{leaves} |")
        lines.append("")
        for statement, ok in targets(env, quality, figures):
            lines.append(f"- {'met' if ok else '**not met**'}: {statement}")
            met += ok
            checked += 1
        lines.append("")
    return lines, met, checked


def plot_env(out: Path, env: str, analyses: dict[str, dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    colours = {"kfdqn": "tab:blue", "dqn": "tab:orange", "knowledge": "tab:green"}
    for by_steps in (False, True):
        figure, axes = plt.subplots(1, len(analyses), figsize=(3.2 * len(analyses), 3.0),
                                    sharey=True, squeeze=False)
        for axis, (quality, analysis) in zip(axes[0], analyses.items(), strict=True):
            budget = analysis["budget"]
            grid = np.linspace(0, budget, 200)
            for name in LEARNERS:
                curves = []
                for run in analysis["runs"][name]:
                    average = moving_average(run.returns, WINDOW)
                    curves.append(np.interp(grid, run.env_steps, average) if by_steps
                                  else average)
                band = curve_band(curves)
                if band.n == 0:
                    continue
                x = grid if by_steps else np.arange(band.median.size)
                axis.plot(x, band.median, color=colours[name], label=ROW_NAMES[name], lw=1.2)
                axis.fill_between(x, band.q1, band.q3, color=colours[name], alpha=0.2, lw=0)
            axis.set_title(quality, fontsize=9)
            axis.set_xlabel("env steps" if by_steps else "episode", fontsize=8)
            axis.tick_params(labelsize=7)
        axes[0][0].set_ylabel(f"return ({WINDOW}-episode average)", fontsize=8)
        axes[0][-1].legend(fontsize=7)
        figure.suptitle(f"{env}: median and IQR over seeds", fontsize=10)
        figure.tight_layout()
        path = out / (f"{env}-steps.png" if by_steps else f"{env}.png")
        figure.savefig(path, dpi=100)
        plt.close(figure)


def copy_raw(out: Path, env: str, quality: str, runs: list[Run]) -> None:
    """Each run's raw data under OUT/raw/<env>/<quality or dqn>/<run>/ (pack_runs.py)."""
    for run in runs:
        folder = out / "raw" / env / ("dqn" if run.learner == "dqn" else quality) / run.source.name
        if folder.resolve() != run.source.resolve():
            pack_run(run.source, folder)


def _commit() -> dict[str, Any]:
    here = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "kfdqn"],
                               check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "kfdqn_modified": None}
    return {"commit": head, "kfdqn_modified": bool(dirty)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("envs", nargs="*", default=list(ENVS))
    parser.add_argument("--runs", type=Path, default=Path("runs/knowledge"))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/knowledge"))
    parser.add_argument("--from-raw", action="store_true",
                        help="read the committed raw data under OUT/raw instead of --runs")
    parser.add_argument("--code-commit", default=None,
                        help="the commit the runs were trained with, when it is not this "
                             "checkout's HEAD (e.g. runs made from a pinned worktree)")
    parser.add_argument("--provenance-note", default=None,
                        help="a sentence after the code line: which runs came from which "
                             "commit when they did not all come from one")
    args = parser.parse_args()
    root = args.out / "raw" if args.from_raw else args.runs
    args.out.mkdir(parents=True, exist_ok=True)
    provenance_path = args.out / "summary.json"
    previous = json.loads(provenance_path.read_text()) if provenance_path.exists() else {}
    provenance = (previous.get("provenance") if args.from_raw and previous
                  else {**_commit(), "versions": versions()})
    if args.code_commit:
        provenance = {**provenance, "commit": args.code_commit, "kfdqn_modified": False}
    if args.provenance_note:
        provenance = {**provenance, "note": args.provenance_note}
    lines = ["# Knowledge quality: good, partial, coarse, noisy and wrong rules", "",
             "Made by `benchmarks/knowledge_quality.sh` (the tables by "
             "`benchmarks/knowledge_quality.py`, which `--from-raw` recomputes from the "
             "committed raw data under `raw/`). Cells: median [interquartile range] over "
             "seeds. Test: greedy episodes on seeds training never used. The rules alone "
             "do not learn: their training return is the same at any step count.", "",
             f"Code: commit `{provenance.get('commit')}`"
             + (" with uncommitted changes under kfdqn/" if provenance.get("kfdqn_modified")
                else "") + "; versions: "
             + ", ".join(f"{k} {v}" for k, v in provenance.get("versions", {}).items()), ""]
    if provenance.get("note"):
        lines += [provenance["note"], ""]
    head_end = len(lines)  # the overview goes here, once the targets are counted
    summary: dict[str, Any] = {"provenance": provenance, "envs": {}}
    total_met = total_checked = 0
    overview = ["| env | rules | test: rules alone | test: DQN | test: KFDQN | training: DQN | "
                "training: KFDQN | targets met |", "|---|---|---|---|---|---|---|---|"]
    for env in args.envs:
        dqn = _runs_of(root, env, "", "dqn")
        analyses = {}
        for quality in QUALITIES:
            if not (root / env / quality).exists():
                continue
            analyses[quality] = analyse_file(root, env, quality, dqn)
        if not analyses:
            continue
        env_lines, met, checked = render_env(env, analyses)
        overview += overview_rows(env, analyses)
        lines += env_lines
        total_met += met
        total_checked += checked
        plot_env(args.out, env, analyses)
        summary["envs"][env] = {quality: {"budget": a["budget"], "figures": _figures_of(a)}
                                for quality, a in analyses.items()}
        if not args.from_raw:
            for quality, analysis in analyses.items():
                for name in ("kfdqn", "knowledge"):
                    copy_raw(args.out, env, quality, analysis["runs"][name])
            copy_raw(args.out, env, "", dqn)
    lines[head_end:head_end] = [
        f"**Targets met: {total_met} of {total_checked}.** Medians over seeds; "
        "test: greedy test return; training: mean training return per episode.",
        "", *overview, ""]
    atomic_write_text(args.out / "results.md", "\n".join(lines) + "\n")
    atomic_write_text(provenance_path, json.dumps(summary, indent=1) + "\n")
    print(args.out / "results.md")


if __name__ == "__main__":
    main()
