"""What a bench runs: one `RunJob` per (algorithm or ablation, seed), each in its own run
directory under OUT/runs/. A job is plain, picklable data so that a worker process or a
Ray task can execute it; its `identity()` is stored in the run dir (`bench_job.json`)
so that a rerun can tell a run of this bench from a run of a different one.
"""

from __future__ import annotations

import difflib
import hashlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from kfdqn.config import ABLATIONS
from kfdqn.config.algorithms import ALGORITHMS
from kfdqn.errors import UnreadableFileError, UsageError

TRAINED_ALGOS: tuple[str, ...] = tuple(ALGORITHMS)
"""The registry's algorithms (kfdqn.config.algorithms), each trained per seed."""
KNOWLEDGE = "knowledge"
"""The bench's own baseline: the rules alone, acting greedily (nothing is trained)."""
ALGOS = (*TRAINED_ALGOS, KNOWLEDGE)
NEEDS_RULES = (*(name for name, spec in ALGORITHMS.items() if spec.needs_rules), KNOWLEDGE)
DEFAULT_ALGOS: tuple[str, ...] = (
    *(name for name, spec in ALGORITHMS.items() if spec.has_q_network), KNOWLEDGE)
"""`kfdqn bench`'s default --algos: the Q-learners and the rules alone."""

# The KFDQN ablations (kfdqn.config.ABLATIONS) are KFDQN runs with one part switched off;
# one ablation alone is named in --algos as its run label, e.g. `kfdqn-no-update`.
ABLATED = "kfdqn"
ABLATION_NAMES = tuple(f"{ABLATED}-{ablation}" for ablation in ABLATIONS)

# Config keys that the bench sets per run itself: a --set of one would be overwritten.
BENCH_OWNED_KEYS = {
    "env_id": "--env", "algo": "--algos", "seed": "--seeds / --first-seed",
    "episodes": "--episodes", "ablations": "--algos kfdqn-no-update (etc.) or --ablations",
}

# Test episodes use env seeds the training never saw: training seeds are small (0..N-1,
# or first_seed.. for a bench that must not share seeds with another, such as a tuning
# sweep), test seeds are offset far away from them.
TEST_SEED_OFFSET = 10_000


@dataclass(frozen=True)
class RunJob:
    """One training run (or, for `knowledge`, one series of episodes of the rules alone)
    and its test episodes."""

    env_id: str
    algo: str
    """The trained algorithm (`kfdqn`, `dqn`, …) or `knowledge`."""
    seed: int
    episodes: int | None
    """Training episodes; None keeps the config's default."""
    test_episodes: int
    test_seed: int
    run_dir: str
    rules_path: str | None = None
    rules_sha256: str | None = None
    """The rules' text digest: editing the rules makes finished runs stale."""
    ablation: str | None = None
    """One of ABLATIONS (KFDQN only), or None."""
    overrides: tuple[str, ...] = field(default_factory=tuple)
    """`key=value` config settings, as given to `--set`."""

    @property
    def label(self) -> str:
        """The name the tables and plots use: the algorithm, or `kfdqn-no-hyas` etc."""
        return f"{self.algo}-{self.ablation}" if self.ablation else self.algo

    @property
    def name(self) -> str:
        return f"{self.label}-seed{self.seed}"

    def identity(self) -> dict:
        """Everything that decides the run's numbers (not where it lives)."""
        data = asdict(self)
        data.pop("run_dir")
        data["overrides"] = list(self.overrides)
        return data


def parse_algos(text: str) -> list[str]:
    """`kfdqn,dqn` → ["kfdqn", "dqn"]; an unknown name is a usage error with close names.
    A KFDQN ablation may be named by its label (`kfdqn-no-update`)."""
    names = [part.strip() for part in text.split(",") if part.strip()]
    valid = (*ALGOS, *ABLATION_NAMES)
    if not names:
        raise UsageError("--algos names no algorithm", hint=f"choose from {', '.join(ALGOS)}")
    for name in names:
        if name not in valid:
            close = difflib.get_close_matches(name, valid, n=3)
            hint = f"did you mean {', '.join(close)}?" if close else ""
            raise UsageError(f"unknown algorithm {name!r} in --algos",
                             hint=f"{hint} choose from {', '.join(valid)}".strip())
    return list(dict.fromkeys(names))


def variant_of(name: str) -> tuple[str, str | None]:
    """An --algos name as (algorithm, ablation): `kfdqn-no-hyl` → ("kfdqn", "no-hyl")."""
    if name in ABLATION_NAMES:
        return ABLATED, name.removeprefix(f"{ABLATED}-")
    return name, None


