"""Write benchmarks/RESULTS.md: the paper's numbers beside ours, from the benches in
benchmarks/results/<env>/results.json (made by classic_control.sh, ablations.sh,
robot.sh, tune_dqn.py). Nothing here is measured: an env without results says so.

    .venv/bin/python benchmarks/make_results.py [--results benchmarks/results]

A hand-written `results/<env>/FINDINGS.md`, when present, opens that env's section: what
the figures mean, and where ours fall short.

The paper's numbers are the ones its text states (sections 5.2-5.5, Table 11); figures
it shows only as bars without a number are left out. "verdict" compares our median
over seeds with the paper's single run: within 5 % (2 points for shares) is "≈",
otherwise "better" or "worse" in the figure's own direction.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kfdqn.atomic import atomic_write_text
from kfdqn.config import default_config

ROOT = Path(__file__).resolve().parent


@dataclass(frozen=True)
class PaperFigure:
    key: str
    """Our figure key in results.json runs (or a derived key, see DERIVED)."""
    title: str
    kind: str
    """"share", "num", "int" or "s"."""
    higher_is_better: bool
    paper: dict[str, float]
    """Algorithm label → the paper's value."""
    note: str = ""


MISSING = object()
"""A run whose results hold no such figure (not measured), unlike None (never reached)."""

DERIVED = {
    # CartPole: share of episodes with return >= 100 = bands 100-199 plus =200.
    "share >= 100": lambda f: (f["band 100–199"] + f["band =200"])
    if "band 100–199" in f and "band =200" in f else MISSING,
}

PAPER: dict[str, list[PaperFigure]] = {
    "CartPole-v0": [
        PaperFigure("mad", "MAD of the 50-episode average vs 200", "num", False,
                    {"kfdqn": 0.4813},
                    "paper 5.2.4; the largest MAD among its methods is 89.1275 (method "
                    "not named)"),
        PaperFigure("share_at_max_return", "share of training episodes at 200", "share",
                    True, {"kfdqn": 0.87}, "paper 5.2.4, Fig. 11"),
        PaperFigure("share >= 100", "share of training episodes ≥ 100", "share", True,
                    {"kfdqn": 0.98}, "paper 5.2.4, Fig. 11"),
        PaperFigure("success_rate", "training success rate (return 200)", "share", True,
                    {"kfdqn": 0.87}, "paper 5.2.4"),
        PaperFigure("test_mean_return", "test mean return", "num", True,
                    {"kfdqn": 200.0, "dqn": 200.0, "double-dqn": 200.0,
                     "dueling-dqn": 200.0},
                    "paper 5.4: every method scored 200 in every test episode"),
    ],
    "MountainCar-v0": [
        PaperFigure("episodes_to_successes", "episodes until 250 successes", "int", False,
                    {"kfdqn": 252}, "paper 5.3.3, Fig. 18"),
        PaperFigure("normalised_ma_variance", "variance of the normalised 50-episode "
                    "average", "num", False,
                    {"kfdqn": 0.0489, "double-dqn": 0.059, "dueling-dqn": 0.0805},
                    "paper 5.3.3; a run that never reaches the flag has a flat curve and "
                    "variance 0, so read it beside the success rate"),
        PaperFigure("success_rate", "training success rate", "share", True,
                    {"kfdqn": 0.99, "double-dqn": 0.78, "dueling-dqn": 0.70},
                    "paper 5.3.3, Fig. 20"),
        PaperFigure("mean_success_return", "mean return of successful training "
                    "episodes", "num", True, {"kfdqn": -113.9779},
                    "paper 5.3.3; its three baseline values (-114.3352, -149.9409, "
                    "-178.625) are not attributed to methods in the text"),
        PaperFigure("band ≥-100", "share of training episodes with return ≥ -100",
                    "share", True, {"kfdqn": 0.36, "double-dqn": 0.03, "dueling-dqn": 0.07},
                    "paper 5.3.3 (its wording 'scores less than -100' read as fewer "
                    "than 100 steps)"),
        PaperFigure("test_success_rate", "test success rate", "share", True,
                    {"kfdqn": 1.0, "dqn": 0.0}, "paper 5.4, Fig. 23"),
        PaperFigure("test band ≥-100", "test share with return ≥ -100", "share", True,
                    {"kfdqn": 0.26, "double-dqn": 0.20, "dueling-dqn": 0.23},
                    "paper 5.4, Fig. 23(a)"),
        PaperFigure("test_mean_success_return", "test mean return of successes", "num",
                    True, {"kfdqn": -110.512, "double-dqn": -132.984,
                           "dueling-dqn": -146.958},
                    "paper 5.4, Fig. 23(c); baselines in the order the text lists them"),
        PaperFigure("test_share_kfdqn_higher", "test: share of the same episodes where "
                    "KFDQN's return is higher than this algorithm's", "share", True,
                    {"double-dqn": 0.81, "dueling-dqn": 0.99}, "paper 5.4, Fig. 23(b)"),
    ],
    "robot-goal": [
        PaperFigure("seconds_to_success_rate", "seconds until 75 % success", "s", False,
                    {"dqn": 2957.67, "double-dqn": 2174.70, "dueling-dqn": 2272.76,
                     "kfdqn": 1565.39}, "paper Table 11 (Env1); their machine, not ours"),
    ],
    "robot-obstacle": [
        PaperFigure("seconds_to_success_rate", "seconds until 75 % success", "s", False,
                    {"dqn": 3919.78, "double-dqn": 3923.80, "dueling-dqn": 5413.21,
                     "kfdqn": 3717.81}, "paper Table 11 (Env2); their machine, not ours"),
    ],
}

