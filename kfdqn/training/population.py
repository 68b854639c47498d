"""`train_population(config, seeds, rules_path, out_dir)`: many seeds in one process.

Every seed is a normal run in its own directory, `OUT/seed-K/` (kfdqn.rundir's layout:
config.toml with `seed = K`, rules.kfr, metrics.jsonl, checkpoints/last.pt,
summary.json, learned.kfr), which `kfdqn eval`, `export`, `diff` and `distill` read as
they read a single run; `--resume` continues every seed from its own checkpoint.

The seeds step in lockstep: once per population step every seed still training takes
one env step in its own env, the learner (kfdqn.population) chooses all their actions
in one call and makes one batched update; a seed whose episode ends starts its next
one at the next step, and a seed that has played all its episodes leaves the
population (its rows are dropped, so the others do not carry it). Each seed keeps
its own RNGs, episode reset seeds (`episode_seed`, as a single run), ε schedule,
buffer and counters, so its numbers do not depend on the other seeds in the process.

A seed whose loss becomes NaN stops with its last good checkpoint kept, while the
others go on; the error names it at the end.
"""

from __future__ import annotations

import json
import math
import time
from contextlib import ExitStack, closing
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch

from kfdqn.atomic import atomic_write_text
from kfdqn.config import TrainConfig
from kfdqn.config.algorithms import needs_rules
from kfdqn.envs.lookup import make_env
from kfdqn.errors import TrainingDiverged, UsageError
from kfdqn.population import PopulationLearner, build_population
from kfdqn.rundir import (
    CHECKPOINT_DIR,
    LEARNED_NAME,
    LOCK_NAME,
    METRICS_NAME,
    RULES_NAME,
    SUMMARY_NAME,
    population_seeds,
    read_run_config,
    seed_run_dir,
)
from kfdqn.rundir.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from kfdqn.rundir.lock import run_dir_lock
from kfdqn.training.loop import episode_seed, success_of
from kfdqn.training.progress import TrainingProgress
from kfdqn.training.run import (
    RunDirExistsError,
    actions_unfavoured,
    check_rules_unchanged,
    checkpoint_payload,
    compile_rules,
    env_spaces,
    free_run_dir,
    load_rules,
    read_records,
    restore_env_random,
    run_summary,
    seeded_agent,
    start_run_dir,
    truncate_metrics,
    write_learned_rules,
    write_refused,
)


@dataclass
class SeedRun:
    """One seed's run: its directory, env, log and where it is."""

    config: TrainConfig
    run_dir: Path
    env: Any
    metrics_file: IO[str]
    episode: int
    env_steps: int
    wall_offset: float
    torch_rng: torch.Tensor
    rules_source: str | None
    rules_bytes: bytes
    obs: np.ndarray | None = None
    length: int = 0
    episode_return: float = 0.0
    last_checkpoint: int | None = None


@dataclass(frozen=True)
class SeedPlan:
    """One seed to train in a population: its config, its run directory, and whether it
    resumes there (from its checkpoint, with its saved config and rules) or starts."""

    config: TrainConfig
    run_dir: Path
    resume: bool = False
    rules_path: Path | None = None


def train_population(config: TrainConfig, seeds: list[int], rules_path: Path | None,
                     out_dir: Path, resume: bool = False, progress: bool = True
                     ) -> list[dict[str, Any]]:
    """Train `config` once per seed into `out_dir/seed-K`; return the summaries.

    `resume=True` continues each seed directory under `out_dir` from its checkpoint
    with its saved config (only `episodes` is taken from `config`)."""
    out_dir = Path(out_dir)
    if resume:
        seeds = population_seeds(out_dir)
    elif out_dir.exists() and not out_dir.is_dir():
        raise RunDirExistsError(f"{out_dir} already exists and is not a directory",
                                hint="pick another --out")
    plans = [SeedPlan(replace(config, seed=seed), seed_run_dir(out_dir, seed), resume,
                      rules_path) for seed in seeds]
    return train_runs(plans, progress, resume_hint=f"kfdqn train --out {out_dir} --resume")


