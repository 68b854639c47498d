"""The table of benchmarks/distill.sh: read every case's files, write results.md and
raw.json (every per-seed figure the table is made from) into the results directory.

    .venv/bin/python benchmarks/distill_table.py --runs runs/distill \\
        --out benchmarks/results/distill --seeds "0 1 2 3 4" CartPole-v1-partial ...

Medians with the interquartile range (25th-75th percentile, numpy's linear
interpolation) over the seeds; each target is stated as met or not with its figures.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import statistics
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from kfdqn.atomic import atomic_write_bytes, atomic_write_json, atomic_write_text

MODES = {"plain": "file's own inputs", "new": "--new-inputs"}
WINDOW = 10
"""Episodes of the moving average that `_reaches` compares with a test return."""


def _json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _seed_row(directory: Path, mode: str) -> dict[str, Any] | None:
    report = _json(directory / f"distill-{mode}.json")
    if report is None:
        return None
    played = _json(directory / f"play-{mode}.json")
    fmt = _json(directory / f"fmt-diff-{mode}.json")
    lint = (directory / f"lint-{mode}.txt").read_text(encoding="utf-8").strip().splitlines()
    diff = (directory / f"diff-{mode}.txt").read_text(encoding="utf-8").strip().splitlines()
    fmt_same = fmt is not None and all(
        v == 0 for k, v in fmt["summary"].items() if k != "rules_unchanged")
    returns = report["returns"]
    return {
        "fidelity": report["fidelity"]["distilled"],
        "fidelity_file_rules": report["fidelity"]["file_rules"],
        "rules_total": report["rules"]["total"],
        "rules_new": report["rules"]["new"],
        "new_inputs": report["new_inputs"],
        "flagged": [f["rule"] for f in report["flagged"]],
        "distilled_alone": played["summary"]["return"]["mean"] if played else None,
        "distilled_in_distill": returns["distilled"]["mean"],
        "agent": returns["agent"]["mean"],
        "written": returns["written"]["mean"] if returns.get("written") else None,
        "exported": returns["exported"]["mean"] if returns.get("exported") else None,
        # which consequents the user's rules kept (reports from before --consequents: the
        # export, always)
        "consequents": report.get("consequents", {}).get("kept", "exported"),
        "distilled_success": played["summary"]["success_rate"] if played else None,
        "written_success": (returns["written"] or {}).get("success_rate"),
        "seconds": report["seconds"],
        "cpu_seconds": report.get("cpu_seconds"),
        "lint_clean": lint[-1] == "exit 0",
        "fmt_round_trip": fmt_same,
        "diff_summary": diff[-1] if diff else "",
    }


def _second_row(directory: Path) -> dict[str, Any] | None:
    first, second = _json(directory / "eval-first.json"), _json(directory / "eval-second.json")
    if first is None or second is None:
        return None
    curves = {}
    for which in ("first", "second"):
        text = (directory / which / "metrics.jsonl").read_text(encoding="utf-8")
        curves[which] = [json.loads(line)["return"] for line in text.splitlines() if line.strip()]
    target = first["mean_return"]
    return {"first_test": target, "second_test": second["mean_return"],
            "first_episodes": len(curves["first"]), "second_episodes": len(curves["second"]),
            "first_reaches": _reaches(curves["first"], target),
            "second_reaches": _reaches(curves["second"], target)}


def _reaches(returns: list[float], target: float, window: int = WINDOW) -> int | None:
    """The first episode (1-based) at which the mean training return of the last
    `window` episodes is at least `target`; None if it never is."""
    for end in range(window, len(returns) + 1):
        if sum(returns[end - window:end]) / window >= target:
            return end
    return None


RAW_FILES = ("distill-{m}.json", "distilled-{m}.kfr", "diff-{m}.txt", "lint-{m}.txt",
             "play-{m}.json", "fmt-diff-{m}.json", "eval-first.json", "eval-second.json")
"""Each seed's files copied beside the table (and each training's config, summary and
gzipped metrics)."""


def copy_raw(runs: Path, out: Path, case: str, seed: str) -> None:
    source, target = runs / case / f"s{seed}", out / "per-seed" / case / f"s{seed}"
    target.mkdir(parents=True, exist_ok=True)
    for pattern in RAW_FILES:
        for mode in MODES:
            name = pattern.format(m=mode)
            if (source / name).is_file():
                atomic_write_bytes(target / name, (source / name).read_bytes())
    for training in ("first", "second"):
        if not (source / training / "summary.json").is_file():
            continue
        (target / training).mkdir(exist_ok=True)
        for name in ("config.toml", "summary.json", "rules.kfr"):
            atomic_write_bytes(target / training / name, (source / training / name).read_bytes())
        data = (source / training / "metrics.jsonl").read_bytes()
        atomic_write_bytes(target / training / "metrics.jsonl.gz", gzip.compress(data, mtime=0))


def _median_iqr(values: list[float]) -> str:
    if not values:
        return "–"
    q1, q3 = np.percentile(values, [25, 75])
    return f"{statistics.median(values):.1f} ({q1:.1f}–{q3:.1f})"


def _median_max(values: list[float]) -> str:
    return f"{statistics.median(values):.1f} ({max(values):.1f})" if values else "–"


def _pct(values: list[float]) -> str:
    if not values:
        return "–"
    q1, q3 = np.percentile(values, [25, 75])
    return f"{100 * statistics.median(values):.1f} % ({100 * q1:.1f}–{100 * q3:.1f})"


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", required=True, help="space-separated seeds")
    parser.add_argument("cases", nargs="+")
    args = parser.parse_args()
    seeds = args.seeds.split()
    args.out.mkdir(parents=True, exist_ok=True)
    raw: dict[str, Any] = {"seeds": seeds, "cases": {}}
    lines = ["# kfdqn distill: the benchmark", "",
             f"Seeds {', '.join(seeds)}; medians with the interquartile range in brackets. "
             "`benchmarks/distill.sh` made every figure; `raw.json` holds them per seed.", "",
             "| case | vocabulary | rules alone: distilled | agent | rules as written | "
             "rules as exported | consequents kept | "
             "fidelity (held-out) | rules in file | flagged rules | "
             "distill s: wall (max), CPU (max) | lint clean, fmt round trip |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case in args.cases:
        raw["cases"][case] = {}
        for mode, label in MODES.items():
            rows = {seed: _seed_row(args.runs / case / f"s{seed}", mode) for seed in seeds}
            rows = {s: r for s, r in rows.items() if r is not None}
            if not rows:
                continue
            raw["cases"][case][mode] = rows
            got = list(rows.values())

            def values(key: str, got: list[dict[str, Any]] = got) -> list[float]:
                return [r[key] for r in got if r[key] is not None]

            flagged = [len(r["flagged"]) for r in got]
            checks = sum(r["lint_clean"] and r["fmt_round_trip"] for r in got)
            kept = ", ".join(f"{how} {n}" for how, n in sorted(
                collections.Counter(r["consequents"] for r in got).items()))
            lines.append(
                f"| {case} | {label} | {_median_iqr(values('distilled_alone'))} | "
                f"{_median_iqr(values('agent'))} | {_median_iqr(values('written'))} | "
                f"{_median_iqr(values('exported'))} | {kept} | "
                f"{_pct(values('fidelity'))} | {_median_iqr(values('rules_total'))} | "
                f"{statistics.median(flagged):g} (min {min(flagged)}) | "
                f"{_median_max(values('seconds'))}, {_median_max(values('cpu_seconds'))} | "
                f"{checks} of {len(got)} |")
        for seed in seeds:
            if (args.runs / case / f"s{seed}").is_dir():
                copy_raw(args.runs, args.out, case, seed)
        seconds = {s: _second_row(args.runs / case / f"s{s}") for s in seeds}
        seconds = {s: r for s, r in seconds.items() if r is not None}
        if seconds:
            raw["cases"][case]["second_training"] = seconds
    lines += ["", "## Training again from the distilled file (`--new-inputs`)", "",
              "Test: `kfdqn eval RUN --episodes 20` (seed 1) of both trainings. *Reaches*: the "
              f"first episode at which the mean training return of the last {WINDOW} episodes "
              "is at least the first training's test return (– if never).", "",
              "| case | seed | first: episodes, test, reaches | second (from distilled-new.kfr): "
              "episodes, test, reaches | second's test ≥ first's |", "|---|---|---|---|---|"]
    for case, modes in raw["cases"].items():
        for seed, row in modes.get("second_training", {}).items():
            lines.append(f"| {case} | {seed} | {row['first_episodes']}, {row['first_test']:.1f}, "
                         f"{row['first_reaches'] or '–'} | {row['second_episodes']}, "
                         f"{row['second_test']:.1f}, {row['second_reaches'] or '–'} | "
                         f"{'yes' if row['second_test'] >= row['first_test'] else 'no'} |")
    raw["commit"] = _commit()
    lines += ["", f"Table written at commit {raw['commit']} (see README.md for the commits "
              "the runs came from).", ""]
    atomic_write_text(args.out / "results.md", "\n".join(lines))
    atomic_write_json(args.out / "raw.json", raw)
    print(args.out / "results.md")


if __name__ == "__main__":
    main()
