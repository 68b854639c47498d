"""Read what a training run learned: the guiding knowledge module in a checkpoint,
rebuilt on the exact rule text the run used (`RUN_DIR/rules.kfr`). `kfdqn export`
hands it, with that text, to kfdqn.export (text + knowledge → text)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kfdqn.config.algorithms import needs_rules
from kfdqn.dsl import loads
from kfdqn.dsl.source import strip_bom
from kfdqn.errors import KfdqnError, UnreadableFileError
from kfdqn.fuzzy import compile_knowledge
from kfdqn.rundir import (
    CHECKPOINT_NAME,
    RULES_NAME,
    SUMMARY_NAME,
    checkpoint_file,
    read_run_config,
)
from kfdqn.rundir.checkpoint import read_checkpoint_file

if TYPE_CHECKING:
    from kfdqn.fuzzy.module import FuzzyKnowledge


@dataclass
class RunKnowledge:
    run_dir: Path
    rules_path: Path
    """`RUN_DIR/rules.kfr`: the exact text the run trained on."""
    rules_text: str
    """Its text (BOM kept, line ends as written)."""
    knowledge: FuzzyKnowledge
    """The guiding module with the checkpoint's learned values."""
    checkpoint: Path
    episode: int | None
    """How many episodes the checkpoint had finished."""
    source_path: Path | None
    """The rule file the run was started from, when the run recorded it."""


def read_text_exact(path: Path) -> str:
    """A file's text with its BOM and line ends exactly as stored."""
    try:
        return Path(path).read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise UnreadableFileError(f"{path}: no such file", "check the path") from None
    except IsADirectoryError:
        raise UnreadableFileError(f"{path} is a directory, not a file") from None
    except UnicodeDecodeError as error:
        raise UnreadableFileError(f"{path} is not UTF-8 text (byte {error.start})") from None
    except OSError as error:
        raise UnreadableFileError(f"cannot read {path}: {error.strerror or error}") from None


def _load_payload(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise UnreadableFileError(
            f"no checkpoint at {path}",
            hint="the run writes checkpoints/last.pt after its first checkpoint_every episodes",
        )
    return read_checkpoint_file(path)  # its digest checked (kfdqn.rundir.checkpoint)


def recorded_source(run_dir: Path, payload: dict[str, Any]) -> Path | None:
    """The rule file a run was started from, as the run recorded it: `rules_source` in
    the checkpoint (there mid-run), else `rules_path` in summary.json."""
    source = payload.get("rules_source")
    summary = run_dir / SUMMARY_NAME
    if not source and summary.is_file():
        try:
            source = json.loads(summary.read_text(encoding="utf-8")).get("rules_path")
        except (ValueError, OSError, AttributeError):
            source = None
    return Path(str(source)) if source else None


def load_run_knowledge(run_dir: Path, checkpoint: Path | None = None) -> RunKnowledge:
    """The guiding knowledge of the run in `run_dir`, from `checkpoint` (a checkpoint
    file or a directory holding `last.pt`; default `RUN_DIR/checkpoints/last.pt`)."""
    run_dir = Path(run_dir)
    config = read_run_config(run_dir, hint="pass the directory `kfdqn train` printed")
    if not needs_rules(config.algo):
        raise KfdqnError(f"{run_dir} trained {config.algo}, which has no knowledge to export",
                         hint="export a run trained with --algo kfdqn")
    rules_path = run_dir / RULES_NAME
    rules_text = read_text_exact(rules_path)

    if checkpoint is None:
        checkpoint = checkpoint_file(run_dir)
    elif Path(checkpoint).is_dir():
        checkpoint = Path(checkpoint) / CHECKPOINT_NAME
    checkpoint = Path(checkpoint)
    payload = _load_payload(checkpoint)
    agent = payload.get("agent")
    guide = agent.get("guide") if isinstance(agent, dict) else None
    if guide is None or "theta" not in guide:
        raise KfdqnError(f"{checkpoint} holds no guiding knowledge module",
                         hint="export a checkpoint of a kfdqn run")

    tree = loads(strip_bom(rules_text), str(rules_path))
    knowledge = compile_knowledge(tree, n_actions=int(guide["theta"].shape[0]),
                                  learn_memberships=config.learn_memberships)
    try:
        knowledge.load_state_dict(guide)
    except RuntimeError as error:
        raise KfdqnError(f"{checkpoint} does not fit the rules in {rules_path}: "
                         f"{str(error).splitlines()[0]}",
                         hint="the run directory was edited; export from a checkpoint "
                              "of this run") from None
    episode = payload.get("episode")
    return RunKnowledge(run_dir, rules_path, rules_text, knowledge, checkpoint,
                        int(episode) if episode is not None else None,
                        recorded_source(run_dir, payload))
