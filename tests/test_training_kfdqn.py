"""KFDQN's parts against the paper's formulas: HYL target (eq. 18), HYAS (Algorithm 1),
the knowledge update (eq. 13) and the θ ← θ⁻ sync."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from kfdqn.agents import build_agent
from kfdqn.agents.kfdqn import hybrid_action, hyl_target
from kfdqn.config import apply_overrides, default_config
from kfdqn.dsl import load_file
from kfdqn.fuzzy import compile_knowledge

RULES = Path(__file__).resolve().parents[1] / "rules" / "cartpole.kfr"


def make_agent(**changes):
    config = default_config("CartPole-v0", "kfdqn")
    config.learning_starts = 32
    config.batch_size = 16
    config = apply_overrides(config, changes)  # through the config's merge: presets apply
    knowledge = compile_knowledge(load_file(RULES), n_actions=2, obs_dim=4)
    torch.manual_seed(0)
    return build_agent(config, 4, 2, np.random.default_rng(0), knowledge), knowledge


def random_obs(n: int, seed: int = 0) -> np.ndarray:
    scale = np.array([1.0, 1.0, 0.15, 1.0], dtype=np.float32)
    return np.random.default_rng(seed).normal(size=(n, 4)).astype(np.float32) * scale


def test_hyl_target_on_a_hand_built_batch_equals_eq_18():
    reward = torch.tensor([1.0, 0.5, -1.0])
    terminated = torch.tensor([0.0, 1.0, 0.0])
    gamma, m = 0.9, 0.35
    target_next = torch.tensor([[1.0, 3.0], [2.0, -1.0], [0.5, 0.25]])
    online_next = torch.tensor([[4.0, -2.0], [7.0, 8.0], [1.5, 0.5]])
    af_next = torch.tensor([0, 1, 1])
    y = hyl_target(reward, gamma * (1 - terminated), target_next, online_next, af_next, m)
    by_hand = [
        1.0 + 0.9 * (0.35 * 3.0 + 0.65 * 4.0),
        0.5,  # terminal: no bootstrap
        -1.0 + 0.9 * (0.35 * 0.5 + 0.65 * 0.5),
    ]
    assert y.tolist() == pytest.approx(by_hand)


def test_agent_hyl_loss_uses_eq_18_with_the_knowledge_action_of_s_next():
    agent, knowledge = make_agent(guided_episodes=0)
    obs = random_obs(65)
    for i in range(64):
        agent.observe(obs[i], i % 2, 1.0, obs[i + 1], i % 7 == 0, False)
    agent.begin_episode(2)  # hybrid stage, i = 2
    batch = agent.buffer.sample(np.random.default_rng(5))
    loss = agent.q_loss(batch).detach()
    with torch.no_grad():
        s, s_next = batch["obs"], batch["next_obs"]
        af = knowledge.greedy_action(s_next)
        m = 0.35 + 0.6 * math.exp(-2)
        y = batch["reward"] + batch["discount"] * (
            m * agent.target_net(s_next).max(1).values
            + (1 - m) * agent.q_net(s_next).gather(1, af[:, None]).squeeze(1))
        q_sa = agent.q_net(s).gather(1, batch["action"][:, None]).squeeze(1)
        expected = 0.5 * ((q_sa - y) ** 2).mean()
    assert float(loss) == pytest.approx(float(expected), rel=1e-5)


def test_guided_stage_loss_is_cross_entropy_on_the_knowledge_action():
    agent, knowledge = make_agent(guided_episodes=5)
    obs = random_obs(40)
    for i in range(39):
        agent.observe(obs[i], 0, 1.0, obs[i + 1], False, False)
    agent.begin_episode(1)
    batch = agent.buffer.sample(np.random.default_rng(1))
    with torch.no_grad():
        expected = F.cross_entropy(agent.q_net(batch["obs"]),
                                   knowledge.greedy_action(batch["obs"]))
    assert float(agent.q_loss(batch).detach()) == pytest.approx(float(expected), rel=1e-5)


def test_guided_share_caps_stage_1_at_a_share_of_the_training():
    # 50 guided episodes asked for, 20 episodes of training: a quarter is 5.
    agent, _ = make_agent(guided_episodes=50, guided_share=0.25, episodes=20)
    agent.begin_episode(4)
    assert agent.stage == "guided"
    agent.begin_episode(5)
    assert agent.stage == "hybrid"
    # ep_t alone when it is the shorter, and the paper's uncapped ep_t at share 1
    assert make_agent(guided_episodes=3, guided_share=0.25, episodes=20)[0].guided_episodes == 3
    assert make_agent(guided_episodes=50, guided_share=1, episodes=20)[0].guided_episodes == 20
    assert make_agent(preset="paper", episodes=20)[0].guided_episodes == 20
    # the default: a tenth of a short training, the paper's ep_t from 500 episodes on
    assert [make_agent(episodes=n)[0].guided_episodes for n in (20, 300, 500, 1000)] == \
        [2, 30, 50, 50]


def test_hybrid_action_is_eq_16():
    # kf = [1, 0] → softmax [0.731, 0.269]; Q = [0, 2] → softmax [0.119, 0.881]
    # h1 = 0.1, h2 = 0.08: [0.0826, 0.0974] → 1;  h1 = 0.4: [0.302, 0.178] → 0
    assert hybrid_action([1.0, 0.0], [0.0, 2.0], 1.0, 0.1, 0.08) == 1
    assert hybrid_action([1.0, 0.0], [0.0, 2.0], 1.0, 0.4, 0.08) == 0
    # score_scale 3 sharpens the knowledge: softmax([3, 0]) = [0.953, 0.047] → 0
    assert hybrid_action([1.0, 0.0], [0.0, 2.0], 3.0, 0.1, 0.08) == 0
    # ties go to the lowest index, with two actions and with more
    assert hybrid_action([0.0, 0.0], [1.0, 1.0], 1.0, 0.1, 0.08) == 0
    assert hybrid_action([0.0, 1.0, 1.0], [0.0, 0.0, 0.0], 1.0, 0.1, 0.08) == 1
    # and it agrees with the formula in numpy on random values (2 and 3 actions)
    rng = np.random.default_rng(7)
    for n_actions in (2, 3):
        for _ in range(200):
            scores, q = rng.normal(size=n_actions), rng.normal(scale=3, size=n_actions)
            k_p = np.exp(2 * scores) / np.exp(2 * scores).sum()
            q_p = np.exp(q) / np.exp(q).sum()
            assert hybrid_action(scores.tolist(), q.tolist(), 2.0, 0.4, 0.6) == \
                int(np.argmax(0.4 * k_p + 0.6 * q_p))


def test_hyas_in_the_agent_both_stages():
    agent, knowledge = make_agent(guided_episodes=3)
    obs = random_obs(200, seed=2)
    with torch.no_grad():
        af = knowledge.greedy_action(torch.from_numpy(obs)).numpy()
        kp = knowledge.probs(torch.from_numpy(obs)).numpy()
        qp = torch.softmax(agent.q_net(torch.from_numpy(obs)), 1).numpy()
    hybrid = np.argmax(0.1 * kp + 0.08 * qp, axis=1)
    assert (hybrid != af).any(), "the test needs states where the two choices differ"

    agent.begin_episode(2)  # stage 1: the knowledge acts, always
    assert [agent.act(o) for o in obs] == af.tolist()

    agent.begin_episode(3)  # stage 2 with e = 0: always the hybrid action
    agent.config.hyas_eps = 0.0
    assert [agent.act(o) for o in obs] == hybrid.tolist()
    agent.config.hyas_eps = 1.0  # p < e always: a_f
    assert [agent.act(o) for o in obs] == af.tolist()


def test_no_hyas_ablation_acts_epsilon_greedy_on_q_in_stage_2():
    agent, _ = make_agent(guided_episodes=1, ablations=["no-hyas"],
                          exploration_initial_eps=0.0, exploration_final_eps=0.0)
    obs = random_obs(50, seed=3)
    agent.begin_episode(1)
    with torch.no_grad():
        greedy = agent.q_net(torch.from_numpy(obs)).argmax(1).tolist()
    assert [agent.act(o) for o in obs] == greedy


def test_cached_zeta_gives_the_learner_modules_own_logits_and_gradient():
    agent, _ = make_agent()
    assert agent.cache_firing
    obs = random_obs(60, seed=4)
    for i in range(59):
        agent.observe(obs[i], i % 2, 1.0, obs[i + 1], False, False)
    batch = agent.buffer.sample(np.random.default_rng(2))
    fast = F.cross_entropy(agent._learner_logits(batch), batch["action"])
    (fast_grad,) = torch.autograd.grad(fast, agent.learner.theta)
    full = F.cross_entropy(agent.score_scale * agent.learner(batch["obs"]), batch["action"])
    (full_grad,) = torch.autograd.grad(full, agent.learner.theta)
    assert float(fast.detach()) == pytest.approx(float(full.detach()), rel=1e-5)
    assert torch.allclose(fast_grad, full_grad, atol=1e-6)


def _drive_episode(agent, episode: int, obs: np.ndarray) -> None:
    agent.begin_episode(episode)
    for i in range(len(obs) - 1):
        agent.observe(obs[i], agent.act(obs[i]), 1.0, obs[i + 1], False, i == len(obs) - 2)
    agent.end_episode()


def test_knowledge_sync_copies_learner_into_guide_every_knowledge_sync_episodes():
    agent, _ = make_agent(guided_episodes=1, knowledge_sync=3, knowledge_learning_rate=0.05,
                          preset="paper")
    start = agent.guide.theta.detach().clone()
    synced_after = []
    for episode in range(6):
        _drive_episode(agent, episode, random_obs(40, seed=episode))
        guide, learner = agent.guide.theta.detach(), agent.learner.theta.detach()
        if torch.equal(guide, learner):
            synced_after.append(episode)
        else:
            # between syncs the guide holds the value of the last sync
            assert not torch.equal(learner, start)
    assert synced_after == [2, 5]
    assert not torch.equal(agent.guide.theta.detach(), start)


def test_no_update_ablation_freezes_the_knowledge():
    agent, _ = make_agent(guided_episodes=1, knowledge_sync=1, ablations=["no-update"])
    start = agent.guide.theta.detach().clone()
    for episode in range(3):
        _drive_episode(agent, episode, random_obs(40, seed=episode))
    assert torch.equal(agent.guide.theta.detach(), start)
    assert torch.equal(agent.learner.theta.detach(), start)


def test_random_knowledge_init_leaves_the_guide_as_written():
    agent, knowledge = make_agent(knowledge_init="random")
    written = compile_knowledge(load_file(RULES), n_actions=2, obs_dim=4).theta.detach()
    assert torch.equal(agent.guide.theta.detach(), written)
    assert not torch.equal(agent.learner.theta.detach(), written)


def test_cached_knowledge_actions_follow_the_guide_after_every_sync():
    agent, _ = make_agent(guided_episodes=1, knowledge_sync=1, knowledge_learning_rate=0.2,
                          preset="paper")
    assert agent.cache_firing
    for episode in range(3):
        _drive_episode(agent, episode, random_obs(40, seed=10 + episode))
        with torch.no_grad():
            obs = torch.from_numpy(agent.buffer.column("obs"))
            next_obs = torch.from_numpy(agent.buffer.column("next_obs"))
            af = agent.buffer.column("af")
            assert af[:, 0].tolist() == agent.guide.greedy_action(obs).tolist()
            assert af[:, 1].tolist() == agent.guide.greedy_action(next_obs).tolist()
    assert not torch.equal(agent.guide.theta.detach(),
                           compile_knowledge(load_file(RULES), 2, obs_dim=4).theta.detach())


def test_knowledge_anchor_gradient_is_cross_entropy_plus_the_l2_pull():
    agent, knowledge = make_agent(knowledge_anchor=0.5, preset="paper")
    assert agent._explicit_knowledge_grad  # the hand-written path is the one trained
    for i in range(60):
        obs = random_obs(2, seed=100 + i)
        agent.observe(obs[0], i % 2, 1.0, obs[1], False, False)
    theta = agent.learner.theta
    written = knowledge.theta.detach().clone()
    with torch.no_grad():
        theta.add_(0.3 * torch.randn(theta.shape, generator=torch.Generator().manual_seed(0)))
    batch = agent.buffer.sample(np.random.default_rng(0))
    theta.grad = None
    reference = (torch.nn.functional.cross_entropy(batch["zeta"] @ theta.t(), batch["action"])
                 + 0.25 * (theta - written).pow(2).sum())
    reference.backward()
    expected = theta.grad.clone()
    theta.grad = None
    loss = agent._set_knowledge_grad(batch)
    assert torch.allclose(loss, reference.detach(), atol=1e-6)
    assert torch.allclose(theta.grad, expected, atol=1e-6)


def test_knowledge_anchor_keeps_the_learned_consequents_near_the_written_ones():
    """Cross-entropy on a buffer that always holds action 0 drives θ⁻ without bound;
    the anchor holds it."""
    drift = {}
    for anchor in (0.0, 1.0):
        agent, knowledge = make_agent(guided_episodes=0, knowledge_sync=1000,
                                      knowledge_learning_rate=0.05, knowledge_anchor=anchor,
                                      preset="paper")
        obs = random_obs(400, seed=3)
        for i in range(len(obs) - 1):
            agent.observe(obs[i], 0, 1.0, obs[i + 1], False, False)
        drift[anchor] = float((agent.learner.theta.detach() - knowledge.theta.detach())
                              .abs().max())
    assert drift[1.0] < 0.5 * drift[0.0]
    assert drift[1.0] < 1.0
