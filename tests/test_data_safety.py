"""Nothing a user wrote is lost (issue 17, item 7): backups are never overwritten,
--out never replaces the run's source, read-only files stay as they are, symlinks are
written through, and a checkpoint whose bytes changed is refused (its digest)."""

from __future__ import annotations

import io
import os
import shutil
import stat
from pathlib import Path

import pytest
import torch

from kfdqn.cli.app import main
from kfdqn.rundir.checkpoint import MAGIC, read_checkpoint_file

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--set", "max_episode_steps=20", "--set", "learning_starts=30", "--quiet"]
UNFORMATTED = (ROOT / "rules" / "cartpole.kfr").read_text().replace(
    "action move_left", "action    move_left", 1)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, Path]:
    """A tiny KFDQN run and the rule file (outside the repo) it started from."""
    root = tmp_path_factory.mktemp("safety")
    source = root / "mine.kfr"
    shutil.copy(ROOT / "rules" / "cartpole.kfr", source)
    run_dir = root / "run"
    assert main(["train", "--rules", str(source), "--episodes", "2", "--out", str(run_dir),
                 *FAST]) == 0
    return run_dir, source


def test_a_second_in_place_export_keeps_the_first_backup(run, tmp_path, capsys):
    run_dir, source = run
    original = source.read_bytes()
    try:
        assert main(["export", str(run_dir), "--in-place"]) == 0
        first = source.read_bytes()
        assert Path(f"{source}.bak").read_bytes() == original
        assert main(["export", str(run_dir), "--in-place"]) == 0
        assert Path(f"{source}.bak").read_bytes() == original  # still the original
        assert Path(f"{source}.bak.1").read_bytes() == first
        assert f"the previous file is in {source}.bak.1" in capsys.readouterr().err
    finally:
        source.write_bytes(original)
        for extra in source.parent.glob("mine.kfr.bak*"):
            extra.unlink()


def test_export_out_refuses_the_source_and_read_only_files(run, tmp_path, capsys):
    run_dir, source = run
    original = source.read_bytes()
    assert main(["export", str(run_dir), "--out", str(source)]) == 2
    assert "the rule file the run started from" in capsys.readouterr().err
    link = tmp_path / "link.kfr"
    link.symlink_to(source)
    assert main(["export", str(run_dir), "--out", str(link)]) == 2  # the same file
    assert source.read_bytes() == original and link.is_symlink()

    locked = tmp_path / "locked.kfr"
    locked.write_text("keep me\n")
    locked.chmod(0o444)
    assert main(["export", str(run_dir), "--out", str(locked)]) == 2
    assert f"{locked} is read-only" in capsys.readouterr().err
    assert locked.read_text() == "keep me\n"


def test_export_out_writes_through_a_symlink(run, tmp_path):
    run_dir, _ = run
    target = tmp_path / "real.kfr"
    target.write_text("old\n")
    link = tmp_path / "link.kfr"
    link.symlink_to(target)
    assert main(["export", str(run_dir), "--out", str(link)]) == 0
    assert link.is_symlink() and target.read_text().startswith("# CartPole")


def test_fmt_writes_through_symlinks_and_leaves_read_only_files(tmp_path, capsys):
    target = tmp_path / "real.kfr"
    target.write_text(UNFORMATTED)
    link = tmp_path / "link.kfr"
    link.symlink_to(target)
    assert main(["fmt", str(link)]) == 0
    assert link.is_symlink() and "action    move_left" not in target.read_text()

    locked = tmp_path / "locked.kfr"
    locked.write_text(UNFORMATTED)
    locked.chmod(0o444)
    other = tmp_path / "other.kfr"
    other.write_text(UNFORMATTED)
    assert main(["fmt", str(locked), str(other)]) == 2
    err = capsys.readouterr().err
    assert f"error: {locked} is read-only; not overwritten" in err
    assert locked.read_text() == UNFORMATTED
    assert stat.S_IMODE(locked.stat().st_mode) == 0o444
    assert "action    move_left" not in other.read_text()  # the others still formatted


def _tampered_copy(run_dir: Path, tmp_path: Path, change) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    checkpoint = copy / "checkpoints" / "last.pt"
    checkpoint.write_bytes(change(checkpoint.read_bytes()))
    return copy


def _resave_with_a_changed_value(data: bytes) -> bytes:
    """What a hand edit does: load, change one learned value, torch.save again."""
    payload = read_checkpoint_file_bytes(data)
    payload["agent"]["guide"]["theta"][0, 0] += 5.0
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return buffer.getvalue()


def read_checkpoint_file_bytes(data: bytes) -> dict:
    body = data[data.index(b"\n", len(MAGIC)) + 1:]
    return torch.load(io.BytesIO(body), weights_only=True)


def _flip_a_value_byte(data: bytes) -> bytes:
    at = len(data) - 200
    return data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1:]


def _with_a_matching_header(data: bytes) -> bytes:
    """A resaved payload behind a header whose digest does not match it."""
    return data[:data.index(b"\n", len(MAGIC)) + 1] + _resave_with_a_changed_value(data)


@pytest.mark.parametrize(("change", "expected"), [
    (_resave_with_a_changed_value, "has no digest"),
    (_flip_a_value_byte, "is damaged"),
    (_with_a_matching_header, "is damaged"),
    (lambda data: data[: len(data) // 2], "is damaged"),
    (lambda data: data[:30], "is truncated"),
    (lambda data: b"", "is empty (0 bytes)"),
])
def test_a_changed_checkpoint_is_refused_everywhere(run, tmp_path, capsys, change, expected):
    run_dir, _ = run
    copy = _tampered_copy(run_dir, tmp_path, change)
    for argv in (["eval", str(copy), "-n", "1"], ["export", str(copy)],
                 ["train", "--out", str(copy), "--resume", "--episodes", "3", "--quiet"]):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert f"checkpoint {copy / 'checkpoints' / 'last.pt'} {expected}" in err, err
        assert "Errno" not in err and "Traceback" not in err


def test_an_intact_checkpoint_loads(run):
    run_dir, _ = run
    payload = read_checkpoint_file(run_dir / "checkpoints" / "last.pt")
    assert payload["episode"] == 2
    assert os.path.getsize(run_dir / "checkpoints" / "last.pt") > len(MAGIC) + 72