COMMANDS = {
    "CartPole-v0": "benchmarks/classic_control.sh CartPole-v0",
    "MountainCar-v0": "benchmarks/classic_control.sh MountainCar-v0",
    "robot-goal": "benchmarks/robot.sh robot-goal",
    "robot-obstacle": "benchmarks/robot.sh robot-obstacle",
}


def fmt(value: float | None, kind: str) -> str:
    if value is None:
        return "–"
    if kind == "share":
        return f"{value:.0%}" if abs(value * 100 - round(value * 100)) < 1e-9 else f"{value:.1%}"
    if kind == "int":
        return f"{value:,.0f}" if float(value).is_integer() else f"{value:,.1f}"
    if kind == "s":
        return f"{value:,.0f} s"
    return f"{value:.5g}"


def per_seed(results: dict, label: str, key: str) -> list[float | None]:
    values = []
    for run in results["runs"]:
        if run["label"] != label or not run["figures"]:
            continue
        figures = run["figures"]
        if key in DERIVED:
            values.append(DERIVED[key](figures))
        else:
            values.append(figures.get(key, MISSING))
    return values


ORDER = ("kfdqn", "dqn", "double-dqn", "dueling-dqn", "reinforce", "actor-critic",
         "knowledge")


def label_order(label: str) -> tuple[int, str]:
    """KFDQN first, the baselines in the paper's order, the rules alone, ablations."""
    return (ORDER.index(label) if label in ORDER else len(ORDER), label)


def verdict(ours: float, paper: float, figure: PaperFigure) -> str:
    tolerance = 0.02 if figure.kind == "share" else 0.05 * max(abs(paper), 1e-9)
    if abs(ours - paper) <= tolerance:
        return "≈"
    better = ours > paper if figure.higher_is_better else ours < paper
    return "better" if better else "**worse**"


def section_head(title: str, findings: str | None) -> list[str]:
    """A section's title, then what its numbers mean when someone wrote it down (the
    bench dir's FINDINGS.md)."""
    return [title, ""] + ([findings.strip(), ""] if findings else [])


