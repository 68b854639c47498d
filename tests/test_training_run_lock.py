"""One process per run directory (issue 17, item 2): a second `train` on the same
`--out`, or a second `--resume`, exits 2 naming the holder's pid instead of both
writing into the directory."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from kfdqn.cli.app import main

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--algo", "dqn", "--env", "CartPole-v0", "--set", "max_episode_steps=20",
        "--set", "learning_starts=30", "--quiet"]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _count_lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


def test_a_second_resume_while_one_runs_exits_2_naming_the_holder(tmp_path, capsys):
    run = tmp_path / "run"
    # No checkpoint but the last: the killed resume below leaves episode 2's.
    assert main(["train", *FAST, "--episodes", "2", "--set", "checkpoint_every=100000",
                 "--out", str(run)]) == 0
    metrics = run / "metrics.jsonl"
    child = subprocess.Popen(
        [sys.executable, "-c", "from kfdqn.cli.app import run; run()", "train", "--out",
         str(run), "--resume", "--episodes", "100000", "--quiet"],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while _count_lines(metrics) < 4 and child.poll() is None:
            assert time.monotonic() < deadline, "the first resume never got going"
            time.sleep(0.05)
        assert child.poll() is None
        capsys.readouterr()
        assert main(["train", "--out", str(run), "--resume", "--episodes", "5"]) == 2
        err = capsys.readouterr().err
        assert f"pid {child.pid}" in err and str(run) in err and "Traceback" not in err
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    # The kill -9 left the lock file but no lock: the run resumes normally.
    assert main(["train", "--out", str(run), "--resume", "--episodes", "8", "--quiet"]) == 0
    assert _count_lines(metrics) == 8
    assert not (run / ".kfdqn.lock").exists()


_HOLD = """
import sys
from pathlib import Path
from kfdqn.rundir.lock import run_dir_lock
with run_dir_lock(Path(sys.argv[1])):
    print("locked", flush=True)
    sys.stdin.read()
"""


def test_a_fresh_train_on_a_directory_in_use_exits_2_and_writes_nothing(tmp_path, capsys):
    run = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(run)], env=ENV,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(["train", *FAST, "--episodes", "2", "--out", str(run)]) == 2
        err = capsys.readouterr().err
        assert f"another kfdqn process (pid {holder.pid})" in err
        assert sorted(p.name for p in run.iterdir()) == [".kfdqn.lock"]
    finally:
        holder.communicate("")
    assert holder.returncode == 0
    assert not run.exists()  # the holder created it, wrote nothing, removed it


def test_a_run_that_stops_on_bad_input_leaves_no_directory(tmp_path, capsys):
    out = tmp_path / "a" / "b" / "run"
    assert main(["train", "--rules", str(ROOT / "rules" / "mountaincar.kfr"), "--env",
                 "CartPole-v0", "--episodes", "2", "--quiet", "--out", str(out)]) == 1
    assert "mountaincar.kfr:" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
