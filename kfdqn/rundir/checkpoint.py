"""Checkpoints: one file, written atomically, that holds everything a resumed run needs.

`checkpoints/last.pt` holds the agent's state (networks, target, both knowledge
modules, optimiser, replay buffer, counters, the agent's RNG), torch's RNG state, the
env's `np_random` state, the next episode index and the number of `metrics.jsonl`
lines that belong to it. It is written to a temporary file in the same directory and
moved into place with `os.replace`, so a run killed at any moment (even `kill -9`)
leaves either the old or the new checkpoint, never half of one.

The file is a two-line header and the `torch.save` bytes:

    kfdqn-checkpoint 2
    sha256 <64 hex digits of the bytes that follow>
    <torch.save of the payload>

and the digest is checked before torch reads anything, so a damaged, truncated or
hand-edited checkpoint (a value changed and saved again with torch.save) is refused
with a message instead of loading silently. The digest guards integrity, not
authenticity: whoever can write the file can also write a matching digest.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import Any

import torch

from kfdqn.atomic import atomic_open
from kfdqn.errors import KfdqnError
from kfdqn.rundir import CHECKPOINT_NAME

FORMAT_VERSION = 2
MAGIC = b"kfdqn-checkpoint 2\n"
_DIGEST_PREFIX = b"sha256 "
_HEADER_LEN = len(MAGIC) + len(_DIGEST_PREFIX) + 64 + 1


class CheckpointError(KfdqnError):
    """A run directory has no usable checkpoint."""


class CheckpointWriteError(CheckpointError):
    """The checkpoint could not be written (disk full, no permission)."""


_WRITE_HINT = ("the previous checkpoint is kept (writes are atomic); free some space, then "
               "continue with `kfdqn train --out RUN_DIR --resume`")


def checkpoint_bytes(payload: dict[str, Any]) -> bytes:
    """The file's bytes for `payload`: header with the digest, then torch's bytes."""
    buffer = io.BytesIO()
    torch.save({"format": FORMAT_VERSION, **payload}, buffer)
    body = buffer.getvalue()
    digest = hashlib.sha256(body).hexdigest().encode("ascii")
    return MAGIC + _DIGEST_PREFIX + digest + b"\n" + body


def save_checkpoint(directory: Path, payload: dict[str, Any]) -> Path:
    """Write `payload` as `directory/last.pt`, atomically; return the path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / CHECKPOINT_NAME
    try:
        data = checkpoint_bytes(payload)
        with atomic_open(path) as handle:
            handle.write(data)
    except OSError as error:
        raise CheckpointWriteError(f"cannot write checkpoint {path}: "
                                   f"{error.strerror or error}", hint=_WRITE_HINT) from error
    except RuntimeError as error:
        # torch's own writer reports a failed write (a full disk) as a RuntimeError,
        # "[enforce fail at inline_container.cc:…] … file write failed".
        if "write" not in str(error):
            raise
        raise CheckpointWriteError(
            f"cannot write checkpoint {path}: torch could not write it (is the disk full?)",
            hint=_WRITE_HINT) from error
    return path


def read_checkpoint_file(path: Path) -> dict[str, Any]:
    """The payload of the checkpoint file `path`, its digest checked first. Raises
    CheckpointError, with a message that says what is wrong, for a missing, empty,
    truncated, foreign or edited file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"no checkpoint at {path}") from None
    except OSError as error:
        raise CheckpointError(f"cannot read checkpoint {path}: "
                              f"{error.strerror or error}") from None
    rewrite = "start a new run, or copy the checkpoint back from where it came from"
    if not data:
        raise CheckpointError(f"checkpoint {path} is empty (0 bytes)", hint=rewrite)
    if not data.startswith(MAGIC):
        if data.startswith(b"PK"):  # a bare torch.save zip: an old kfdqn, or an edit
            raise CheckpointError(
                f"checkpoint {path} has no digest: written by a kfdqn before checkpoints "
                "carried one, or rewritten by hand with torch.save; not loaded unchecked",
                hint=rewrite)
        raise CheckpointError(f"{path} is not a kfdqn checkpoint", hint=rewrite)
    header, body = data[:_HEADER_LEN], data[_HEADER_LEN:]
    recorded = header[len(MAGIC):]
    if len(header) < _HEADER_LEN or not (recorded.startswith(_DIGEST_PREFIX)
                                         and recorded.endswith(b"\n")):
        raise CheckpointError(f"checkpoint {path} is truncated (its header is cut)",
                              hint=rewrite)
    expected = recorded[len(_DIGEST_PREFIX):-1].decode("ascii", "replace")
    if hashlib.sha256(body).hexdigest() != expected:
        raise CheckpointError(
            f"checkpoint {path} is damaged: its {len(body):,} bytes do not match the "
            "digest it was written with (truncated, corrupted or edited)", hint=rewrite)
    try:
        payload = torch.load(io.BytesIO(body), map_location="cpu", weights_only=True)
    except Exception as error:  # a matching digest over bytes torch cannot read
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise CheckpointError(f"cannot read checkpoint {path}: {first}") from error
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"{path} has checkpoint format "
                              f"{payload.get('format') if isinstance(payload, dict) else None!r},"
                              f" this kfdqn reads format {FORMAT_VERSION}")
    return payload


def load_checkpoint(directory: Path) -> dict[str, Any]:
    path = Path(directory) / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(
            f"no checkpoint in {directory}",
            hint="the run was stopped before its first checkpoint; start it again "
                 "without --resume in a new directory",
        )
    return read_checkpoint_file(path)