def env_section(env_id: str, results: dict | None, figure_path: str | None,
                report_path: str, findings: str | None = None) -> list[str]:
    lines = section_head(f"## {env_id}", findings)
    if results is None:
        lines += [f"Not run yet: `{COMMANDS[env_id]}`.", ""]
        return lines
    s = results["settings"]
    v = results["versions"]
    m = results["machine"]
    lines += [
        f"Command as run: `{s['command']}` (the one-command script for this env: "
        f"`{COMMANDS[env_id]}`; its defaults may ask for more seeds or episodes)",
        "",
        f"{s['seeds']} seeds, {s['episodes'] or 'default'} training episodes, "
        f"{s['test_episodes']} greedy test episodes per run on unseen seeds. "
        + ", ".join(f"{k} {val}" for k, val in v.items())
        + f"; {m['cpu_model'] or m['processor']}, {m['cpu_count']} CPUs.",
        "",
        "| figure | algorithm | paper (one run) | ours: median [IQR] (seeds) | verdict |",
        "|---|---|---|---|---|",
    ]
    labels = sorted(results["algorithms"], key=label_order)
    shown: list[PaperFigure] = []
    for figure in PAPER.get(env_id, []):
        for label in labels:
            if label not in figure.paper and label != "knowledge":
                continue
            values = per_seed(results, label, figure.key)
            if all(x is MISSING for x in values):
                continue
            values = [None if x is MISSING else x for x in values]
            if figure not in shown:
                shown.append(figure)
            present = [x for x in values if x is not None]
            paper = figure.paper.get(label)
            if present:
                q1, median, q3 = np.percentile(present, [25, 50, 75])
                ours = f"{fmt(median, figure.kind)} [{fmt(q1, figure.kind)}–" \
                       f"{fmt(q3, figure.kind)}] ({len(present)}/{len(values)})"
                judged = verdict(median, paper, figure) if paper is not None else ""
            else:
                ours = f"never ({0}/{len(values)})" if values else "not run"
                judged = "**worse**" if values and paper is not None else ""
            lines.append(f"| {figure.title} | {label} | {fmt(paper, figure.kind)} | {ours} "
                         f"| {judged} |")
    notes = [f"- {f.title}: {f.note}" for f in shown if f.note]
    if notes:
        lines += ["", "Where the paper's numbers come from:", *notes]
    lines += ["", "Throughput (per run, median over seeds):", "",
              "| algorithm | wall time | env steps | env steps/s |", "|---|---|---|---|"]
    for label in labels:
        figures = results["algorithms"][label]["figures"]

        def median(key: str, kind: str, figures=figures) -> str:
            stats = figures.get(key)
            return fmt(stats["median"], kind) if stats and stats["n"] else "–"

        lines.append(f"| {label} | {median('wall_time', 's')} | {median('env_steps', 'int')} "
                     f"| {median('env_steps_per_s', 'num')} |")
    lines.append("")
    if figure_path:
        lines += [f"![{env_id} moving-average return]({figure_path})", ""]
    lines += [f"All tables and figures: [{report_path}]({report_path})", ""]
    return lines


ABLATION_FIGURES: dict[str, list[tuple[str, str, str]]] = {
    # env → (figure key, column title, kind)
    "CartPole-v0": [("share_at_max_return", "share of episodes at 200", "share"),
                    ("episodes_to_return_bar", "episodes to Σ return 50,000", "int"),
                    ("mad", "MAD vs 200", "num"),
                    ("test_mean_return", "test mean return", "num")],
    "MountainCar-v0": [("episodes_to_successes", "episodes to 250 successes", "int"),
                       ("success_rate", "training success", "share"),
                       ("test_success_rate", "test success", "share"),
                       ("test_mean_return", "test mean return", "num")],
}

PAPER_ABLATION_CLAIMS = {
    # What the paper's text says of each ablation (it gives curves, not numbers).
    "CartPole-v0": {
        "kfdqn-no-hyas": "converges clearly slower than KFDQN and than DQN (5.2.5, Fig. 12)",
        "kfdqn-no-hyl": "like DQN over the first 100 episodes; clearly worse than KFDQN "
                        "(5.2.5, Fig. 13)",
    },
    "MountainCar-v0": {
        "kfdqn-no-hyas": "lower reward over the first 50 episodes, converges well before "
                         "DQN, less stable than KFDQN (5.3.4, Fig. 21)",
        "kfdqn-no-hyl": "converges well before DQN, then fluctuates between −90 and −160 "
                        "(5.3.4, Fig. 22)",
    },
}


def ablation_section(env_id: str, results: dict, baselines: dict | None,
                     report_path: str, findings: str | None = None) -> list[str]:
    """KFDQN beside each ablation (and DQN from the main bench, when it ran with the
    same episodes) on the env's main figures, after results/<env>-ablations/FINDINGS.md."""
    columns = ABLATION_FIGURES.get(env_id)
    if not columns:
        return []
    s = results["settings"]
    lines = section_head(f"### {env_id}: ablations", findings)
    lines += [
        f"Command as run: `{s['command']}` ({s['seeds']} seeds; `benchmarks/ablations.sh "
        f"{env_id}` reproduces it). The paper shows these as curves only; its words are "
        "in the last column.",
        "",
        *table_head(columns, "the paper says"),
    ]
    sources = [(label, results) for label in sorted(results["algorithms"], key=label_order)]
    if baselines is not None and baselines["settings"]["episodes"] == s["episodes"] \
            and "dqn" in baselines["algorithms"] and "dqn" not in results["algorithms"]:
        sources.append(("dqn", baselines))
    claims = PAPER_ABLATION_CLAIMS.get(env_id, {})
    for label, source in sources:
        cells = figure_cells(source, label, columns)
        seeds = len(per_seed(source, label, columns[0][0]))
        name = label if source is results else f"{label} (main bench, {seeds} seeds)"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {claims.get(label, '')} |")
    lines += ["", f"All tables and figures: [{report_path}]({report_path})", ""]
    return lines


