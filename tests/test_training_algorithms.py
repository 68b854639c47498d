"""Every algorithm trains on CartPole through the real `train()`; same seed, same numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from kfdqn.agents import AGENT_CLASSES, Agent, build_agent
from kfdqn.bench.plan import TRAINED_ALGOS, parse_algos
from kfdqn.config import default_config
from kfdqn.config.algorithms import ALGORITHMS
from kfdqn.errors import ConfigError
from kfdqn.training.run import train

RULES = Path(__file__).resolve().parents[1] / "rules" / "cartpole.kfr"
KEYS = {"episode", "return", "length", "success", "stage", "env_steps", "loss",
        "knowledge_loss", "m", "controller", "wall_time"}


def small_config(algo: str, episodes: int = 8, **changes):
    config = default_config("CartPole-v0", algo)
    config.episodes = episodes
    config.max_episode_steps = 40  # short episodes keep the test fast
    config.learning_starts = 64
    config.guided_episodes = 3
    config.guided_share = 1.0  # stage 1 of exactly guided_episodes, however short the run
    config.knowledge_sync = 2
    config.checkpoint_every = 4
    for key, value in changes.items():
        setattr(config, key, value)
    return config


def records(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_each_algorithm_trains_a_few_hundred_steps(algo, tmp_path):
    # An untrained baseline drops the pole in ~10 steps; the knowledge holds it.
    config = small_config(algo, episodes=8 if algo == "kfdqn" else 30)
    summary = train(config, RULES if algo == "kfdqn" else None, tmp_path / "run", progress=False)
    log = records(tmp_path / "run")
    assert [r["episode"] for r in log] == list(range(config.episodes))
    assert all(set(r) == KEYS for r in log)
    assert log[-1]["env_steps"] == sum(r["length"] for r in log) == summary["env_steps"]
    assert summary["env_steps"] >= 200
    losses = [r["loss"] for r in log if r["loss"] is not None]
    assert losses and all(math.isfinite(v) for v in losses)
    # CartPole-v0's success is the paper's (and the bench's): the full 200 steps.
    assert all(r["success"] is (r["return"] >= 200) for r in log)
    if algo == "kfdqn":
        assert [r["stage"] for r in log] == ["guided"] * 3 + ["hybrid"] * 5
        assert all(r["loss"] is not None for r in log[2:])
        assert all(r["m"] is None for r in log[:3])
        # The paper's schedule, or 1 (the plain DQN target) in an episode where the
        # evidence put Q ahead of the rules or nothing had worked (docs/algorithm.md §4).
        for i, record in enumerate(log[3:]):
            assert record["m"] == 1.0 or record["m"] == pytest.approx(
                0.35 + 0.6 * math.exp(-i))
        assert any(r["knowledge_loss"] is not None for r in log)
        assert (tmp_path / "run" / "rules.kfr").read_bytes() == RULES.read_bytes()
    else:
        assert {r["stage"] for r in log} == {"train"}
        assert all(r["m"] is None and r["knowledge_loss"] is None for r in log)
        assert not (tmp_path / "run" / "rules.kfr").exists()
    assert (tmp_path / "run" / "checkpoints" / "last.pt").is_file()
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["episodes"] == config.episodes and saved["algo"] == algo


def _without_wall_time(log: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in log]


@pytest.mark.parametrize("algo", ["kfdqn", "double-dqn", "actor-critic"])
def test_same_seed_same_numbers(algo, tmp_path):
    rules = RULES if algo == "kfdqn" else None
    train(small_config(algo, episodes=6, seed=3), rules, tmp_path / "a", progress=False)
    train(small_config(algo, episodes=6, seed=3), rules, tmp_path / "b", progress=False)
    train(small_config(algo, episodes=6, seed=4), rules, tmp_path / "c", progress=False)
    a, b, c = (_without_wall_time(records(tmp_path / n)) for n in "abc")
    assert a == b
    assert a != c


def test_truncation_bootstraps_unless_told_otherwise():
    import numpy as np

    from kfdqn.agents import build_agent

    obs = np.zeros(4, dtype=np.float32)
    for terminal_on_truncation, expected in ((False, 0.98), (True, 0.0)):
        config = small_config("dqn", terminal_on_truncation=terminal_on_truncation)
        agent = build_agent(config, 4, 2, np.random.default_rng(0))
        agent.observe(obs, 0, 1.0, obs, False, True)  # time limit
        agent.observe(obs, 0, 1.0, obs, True, False)  # termination
        stored = agent.buffer.state_dict()["arrays"]["discount"].tolist()
        assert stored == pytest.approx([expected, 0.0])


def test_every_registered_algorithm_builds_the_agent_its_entry_says():
    # The registry (kfdqn.config.algorithms) names each agent class and what it needs;
    # build_agent, the CLI choices and the bench plan all read it.
    import numpy as np

    import kfdqn

    for name, spec in ALGORITHMS.items():
        config = small_config(name)
        knowledge = kfdqn.compile(RULES, env="CartPole-v0") if spec.needs_rules else None
        if spec.needs_rules:
            with pytest.raises(ValueError, match="needs a compiled knowledge"):
                build_agent(config, 4, 2, np.random.default_rng(0))
        agent = build_agent(config, 4, 2, np.random.default_rng(0), knowledge)
        assert type(agent) is AGENT_CLASSES[spec.agent] and isinstance(agent, Agent)
        assert (getattr(agent, "q_net", None) is not None) == spec.has_q_network, name
    assert build_agent(small_config("double-dqn"), 4, 2, np.random.default_rng(0)).double is True


def test_the_algorithm_choices_come_from_the_registry():
    assert tuple(ALGORITHMS) == TRAINED_ALGOS
    assert parse_algos(",".join(ALGORITHMS)) == list(ALGORITHMS)
    config = default_config("CartPole-v0", "dqn")
    config.algo = "ppo"
    with pytest.raises(ConfigError, match="is not one of " + ", ".join(ALGORITHMS)):
        config.validate()
