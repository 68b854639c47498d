"""A tuned DQN beside KFDQN: is the knowledge worth more than a few hours of tuning?

The classic bench (`benchmarks/classic_control.sh`) runs every learner with the paper's
shared settings, as the issue asks. Those settings (a constant ε of 0.01, a target
copy every 10 updates) are not what a practitioner would pick for plain DQN. This
benchmark gives DQN a fair chance, and with `--algo` Double or Dueling DQN the same one:

1. **Tune** on seeds the reported bench never uses (100, 101, … by default): each
   candidate below is a `kfdqn bench --algos <algo> --first-seed 100` run. The score is
   the median total training return (the sum over all episodes' returns). It rewards
   learning early and staying good, on both envs, and needs no threshold.
2. **Report**: the best candidate runs on the reported seeds 0…9, and its runs join the
   classic bench's KFDQN, DQN, same-algo (for Double/Dueling DQN) and rules-alone runs in
   one standard bench report (results.md, results.json and the PNG figures) with the
   label `<algo>-tuned` (`dqn-tuned`, `double-dqn-tuned`, `dueling-dqn-tuned`).

    PYTHONPATH=. .venv/bin/python benchmarks/tune_dqn.py                # DQN, both envs
    PYTHONPATH=. .venv/bin/python benchmarks/tune_dqn.py --algo double-dqn
    PYTHONPATH=. .venv/bin/python benchmarks/tune_dqn.py --env MountainCar-v0 \
        --algo dueling-dqn --runs-root /tmp/tuned --classic-root /tmp/bench

`--algo` is dqn (default), double-dqn or dueling-dqn. Every algo gets the same budget:
the same candidates, tuning seeds, score, reported seeds and test episodes.

Rerunning resumes: finished runs are skipped. Paths, with RUNS = `--runs-root`
(default runs/tuned-dqn) and RESULTS = `--results-root` (default benchmarks/results):

- run dirs: RUNS/<env>/tuning/<candidate> and RUNS/<env>/reported for dqn;
  RUNS/<env>/<algo>/tuning/<candidate> and RUNS/<env>/<algo>/reported for the others;
- results: RESULTS/<env>-tuned-<algo>/ (`tuning.md` for step 1; `results.md`,
  `results.json` and figures for step 2).

Step 2's report needs the classic bench's run dirs (`--classic-root`, default: the run
dirs named in benchmarks/results/<env>/results.json); without them it reports the tuned
algo alone.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kfdqn.atomic import atomic_write_text
from kfdqn.bench.collect import (
    RunRecord,
    add_paired_test_figures,
    aggregate_groups,
    collect_run,
)
from kfdqn.bench.plan import TEST_SEED_OFFSET, RunJob
from kfdqn.bench.report import write_plots, write_results
from kfdqn.bench.runner import BenchOptions, BenchOutcome, run_bench
from kfdqn.bench.worker import job_file_of, read_json
from kfdqn.errors import KfdqnError
from kfdqn.metrics.presets import MetricSpec, spec_for

REPO = Path(__file__).resolve().parents[1]
DEFAULT_ALGO = "dqn"
TEST_EPISODES = {"CartPole-v0": 100, "MountainCar-v0": 500}  # as the classic bench
BUDGET: dict[str, int | None] = {"--tuning-seeds": 2, "--tuning-first-seed": 100,
                                 "--seeds": 10, "--episodes": None}
"""The budget options' defaults: the parser's, and the ones `command_line` leaves out."""


@dataclass(frozen=True)
class Candidate:
    name: str
    overrides: tuple[str, ...]
    why: str
    """Why try it; `{algo}` stands for the tuned algo's name (DQN, Double DQN, …)."""


@dataclass(frozen=True)
class TunedAlgo:
    """How tuning.md names one algo of the DQN family, and what it says about it."""

    title: str
    """In the heading and the paper candidate's "why": `DQN`, `Double DQN`, …"""

    trains: str
    """What each candidate trains, in the text below the command."""

    note: str
    """How the candidates (all written for DQN) apply to this algo; empty for DQN."""


# One candidate list for the whole DQN family, so Double and Dueling DQN get DQN's
# budget. Every candidate sets DQNAgent config keys, and all three algos are one agent
# class (kfdqn.config.algorithms), so each override applies to each; the notes say how.
ZOO_NOTE = ("The zoo rows are rl-baselines3-zoo's settings for plain DQN "
            "(hyperparams/dqn.yml), used as they are.")