def train_runs(plans: list[SeedPlan], progress: bool = True,
               resume_hint: str = "kfdqn train --out RUN_DIR --resume"
               ) -> list[dict[str, Any]]:
    """Train the plans' seeds as one population; return their summaries in plan order.
    The configs must be the same but for `seed` and `episodes` (one learner, one set of
    hyperparameters). Every run directory is locked for the whole run
    (kfdqn.rundir.lock). `kfdqn bench` calls this with its own run directories."""
    first = plans[0].config.to_dict()
    for plan in plans[1:]:
        other = plan.config.to_dict()
        differ = sorted(key for key in first if key not in ("seed", "episodes")
                        and first[key] != other[key])
        if differ:
            raise ValueError(f"a population's configs differ in {', '.join(differ)}")
    with ExitStack() as stack:
        for plan in plans:
            stack.enter_context(run_dir_lock(plan.run_dir))
        try:
            return _train_locked(plans, progress, stack)
        except OSError as error:
            raise write_refused(error, resume_hint) from error


def _train_locked(plans: list[SeedPlan], progress: bool, stack: ExitStack
                  ) -> list[dict[str, Any]]:
    all_runs: list[SeedRun] = []
    agents = []
    checkpoints: list[dict[str, Any] | None] = []
    tree = None
    for plan in plans:
        run_dir, resume = plan.run_dir, plan.resume
        if resume:
            seed_config = read_run_config(run_dir)
            seed_config.episodes = plan.config.episodes
            seed_rules = run_dir / RULES_NAME
            seed_rules_path: Path | None = seed_rules if seed_rules.is_file() else None
        else:
            if any(entry.name != LOCK_NAME for entry in run_dir.iterdir()):
                raise RunDirExistsError(f"{run_dir} already exists; refusing to overwrite it",
                                        hint="add --resume to continue that population, or "
                                             "pick another --out")
            seed_config = plan.config
            seed_rules_path = plan.rules_path
        seed_config.validate()
        torch.set_num_threads(1)
        env = stack.enter_context(closing(make_env(seed_config.env_id)))
        obs_dim, n_actions = env_spaces(env)
        knowledge, rules_bytes = None, b""
        if needs_rules(seed_config.algo):
            if seed_rules_path is None:
                raise UsageError("KFDQN needs a rule file" if not resume else
                                 f"{run_dir / RULES_NAME}: no such file; a KFDQN run resumes "
                                 "from the rules it was started with",
                                 hint="pass --rules FILE.kfr")
            if tree is None or resume:  # one check of the file the fresh seeds share
                tree = load_rules(seed_rules_path, env)
            rules_bytes = Path(seed_rules_path).read_bytes()
            knowledge = compile_rules(tree, n_actions, obs_dim, seed_config)
        agent = seeded_agent(seed_config, obs_dim, n_actions, knowledge, env)
        torch_rng = torch.get_rng_state()  # as a single run's checkpoint records it
        metrics_path = run_dir / METRICS_NAME
        payload = None
        start, steps, wall = 0, 0, 0.0
        rules_source = (str(Path(plan.rules_path).resolve())
                        if plan.rules_path and not resume else None)
        if resume:
            payload = load_checkpoint(run_dir / CHECKPOINT_DIR)
            check_rules_unchanged(payload, rules_bytes, run_dir / RULES_NAME)
            torch_rng = payload["torch_rng"]
            restore_env_random(env, payload)
            rules_source = payload.get("rules_source")
            start, steps = int(payload["episode"]), int(payload["env_steps"])
            wall = float(payload["wall_time"])
            truncate_metrics(metrics_path, start)
        else:
            start_run_dir(run_dir, seed_config, rules_bytes if knowledge is not None else None)
        metrics_file = stack.enter_context(open(metrics_path, "a", encoding="utf-8"))  # noqa: SIM115 - closed by the stack
        all_runs.append(SeedRun(seed_config, run_dir, env, metrics_file, start, steps, wall,
                                torch_rng, rules_source, rules_bytes,
                                last_checkpoint=start if resume else None))
        agents.append(agent)
        checkpoints.append(payload)

    learner = build_population(agents, all_runs[0].config)
    for row, payload in enumerate(checkpoints):
        if payload is not None:
            try:
                learner.load_seed(row, payload["agent"])
            except (KeyError, ValueError, RuntimeError) as error:
                first = str(error).splitlines()[0] if str(error) else type(error).__name__
                where = all_runs[row].run_dir / CHECKPOINT_DIR
                raise CheckpointError(f"the checkpoint in {where} does not fit this run: "
                                      f"{first}", hint="start a new run") from None
    # Seeds a resumed population had finished already: their summary is written again.
    summaries: dict[int, dict[str, Any]] = {}
    playing = []
    for row, run in enumerate(all_runs):
        if run.episode >= run.config.episodes:
            summaries[run.config.seed] = _finish(run, learner.seed_agent(row))
        else:
            playing.append(row)
    learner.keep_rows(playing)
    runs = [all_runs[row] for row in playing]

    failures = _run_lockstep(learner, runs, progress, summaries)
    if failures:
        raise TrainingDiverged(
            "; ".join(failures),
            hint="lower learning_rate (e.g. --set learning_rate=1e-4) or set max_grad_norm, "
                 "then start a new run; the other seeds finished")
    return [summaries[run.config.seed] for run in all_runs]