def table_head(columns: list[tuple[str, str, str]], *extra: str) -> list[str]:
    """A markdown table's two head lines: `algorithm`, the figures' titles, `extra`."""
    titles = ["algorithm", *(title for _, title, _ in columns), *extra]
    return ["| " + " | ".join(titles) + " |", "|" + "---|" * len(titles)]


def figure_cells(source: dict, label: str, columns: list[tuple[str, str, str]]) -> list[str]:
    """One table row's cells: per figure, `median [q1–q3] (k/n)` over the label's seeds."""
    cells = []
    for key, _, kind in columns:
        values = [None if x is MISSING else x for x in per_seed(source, label, key)]
        present = [x for x in values if x is not None]
        if present:
            q1, median, q3 = np.percentile(present, [25, 50, 75])
            cells.append(f"{fmt(median, kind)} [{fmt(q1, kind)}–{fmt(q3, kind)}] "
                         f"({len(present)}/{len(values)})")
        else:
            cells.append(f"never (0/{len(values)})")
    return cells


TUNED_ALGOS = {"dqn": "DQN", "double-dqn": "Double DQN", "dueling-dqn": "Dueling DQN"}
"""The algos benchmarks/tune_dqn.py tunes (`--algo`), each with its results in
`<env>-tuned-<algo>/`."""

TUNED_LABELS = {
    # The classic bench's KFDQN ran the paper's algorithm (docs/algorithm.md, §2).
    "kfdqn": "KFDQN, paper preset",
    "dqn": "DQN (paper's settings)",
    "dqn-tuned": "DQN, tuned",
    "double-dqn": "Double DQN (paper's settings)",
    "double-dqn-tuned": "Double DQN, tuned",
    "dueling-dqn": "Dueling DQN (paper's settings)",
    "dueling-dqn-tuned": "Dueling DQN, tuned",
    "knowledge": "rules alone",
}


def tuned_section(env_id: str, results: dict, tuning_path: str, figure_path: str | None,
                  report_path: str, findings: str | None = None, algo: str = "dqn",
                  main_bench: dict | None = None) -> list[str]:
    """KFDQN beside a DQN (or Double / Dueling DQN) tuned on held-out seeds
    (benchmarks/tune_dqn.py). Rows the tuned report lacks (its runs did not read the
    classic bench's) come from the main bench, when it ran as many episodes."""
    columns = ABLATION_FIGURES.get(env_id)
    if not columns:
        return []
    s = results["settings"]
    name = TUNED_ALGOS[algo]
    lines = section_head(f"### {env_id}: KFDQN against a tuned {name}", findings)
    lines += [
        f"Command: `{s['command']}`. {name}'s settings were chosen on seeds the table does "
        f"not use ([the tuning]({tuning_path})). Chosen: `{s['tuned_candidate']}`, that "
        "is " + (", ".join(f"`{item}`" for item in s["tuned_overrides"]) or "no change")
        + " over the paper's settings.",
        "",
        *table_head(columns),
    ]
    sources = {label: results for label in results["algorithms"]}
    if main_bench is not None and (_episodes(env_id, main_bench["settings"])
                                   == _episodes(env_id, s)):
        for label in ("kfdqn", "dqn", algo, "knowledge"):
            if label in main_bench["algorithms"]:
                sources.setdefault(label, main_bench)
    labels = [label for label in TUNED_LABELS if label in sources]
    for label in labels + sorted(set(sources) - set(labels)):
        cells = figure_cells(sources[label], label, columns)
        origin = "" if sources[label] is results else " (main bench)"
        lines.append(f"| {TUNED_LABELS.get(label, label)}{origin} | " + " | ".join(cells)
                     + " |")
    lines.append("")
    if figure_path:
        lines += [f"![{env_id}: KFDQN against a tuned {name}]({figure_path})", ""]
    lines += [f"All tables and figures: [{report_path}]({report_path})", ""]
    return lines


def _episodes(env_id: str, settings: dict) -> int:
    """The training episodes a bench ran: its `--episodes`, else the env's default."""
    return settings["episodes"] or default_config(env_id).episodes