TUNED_ALGOS: dict[str, TunedAlgo] = {
    "dqn": TunedAlgo("DQN", "plain DQN", ""),
    "double-dqn": TunedAlgo(
        "Double DQN", "Double DQN",
        "The candidates are the ones DQN was tuned with (the same list, seeds and score "
        "for DQN, Double and Dueling DQN). Each applies unchanged: Double DQN differs "
        "from DQN only in its target, y = r + γ Q_ω⁻(s′, argmax_a Q_ω(s′, a)), so ε, "
        "the target copy interval, the step size and `net_arch` mean what they mean for "
        "DQN. " + ZOO_NOTE),
    "dueling-dqn": TunedAlgo(
        "Dueling DQN", "Dueling DQN",
        "The candidates are the ones DQN was tuned with (the same list, seeds and score "
        "for DQN, Double and Dueling DQN). Each applies: ε, the target copy interval "
        "and the step size as for DQN; `net_arch` sets the hidden layers of the "
        "Dueling network's shared trunk, on which the value head (one linear layer to "
        "V(s)) and the advantage head (one linear layer to A(s, a)) sit, so "
        "`net_arch=[256, 256]` is a 256-256 trunk and two heads "
        "(kfdqn/agents/networks.py, DuelingQNet). " + ZOO_NOTE),
}


# ε decays linearly from 1 over the first `exploration_fraction` of the training
# episodes: the usual DQN schedule, and the one thing the paper's settings lack.
DECAY_10 = ("exploration_initial_eps=1.0", "exploration_final_eps=0.05",
            "exploration_fraction=0.1")
DECAY_20 = ("exploration_initial_eps=1.0", "exploration_final_eps=0.05",
            "exploration_fraction=0.2")
DECAY_50 = ("exploration_initial_eps=1.0", "exploration_final_eps=0.05",
            "exploration_fraction=0.5")

# rl-baselines3-zoo's DQN settings (hyperparams/dqn.yml), in our units: SB3 counts the
# target interval in env steps and trains `gradient_steps` times every `train_freq`
# steps; we count the interval in updates and update once every `train_freq` steps, so
# 16 steps / 8 updates becomes train_freq 2 and 5,000 steps become 2,500 updates. SB3's
# ε fraction is of its 120,000 steps; 0.24 of our 500 MountainCar episodes is about as
# many steps (an episode is 200 steps while the car fails).
ZOO_MOUNTAINCAR = (
    "learning_rate=0.004", "batch_size=128", "buffer_size=10000", "learning_starts=1000",
    "gamma=0.98", "train_freq=2", "target_update_interval=2500",
    "exploration_initial_eps=1.0", "exploration_final_eps=0.07",
    "exploration_fraction=0.24", "net_arch=[256, 256]",
)
# The zoo's CartPole-v1 entry ("almost tuned", 200,000 steps): 16 steps / 4 updates
# becomes train_freq 4, 5,000 steps 1,250 updates; SB3's default MLP is 64-64. Its
# learning_starts of 0 becomes one batch (a batch needs that many transitions).
ZOO_CARTPOLE = (
    "learning_rate=0.00025", "batch_size=512", "buffer_size=100000", "learning_starts=512",
    "gamma=0.99", "train_freq=4", "target_update_interval=1250",
    "exploration_initial_eps=1.0", "exploration_final_eps=0.11",
    "exploration_fraction=0.1", "net_arch=[64, 64]",
)