def check_overrides(overrides: Sequence[str]) -> None:
    """Refuse a --set of a key the bench sets per run (it would be silently replaced)."""
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if key in BENCH_OWNED_KEYS:
            raise UsageError(f"--set {item}: the bench sets {key} for each run itself",
                             hint=f"use {BENCH_OWNED_KEYS[key]}")


def plan_jobs(*, env_id: str, algos: Sequence[str], seeds: int, out_dir: Path,
              episodes: int | None, test_episodes: int, rules_path: Path | None,
              ablations: bool = False, overrides: Sequence[str] = (),
              first_seed: int = 0) -> list[RunJob]:
    """Every (algorithm, seed) and, with `ablations`, every (KFDQN ablation, seed), for
    the seeds first_seed … first_seed + seeds − 1.
    Jobs are ordered seed-major so that an interrupted bench has finished whole seeds
    of every algorithm rather than all seeds of the first one."""
    if seeds < 1:
        raise UsageError("--seeds must be at least 1")
    if not 0 <= first_seed <= TEST_SEED_OFFSET - seeds:
        raise UsageError(f"--first-seed must be between 0 and {TEST_SEED_OFFSET - seeds}",
                         hint="test seeds start at 10,000 + seed; training seeds stay below")
    if episodes is not None and episodes < 1:
        raise UsageError("--episodes must be at least 1")
    check_overrides(overrides)
    variants = list(dict.fromkeys(variant_of(name) for name in algos))
    if ablations:
        variants += [(ABLATED, a) for a in ABLATIONS if (ABLATED, a) not in variants]
    if rules_path is None and any(algo in NEEDS_RULES for algo, _ in variants):
        needing = " and ".join(NEEDS_RULES)
        raise UsageError(f"{needing} need rules: give --rules PATH",
                         hint=f"or leave {', '.join(NEEDS_RULES)} and --ablations out of "
                              "the bench")
    digest = _digest(rules_path) if rules_path is not None else None
    runs_dir = Path(out_dir) / "runs"
    jobs = []
    for seed in range(first_seed, first_seed + seeds):
        for algo, ablation in variants:
            uses_rules = algo in NEEDS_RULES
            job = RunJob(
                env_id=env_id, algo=algo, seed=seed, episodes=episodes,
                test_episodes=test_episodes, test_seed=TEST_SEED_OFFSET + seed,
                run_dir="", rules_path=str(rules_path) if uses_rules else None,
                rules_sha256=digest if uses_rules else None,
                ablation=ablation, overrides=tuple(overrides),
            )
            jobs.append(_with_run_dir(job, runs_dir / job.name))
    return jobs


def _digest(path: Path) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as error:
        raise UnreadableFileError(f"cannot read {path}: {error.strerror or error}",
                                  hint="--rules takes a .kfr file") from error


def _with_run_dir(job: RunJob, run_dir: Path) -> RunJob:
    data = asdict(job)
    data["run_dir"] = str(run_dir)
    data["overrides"] = tuple(job.overrides)
    return RunJob(**data)


@dataclass(frozen=True)
class PopulationJob:
    """Runs of one algorithm that differ only in their seed, trained as one population
    in one worker (`kfdqn train --seeds`, docs/population.md). Each run keeps its own
    run directory, job identity and test episodes."""

    jobs: tuple[RunJob, ...]

    @property
    def label(self) -> str:
        return self.jobs[0].label

    @property
    def name(self) -> str:
        seeds = [job.seed for job in self.jobs]
        return f"{self.label}-seeds{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else \
            self.jobs[0].name

    @property
    def size(self) -> int:
        """How many runs the job holds (what the progress display counts)."""
        return len(self.jobs)


def as_populations(jobs: Sequence[RunJob], workers: int) -> list[RunJob | PopulationJob]:
    """The jobs grouped into populations: the trained runs of each algorithm (or
    ablation) in at most `workers` groups of consecutive seeds, so that the workers
    each train a population at once; the rules-alone runs (nothing to batch) stay
    single. Groups come in the order of their first job."""
    groups: dict[str, list[RunJob]] = {}
    singles: list[RunJob] = []
    for job in jobs:
        if job.algo == KNOWLEDGE:
            singles.append(job)
        else:
            groups.setdefault(job.label, []).append(job)
    units: list[RunJob | PopulationJob] = []
    for members in groups.values():
        members.sort(key=lambda job: job.seed)
        count = min(workers, len(members))
        size, extra = divmod(len(members), count)
        start = 0
        for index in range(count):
            end = start + size + (1 if index < extra else 0)
            units.append(PopulationJob(tuple(members[start:end])))
            start = end
    return units + singles
