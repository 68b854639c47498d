"""Checkpoints: one file, written atomically, that holds everything a resumed run needs.

`checkpoints/last.pt` holds the agent's state (networks, target, both knowledge
modules, optimiser, replay buffer, counters, the agent's RNG), torch's RNG state, the
env's `np_random` state, the next episode index and the number of `metrics.jsonl`
lines that belong to it. It is written to a temporary file in the same directory and
moved into place with `os.replace`, so a run killed at any moment (even `kill -9`)
leaves either the old or the new checkpoint, never half of one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from kfdqn.atomic import atomic_open
from kfdqn.errors import KfdqnError

CHECKPOINT_NAME = "last.pt"
FORMAT_VERSION = 1


class CheckpointError(KfdqnError):
    """A run directory has no usable checkpoint."""


def save_checkpoint(directory: Path, payload: dict[str, Any]) -> Path:
    """Write `payload` as `directory/last.pt`, atomically; return the path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / CHECKPOINT_NAME
    with atomic_open(path) as handle:
        torch.save({"format": FORMAT_VERSION, **payload}, handle)
    return path


def load_checkpoint(directory: Path) -> dict[str, Any]:
    path = Path(directory) / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(
            f"no checkpoint in {directory}",
            hint="the run was stopped before its first checkpoint; start it again "
                 "without --resume in a new directory",
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # a foreign or damaged file
        raise CheckpointError(f"cannot read checkpoint {path}: {error}") from error
    if payload.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"{path} has checkpoint format {payload.get('format')!r}, "
                              f"this kfdqn reads format {FORMAT_VERSION}")
    return payload
