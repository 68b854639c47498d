"""Executing one `RunJob` inside a worker process (or a Ray task).

A run moves through three states, each marked by a file, which is what makes a bench
resumable:
- `OUT/jobs/<run>.json` — the job's identity, written first (outside the run dir,
  which `train()` wants empty for a fresh run);
- `OUT/runs/<run>/summary.json` — training finished (written by `train()`; for
  `knowledge` by us);
- `OUT/runs/<run>/test.json` — the test episodes on unseen seeds are done.
A rerun skips a run with both files, only tests a run with a summary, resumes an
unfinished one from its last checkpoint (`train(..., resume=True)`), and starts over
one that was killed before its first checkpoint.
"""

from __future__ import annotations

import functools
import json
import shutil
import time
from pathlib import Path
from typing import Any

import torch

from kfdqn.atomic import atomic_write_json, atomic_write_text
from kfdqn.bench.plan import KNOWLEDGE, PopulationJob, RunJob
from kfdqn.config import TrainConfig, default_config, merge_config, parse_set_options
from kfdqn.dsl import load_file
from kfdqn.dsl.binding import spaces_of
from kfdqn.envs.lookup import make_env
from kfdqn.errors import UsageError
from kfdqn.fuzzy import compile_knowledge
from kfdqn.fuzzy.play import play_episodes
from kfdqn.rundir import CHECKPOINT_DIR, METRICS_NAME, SUMMARY_NAME, TEST_NAME, is_run_dir
from kfdqn.training.evaluate import evaluate
from kfdqn.training.population import SeedPlan, train_runs
from kfdqn.training.run import train


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON atomically (creating the folder), so a killed process never leaves a
    half-written file that reads as finished."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, data)


def read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def run_state(job: RunJob) -> str:
    """"done" (trained and tested), "tested-missing" (trained), "partial" or "new"."""
    run_dir = Path(job.run_dir)
    if (run_dir / SUMMARY_NAME).exists():
        return "done" if (run_dir / TEST_NAME).exists() else "tested-missing"
    return "partial" if run_dir.exists() else "new"


def job_file(job: RunJob) -> Path:
    return job_file_of(Path(job.run_dir))


def job_file_of(run_dir: Path) -> Path:
    """Where the bench keeps the identity of the run in `run_dir` (OUT/runs/<run>)."""
    return run_dir.parent.parent / "jobs" / f"{run_dir.name}.json"


def check_identity(job: RunJob) -> None:
    """A run dir written by a different bench (other episodes, overrides, rules…) must
    not be mixed into this one's results."""
    path = job_file(job)
    if not path.exists():
        return
    stored = read_json(path)
    if stored != job.identity():
        changed = sorted(k for k in set(stored) | set(job.identity())
                         if stored.get(k) != job.identity().get(k))
        raise UsageError(
            f"{job.run_dir} holds a run of a different bench (differs in: "
            f"{', '.join(changed)})",
            hint=f"use another --out, or delete {job.run_dir} and {path} to redo that run",
        )


def build_config(job: RunJob) -> TrainConfig:
    """The run's TrainConfig, merged as `kfdqn train` merges it (kfdqn.config.merge_config):
    the env's defaults, then `--set`, then the bench's own seed, episodes and ablation
    (those always win; the bench has no config file)."""
    return merge_config(job.env_id, job.algo, {}, parse_set_options(list(job.overrides)),
                        job.episodes, job.seed, [job.ablation] if job.ablation else [])


def execute_job(job: RunJob | PopulationJob, train_fn=None, evaluate_fn=None,
                population_fn=None) -> dict[str, Any]:
    """Train (or resume) and test one run, or the runs of a population; returns a small
    outcome dict. Runs in a worker process with one torch thread, since the bench runs
    several jobs side by side. `train_fn` / `population_fn` / `evaluate_fn` default to
    the real `train`, `train_runs` and `evaluate`; only tests pass others (to exercise
    resuming without minutes of training)."""
    started = time.perf_counter()
    if isinstance(job, PopulationJob):
        _execute_population(job, population_fn, evaluate_fn)
        return {"name": job.name, "seconds": time.perf_counter() - started}
    check_identity(job)
    write_json_atomic(job_file(job), job.identity())
    run_dir = Path(job.run_dir)
    if job.algo == KNOWLEDGE:
        _execute_knowledge(job, run_dir)
    else:
        _execute_training(job, run_dir, train_fn, evaluate_fn)
    return {"name": job.name, "seconds": time.perf_counter() - started}


def _execute_population(unit: PopulationJob, population_fn, evaluate_fn) -> None:
    """Train the unfinished runs of `unit` as one population (each resumed from its
    checkpoint or started clean, as `_execute_training` does one), then test each."""
    if population_fn is None or evaluate_fn is None:
        _one_torch_thread()
    if population_fn is None:
        population_fn = functools.partial(train_runs, progress=False)
    if evaluate_fn is None:
        evaluate_fn = functools.partial(evaluate, allow_import=True)
    plans = []
    for job in unit.jobs:
        check_identity(job)
        write_json_atomic(job_file(job), job.identity())
        run_dir = Path(job.run_dir)
        if (run_dir / SUMMARY_NAME).exists():
            continue
        resume = _can_resume(run_dir)
        plans.append(SeedPlan(build_config(job), run_dir, resume,
                              Path(job.rules_path) if job.rules_path else None))
    if plans:
        population_fn(plans)
    for job in unit.jobs:
        _test(job, Path(job.run_dir), evaluate_fn)


