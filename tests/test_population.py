"""`kfdqn train --seeds`: many seeds in one process, each a normal run.

What a user relies on: a seed's numbers do not depend on which other seeds share the
process; a population stopped at any moment (even SIGKILL) and resumed writes, for
every seed, the metrics.jsonl of a population that never stopped; every seed's run
directory works with eval / export / a single-run --resume; every algorithm runs this
way; bad --seeds input is refused with a message.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from kfdqn.config import apply_overrides, default_config, parse_seeds
from kfdqn.errors import TrainingDiverged, UsageError
from kfdqn.population import SeparateAgents, StackedDQN, StackedKFDQN
from kfdqn.population.stacked import RowAdam, RowParameters
from kfdqn.training.population import train_population
from kfdqn.training.run import train

ROOT = Path(__file__).resolve().parents[1]
RULES = ROOT / "rules" / "cartpole.kfr"
# Short episodes and early learning, so that a few episodes reach the hybrid stage,
# the knowledge syncs, the target updates and episodes of different lengths (seeds
# finish at different steps and leave the population).
SMALL = {"max_episode_steps": 40, "learning_starts": 64, "guided_episodes": 3,
         "knowledge_sync": 2, "checkpoint_every": 3, "target_update_interval": 5}


def config_for(algo: str, episodes: int, **extra):
    config = apply_overrides(default_config("CartPole-v0", algo), {**SMALL, **extra})
    config.episodes = episodes
    return config


def log_of(run_dir: Path) -> list[dict]:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k != "wall_time"} for line in lines]


def rules_for(algo: str) -> Path | None:
    return RULES if algo == "kfdqn" else None


@pytest.mark.parametrize("algo", ["kfdqn", "dqn", "double-dqn", "dueling-dqn"])
def test_a_seed_learns_the_same_whatever_company_it_keeps(algo, tmp_path):
    config = config_for(algo, 9)
    train_population(config, [3], rules_for(algo), tmp_path / "alone", progress=False)
    train_population(config, [1, 3, 8], rules_for(algo), tmp_path / "three", progress=False)
    alone = log_of(tmp_path / "alone" / "seed-3")
    assert alone == log_of(tmp_path / "three" / "seed-3")
    assert any(record["loss"] is not None for record in alone)  # it did learn
    assert log_of(tmp_path / "three" / "seed-1") != alone  # and seeds differ


def test_the_batched_learners_are_used_where_they_exist(tmp_path):
    from kfdqn.population import build_population
    from kfdqn.training import population as module

    built = []
    original = module.build_population

    def spy(agents, config):
        learner = original(agents, config)
        built.append(type(learner))
        return learner

    module.build_population = spy
    try:
        for algo in ("kfdqn", "dqn", "reinforce"):
            train_population(config_for(algo, 2), [0, 1], rules_for(algo), tmp_path / algo,
                             progress=False)
    finally:
        module.build_population = original
    assert built == [StackedKFDQN, StackedDQN, SeparateAgents]
    assert build_population is original


@pytest.mark.parametrize("algo", ["reinforce", "actor-critic"])
def test_every_algorithm_trains_as_a_population(algo, tmp_path):
    summaries = train_population(config_for(algo, 4), [0, 2], None, tmp_path / "pop",
                                 progress=False)
    assert [s["seed"] for s in summaries] == [0, 2]
    train(config_for(algo, 4).__class__(**{**config_for(algo, 4).to_dict(), "seed": 2}),
          None, tmp_path / "single", progress=False)
    # Side by side, such a seed is exactly its single run.
    assert log_of(tmp_path / "pop" / "seed-2") == log_of(tmp_path / "single")


class Stop(Exception):
    pass


def test_stopped_then_resumed_equals_uninterrupted(tmp_path, monkeypatch):
    seeds = [0, 1, 2]
    train_population(config_for("kfdqn", 10), seeds, RULES, tmp_path / "whole", progress=False)

    from kfdqn.training import progress

    original = progress.TrainingProgress.update

    def stop_after_20_episodes(self, record, completed=None):
        original(self, record, completed)
        if completed == 20:  # the seeds stand at different episodes and checkpoints
            raise Stop

    monkeypatch.setattr(progress.TrainingProgress, "update", stop_after_20_episodes)
    with pytest.raises(Stop):
        train_population(config_for("kfdqn", 10), seeds, RULES, tmp_path / "cut",
                         progress=False)
    monkeypatch.setattr(progress.TrainingProgress, "update", original)
    logged = [len(log_of(tmp_path / "cut" / f"seed-{seed}")) for seed in seeds]
    assert sum(logged) == 20 and len(set(logged)) > 1 or min(logged) % 3

    train_population(config_for("kfdqn", 10), [], None, tmp_path / "cut", resume=True,
                     progress=False)
    for seed in seeds:
        assert log_of(tmp_path / "cut" / f"seed-{seed}") == \
            log_of(tmp_path / "whole" / f"seed-{seed}")


_CHILD = """
import sys
from pathlib import Path
from kfdqn.config import apply_overrides, default_config
from kfdqn.training.population import train_population
config = apply_overrides(default_config("CartPole-v0", "kfdqn"), {small})
config.episodes = {episodes}
train_population(config, [0, 1], Path({rules!r}), Path(sys.argv[1]), progress=False)
"""


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    episodes = 18
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = _CHILD.format(small=SMALL, episodes=episodes, rules=str(RULES))
    child = subprocess.Popen([sys.executable, "-c", code, str(out)], env=env,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        # Kill once both seeds have a checkpoint and logged episodes after it.
        while time.monotonic() < deadline and child.poll() is None:
            counts = [(out / f"seed-{seed}" / "metrics.jsonl") for seed in (0, 1)]
            ready = all((out / f"seed-{seed}" / "checkpoints" / "last.pt").exists()
                        for seed in (0, 1))
            if ready and all(path.exists() and path.read_text().count("\n") % 3 == 1
                             for path in counts):
                break
            time.sleep(0.005)
        assert child.poll() is None, "the child finished before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL

    config = config_for("kfdqn", episodes)
    train_population(config, [], None, out, resume=True, progress=False)
    train_population(config, [0, 1], RULES, tmp_path / "whole", progress=False)
    for seed in (0, 1):
        assert log_of(out / f"seed-{seed}") == log_of(tmp_path / "whole" / f"seed-{seed}")


def test_a_seed_directory_is_a_normal_run(tmp_path, capsys):
    from kfdqn.api import load
    from kfdqn.cli.app import main

    train_population(config_for("kfdqn", 6), [0, 1], RULES, tmp_path / "pop", progress=False)
    run_dir = tmp_path / "pop" / "seed-1"
    for name in ("config.toml", "rules.kfr", "metrics.jsonl", "summary.json", "learned.kfr",
                 "checkpoints/last.pt"):
        assert (run_dir / name).is_file(), name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["seed"] == 1 and summary["episodes"] == 6
    assert load(run_dir).predict(np.zeros(4, dtype=np.float32)) in (0, 1)
    capsys.readouterr()
    assert main(["export", str(run_dir)]) == 0
    assert "THEN move_left IS large @" in capsys.readouterr().out
    # …and a single run can carry on from it.
    longer = train(config_for("kfdqn", 8), None, run_dir, resume=True, progress=False)
    assert longer["episodes"] == 8 and len(log_of(run_dir)) == 8


def test_a_nan_loss_stops_only_its_seed(tmp_path, monkeypatch):
    original = StackedDQN.losses

    def poisoned(self, views, batch):
        losses = original(self, views, batch)
        seeds = torch.tensor([agent.config.seed for agent in self.agents])
        late = torch.tensor([agent.episode >= 5 for agent in self.agents])
        # NaN for seed 1 only (a factor, so that no NaN reaches the other rows' gradient)
        factor = torch.where((seeds == 1) & late, torch.tensor(torch.nan), torch.tensor(1.0))
        losses["q"] = losses["q"] * factor
        return losses

    monkeypatch.setattr(StackedDQN, "losses", poisoned)
    with pytest.raises(TrainingDiverged) as caught:
        train_population(config_for("dqn", 8), [0, 1], None, tmp_path / "pop", progress=False)
    assert "seed 1" in caught.value.message and "episode 5" in caught.value.message
    assert len(log_of(tmp_path / "pop" / "seed-1")) == 5
    assert len(log_of(tmp_path / "pop" / "seed-0")) == 8  # the other seed finished


def test_row_adam_steps_only_the_rows_asked_and_matches_torch_adam():
    torch.manual_seed(0)
    values = [{"w": torch.randn(3, 5), "b": torch.randn(3)} for _ in range(4)]
    table = RowParameters(values, requires_grad=False)
    adam = RowAdam(4, table.width, [(0, table.width, 1e-2)])
    grads = torch.randn(4, table.width)
    before = table.table_NP.clone()
    adam.step(table.table_NP, grads, [1, 3])
    assert torch.equal(table.table_NP[[0, 2]], before[[0, 2]])
    assert adam.steps_N.tolist() == [0.0, 1.0, 0.0, 1.0]
    # Row 1 moved as torch's Adam moves one parameter with that gradient.
    reference = before[1].clone().requires_grad_()
    optimizer = torch.optim.Adam([reference], lr=1e-2)
    reference.grad = grads[1].clone()
    optimizer.step()
    assert torch.allclose(table.table_NP[1], reference.detach(), atol=1e-7)


@pytest.mark.parametrize(("text", "seeds"), [("3", [5, 6, 7]), ("0-2", [0, 1, 2]),
                                             ("4,1,9", [4, 1, 9])])
def test_seeds_are_a_count_a_range_or_a_list(text, seeds):
    assert parse_seeds(text, first=5) == seeds


@pytest.mark.parametrize("text", ["x", "0", "3-1", "1,1", "-2", "1-"])
def test_bad_seeds_are_refused(text):
    with pytest.raises(UsageError) as caught:
        parse_seeds(text)
    assert "--seeds" in caught.value.message


def test_cli_trains_seeds_and_refuses_what_does_not_fit(tmp_path, capsys):
    from kfdqn.cli.app import main

    out = tmp_path / "pop"
    code = main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--episodes", "2",
                 "--seeds", "0-1", "--set", "max_episode_steps=20", "--out", str(out), "-q"])
    captured = capsys.readouterr()
    assert code == 0
    assert captured.out.split() == [str(out / "seed-0"), str(out / "seed-1")]
    code = main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--seeds", "2-1"])
    assert code == 2 and "--seeds" in capsys.readouterr().err
    code = main(["train", "--out", str(out), "--resume", "--seeds", "3"])
    assert code == 2 and "--seeds" in capsys.readouterr().err
    code = main(["train", "--out", str(out), "--resume", "--episodes", "3", "-q"])
    assert code == 0
    assert len(log_of(out / "seed-0")) == 3
