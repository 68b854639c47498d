"""`kfdqn train --tensorboard`: per-episode scalars in RUN_DIR/tensorboard that agree with
metrics.jsonl and with the trained knowledge."""

from __future__ import annotations

import builtins
import json
from pathlib import Path

import numpy as np
import pytest

import kfdqn
from kfdqn.cli.app import main

ROOT = Path(__file__).resolve().parents[1]
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
FAST = ["--set", "max_episode_steps=40", "--set", "learning_starts=40", "--quiet"]


def _scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir / "tensorboard"), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)]
            for tag in events.Tags()["scalars"]}


def test_tensorboard_logs_every_episode_and_the_rules(tmp_path, capsys):
    pytest.importorskip("tensorboard", reason="the tensorboard extra is not installed")
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "4", "--seed", "2",
                 "--out", str(out), "--tensorboard", *FAST]) == 0
    capsys.readouterr()
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    scalars = _scalars(out)

    assert scalars["episode/return"] == [(r["episode"], r["return"]) for r in records]
    assert [v for _, v in scalars["episode/length"]] == [r["length"] for r in records]
    losses = [(r["episode"], r["loss"]) for r in records if r["loss"] is not None]
    assert losses and [(s, pytest.approx(v)) for s, v in losses] == scalars["loss/q"]
    assert {"kfdqn/h1", "kfdqn/h2"} <= set(scalars)

    policy = kfdqn.load(out)
    knowledge = policy.knowledge
    for k, label in enumerate(knowledge.rule_labels):
        for a, action in enumerate(knowledge.action_names):
            step, value = scalars[f"consequent/{label}/{action}"][-1]
            assert step == 3 and value == pytest.approx(float(knowledge.theta[a, k]))
    # firing/<rule> of the last episode: the mean firing over that episode's observations.
    buffer = policy.agent.buffer
    assert buffer.size == 0  # eval loads no buffer; read the training one from the checkpoint
    from kfdqn.rundir.checkpoint import read_checkpoint_file

    state = read_checkpoint_file(out / "checkpoints" / "last.pt")["agent"]["buffer"]
    last = records[-1]["length"]
    obs = state["arrays"]["obs"][state["size"] - last: state["size"]]
    mean_firing = knowledge.firing(obs).mean(dim=0)
    for k, label in enumerate(knowledge.rule_labels):
        step, value = scalars[f"firing/{label}"][-1]
        assert step == 3 and value == pytest.approx(float(mean_firing[k]), rel=1e-5)
    assert np.isfinite([v for tag in scalars for _, v in scalars[tag]]).all()


def test_without_tensorboard_the_run_is_refused_before_anything_is_written(
        tmp_path, capsys, monkeypatch):
    real_import = builtins.__import__

    def no_tensorboard(name, *args, **kwargs):
        if name == "tensorboard" or name.startswith("tensorboard."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_tensorboard)
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "2", "--out", str(out),
                 "--tensorboard", *FAST]) == 1
    err = capsys.readouterr().err
    assert "--tensorboard needs the tensorboard package" in err and "kfdqn[tensorboard]" in err
    assert not out.exists()



def test_a_resumed_run_logs_each_episode_once(tmp_path, capsys, monkeypatch):
    """Killed after episode 3 with the last checkpoint after episode 2: the resumed run
    replays episode 3, and the log keeps only the replayed one (purge_step)."""
    pytest.importorskip("tensorboard", reason="the tensorboard extra is not installed")
    from kfdqn.training import tensorboard as board

    out = tmp_path / "run"
    real_episode = board.TensorBoardLog.episode

    def killed_after_episode_3(self, record):
        real_episode(self, record)
        if record["episode"] == 3:
            self.writer.flush()
            raise KeyboardInterrupt

    monkeypatch.setattr(board.TensorBoardLog, "episode", killed_after_episode_3)
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "6", "--out", str(out),
                 "--set", "checkpoint_every=2", "--tensorboard", *FAST]) == 130
    monkeypatch.setattr(board.TensorBoardLog, "episode", real_episode)
    assert main(["train", "--out", str(out), "--resume", "--tensorboard", "--quiet"]) == 0
    capsys.readouterr()
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(records) == 6
    assert _scalars(out)["episode/return"] == [(r["episode"], r["return"]) for r in records]


def test_a_big_rule_base_gets_histograms_instead_of_a_chart_per_rule(tmp_path, capsys,
                                                                     monkeypatch):
    pytest.importorskip("tensorboard", reason="the tensorboard extra is not installed")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from kfdqn.training import tensorboard as board

    monkeypatch.setattr(board, "MAX_RULE_SCALARS", 8)  # the shipped CartPole file has 16
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "2", "--out", str(out),
                 "--tensorboard", *FAST]) == 0
    capsys.readouterr()
    events = EventAccumulator(str(out / "tensorboard"), size_guidance={"histograms": 0})
    events.Reload()
    assert set(events.Tags()["histograms"]) == {"firing", "consequents"}
    assert [e.step for e in events.Histograms("consequents")] == [0, 1]
    assert events.Histograms("consequents")[-1].histogram_value.num == 32  # 2 actions x 16
    assert not [t for t in events.Tags()["scalars"] if t.startswith(("firing/", "consequent/"))]