def _can_resume(run_dir: Path) -> bool:
    """Whether the run in `run_dir` has a checkpoint to resume from; a run killed
    before its first checkpoint is removed (the run dir is ours, under OUT/runs/)."""
    checkpoints = run_dir / CHECKPOINT_DIR
    resume = is_run_dir(run_dir) and checkpoints.is_dir() and any(checkpoints.iterdir())
    if not resume and run_dir.exists():
        shutil.rmtree(run_dir)
    return resume


def _test(job: RunJob, run_dir: Path, evaluate_fn) -> None:
    if not (run_dir / TEST_NAME).exists():
        result = evaluate_fn(run_dir, job.test_episodes, job.test_seed)
        write_json_atomic(run_dir / TEST_NAME, {"seed": job.test_seed, "result": result})


def _one_torch_thread() -> None:
    torch.set_num_threads(1)


def _execute_training(job: RunJob, run_dir: Path, train_fn, evaluate_fn) -> None:
    if train_fn is None or evaluate_fn is None:
        _one_torch_thread()
    if train_fn is None:
        train_fn = train
    if evaluate_fn is None:
        # The run's env is the bench's own --env, typed by the user (the job identity
        # check keeps another bench's run dir out), so its code may be imported.
        evaluate_fn = functools.partial(evaluate, allow_import=True)

    if not (run_dir / SUMMARY_NAME).exists():
        config = build_config(job)
        rules = Path(job.rules_path) if job.rules_path else None
        resume = _can_resume(run_dir)
        train_fn(config, rules, run_dir, resume=resume, progress=False)
    _test(job, run_dir, evaluate_fn)


def _load_knowledge(job: RunJob):
    env = make_env(job.env_id)
    try:
        spaces = spaces_of(env)
    finally:
        env.close()
    tree = load_file(Path(job.rules_path), spaces)
    return compile_knowledge(tree, n_actions=spaces.n_actions,
                             obs_dim=int(spaces.obs_shape[0]))


# play_episodes resets episode i with seed + i, so consecutive seeds would replay each
# other's episodes shifted by one; each knowledge run gets its own block of seeds
# instead: training block seed·100,000 + i, test block test_seed·100,000 + i (test
# seeds are 10,000 + seed, so the blocks never meet while episodes < 100,000).
KNOWLEDGE_SEED_BLOCK = 100_000


def _execute_knowledge(job: RunJob, run_dir: Path) -> None:
    """The rules alone, acting greedily: the 'training' log is `episodes` episodes of
    play (nothing learns), the test is `test_episodes` more on the unseen seed."""
    _one_torch_thread()
    knowledge = None
    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / SUMMARY_NAME).exists():
        episodes = job.episodes or default_config(job.env_id).episodes
        knowledge = _load_knowledge(job)
        started = time.perf_counter()
        played = play_episodes(knowledge, job.env_id, episodes,
                               job.seed * KNOWLEDGE_SEED_BLOCK)
        seconds = time.perf_counter() - started
        records = _as_metrics_records(played, seconds)
        _write_lines_atomic(run_dir / METRICS_NAME, records)
        write_json_atomic(run_dir / SUMMARY_NAME, {
            "algo": KNOWLEDGE, "env_id": job.env_id, "seed": job.seed,
            "episodes": len(records), "wall_time": seconds,
            "env_steps": records[-1]["env_steps"] if records else 0,
        })
    if not (run_dir / TEST_NAME).exists():
        knowledge = knowledge or _load_knowledge(job)
        played = play_episodes(knowledge, job.env_id, job.test_episodes,
                               job.test_seed * KNOWLEDGE_SEED_BLOCK)
        write_json_atomic(run_dir / TEST_NAME, {
            "seed": job.test_seed * KNOWLEDGE_SEED_BLOCK, "result": {"episodes": played}})


def _as_metrics_records(played: list[dict], seconds: float) -> list[dict]:
    """play_episodes' dicts in metrics.jsonl's shape (plus each episode's reset `seed`).
    Per-episode wall time is not measured (the episodes run in one call); the last
    episode carries the total so that throughput is right, the others have null."""
    records, steps = [], 0
    for index, episode in enumerate(played):
        steps += int(episode["length"])
        records.append({
            "episode": index, "return": float(episode["return"]),
            "length": int(episode["length"]), "success": episode.get("success"),
            "stage": "knowledge", "env_steps": steps, "loss": None,
            "knowledge_loss": None, "m": None,
            "wall_time": seconds if index == len(played) - 1 else None,
            "seed": episode.get("seed"),
        })
    return records


def _write_lines_atomic(path: Path, records: list[dict]) -> None:
    atomic_write_text(path, "".join(json.dumps(record) + "\n" for record in records))
