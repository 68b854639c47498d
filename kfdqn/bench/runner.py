"""`run_bench`: plan the runs, skip finished ones, run the rest on a backend with a
progress display, then collect figures and write the report."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kfdqn.bench.backends import JobFunction, JobResult, run_local, run_ray
from kfdqn.bench.collect import (
    add_paired_test_figures,
    aggregate_groups,
    collect_run,
    group_by_label,
)
from kfdqn.bench.plan import (
    KNOWLEDGE,
    TEST_SEED_OFFSET,
    PopulationJob,
    RunJob,
    as_populations,
    plan_jobs,
)
from kfdqn.bench.progress import BenchProgress
from kfdqn.bench.report import write_plots, write_results
from kfdqn.bench.worker import build_config, check_identity, execute_job, run_state
from kfdqn.dsl import load_file
from kfdqn.dsl.binding import spaces_of
from kfdqn.envs.lookup import make_env
from kfdqn.errors import UsageError
from kfdqn.metrics.presets import spec_for


@dataclass
class BenchOptions:
    env_id: str
    algos: Sequence[str]
    out_dir: Path
    rules_path: Path | None = None
    seeds: int = 10
    first_seed: int = 0
    episodes: int | None = None
    test_episodes: int = 100
    ablations: bool = False
    workers: int = 2
    backend: str = "local"
    address: str | None = None
    overrides: Sequence[str] = field(default_factory=tuple)
    success_return: float | None = None
    """A training or test episode with at least this return counts as a success (for
    envs that define none, or to replace the paper's bar)."""
    population: bool = True
    """Train each algorithm's seeds as populations (one per worker: `kfdqn train
    --seeds`, docs/population.md); False trains one run per process."""
    command: str = ""


@dataclass
class BenchOutcome:
    results: dict[str, Any]
    skipped: list[str]
    ran: list[str]
    failed: list[JobResult]


def run_bench(options: BenchOptions, *, job_fn: JobFunction = execute_job,
              progress: bool = True) -> BenchOutcome:
    """Run the bench described by `options` and write OUT/results.{md,json} and plots.
    `job_fn` executes one job in a worker; production uses `execute_job` (the real
    training), tests may pass another importable function."""
    if options.backend not in ("local", "ray"):
        raise UsageError(f"unknown backend {options.backend!r}", hint="use local or ray")
    if options.address and options.backend != "ray":
        raise UsageError("--address only applies to --backend ray")
    if options.test_episodes < 1:
        raise UsageError("--test-episodes must be at least 1")
    if options.workers < 1:
        raise UsageError("--workers must be at least 1")
    started = time.perf_counter()
    out_dir = Path(options.out_dir)
    jobs = plan_jobs(env_id=options.env_id, algos=options.algos, seeds=options.seeds,
                     out_dir=out_dir, episodes=options.episodes,
                     test_episodes=options.test_episodes, rules_path=options.rules_path,
                     ablations=options.ablations, overrides=options.overrides,
                     first_seed=options.first_seed)
    _check_before_running(options.env_id, jobs)
    out_dir.mkdir(parents=True, exist_ok=True)
    with _exclusive(out_dir):
        return _run_locked(options, jobs, job_fn, progress, started)


def _run_locked(options: BenchOptions, jobs: list[RunJob], job_fn: JobFunction,
                progress: bool, started: float) -> BenchOutcome:
    out_dir = Path(options.out_dir)
    todo = [job for job in jobs if run_state(job) != "done"]
    skipped = [job.name for job in jobs if run_state(job) == "done"]

    units: list[RunJob | PopulationJob] = (as_populations(todo, options.workers)
                                           if options.population else list(todo))
    display = BenchProgress(len(jobs), len(skipped), enabled=progress)
    with display:
        try:
            if options.backend == "local":
                results = run_local(units, job_fn, options.workers, display.started,
                                    display.finished)
            else:
                results = run_ray(units, job_fn, options.workers, options.address,
                                  display.started, display.finished)
        except KeyboardInterrupt:
            display.note("bench interrupted: finished runs are kept; rerun the same "
                         "command to resume the others")
            raise
    failed = [r for r in results if r.error is not None]
    # A failed population fails each of its runs.
    errors = {job.name: r.error for r in failed for job in _runs_of(r.job)}

    spec = spec_for(options.env_id)
    if options.success_return is not None:
        spec = dataclasses.replace(spec, success_return=options.success_return)
    records = [collect_run(job, spec, errors.get(job.name)) for job in jobs]
    groups = group_by_label(records)
    add_paired_test_figures(groups)
    aggregated = aggregate_groups(groups)
    plot_paths = write_plots(out_dir, groups, spec, options.env_id)
    settings = {
        "command": options.command, "env_id": options.env_id, "algos": list(options.algos),
        "ablations": options.ablations, "seeds": options.seeds,
        "first_seed": options.first_seed,
        "episodes": options.episodes, "test_episodes": options.test_episodes,
        "test_seed_offset": TEST_SEED_OFFSET,
        "rules": str(options.rules_path) if options.rules_path else None,
        "rules_sha256": next((j.rules_sha256 for j in jobs if j.rules_sha256), None),
        "overrides": list(options.overrides), "backend": options.backend,
        "population": options.population,
        "workers": options.workers, "address": options.address,
    }
    results_data = write_results(out_dir, settings=settings, spec=spec, groups=groups,
                                 aggregated=aggregated, plot_paths=plot_paths,
                                 wall_time=time.perf_counter() - started)
    return BenchOutcome(results_data, skipped,
                        [job.name for r in results for job in _runs_of(r.job)], failed)


def _runs_of(unit: RunJob | PopulationJob) -> tuple[RunJob, ...]:
    return unit.jobs if isinstance(unit, PopulationJob) else (unit,)


LOCK_FILE = ".bench.lock"


@contextlib.contextmanager
def _exclusive(out_dir: Path):
    """One bench per OUT at a time: two would train the same runs into the same dirs.
    A lock left by a killed bench (its pid is gone) is taken over."""
    lock = out_dir / LOCK_FILE
    for _ in range(2):
        try:
            handle = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            owner = _lock_owner(lock)
            if owner is not None and _alive(owner):
                raise UsageError(f"another bench (pid {owner}) is running in {out_dir}",
                                 hint="wait for it, or use another --out") from None
            lock.unlink(missing_ok=True)
            continue
        with os.fdopen(handle, "w") as stream:
            stream.write(str(os.getpid()))
        break
    else:
        raise UsageError(f"cannot lock {out_dir}", hint=f"remove {lock} if no bench runs")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _lock_owner(lock: Path) -> int | None:
    try:
        return int(lock.read_text().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _check_before_running(env_id: str, jobs: Sequence[RunJob]) -> None:
    """Fail on bad input once, before any worker starts, rather than once per run: an
    unknown env, rules with errors or that do not fit the env, a bad --set, a run dir
    of another bench."""
    env = make_env(env_id)
    try:
        rules = next((job.rules_path for job in jobs if job.rules_path), None)
        if rules is not None:
            load_file(Path(rules), spaces_of(env))
    finally:
        env.close()
    for job in jobs:
        check_identity(job)
        if job.algo != KNOWLEDGE:
            build_config(job)
