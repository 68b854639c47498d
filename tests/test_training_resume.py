"""A run stopped at any moment (even SIGKILL) and resumed writes the same metrics.jsonl
as a run that never stopped; a NaN loss stops training and keeps the last good
checkpoint."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kfdqn.config import apply_overrides, default_config
from kfdqn.errors import TrainingDiverged
from kfdqn.training.run import train

ROOT = Path(__file__).resolve().parents[1]
RULES = ROOT / "rules" / "cartpole.kfr"
SMALL = {"max_episode_steps": 40, "learning_starts": 64, "guided_episodes": 3,
         "knowledge_sync": 2, "checkpoint_every": 3}


def config_for(algo: str, episodes: int):
    config = apply_overrides(default_config("CartPole-v0", algo), SMALL)
    config.episodes = episodes
    return config


def log_of(run_dir: Path) -> list[dict]:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k != "wall_time"} for line in lines]


class Stop(Exception):
    pass


@pytest.mark.parametrize("algo", ["kfdqn", "reinforce"])
def test_stopped_then_resumed_equals_uninterrupted(algo, tmp_path, monkeypatch):
    rules = RULES if algo == "kfdqn" else None
    train(config_for(algo, 10), rules, tmp_path / "whole", progress=False)

    from kfdqn.training import progress

    original = progress.TrainingProgress.update

    def stop_after_episode_7(self, record):
        original(self, record)
        if record["episode"] == 7:  # the last checkpoint was after episode 5
            raise Stop

    monkeypatch.setattr(progress.TrainingProgress, "update", stop_after_episode_7)
    with pytest.raises(Stop):
        train(config_for(algo, 10), rules, tmp_path / "cut", progress=False)
    monkeypatch.setattr(progress.TrainingProgress, "update", original)
    with open(tmp_path / "cut" / "metrics.jsonl", "a") as handle:
        handle.write('{"episode": 8, "ret')  # a line torn by the kill
    assert (tmp_path / "cut" / "metrics.jsonl").read_text().count("\n") == 8

    train(config_for(algo, 10), None, tmp_path / "cut", resume=True, progress=False)
    assert log_of(tmp_path / "cut") == log_of(tmp_path / "whole")


def test_a_resume_that_trains_longer_keeps_the_first_runs_stage_1(tmp_path):
    # 8 episodes at guided_share 0.5: stage 1 is episodes 0-3. Resumed to 24 episodes,
    # the share alone would make it 12 episodes long and send episodes 8-11 back to it.
    capped = {"guided_episodes": 50, "guided_share": 0.5}
    train(apply_overrides(config_for("kfdqn", 8), capped), RULES, tmp_path / "run",
          progress=False)
    train(apply_overrides(config_for("kfdqn", 24), capped), None, tmp_path / "run",
          resume=True, progress=False)
    stages = [record["stage"] for record in log_of(tmp_path / "run")]
    assert stages == ["guided"] * 4 + ["hybrid"] * 20


_CHILD = """
import sys, torch
from pathlib import Path
from kfdqn.config import apply_overrides, default_config
from kfdqn.training.run import train
config = apply_overrides(default_config("CartPole-v0", "kfdqn"), {small})
config.episodes = {episodes}
train(config, Path({rules!r}), Path(sys.argv[1]), progress=False)
"""


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    episodes = 24
    run_dir = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = _CHILD.format(small=SMALL, episodes=episodes, rules=str(RULES))
    child = subprocess.Popen([sys.executable, "-c", code, str(run_dir)], env=env,
                             stderr=subprocess.DEVNULL)
    checkpoint = run_dir / "checkpoints" / "last.pt"
    deadline = time.monotonic() + 120
    try:
        # Kill once a checkpoint exists and more episodes have been logged since.
        while time.monotonic() < deadline and child.poll() is None:
            metrics = run_dir / "metrics.jsonl"
            if checkpoint.exists() and metrics.exists() and \
                    metrics.read_text().count("\n") % SMALL["checkpoint_every"] == 2:
                break
            time.sleep(0.01)
        assert child.poll() is None, "the child finished before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    logged = len(log_of(run_dir))
    assert 0 < logged < episodes

    train(config_for("kfdqn", episodes), None, run_dir, resume=True, progress=False)
    train(config_for("kfdqn", episodes), RULES, tmp_path / "whole", progress=False)
    assert log_of(run_dir) == log_of(tmp_path / "whole")


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    import torch

    from kfdqn.agents.dqn import DQNAgent
    from kfdqn.rundir.checkpoint import load_checkpoint

    original = DQNAgent.q_loss
    calls = {"n": 0}

    def poisoned(self, batch):
        calls["n"] += 1
        loss = original(self, batch)
        return loss * torch.nan if self.episode >= 7 else loss

    monkeypatch.setattr(DQNAgent, "q_loss", poisoned)
    with pytest.raises(TrainingDiverged) as caught:
        train(config_for("dqn", 12), None, tmp_path / "run", progress=False)
    message = caught.value.message
    assert "nan" in message and "episode 7" in message
    assert "last good checkpoint" in message and "after episode 5" in message
    assert caught.value.hint
    assert [r["episode"] for r in log_of(tmp_path / "run")] == list(range(7))
    assert load_checkpoint(tmp_path / "run" / "checkpoints")["episode"] == 6