def _run_lockstep(learner: PopulationLearner, runs: list[SeedRun], progress: bool,
                  summaries: dict[int, dict[str, Any]]) -> list[str]:
    """Step every seed once per population step until each has played its episodes.
    Returns the failures (seeds whose loss became NaN)."""
    failures: list[str] = []
    total = sum(run.config.episodes for run in runs)
    completed = sum(run.episode for run in runs)
    first = runs[0].config if runs else None
    label = (f"{first.algo} {first.env_id} {len(runs)} seeds" if first else "population")
    started = time.perf_counter()
    fresh = [True] * len(runs)
    with TrainingProgress(total, completed, 0, progress and bool(runs), label) as bar:
        while runs:
            for row, run in enumerate(runs):
                if fresh[row]:
                    learner.begin_episode(row, run.episode)
                    obs, _ = run.env.reset(seed=episode_seed(run.config.seed, run.episode))
                    run.obs = np.array(obs, dtype=np.float32)
                    run.length, run.episode_return = 0, 0.0
                    fresh[row] = False
            obs_ND = np.stack([run.obs for run in runs])
            action_N = learner.act(obs_ND)
            n = len(runs)
            next_obs_ND = np.empty_like(obs_ND)
            reward_N = np.empty(n)
            terminated_N = np.zeros(n, dtype=bool)
            truncated_N = np.zeros(n, dtype=bool)
            infos = []
            for row, run in enumerate(runs):
                next_obs, reward, terminated, truncated, info = run.env.step(int(action_N[row]))
                next_obs_ND[row] = next_obs
                run.length += 1
                limit = run.config.max_episode_steps
                if limit and run.length >= limit:
                    truncated = True
                reward_N[row] = float(reward)
                terminated_N[row], truncated_N[row] = terminated, truncated
                run.episode_return += float(reward)
                infos.append(info)
            learner.observe(obs_ND, action_N, reward_N, next_obs_ND, terminated_N, truncated_N)
            keep: list[int] = []
            for row, run in enumerate(runs):
                run.obs = next_obs_ND[row].copy()
                if not (terminated_N[row] or truncated_N[row]):
                    keep.append(row)
                    continue
                finished, failure = _end_episode(learner, row, run, bool(terminated_N[row]),
                                                 bool(truncated_N[row]), infos[row], started)
                completed += 1
                bar.update({"episode": run.episode - 1, "return": run.episode_return,
                            "stage": "", "env_steps": sum(r.env_steps for r in runs)},
                           completed=completed)
                if failure is not None:
                    failures.append(failure)
                    completed += run.config.episodes - run.episode
                elif finished:
                    summaries[run.config.seed] = _finish(run, learner.seed_agent(row))
                else:
                    keep.append(row)
                    fresh[row] = True
            if len(keep) < len(runs):
                learner.keep_rows(keep)
                runs = [runs[row] for row in keep]
                fresh = [fresh[row] for row in keep]
    return failures