def default_section(env_id: str, default: dict, main_bench: dict | None, report_path: str,
                    findings: str | None = None) -> list[str]:
    """The project's default KFDQN (trust that follows the evidence) beside the main
    bench, whose KFDQN ran the paper's algorithm (`--set preset=paper` gives the same
    numbers); each cell's k/n says how many seeds it covers."""
    columns = ABLATION_FIGURES.get(env_id)
    if not columns:
        return []
    s = default["settings"]
    lines = section_head(f"### {env_id}: the default KFDQN beside the paper's", findings)
    lines += [
        f"Command: `{s['command']}` ({s['seeds']} seeds from {s.get('first_seed', 0)}). "
        "The other rows are the main bench's (their seeds: the n of each cell's k/n): its KFDQN "
        "is the paper's algorithm, which `--set preset=paper` reproduces number for "
        "number (docs/algorithm.md).",
        "",
        *table_head(columns),
    ]
    rows = [("KFDQN, default (trust follows the evidence)", default, "kfdqn")]
    if main_bench is not None and main_bench["settings"]["episodes"] == s["episodes"]:
        rows += [(name, main_bench, label) for name, label in (
            ("KFDQN, paper preset", "kfdqn"), ("DQN", "dqn"), ("rules alone", "knowledge"))
            if label in main_bench["algorithms"]]
    for name, source, label in rows:
        lines.append(f"| {name} | " + " | ".join(figure_cells(source, label, columns)) + " |")
    lines += ["", f"All tables and figures: [{report_path}]({report_path})", ""]
    return lines


# A markdown link or image target: ](target) or ](target "title").
LINK = re.compile(r"\]\(([^)\s]+)")


def read_findings(path: Path, out_dir: Path) -> str | None:
    """A FINDINGS.md, its relative links rewritten to work from `out_dir` (they are
    written relative to the FINDINGS file, which RESULTS.md embeds elsewhere)."""
    if not path.exists():
        return None

    def rebase(match: re.Match) -> str:
        target = match.group(1)
        if "://" in target or target.startswith(("#", "/", "mailto:")):
            return match.group(0)
        return "](" + os.path.relpath(path.parent / target, out_dir)

    return LINK.sub(rebase, path.read_text(encoding="utf-8"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=ROOT / "results")
    parser.add_argument("--out", type=Path, default=ROOT / "RESULTS.md")
    args = parser.parse_args(argv)
    lines = [
        "# Benchmark results: the paper's numbers beside ours",
        "",
        "Generated by `benchmarks/make_results.py` from the benches in "
        "`benchmarks/results/`. The paper reports one run per method; ours are the median "
        "and interquartile range over seeds, with `(k/n)` the seeds that reached the "
        "figure. A verdict of **worse** means our median is worse than the paper's value.",
        "",
    ]
    for env_id in PAPER:
        path = args.results / env_id / "results.json"
        results = json.loads(path.read_text()) if path.exists() else None
        png = args.results / env_id / "moving_average.png"
        relative = os.path.relpath(png, args.out.parent) if png.exists() else None
        report = os.path.relpath(args.results / env_id / "results.md", args.out.parent)
        findings = read_findings(args.results / env_id / "FINDINGS.md", args.out.parent)
        lines += env_section(env_id, results, relative, report, findings)
        ablations = args.results / f"{env_id}-ablations" / "results.json"
        if ablations.exists():
            lines += ablation_section(
                env_id, json.loads(ablations.read_text()), results,
                os.path.relpath(ablations.with_name("results.md"), args.out.parent),
                read_findings(ablations.with_name("FINDINGS.md"), args.out.parent))
        default = args.results / f"{env_id}-default" / "results.json"
        if default.exists():
            lines += default_section(
                env_id, json.loads(default.read_text()), results,
                os.path.relpath(default.with_name("results.md"), args.out.parent),
                read_findings(default.with_name("FINDINGS.md"), args.out.parent))
        for algo in TUNED_ALGOS:
            tuned = args.results / f"{env_id}-tuned-{algo}"
            if not (tuned / "results.json").exists():
                continue
            png = tuned / "moving_average.png"
            lines += tuned_section(
                env_id, json.loads((tuned / "results.json").read_text()),
                os.path.relpath(tuned / "tuning.md", args.out.parent),
                os.path.relpath(png, args.out.parent) if png.exists() else None,
                os.path.relpath(tuned / "results.md", args.out.parent),
                read_findings(tuned / "FINDINGS.md", args.out.parent),
                algo=algo, main_bench=results)
    atomic_write_text(args.out, "\n".join(lines))
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
