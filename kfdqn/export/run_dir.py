"""Read what a training run learned: the guiding knowledge module in a checkpoint,
rebuilt on the exact rule text the run used (`RUN_DIR/rules.kfr`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kfdqn.errors import KfdqnError, UnreadableFileError, UsageError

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
    from kfdqn.training.checkpoint import read_checkpoint_file

    if not path.is_file():
        raise UnreadableFileError(
            f"no checkpoint at {path}",
            hint="the run writes checkpoints/last.pt after its first checkpoint_every episodes",
        )
    return read_checkpoint_file(path)  # its digest checked (kfdqn.training.checkpoint)


def recorded_source(run_dir: Path, payload: dict[str, Any]) -> Path | None:
    """The rule file a run was started from, as the run recorded it: `rules_source` in
    the checkpoint (there mid-run), else `rules_path` in summary.json."""
    import json

    source = payload.get("rules_source")
    summary = run_dir / "summary.json"
    if not source and summary.is_file():
        try:
            source = json.loads(summary.read_text(encoding="utf-8")).get("rules_path")
        except (ValueError, OSError, AttributeError):
            source = None
    return Path(str(source)) if source else None


def load_run_knowledge(run_dir: Path, checkpoint: Path | None = None) -> RunKnowledge:
    """The guiding knowledge of the run in `run_dir`, from `checkpoint` (a checkpoint
    file or a directory holding `last.pt`; default `RUN_DIR/checkpoints/last.pt`)."""
    from kfdqn.config import TrainConfig, load_config_file
    from kfdqn.dsl import loads
    from kfdqn.dsl.source import strip_bom
    from kfdqn.fuzzy import compile_knowledge
    from kfdqn.training.checkpoint import CHECKPOINT_NAME
    from kfdqn.training.run import CHECKPOINT_DIR, CONFIG_NAME, RULES_NAME

    run_dir = Path(run_dir)
    if not (run_dir / CONFIG_NAME).is_file():
        raise UsageError(f"{run_dir} is not a run directory (no {CONFIG_NAME})",
                         hint="pass the directory `kfdqn train` printed")
    config = load_config_file(run_dir / CONFIG_NAME, base=TrainConfig())
    if config.algo != "kfdqn":
        raise KfdqnError(f"{run_dir} trained {config.algo}, which has no knowledge to export",
                         hint="export a run trained with --algo kfdqn")
    rules_path = run_dir / RULES_NAME
    rules_text = read_text_exact(rules_path)

    if checkpoint is None:
        checkpoint = run_dir / CHECKPOINT_DIR / CHECKPOINT_NAME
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