def _end_episode(learner: PopulationLearner, row: int, run: SeedRun, terminated: bool,
                 truncated: bool, info: dict, started: float) -> tuple[bool, str | None]:
    """Log the seed's finished episode and checkpoint it when due. Returns (whether
    the seed has played all its episodes, a failure message or None)."""
    config = run.config
    run.env_steps += run.length
    logged = learner.end_episode(row)
    for key in ("loss", "knowledge_loss"):
        value = logged[key]
        if value is not None and not math.isfinite(value):
            kept = (f"its last good checkpoint (after episode {run.last_checkpoint - 1}) is kept"
                    if run.last_checkpoint else "no checkpoint had been written yet")
            return False, (f"seed {config.seed}: the {key.replace('_', ' ')} became {value} "
                           f"in episode {run.episode}; {kept}")
    wall = run.wall_offset + time.perf_counter() - started
    record = {
        "episode": run.episode,
        "return": run.episode_return,
        "length": run.length,
        "success": success_of(config.env_id, terminated, truncated, info, run.episode_return),
        "stage": logged["stage"],
        "env_steps": run.env_steps,
        "loss": logged["loss"],
        "knowledge_loss": logged["knowledge_loss"],
        "m": logged["m"],
        "controller": logged.get("controller"),
        "wall_time": round(wall, 4),
    }
    run.metrics_file.write(json.dumps(record) + "\n")
    run.metrics_file.flush()
    run.episode += 1
    if run.episode % config.checkpoint_every == 0 or run.episode == config.episodes:
        _checkpoint(run, learner.seed_agent(row), wall)
    return run.episode >= config.episodes, None


def _checkpoint(run: SeedRun, agent, wall: float) -> None:
    """The seed's checkpoint, exactly as a single run writes it, and its learned.kfr."""
    uses_rules = needs_rules(run.config.algo)
    save_checkpoint(run.run_dir / CHECKPOINT_DIR, checkpoint_payload(
        run.episode, run.env_steps, wall, agent, run.torch_rng, run.env, run.rules_source,
        run.rules_bytes if uses_rules else None))
    run.last_checkpoint = run.episode
    if uses_rules:
        write_learned_rules(run.run_dir, agent, run.rules_bytes.decode("utf-8"))


def _finish(run: SeedRun, agent) -> dict[str, Any]:
    """The seed's learned.kfr and summary.json, as a single run ends."""
    run.metrics_file.flush()
    learned = unfavoured = None
    if needs_rules(run.config.algo):
        exported = write_learned_rules(run.run_dir, agent, run.rules_bytes.decode("utf-8"))
        learned, unfavoured = run.run_dir / LEARNED_NAME, actions_unfavoured(exported)
    summary = run_summary(run.config, run.run_dir, read_records(run.run_dir / METRICS_NAME),
                          learned, run.rules_source, unfavoured)
    atomic_write_text(run.run_dir / SUMMARY_NAME, json.dumps(summary, indent=2) + "\n")
    return summary


def default_population_dir(config: TrainConfig, seeds: list[int],
                           root: Path = Path("runs")) -> Path:
    """`runs/<algo>-<env>-seeds<first>-<last>-<n>` with the first free n."""
    return free_run_dir(root, config, f"seeds{seeds[0]}-{seeds[-1]}")


__all__ = ["SeedPlan", "default_population_dir", "train_population", "train_runs"]
