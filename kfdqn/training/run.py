"""`train(config, rules_path, out_dir)`: one training run into one run directory.

The run directory's layout is kfdqn.rundir's: `config.toml` (the resolved config),
`rules.kfr` (the exact bytes of the rule file used, KFDQN only), `metrics.jsonl`,
`checkpoints/last.pt`, `summary.json`, and `learned.kfr` (KFDQN; see
`write_learned_rules`).

Everything that can be wrong with the input is checked before the first episode: the
env is built (unknown ids get close names), its spaces must be Discrete actions and a
flat Box observation, the rules are checked against those spaces, the config is
validated. The function is importable and safe to call from a worker process (it sets
torch to one thread and keeps no global state besides torch's RNG).
"""

from __future__ import annotations

import hashlib
import json
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from kfdqn.agents import build_agent
from kfdqn.atomic import atomic_write_bytes, atomic_write_text
from kfdqn.config import TrainConfig, dumps_toml
from kfdqn.config.algorithms import needs_rules
from kfdqn.dsl import load_file
from kfdqn.dsl.binding import spaces_of
from kfdqn.envs.lookup import make_env
from kfdqn.errors import ConfigError, KfdqnError, UsageError
from kfdqn.export import ExportResult, diff_trees, export_text
from kfdqn.fuzzy import compile_knowledge
from kfdqn.rundir import (
    CHECKPOINT_DIR,
    CHECKPOINT_NAME,
    CONFIG_NAME,
    LEARNED_NAME,
    LOCK_NAME,
    METRICS_NAME,
    RULES_NAME,
    SUMMARY_NAME,
    read_run_config,
)
from kfdqn.rundir.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from kfdqn.rundir.lock import run_dir_lock
from kfdqn.training.loop import DivergedAt, run_episodes
from kfdqn.training.progress import TrainingProgress
from kfdqn.training.tensorboard import TensorBoardLog, require_tensorboard


class RunDirExistsError(UsageError):
    """The output directory already holds a run and --resume was not given."""


def env_spaces(env) -> tuple[int, int]:
    """(obs_dim, n_actions) of an env with a Discrete action space and a 1-D Box
    observation; anything else is a ConfigError."""
    action_space, obs_space = env.action_space, env.observation_space
    if not isinstance(action_space, gymnasium.spaces.Discrete):
        raise ConfigError(
            f"env {env.spec.id if env.spec else env!r} has a {type(action_space).__name__} "
            "action space; kfdqn trains on Discrete actions only",
            hint="pick an env with discrete actions (e.g. CartPole-v1, MountainCar-v0)")
    if not isinstance(obs_space, gymnasium.spaces.Box) or len(obs_space.shape) != 1:
        raise ConfigError(
            f"env observation space {obs_space} is not a flat Box",
            hint="wrap the env so that it returns a 1-D float vector")
    return int(obs_space.shape[0]), int(action_space.n)


def obs_bounds(env) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the env's observation space."""
    return (np.asarray(env.observation_space.low, dtype=np.float32),
            np.asarray(env.observation_space.high, dtype=np.float32))


def load_rules(rules_path: Path, env):
    """Check the rule file against the env's spaces (raises DiagnosticsError with the
    diagnostics before any training) and compile it."""
    return load_file(Path(rules_path), spaces_of(env))


def compile_rules(tree, n_actions: int, obs_dim: int, config: TrainConfig):
    return compile_knowledge(tree, n_actions=n_actions, obs_dim=obs_dim,
                             learn_memberships=config.learn_memberships)


def write_learned_rules(run_dir: Path, agent, rules_text: str) -> ExportResult:
    """Write the guiding knowledge's learned values into the run's rule text, saved as
    `learned.kfr` (comments and layout kept: `kfdqn.export.export_text`). Returns the
    `ExportResult`, whose two parsed trees say what changed."""
    result = export_text(rules_text, agent.guide, RULES_NAME)
    atomic_write_text(Path(run_dir) / LEARNED_NAME, result.text)
    return result


def actions_unfavoured(exported: ExportResult) -> list[str]:
    """The actions some written rule preferred that no learned rule prefers any more:
    the signature of the knowledge update drifting towards one action."""
    return diff_trees(exported.source_tree, exported.tree).actions_unfavoured


