"""Hostile input ends in a message and exit 1 or 2, never a traceback (issue 17, item 5):
out-of-range seeds, an --out that cannot be written, a full disk, an observation beyond
float32, /dev/zero as a rule file, a damaged metrics.jsonl on --resume."""

from __future__ import annotations

import contextlib
import errno
import pathlib
from pathlib import Path

import pytest

from kfdqn.cli.app import main

ROOT = Path(__file__).resolve().parents[1]
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
FAST = ["--set", "max_episode_steps=20", "--set", "learning_starts=30", "--quiet"]
DQN = ["--algo", "dqn", "--env", "CartPole-v0", *FAST]
HUGE = str(2**70)


def _clean(err: str) -> None:
    assert "Traceback" not in err and err.strip(), err


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "run"
    assert main(["train", *DQN, "--episodes", "2", "--out", str(run)]) == 0
    return run


@pytest.mark.parametrize("seed", ["-1", HUGE])
def test_out_of_range_seeds_are_refused_by_every_command(seed, tiny_run, tmp_path, capsys):
    for argv in (["train", *DQN, "--episodes", "1", "--out", str(tmp_path / "r"), "--seed", seed],
                 ["play", "--rules", str(CARTPOLE), "-n", "1", "--seed", seed],
                 ["eval", str(tiny_run), "-n", "1", "--seed", seed]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        _clean(err)
        assert "--seed" in err
    for key in ("seed", "eval_seed"):
        assert main(["train", *DQN, "--episodes", "1", "--out", str(tmp_path / "r"),
                     "--set", f"{key}={seed}"]) == 1
        err = capsys.readouterr().err
        assert f"{key} must be an integer from 0 to 4294967295" in err
    assert not (tmp_path / "r").exists()


def test_an_edited_eval_seed_is_refused_by_eval(tiny_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "edited"
    shutil.copytree(tiny_run, run)
    config = run / "config.toml"
    config.write_text(config.read_text().replace("eval_seed = 1", "eval_seed = -1"))
    assert main(["eval", str(run), "-n", "1"]) == 2
    err = capsys.readouterr().err
    _clean(err)
    assert "test seed -1" in err and "eval_seed" in err


def test_an_out_that_cannot_be_created_is_a_message(tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["train", *DQN, "--episodes", "1", "--out", str(blocker / "run")]) == 2
    err = capsys.readouterr().err
    _clean(err)
    assert f"{blocker / 'run'}" in err and "a file stands in its path" in err

    # A read-only folder (simulated: the tests may run as root, who may write anywhere).
    locked = tmp_path / "read-only"
    locked.mkdir()
    real_mkdir = pathlib.Path.mkdir

    def refuse(self, *args, **kwargs):
        if str(self).startswith(str(locked)):
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "mkdir", refuse)
    assert main(["train", *DQN, "--episodes", "1", "--out", str(locked / "run")]) == 2
    err = capsys.readouterr().err
    _clean(err)
    assert f"cannot create run directory {locked / 'run'}: Permission denied" in err
    assert main(["bench", "--env", "CartPole-v0", "--algos", "dqn", "--seeds", "1",
                 "--out", str(locked / "bench"), "--quiet"]) == 1
    err = capsys.readouterr().err
    _clean(err)
    assert f"{locked / 'bench'}: Permission denied" in err


@contextlib.contextmanager
def _full_disk(path, mode="wb", **_):
    with open("/dev/full", mode) as handle:
        yield handle


def test_a_full_disk_stops_training_with_a_message(tmp_path, capsys, monkeypatch):
    import kfdqn.rundir.checkpoint as checkpoint

    monkeypatch.setattr(checkpoint, "atomic_open", _full_disk)
    assert main(["train", *DQN, "--episodes", "2", "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    _clean(err)
    assert "cannot write checkpoint" in err and "No space left on device" in err
    assert "--resume" in err

    def torch_enforce_fail(*args, **kwargs):
        # What torch's own writer raised on the full disk.
        raise RuntimeError("[enforce fail at inline_container.cc:603] . unexpected pos "
                           "4544 vs 4432: PytorchStreamWriter failed writing file data/0: "
                           "file write failed")

    monkeypatch.setattr(checkpoint.torch, "save", torch_enforce_fail)
    assert main(["train", *DQN, "--episodes", "2", "--out", str(tmp_path / "r2")]) == 1
    err = capsys.readouterr().err
    _clean(err)
    assert "cannot write checkpoint" in err and "disk full" in err


def test_an_observation_beyond_float32_is_refused(capsys):
    assert main(["explain", "--rules", str(CARTPOLE), "--obs=1e300,0,0,0"]) == 1
    err = capsys.readouterr().err
    _clean(err)
    assert "--obs value 0 is 1e300, beyond float32's range" in err


def test_lint_refuses_devices_and_oversized_files_without_reading_them(tmp_path, capsys):
    assert main(["lint", "/dev/zero"]) == 2
    assert "/dev/zero is a character device, not a rule file" in capsys.readouterr().err
    big = tmp_path / "big.kfr"
    with open(big, "wb") as handle:
        handle.truncate(65 * 1024 * 1024)  # sparse: costs no disk
    assert main(["lint", str(big)]) == 2
    assert "is larger than 64 MiB" in capsys.readouterr().err


def test_a_damaged_metrics_line_is_found_on_resume_before_training(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", *DQN, "--episodes", "3", "--set", "checkpoint_every=1",
                 "--out", str(run)]) == 0
    metrics = run / "metrics.jsonl"
    lines = metrics.read_text().splitlines(keepends=True)
    lines[1] = lines[1][:10] + "\n"
    metrics.write_text("".join(lines))
    before = metrics.read_bytes()
    capsys.readouterr()
    assert main(["train", "--out", str(run), "--resume", "--episodes", "6", "--quiet"]) == 1
    err = capsys.readouterr().err
    _clean(err)
    assert f"{metrics}:2: damaged" in err
    assert metrics.read_bytes() == before  # nothing trained, nothing cut
