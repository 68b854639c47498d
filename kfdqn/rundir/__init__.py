"""The run directory: what one training run writes, and where.

    RUN_DIR/
      config.toml        the resolved config (kfdqn.config), read back by --resume and eval
      rules.kfr          the exact bytes of the rule file trained on (runs with rules)
      metrics.jsonl      one JSON record per training episode
      checkpoints/last.pt  everything a resumed run needs (kfdqn.rundir.checkpoint)
      summary.json       the finished run's figures
      learned.kfr        the rule file with the learned values (runs with rules)
      tensorboard/       with --tensorboard
      test.json          a bench run's test episodes (kfdqn bench only)
      .kfdqn.lock        held while a process trains here (kfdqn.rundir.lock)

A population (`kfdqn train --seeds`) is a directory of such run directories, one per
seed: `OUT/seed-K/` (`seed_run_dir`).

This room is the one place that knows the layout: training writes it, `kfdqn eval`,
`kfdqn export`, the Python API and the bench read it through these names.
`kfdqn.rundir.checkpoint` reads and writes the checkpoint file, `kfdqn.rundir.lock` locks
the directory, `kfdqn.rundir.knowledge` rebuilds a run's learned rules module.
"""

from __future__ import annotations

from pathlib import Path

from kfdqn.config import TrainConfig, load_config_file
from kfdqn.errors import UsageError

CONFIG_NAME = "config.toml"
RULES_NAME = "rules.kfr"
METRICS_NAME = "metrics.jsonl"
SUMMARY_NAME = "summary.json"
LEARNED_NAME = "learned.kfr"
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_NAME = "last.pt"
TENSORBOARD_DIR = "tensorboard"
TEST_NAME = "test.json"
LOCK_NAME = ".kfdqn.lock"


def is_run_dir(run_dir: Path) -> bool:
    """Whether `run_dir` holds a run (its config.toml is what every reader needs)."""
    return (Path(run_dir) / CONFIG_NAME).is_file()


def require_run_dir(run_dir: Path, hint: str | None = None) -> Path:
    """`run_dir` as a Path, or a UsageError saying it holds no run."""
    run_dir = Path(run_dir)
    if not is_run_dir(run_dir):
        raise UsageError(f"{run_dir} is not a run directory (no {CONFIG_NAME})", hint=hint)
    return run_dir


def read_run_config(run_dir: Path, hint: str | None = None) -> TrainConfig:
    """The config the run in `run_dir` trained with (its config.toml, over the
    dataclass defaults: the file holds every key); a UsageError when it holds no run."""
    return load_config_file(require_run_dir(run_dir, hint) / CONFIG_NAME, base=TrainConfig())


def checkpoint_file(run_dir: Path) -> Path:
    """`RUN_DIR/checkpoints/last.pt`."""
    return Path(run_dir) / CHECKPOINT_DIR / CHECKPOINT_NAME


def seed_run_dir(population_dir: Path, seed: int) -> Path:
    """`OUT/seed-K`: the run directory of seed K of a population (`kfdqn train --seeds`)."""
    return Path(population_dir) / f"seed-{seed}"


def population_seeds(population_dir: Path) -> list[int]:
    """The seeds of the population in `population_dir` (its `seed-K` run directories),
    in order; a UsageError when it holds none."""
    population_dir = Path(population_dir)
    seeds = sorted(int(path.name[len("seed-"):]) for path in population_dir.glob("seed-*")
                   if path.name[len("seed-"):].isdigit() and is_run_dir(path))
    if not seeds:
        raise UsageError(f"{population_dir} holds no population (no seed-K/{CONFIG_NAME})",
                         hint="pass the --out directory of the `kfdqn train --seeds` run")
    return seeds


def is_population_dir(path: Path) -> bool:
    """Whether `path` holds seed-K run directories (`kfdqn train --seeds`)."""
    path = Path(path)
    return path.is_dir() and any(is_run_dir(child) for child in path.glob("seed-*"))