def truncate_metrics(path: Path, keep_lines: int) -> None:
    """Keep the first `keep_lines` complete lines of metrics.jsonl (those the checkpoint
    knows about); later ones, and a torn last line, belong to lost work. Each kept line
    must be a JSON record: a damaged one is refused now, before training, rather than
    when the summary reads the log at the end of the run."""
    data = path.read_bytes() if path.exists() else b""
    lines = data.split(b"\n")
    complete = lines[:-1]  # the piece after the last newline is torn or empty
    if len(complete) < keep_lines:
        raise KfdqnError(f"{path} holds {len(complete)} episodes but the checkpoint "
                         f"expects {keep_lines}", hint="the run directory was edited")
    for number, line in enumerate(complete[:keep_lines], start=1):
        try:
            record = json.loads(line)
        except ValueError as error:  # JSONDecodeError and UnicodeDecodeError
            raise KfdqnError(f"{path}:{number}: damaged, not a JSON record ({error})",
                             hint="the run directory was edited; restore the line or "
                                  "start a new run") from None
        if not isinstance(record, dict) or "return" not in record:
            raise KfdqnError(f"{path}:{number}: damaged, not an episode record",
                             hint="the run directory was edited; restore the line or "
                                  "start a new run")
    kept = b"".join(line + b"\n" for line in complete[:keep_lines])
    atomic_write_bytes(path, kept)


def seeded_agent(config: TrainConfig, obs_dim: int, n_actions: int, knowledge, env):
    """The run's agent, built from its seed alone: torch's global RNG seeded with it for
    the network init (left in that state, which the checkpoint records), the agent's
    own numpy RNG from (seed, 1)."""
    torch.manual_seed(config.seed)
    agent_rng = np.random.default_rng(np.random.SeedSequence([config.seed, 1]))
    return build_agent(config, obs_dim, n_actions, agent_rng, knowledge, obs_bounds(env))


def check_rules_unchanged(payload: dict[str, Any], rules_bytes: bytes, run_rules: Path
                          ) -> None:
    """Refuse to resume when the run's rules.kfr is not the text the checkpoint was
    trained on. Said before the state is loaded: edited rules may load without error
    (same shapes) and silently train other knowledge than the checkpoint's."""
    recorded = payload.get("rules_sha256")
    if recorded is not None and recorded != sha256_hex(rules_bytes):
        raise CheckpointError(
            f"{run_rules} has changed since the checkpoint was written; a run "
            "resumes only with the rules it trained on",
            hint=f"put those rules back in {run_rules}; to train edited rules, start "
                 "a new run (`kfdqn train --rules FILE --out NEW_DIR`)")


def restore_env_random(env, payload: dict[str, Any]) -> None:
    """Put the env's `np_random` back where the checkpoint left it."""
    env_random = getattr(env.unwrapped, "np_random", None)
    if env_random is not None and payload.get("env_np_random") is not None:
        env_random.bit_generator.state = payload["env_np_random"]


def checkpoint_payload(next_episode: int, env_steps: int, wall: float, agent, torch_rng,
                       env, rules_source: str | None, rules_bytes: bytes | None
                       ) -> dict[str, Any]:
    """What `checkpoints/last.pt` holds (kfdqn.rundir.checkpoint); `rules_bytes` is None
    for a run without rules."""
    env_random = getattr(env.unwrapped, "np_random", None)
    return {
        "episode": next_episode,
        "env_steps": env_steps,
        "wall_time": wall,
        "agent": agent.state_dict(),
        "torch_rng": torch_rng,
        "env_np_random": env_random.bit_generator.state if env_random is not None else None,
        "rules_source": rules_source,
        # What `check_rules_unchanged` compares the run's rules.kfr against.
        "rules_sha256": sha256_hex(rules_bytes) if rules_bytes is not None else None,
    }


def start_run_dir(out_dir: Path, config: TrainConfig, rules_bytes: bytes | None) -> None:
    """A fresh run directory's files: checkpoints/, config.toml, rules.kfr (runs with
    rules) and an empty metrics.jsonl."""
    (out_dir / CHECKPOINT_DIR).mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / CONFIG_NAME, dumps_toml(config))
    if rules_bytes is not None:
        atomic_write_bytes(out_dir / RULES_NAME, rules_bytes)
    atomic_write_bytes(out_dir / METRICS_NAME, b"")


