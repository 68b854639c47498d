"""The config of a new run, from what `kfdqn train` or `kfdqn.train` was given.

Which algorithm and env a run is for is decided here once for both: the algorithm is
the one named (else `--set algo`, else the config file's, else the registry's default);
the env is the one named (else `--set env_id`, else the config file's `env_id`, else the
rule file's `for ENV` header). An env named by a file may not be code unless the user
allows it (kfdqn.envs.trust). The values are then merged in the one order
(kfdqn.config.merge_config: defaults, file, `--set`, flags).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kfdqn.config import TrainConfig, merge_config
from kfdqn.config.algorithms import ALGORITHMS, DEFAULT_ALGORITHM, needs_rules
from kfdqn.envs.trust import check_file_env
from kfdqn.errors import UsageError
from kfdqn.fuzzy.loading import rule_file_env


@dataclass(frozen=True)
class Spelling:
    """How the caller names the env and the rules in a hint: `--env ID` on the command
    line, `env='CartPole-v1'` in Python."""

    env: str
    rules: str


def resolve_config(rules: Path | None, env: str | None, algo: str | None,
                   file_values: Mapping[str, Any], config_file: Path | None,
                   overrides: Mapping[str, Any], episodes: int | None, seed: int | None,
                   allow_import: bool, spelling: Spelling) -> TrainConfig:
    """The validated config of a new run. `file_values` are the config file's keys;
    `config_file` is that file (None when the values are the caller's own words, as a
    mapping given to `kfdqn.train`, which may then name any env)."""
    chosen = algo or overrides.get("algo") or file_values.get("algo") or DEFAULT_ALGORITHM
    if chosen not in ALGORITHMS:
        raise UsageError(f"unknown algorithm {chosen!r}", hint="one of " + ", ".join(ALGORITHMS))
    env_id = env or overrides.get("env_id")
    if env_id is None and file_values.get("env_id") is not None:
        env_id = (check_file_env(str(file_values["env_id"]), str(config_file), allow_import)
                  if config_file is not None else file_values["env_id"])
    if env_id is None and rules is not None:
        # Checks the whole file first; train() checks it against the env's spaces.
        env_id = rule_file_env(rules, allow_import)[0]
    if env_id is None:
        raise UsageError("no env given", hint=f"pass {spelling.env}, or name it in the rule "
                                              "file's header (`knowledge NAME for ENV`)")
    if needs_rules(chosen) and rules is None:
        raise UsageError(f"{chosen} needs a rule file", hint=f"pass {spelling.rules}")
    return merge_config(str(env_id), str(chosen), dict(file_values), dict(overrides),
                        episodes, seed)