CANDIDATES: dict[str, list[Candidate]] = {
    "CartPole-v0": [
        Candidate("paper", (), "the paper's shared settings (the classic bench's {algo})"),
        Candidate("decay10", DECAY_10, "ε 1 → 0.05 over the first 50 episodes"),
        Candidate("target100", ("target_update_interval=100",), "a slower target copy"),
        Candidate("decay10-target100", (*DECAY_10, "target_update_interval=100"),
                  "both"),
        Candidate("decay10-target500", (*DECAY_10, "target_update_interval=500"),
                  "both, a much slower target copy"),
        Candidate("decay10-target100-lr1e-3",
                  (*DECAY_10, "target_update_interval=100", "learning_rate=0.001"),
                  "both, half the step size"),
        Candidate("decay10-target100-256x2",
                  (*DECAY_10, "target_update_interval=100", "net_arch=[256, 256]"),
                  "both, a bigger network"),
        Candidate("zoo", ZOO_CARTPOLE, "rl-baselines3-zoo's CartPole-v1 settings"),
    ],
    "MountainCar-v0": [
        Candidate("paper", (), "the paper's shared settings (the classic bench's {algo})"),
        Candidate("decay20", DECAY_20, "ε 1 → 0.05 over the first 100 episodes"),
        Candidate("decay50", DECAY_50, "ε 1 → 0.05 over the first 250 episodes"),
        Candidate("decay20-target100", (*DECAY_20, "target_update_interval=100"),
                  "decay and a slower target copy"),
        Candidate("decay20-target500", (*DECAY_20, "target_update_interval=500"),
                  "decay and a much slower target copy"),
        Candidate("decay20-lr1e-3", (*DECAY_20, "learning_rate=0.001"),
                  "decay, half the step size"),
        Candidate("decay20-256x2", (*DECAY_20, "net_arch=[256, 256]"),
                  "decay, a bigger network"),
        Candidate("zoo", ZOO_MOUNTAINCAR, "rl-baselines3-zoo's tuned MountainCar-v0 settings"),
    ],
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", action="append", choices=sorted(CANDIDATES),
                        help="repeatable; default: both")
    parser.add_argument("--algo", choices=list(TUNED_ALGOS), default=DEFAULT_ALGO,
                        help="the algo to tune (default: dqn); each gets the same "
                        "candidates, seeds and score")
    parser.add_argument("--tuning-seeds", type=int, default=BUDGET["--tuning-seeds"])
    parser.add_argument("--tuning-first-seed", type=int,
                        default=BUDGET["--tuning-first-seed"])
    parser.add_argument("--seeds", type=int, default=BUDGET["--seeds"],
                        help="reported seeds 0…N-1")
    parser.add_argument("--episodes", type=int, default=BUDGET["--episodes"],
                        help="training episodes (default: the env's config, 500)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs-root", type=Path, default=REPO / "runs" / "tuned-dqn",
                        help="where the training run dirs go (a non-dqn algo's under "
                        "<env>/<algo>/)")
    parser.add_argument("--results-root", type=Path, default=REPO / "benchmarks" / "results")
    parser.add_argument("--classic-root", type=Path, default=None,
                        help="the classic bench's OUT_ROOT (with <env>/runs and <env>/jobs); "
                        "default: the run dirs named in benchmarks/results/<env>/results.json")
    parser.add_argument("--tune-only", action="store_true",
                        help="stop after step 1 (write tuning.md)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    try:
        for env_id in args.env or list(CANDIDATES):
            tune_and_report(env_id, args)
    except KfdqnError as error:
        sys.stderr.write(f"error: {error.message}\n")
        if error.hint:
            sys.stderr.write(f"hint: {error.hint}\n")
        return 1
    return 0


def runs_dir(env_id: str, args: argparse.Namespace) -> Path:
    """Where one env's tuning and reported run dirs go. DQN's stay where they were
    before `--algo` existed, so its finished runs are still found and skipped."""
    root = args.runs_root / env_id
    return root if args.algo == DEFAULT_ALGO else root / args.algo


def results_dir(env_id: str, args: argparse.Namespace) -> Path:
    """benchmarks/results/<env>-tuned-<algo>/ (for dqn the old <env>-tuned-dqn/)."""
    return args.results_root / f"{env_id}-tuned-{args.algo}"


def tuned_label(algo: str) -> str:
    """The tuned runs' group in the report, beside the classic bench's `algo` row."""
    return f"{algo}-tuned"


def command_line(env_id: str, args: argparse.Namespace) -> str:
    """The command that made a report: the env, and every option that changes the runs
    or their number (left out when at its default, so DQN's line is the one it was)."""
    parts = ["PYTHONPATH=. .venv/bin/python benchmarks/tune_dqn.py --env", env_id]
    if args.algo != DEFAULT_ALGO:
        parts += ["--algo", args.algo]
    for option, default in BUDGET.items():
        value = getattr(args, option.removeprefix("--").replace("-", "_"))
        if value != default:
            parts += [option, str(value)]
    return " ".join(parts)


def tune_and_report(env_id: str, args: argparse.Namespace) -> None:
    out_dir = results_dir(env_id, args)
    out_dir.mkdir(parents=True, exist_ok=True)
    scored = []
    for candidate in CANDIDATES[env_id]:
        outcome = _bench(env_id, args.algo, candidate.overrides, seeds=args.tuning_seeds,
                         first_seed=args.tuning_first_seed, workers=args.workers,
                         episodes=args.episodes, quiet=args.quiet,
                         out=runs_dir(env_id, args) / "tuning" / candidate.name)
        scored.append((candidate, _per_seed(outcome.results, "total_return"), outcome.results))
    # max() keeps the first of equal scores: a tie goes to the paper's settings.
    best = max(scored, key=lambda item: _median(item[1]))[0]
    atomic_write_text(out_dir / "tuning.md", _tuning_markdown(env_id, scored, best, args))
    print(out_dir / "tuning.md")
    if args.tune_only:
        return
    final = _bench(env_id, args.algo, best.overrides, seeds=args.seeds, first_seed=0,
                   workers=args.workers, episodes=args.episodes, quiet=args.quiet,
                   out=runs_dir(env_id, args) / "reported",
                   test_episodes=TEST_EPISODES[env_id])
    _combined_report(env_id, best, final, out_dir, args)
    print(out_dir / "results.md")


def _bench(env_id: str, algo: str, overrides: tuple[str, ...], *, seeds: int,
           first_seed: int, workers: int, episodes: int | None, out: Path, quiet: bool,
           test_episodes: int = 100) -> BenchOutcome:
    options = BenchOptions(env_id=env_id, algos=[algo], out_dir=out, seeds=seeds,
                           first_seed=first_seed, episodes=episodes,
                           test_episodes=test_episodes,
                           workers=workers, overrides=overrides)
    options.command = "benchmarks/tune_dqn.py (one candidate): " + " ".join(
        ["kfdqn bench --env", env_id, "--algos", algo, "--seeds", str(seeds),
         "--first-seed", str(first_seed), "--test-episodes", str(test_episodes)]
        + [f"--set {item}" for item in overrides])
    outcome = run_bench(options, progress=not quiet)
    if outcome.failed:
        names = ", ".join(r.job.name for r in outcome.failed)
        raise KfdqnError(f"{env_id}: runs failed: {names}",
                         hint=f"see {out}/results.md; rerun to retry")
    return outcome


def _per_seed(results: dict[str, Any], key: str) -> list[float]:
    return [run["figures"][key] for run in results["runs"]
            if run["status"] == "done" and run["figures"].get(key) is not None]


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("-inf")


def _tuning_markdown(env_id: str, scored: list[tuple[Candidate, list[float], dict[str, Any]]],
                     best: Candidate, args: argparse.Namespace) -> str:
    algo = TUNED_ALGOS[args.algo]
    seeds = range(args.tuning_first_seed, args.tuning_first_seed + args.tuning_seeds)
    lines = [
        f"# {algo.title} tuning on {env_id}",
        "",
        f"Command: `{command_line(env_id, args)}`",
        "",
        f"Each candidate trains {algo.trains} on seeds {seeds.start}…{seeds.stop - 1}, "
        f"which the reported bench (seeds 0…{args.seeds - 1}) never uses, "
        f"{args.episodes or 500} episodes each. Score: the median "
        "total training return over those seeds (higher is better). The test columns "
        "are 100 greedy episodes per run on unseen seeds; they did not take part in the "
        "choice.",
        "",
    ]
    if algo.note:
        lines += [algo.note, ""]
    lines += [
        "| candidate | settings over the paper's | total return per seed | median | "
        "test mean return (median) | test success (median) |",
        "|---|---|---|---|---|---|",
    ]
    for candidate, totals, results in scored:
        figures = results["algorithms"][args.algo]["figures"]
        mark = " **(chosen)**" if candidate is best else ""
        settings = ", ".join(f"`{item}`" for item in candidate.overrides) or "none"
        why = candidate.why.format(algo=algo.title)
        per_seed = ", ".join(f"{value:,.0f}" for value in totals)
        lines.append(
            f"| {candidate.name}{mark} | {settings}: {why} | {per_seed} | "
            f"{_median(totals):,.0f} | {_fmt(figures.get('test_mean_return'), '.1f')} | "
            f"{_fmt(figures.get('test_success_rate'), '.0%')} |")
    lines += ["", f"Versions: {_versions(scored[0][2])}.", ""]
    return "\n".join(lines)


def _fmt(stats: dict | None, spec: str) -> str:
    if not stats or stats.get("median") is None:
        return "–"
    return format(stats["median"], spec)


def _versions(results: dict[str, Any]) -> str:
    return ", ".join(f"{name} {value}" for name, value in results["versions"].items())


def report_groups(algo: str, tuned: list[RunRecord],
                  classic: dict[str, list[RunRecord]]) -> dict[str, list[RunRecord]]:
    """The report's rows in order: the classic bench's KFDQN and DQN, the same algo's
    paper-settings row (for Double/Dueling DQN), the tuned runs, the rules alone."""
    groups: dict[str, list[RunRecord]] = {}
    for label in dict.fromkeys(("kfdqn", "dqn", algo)):
        if label in classic:
            groups[label] = classic[label]
    groups[tuned_label(algo)] = tuned
    if "knowledge" in classic:
        groups["knowledge"] = classic["knowledge"]
    return groups


def _combined_report(env_id: str, best: Candidate, final: BenchOutcome, out_dir: Path,
                     args: argparse.Namespace) -> None:
    """One bench report with the tuned algo's runs beside the classic bench's."""
    spec = spec_for(env_id)
    tuned = [_record(Path(run["run_dir"]), spec) for run in final.results["runs"]]
    classic = _classic_records(env_id, args, spec)
    groups = report_groups(args.algo, tuned, classic)
    add_paired_test_figures(groups)
    aggregated = aggregate_groups(groups)
    # Render into a scratch dir, then move each file into place: a reader never sees a
    # half-written report, and a crash leaves the previous one.
    scratch = out_dir.with_name(out_dir.name + ".tmp")
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir()
    plots = write_plots(scratch, groups, spec, env_id)
    settings = {
        "command": command_line(env_id, args),
        "env_id": env_id, "algos": list(groups), "ablations": False,
        "seeds": args.seeds, "first_seed": 0, "episodes": args.episodes,
        "test_episodes": TEST_EPISODES[env_id], "test_seed_offset": TEST_SEED_OFFSET,
        "rules": None, "rules_sha256": None,
        "overrides": [f"{tuned_label(args.algo)} only ({best.name}): "
                      + ", ".join(best.overrides)],
        "backend": "local", "workers": args.workers, "address": None,
        # how the tuned runs trained (populations, or one run per process), as their bench
        "population": bool(final.results["settings"].get("population")),
        "tuned_candidate": best.name, "tuned_overrides": list(best.overrides),
        "classic_runs": sorted({str(Path(r.job.run_dir).parent) for runs in classic.values()
                                for r in runs}),
    }
    write_results(scratch, settings=settings, spec=spec, groups=groups,
                  aggregated=aggregated, plot_paths=plots,
                  wall_time=final.results["bench_wall_time"])
    for path in scratch.iterdir():
        path.replace(out_dir / path.name)
    scratch.rmdir()


def _record(run_dir: Path, spec: MetricSpec) -> RunRecord:
    job_data = read_json(job_file_of(run_dir))
    job_data["overrides"] = tuple(job_data.get("overrides", ()))
    return collect_run(RunJob(**job_data, run_dir=str(run_dir)), spec)


def _classic_records(env_id: str, args: argparse.Namespace,
                     spec: MetricSpec) -> dict[str, list[RunRecord]]:
    """The classic bench's kfdqn, dqn, `args.algo` and knowledge runs, read from their
    run dirs."""
    if args.classic_root is not None:
        classic_runs = args.classic_root / env_id / "runs"
        if not classic_runs.is_dir():
            raise KfdqnError(f"no classic bench runs in {classic_runs}",
                             hint="--classic-root takes the classic bench's OUT_ROOT")
        run_dirs = sorted(classic_runs.iterdir())
    else:
        results_path = REPO / "benchmarks" / "results" / env_id / "results.json"
        if not results_path.exists():
            return {}
        results = json.loads(results_path.read_text())
        run_dirs = [Path(run["run_dir"]) for run in results["runs"]]
    wanted = {"kfdqn", "dqn", args.algo, "knowledge"}
    groups: dict[str, list[RunRecord]] = {}
    missing = 0
    for run_dir in run_dirs:
        if not job_file_of(run_dir).exists():
            missing += 1
            continue
        record = _record(run_dir, spec)
        if record.job.ablation is None and record.job.algo in wanted:
            groups.setdefault(record.job.label, []).append(record)
    if missing:
        sys.stderr.write(f"{missing} classic run dirs not found; the report leaves them out "
                         "(pass --classic-root)\n")
    for runs in groups.values():
        runs.sort(key=lambda r: r.job.seed)
    return groups


if __name__ == "__main__":
    raise SystemExit(main())