def run_summary(config: TrainConfig, run_dir: Path, records: list[dict[str, Any]],
             learned: Path | None, rules_source: str | None,
             actions_unfavoured: list[str] | None) -> dict[str, Any]:
    returns = np.array([r["return"] for r in records], dtype=np.float64)
    successes = [r["success"] for r in records if r["success"] is not None]
    wall = records[-1]["wall_time"] if records else 0.0
    steps = records[-1]["env_steps"] if records else 0
    return {
        "run_dir": str(run_dir),
        "algo": config.algo,
        "env_id": config.env_id,
        "seed": config.seed,
        "ablations": list(config.ablations),
        "episodes": len(records),
        "env_steps": steps,
        "wall_time": wall,
        "steps_per_second": steps / wall if wall > 0 else None,
        "total_return": float(returns.sum()) if len(returns) else 0.0,
        "mean_return": float(returns.mean()) if len(returns) else None,
        "mean_return_last_100": float(returns[-100:].mean()) if len(returns) else None,
        "success_rate": (sum(successes) / len(successes)) if successes else None,
        "checkpoint": f"{CHECKPOINT_DIR}/{CHECKPOINT_NAME}",
        "learned_rules": learned.name if learned else None,
        "actions_unfavoured": actions_unfavoured,
        "rules_path": rules_source,
    }


def read_records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def train(config: TrainConfig, rules_path: Path | None, out_dir: Path, resume: bool = False,
          progress: bool = True, tensorboard: bool = False) -> dict[str, Any]:
    """Train `config.algo` on `config.env_id` into `out_dir`; return the summary.

    `resume=True` continues the run in `out_dir` from its last checkpoint with the
    config saved there (only `episodes` is taken from `config`, so a run can be
    extended), and `metrics.jsonl` is cut back to the checkpoint's episode first: the
    result is the same file an uninterrupted run writes.

    The run directory is locked for the whole run (kfdqn.rundir.lock): a second
    process on the same directory stops at once with RunDirLockedError (exit 2) naming
    the holder's pid, instead of both writing into it.

    `tensorboard=True` also logs every episode to RUN_DIR/tensorboard
    (kfdqn.training.tensorboard); a missing tensorboard package is refused before
    anything is written."""
    if tensorboard:
        require_tensorboard()

    out_dir = Path(out_dir)
    if resume and not (out_dir / CONFIG_NAME).is_file():
        raise UsageError(f"{out_dir} is not a run directory (no {CONFIG_NAME})",
                         hint="pass the --out directory of the run to resume")
    if not resume and out_dir.exists() and not out_dir.is_dir():
        raise RunDirExistsError(f"{out_dir} already exists and is not a directory",
                                hint="pick another --out")
    with run_dir_lock(out_dir):
        try:
            return _train_locked(config, rules_path, out_dir, resume, progress, tensorboard)
        except OSError as error:
            raise write_refused(error, f"kfdqn train --out {out_dir} --resume",
                                f" in {out_dir}") from error


def write_refused(error: OSError, resume_command: str, where: str = "") -> KfdqnError:
    """The error for a write the disk or file system refused (full, read-only) during
    training: a message, not a traceback; the checkpoints written so far are whole
    (atomic writes), so the run carries on with `resume_command`."""
    what = f"{error.filename}: " if error.filename else ""
    return KfdqnError(f"training stopped: cannot write{where}: {what}"
                      f"{error.strerror or error}",
                      hint="free some space or fix the permissions, then continue "
                           f"with `{resume_command}`")


