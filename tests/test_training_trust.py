"""Trust that follows the evidence: who acts in stage 2, who is deployed, what the
rules learn from (kfdqn/agents/trust.py and its use in the KFDQN agent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from kfdqn.agents import build_agent
from kfdqn.agents.trust import CONTROLLERS, ControllerTrust
from kfdqn.config import PRESETS, apply_overrides, default_config
from kfdqn.dsl import load_file
from kfdqn.errors import ConfigError
from kfdqn.fuzzy import compile_knowledge

RULES = Path(__file__).resolve().parents[1] / "rules" / "cartpole.kfr"


# -- the controller choice ---------------------------------------------------------------
def test_every_controller_is_tried_once_before_the_choice_begins():
    trust = ControllerTrust(window=5, explore=0.0, span=50)
    rng = np.random.default_rng(0)
    tried = []
    for episode, _ in enumerate(CONTROLLERS):
        name = trust.choose(rng)
        tried.append(name)
        trust.record(name, episode, 1.0)
    assert tried == list(CONTROLLERS)


def test_the_leader_gets_most_episodes_and_each_other_controller_its_explore_share():
    trust = ControllerTrust(window=5, explore=0.1, span=50)
    for episode, (name, value) in enumerate((("hybrid", 10.0), ("q", 50.0), ("rules", 20.0))):
        trust.record(name, episode, value)
    assert trust.leader == "q"
    rng = np.random.default_rng(1)
    draws = [trust.choose(rng) for _ in range(5000)]
    shares = {name: draws.count(name) / len(draws) for name in CONTROLLERS}
    assert shares["q"] == pytest.approx(0.8, abs=0.03)
    assert shares["hybrid"] == pytest.approx(0.1, abs=0.02)
    assert shares["rules"] == pytest.approx(0.1, abs=0.02)


def test_old_returns_leave_the_window_so_a_controller_that_improves_takes_the_lead():
    trust = ControllerTrust(window=3, explore=0.1, span=1000)
    for episode in range(3):
        trust.record("rules", 2 * episode, 100.0)
        trust.record("q", 2 * episode + 1, 10.0)
    trust.record("hybrid", 6, 0.0)
    assert trust.leader == "rules"
    for episode in range(7, 10):
        trust.record("q", episode, 150.0)
    assert trust.mean_return("q") == 150.0
    assert trust.leader == "q"


def test_returns_older_than_the_span_are_no_evidence_and_the_controller_is_tried_again():
    trust = ControllerTrust(window=10, explore=0.0, span=20)
    trust.record("q", 0, 500.0)
    trust.record("hybrid", 1, 10.0)
    for episode in range(2, 30):
        trust.record("rules", episode, 100.0)
    assert trust.mean_return("q") is None and trust.mean_return("hybrid") is None
    assert trust.leader == "rules"  # q's old 500 no longer counts
    assert trust.choose(np.random.default_rng(0)) == "hybrid"  # stale: tried again


def test_when_nothing_has_worked_yet_q_leads():
    trust = ControllerTrust(window=5, explore=0.1, span=50)
    for episode, name in enumerate(("rules", "hybrid", "q")):
        trust.record(name, episode, -200.0)  # e.g. wrong rules at MountainCar's floor
    assert trust.uninformative and trust.leader == "q"
    trust.record("q", 3, -150.0)  # Q's first success: Q leads on the evidence now
    assert not trust.uninformative and trust.leader == "q"
    trust.record("q", 4, -250.0)  # a worse episode: -200 is no longer the run's lowest
    assert not trust.uninformative and trust.leader == "hybrid"  # all tie at -200


def test_a_tie_at_a_cap_after_worse_episodes_keeps_the_usual_order():
    trust = ControllerTrust(window=1, explore=0.1, span=50)
    trust.record("q", 0, 9.0)
    for episode, name in enumerate(("rules", "hybrid", "q"), start=1):
        trust.record(name, episode, 500.0)  # CartPole-v1's cap, after a failure
    assert not trust.uninformative and trust.leader == "hybrid"


def test_trust_state_round_trips():
    trust = ControllerTrust(window=4, explore=0.1, span=50)
    for episode, name in enumerate(["hybrid", "q", "rules"] * 3):
        trust.record(name, episode, float(episode))
    copy = ControllerTrust(window=4, explore=0.1, span=50)
    copy.load_state_dict(trust.state_dict())
    assert copy.state_dict() == trust.state_dict() and copy.leader == trust.leader
    assert copy.lowest == 0.0


# -- the preset ---------------------------------------------------------------------------
def test_preset_paper_sets_the_papers_algorithm_and_a_key_beside_it_wins():
    config = apply_overrides(default_config("CartPole-v1"), {"preset": "paper"})
    assert config.trust == "fixed" and config.preset == "paper"
    mixed = apply_overrides(default_config("CartPole-v1"),
                            {"trust": "evidence", "preset": "paper"})
    assert mixed.trust == "evidence" and mixed.preset == "paper"  # the key beside it wins
    default = default_config("CartPole-v1")
    assert {key: getattr(default, key) for key in PRESETS["kfdqn"]} == PRESETS["kfdqn"]


def test_an_unknown_preset_is_refused_with_the_valid_names():
    with pytest.raises(ConfigError) as caught:
        apply_overrides(default_config("CartPole-v1"), {"preset": "papr"})
    assert "papr" in caught.value.message and "paper" in caught.value.hint


# -- the agent ------------------------------------------------------------------------------
def make_agent(**changes):
    config = default_config("CartPole-v0", "kfdqn")
    config.learning_starts = 32
    config.batch_size = 16
    config = apply_overrides(config, {"guided_episodes": 1, "trust_explore": 0.0, **changes})
    knowledge = compile_knowledge(load_file(RULES), n_actions=2, obs_dim=4)
    torch.manual_seed(0)
    return build_agent(config, 4, 2, np.random.default_rng(0), knowledge)


def play_episode(agent, episode: int, reward: float, steps: int = 40) -> dict:
    """One episode of random observations with `reward` per step; returns its log."""
    obs = np.random.default_rng(episode).normal(size=(steps, 4)).astype(np.float32)
    obs[:, 2] *= 0.15
    agent.begin_episode(episode)
    controller = agent.controller
    for i in range(steps - 1):
        agent.observe(obs[i], agent.act(obs[i]), reward, obs[i + 1], False, i == steps - 2)
    logged = agent.end_episode()
    assert logged["controller"] == controller
    return logged


def test_when_q_does_better_than_the_rules_q_leads_is_deployed_and_the_rules_lose_their_say():
    agent = make_agent()
    play_episode(agent, 0, reward=1.0)  # guided: the written rules act
    agent.begin_episode(1)
    assert agent.m < 1.0  # Q has not played: HYL as the paper
    for name, value in (("hybrid", 20.0), ("q", 200.0), ("rules", 50.0)):
        agent.trust.record(name, 0, value)
    assert agent.leader == "q"
    assert agent.greedy_weights() == (0.0, 1.0)
    obs = np.array([0.1, -0.2, 0.05, 0.3], dtype=np.float32)
    with torch.no_grad():
        q_best = int(agent.q_net(torch.from_numpy(obs).view(1, -1)).argmax())
    assert agent.greedy_action(obs) == q_best
    agent.begin_episode(2)
    assert agent.controller == "q"  # explore 0: the leader acts
    assert agent.m == 1.0  # the plain DQN target


def test_the_learned_rules_move_and_the_written_copy_never_changes():
    agent = make_agent(knowledge_learning_rate=0.05, knowledge_sync=1)
    written = agent.written.theta.detach().clone()
    for episode in range(3):
        play_episode(agent, episode, reward=1.0)
    assert not torch.equal(agent.guide.theta.detach(), written)  # θ ← θ⁻ after learning
    assert torch.equal(agent.written.theta.detach(), written)
    obs = np.array([0.1, -0.2, 0.05, 0.3], dtype=np.float32)
    with torch.no_grad():
        written_action = int(agent.written(torch.from_numpy(obs).view(1, -1)).argmax())
    assert agent.greedy_action(obs, "rules") == written_action


def test_learned_scores_stay_within_the_files_output_scores():
    runs = {}
    for bounds in ("terms", "none"):
        agent = make_agent(knowledge_learning_rate=0.5, knowledge_bounds=bounds)
        for episode in range(3):
            play_episode(agent, episode, reward=1.0)
        assert agent.updates > 0
        runs[bounds] = agent.learner.theta.detach()
    low, high = float(agent.written.theta.min()), float(agent.written.theta.max())
    assert float(runs["terms"].min()) >= low and float(runs["terms"].max()) <= high
    assert float(runs["none"].max()) > high or float(runs["none"].min()) < low


def test_checkpoint_keeps_the_evidence_so_eval_deploys_the_same_leader():
    agent = make_agent()
    for name, value in (("hybrid", 5.0), ("q", 1.0), ("rules", 9.0)):
        agent.trust.record(name, 3, value)
    state = agent.state_dict()
    fresh = make_agent()
    fresh.load_acting_state(state)
    assert fresh.leader == "rules" == agent.leader
    paper = make_agent(preset="paper")
    with pytest.raises(KeyError):
        fresh.load_acting_state(paper.state_dict())


def test_uninformative_evidence_drops_the_rules_from_qs_target():
    agent = make_agent()
    play_episode(agent, 0, reward=-1.0)  # guided
    for name in ("hybrid", "q"):
        agent.trust.record(name, 0, agent.trust.mean_return("rules"))
    assert agent.trust.uninformative
    agent.begin_episode(1)
    assert agent.m == 1.0 and agent.leader == "q"


def test_the_q_controller_acts_with_q_alone_whatever_leads():
    """An episode given to `q` is Q's (ε-greedy argmax Q), also while the hybrid or
    the rules lead: the trust judges Q by these episodes."""
    import numpy as np
    import torch

    from kfdqn.agents import build_agent
    from kfdqn.config import default_config
    from kfdqn.envs.lookup import make_env
    from kfdqn.training.run import compile_rules, load_rules, obs_bounds

    rules = Path(__file__).resolve().parents[1] / "rules" / "cartpole.kfr"
    config = default_config("CartPole-v0", "kfdqn")
    config.exploration_initial_eps = config.exploration_final_eps = 0.0
    env = make_env("CartPole-v0")
    knowledge = compile_rules(load_rules(rules, env), 2, 4, config)
    torch.manual_seed(0)
    agent = build_agent(config, 4, 2, np.random.default_rng(0), knowledge, obs_bounds(env))
    agent.begin_episode(config.guided_episodes)  # stage 2; nothing played yet
    agent.controller = "q"
    assert agent.leader != "q"  # the hybrid leads while Q has no evidence
    observations = np.random.default_rng(1).normal(0, 0.2, size=(200, 4)).astype(np.float32)
    for obs in observations:
        assert agent.act(obs) == agent.greedy_action(obs, policy="q")
    # …and the hybrid leader really acts otherwise somewhere here, so the test can fail
    assert any(agent.greedy_action(obs) != agent.greedy_action(obs, policy="q")
               for obs in observations)