def _train_locked(config: TrainConfig, rules_path: Path | None, out_dir: Path, resume: bool,
                  progress: bool, tensorboard: bool = False) -> dict[str, Any]:
    run_rules = out_dir / RULES_NAME
    if resume:
        saved = read_run_config(out_dir)
        saved.episodes = config.episodes
        config = saved
        rules_path = run_rules if run_rules.is_file() else None
        rules_source = None
    else:
        rules_source = str(Path(rules_path).resolve()) if rules_path is not None else None
        if any(entry.name != LOCK_NAME for entry in out_dir.iterdir()):
            raise RunDirExistsError(
                f"{out_dir} already exists; refusing to overwrite it",
                hint="add --resume to continue that run, or pick another --out")
    config.validate()
    uses_rules = needs_rules(config.algo)  # KFDQN: keeps rules.kfr, writes learned.kfr
    torch.set_num_threads(1)

    env = make_env(config.env_id)
    try:
        obs_dim, n_actions = env_spaces(env)
        knowledge = tree = None
        rules_bytes = b""
        if uses_rules:
            if rules_path is None and resume:
                # The run keeps the exact rule text it trained on; without it the
                # checkpoint's knowledge has no file to be checked against or exported to.
                raise UsageError(f"{run_rules}: no such file; a KFDQN run resumes from the "
                                 "rules it was started with",
                                 hint=f"put the run's rule file back as {run_rules}")
            if rules_path is None:
                raise UsageError("KFDQN needs a rule file", hint="pass --rules FILE.kfr")
            tree = load_rules(rules_path, env)
            rules_bytes = Path(rules_path).read_bytes()
            knowledge = compile_rules(tree, n_actions, obs_dim, config)

        agent = seeded_agent(config, obs_dim, n_actions, knowledge, env)

        checkpoints = out_dir / CHECKPOINT_DIR
        metrics_path = out_dir / METRICS_NAME
        start_episode, env_steps, wall_offset = 0, 0, 0.0
        if resume:
            payload = load_checkpoint(checkpoints)
            check_rules_unchanged(payload, rules_bytes, run_rules)
            try:
                agent.load_state_dict(payload["agent"])
            except (KeyError, ValueError, RuntimeError) as error:
                first = str(error).splitlines()[0] if str(error) else type(error).__name__
                raise CheckpointError(
                    f"the checkpoint in {checkpoints} does not fit this run: {first}",
                    hint=f"was {out_dir / CONFIG_NAME} (or {run_rules}) edited since it was "
                         "written? Put it back, or start a new run") from None
            torch.set_rng_state(payload["torch_rng"])
            restore_env_random(env, payload)
            rules_source = payload.get("rules_source")
            start_episode = int(payload["episode"])
            env_steps = int(payload["env_steps"])
            wall_offset = float(payload["wall_time"])
            truncate_metrics(metrics_path, start_episode)
        else:
            start_run_dir(out_dir, config, rules_bytes if uses_rules else None)

        last_checkpoint = {"episode": start_episode if resume else None}

        def checkpoint(next_episode: int, steps: int, wall: float) -> None:
            save_checkpoint(checkpoints, checkpoint_payload(
                next_episode, steps, wall, agent, torch.get_rng_state(), env, rules_source,
                rules_bytes if uses_rules else None))
            last_checkpoint["episode"] = next_episode
            if uses_rules:
                # Export hook (kfdqn.export): learned.kfr follows every checkpoint, so a
                # run stopped at any point leaves the rules as of its last checkpoint.
                write_learned_rules(out_dir, agent, rules_bytes.decode("utf-8"))

        label = f"{config.algo} {config.env_id} seed {config.seed}"
        with open(metrics_path, "a", encoding="utf-8") as metrics_file, TrainingProgress(
                config.episodes, start_episode, env_steps, progress, label) as bar, \
                _tensorboard_log(tensorboard, out_dir, agent, start_episode) as board:
            def on_episode(record: dict[str, Any]) -> None:
                bar.update(record)
                if board is not None:
                    board.episode(record)

            try:
                run_episodes(env, agent, config, start_episode, metrics_file, env_steps,
                             wall_offset, on_episode=on_episode, on_checkpoint=checkpoint)
            except DivergedAt as diverged:
                kept = last_checkpoint["episode"]
                where = (f"the last good checkpoint ({out_dir / CHECKPOINT_DIR / CHECKPOINT_NAME},"
                         f" after episode {kept - 1}) is kept" if kept
                         else "no checkpoint had been written yet")
                raise DivergedAt(
                    f"{diverged.message}; training stopped, {where}",
                    diverged.episode,
                    hint="lower learning_rate (e.g. --set learning_rate=1e-4) or set "
                         "max_grad_norm, then start a new run",
                ) from None
    finally:
        env.close()

    learned = unfavoured = None
    if uses_rules:
        # "utf-8", not "utf-8-sig": the exporter keeps a BOM as `kfdqn export` does.
        exported = write_learned_rules(out_dir, agent, rules_bytes.decode("utf-8"))
        learned, unfavoured = out_dir / LEARNED_NAME, actions_unfavoured(exported)
    summary = run_summary(config, out_dir, read_records(metrics_path), learned, rules_source,
                       unfavoured)
    atomic_write_text(out_dir / SUMMARY_NAME, json.dumps(summary, indent=2) + "\n")
    return summary


def _tensorboard_log(enabled: bool, out_dir: Path, agent, start_episode: int):
    """The run's TensorBoard log, or a context that yields None when it is off."""
    if not enabled:
        return nullcontext(None)
    return TensorBoardLog(out_dir, agent, start_episode)


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def default_run_dir(config: TrainConfig, root: Path = Path("runs")) -> Path:
    """`runs/<algo>-<env>-s<seed>-<n>` with the first free n."""
    return free_run_dir(root, config, f"s{config.seed}")


def free_run_dir(root: Path, config: TrainConfig, tag: str) -> Path:
    """`root/<algo>-<env>-<tag>-<n>` with the first n that names no existing path."""
    safe_env = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in config.env_id)
    base = f"{config.algo}-{safe_env}-{tag}"
    n = 1
    while (root / f"{base}-{n}").exists():
        n += 1
    return root / f"{base}-{n}"


__all__ = ["train", "default_run_dir", "env_spaces", "RunDirExistsError"]
