"""KFDQN's per-step shortcuts give the numbers of the plain computations they replace:
bit for bit where they run the same kernels, to float32 rounding where ζ of one
observation is computed in plain Python. A run's metrics must not depend on them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from kfdqn.agents import build_agent
from kfdqn.agents.kfdqn import hybrid_action
from kfdqn.config import default_config
from kfdqn.dsl import loads
from kfdqn.fuzzy import compile_knowledge

RULES_DIR = Path(__file__).resolve().parents[1] / "rules"

WEIGHTED = """knowledge weighted for CartPole-v0
input angle = obs[2] in [-0.21, 0.21] {
    left  = gaussian(-0.1, 0.09)
    right = gaussian(0.1, 0.09)
}
input spin = obs[3] in [-2.0, 2.0] {
    left  = gaussian(-1.0, 0.85)
    right = gaussian(1.0, 0.85)
}
action push_left = 0
action push_right = 1
output {
    small = 0.0
    large = 1.0
    default small
}
rule a: IF angle IS left AND spin IS left THEN push_left IS large WITH 0.5
rule b: IF angle IS right AND spin IS VERY right THEN push_right IS large
rule c: IF angle IS left AND spin IS right THEN push_right IS large WITH 0.25
"""


def _knowledge(name: str, n_actions: int, obs_dim: int):
    text = WEIGHTED if name == "weighted" else (RULES_DIR / name).read_text()
    return compile_knowledge(loads(text), n_actions=n_actions, obs_dim=obs_dim)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize(("name", "n_actions", "obs_dim", "scale"), [
    ("cartpole.kfr", 2, 4, [2.4, 2.0, 0.21, 2.0]),
    ("mountaincar.kfr", 3, 2, [1.2, 0.07]),
    ("weighted", 2, 4, [2.4, 2.0, 0.21, 2.0]),
])
def test_zeta_one_equals_the_batched_zeta(name, n_actions, obs_dim, scale):
    knowledge = _knowledge(name, n_actions, obs_dim)
    assert knowledge._fast_one is not None  # the shortcut is what is tested here
    rng = np.random.default_rng(0)
    obs_ND = (rng.uniform(-1.5, 1.5, size=(2000, obs_dim)) * np.array(scale)).astype(np.float32)
    with torch.no_grad():
        plain_NR = knowledge.zeta(torch.from_numpy(obs_ND)).numpy()
    theta_AR = knowledge.theta.detach().numpy()
    scores_NA = plain_NR @ theta_AR.T
    one_NR = np.stack([knowledge.zeta_one(obs) for obs in obs_ND])
    assert one_NR.dtype == plain_NR.dtype and one_NR.shape == plain_NR.shape
    # the batched path rounds each step to float32 (up to 7.8e-6 relative seen here, on
    # tiny firings far from every set); the scalar path only its result
    np.testing.assert_allclose(one_NR, plain_NR, rtol=2e-5, atol=1e-9)
    # the knowledge's action agrees wherever the top two scores are not a near-tie
    top2_N2 = np.sort(scores_NA, axis=1)[:, -2:]
    clear_N = top2_N2[:, 1] - top2_N2[:, 0] > 1e-5
    one_action_N = (one_NR @ theta_AR.T).argmax(axis=1)
    assert clear_N.mean() > 0.9
    assert (one_action_N[clear_N] == scores_NA.argmax(axis=1)[clear_N]).all()


@pytest.mark.parametrize(("name", "env_id", "n_actions", "obs_dim", "scale"), [
    ("cartpole.kfr", "CartPole-v0", 2, 4, [2.4, 2.0, 0.21, 2.0]),
    ("mountaincar.kfr", "MountainCar-v0", 3, 2, [1.2, 0.07]),
])
def test_the_agents_per_step_knowledge_equals_the_batched_module(name, env_id, n_actions,
                                                                 obs_dim, scale):
    # The agent computes ζ, θ·ζ and a_f of each observation in Python floats; the
    # buffer must get ζ rounded as `zeta_one`, the scores must be the module's, and a_f
    # its greedy action wherever the top two scores are not a near-tie.
    knowledge = _knowledge(name, n_actions, obs_dim)
    assert knowledge.zeta_one_floats(np.zeros(obs_dim, np.float32)) is not None
    config = default_config(env_id, "kfdqn")
    agent = build_agent(config, obs_dim, n_actions, np.random.default_rng(0), knowledge)
    rng = np.random.default_rng(1)
    obs_ND = (rng.uniform(-1.5, 1.5, size=(2000, obs_dim)) * np.array(scale)).astype(np.float32)
    with torch.no_grad():
        scores_NA = knowledge(torch.from_numpy(obs_ND)).numpy()
    for obs, scores_A in zip(obs_ND, scores_NA, strict=True):
        zeta_R, agent_scores_A, af = agent._knowledge_of(obs)
        assert _same_bits(np.array(zeta_R, dtype=np.float32), knowledge.zeta_one(obs))
        np.testing.assert_allclose(agent_scores_A, scores_A, rtol=2e-5, atol=1e-9)
        top, second = np.sort(scores_A)[-1], np.sort(scores_A)[-2]
        if top - second > 1e-5:
            assert af == int(scores_A.argmax())


def test_zeta_one_of_a_big_rule_base_runs_the_batched_kernels_bit_for_bit():
    lines = ["knowledge big for CartPole-v0"]
    for i in range(4):
        sets = " ".join(f"s{j} = gaussian({j / 10 - 0.5}, 0.2)" for j in range(10))
        lines.append(f"input x{i} = obs[{i}] in [-1, 1] {{ {sets} }}")
    lines += ["action left = 0", "action right = 1",
              "output { small = 0.0 large = 1.0 default small }"]
    for r in range(100):  # 100 rules x 4 antecedents: over the scalar path's 96 terms
        conditions = " AND ".join(f"x{i} IS s{(r + i) % 10}" for i in range(4))
        lines.append(f"rule r{r}: IF {conditions} THEN {'left' if r % 2 else 'right'} IS large")
    knowledge = compile_knowledge(loads("\n".join(lines) + "\n"), n_actions=2, obs_dim=4)
    assert type(knowledge._fast_one).__name__ == "_TensorFiring"
    obs_ND = np.random.default_rng(0).uniform(-1, 1, size=(200, 4)).astype(np.float32)
    with torch.no_grad():
        for obs in obs_ND:
            plain = knowledge.zeta(torch.from_numpy(obs.reshape(1, -1))).numpy()[0]
            assert _same_bits(knowledge.zeta_one(obs), plain)


def _agent(score_scale: float = 1.0):
    config = default_config("CartPole-v0", "kfdqn")
    config.learning_starts = 32
    config.batch_size = 24
    knowledge = compile_knowledge(loads((RULES_DIR / "cartpole.kfr").read_text()),
                                  n_actions=2, obs_dim=4, score_scale=score_scale)
    torch.manual_seed(0)
    agent = build_agent(config, 4, 2, np.random.default_rng(0), knowledge)
    obs = np.random.default_rng(1).normal(size=(80, 4)).astype(np.float32) * 0.3
    for i in range(79):
        agent.observe(obs[i], i % 2, 1.0, obs[i + 1], False, False)
    return agent


@pytest.mark.parametrize("score_scale", [1.0, 2.5])
def test_hand_written_knowledge_gradient_equals_autograds_bit_for_bit(score_scale):
    agent = _agent(score_scale)
    assert agent._explicit_knowledge_grad
    theta = agent.learner.theta
    for seed in range(20):
        batch = agent.buffer.sample(np.random.default_rng(seed))
        generator = torch.Generator().manual_seed(seed)
        with torch.no_grad():  # move θ⁻ off the written values, as training does
            theta.add_(0.05 * torch.randn(theta.shape, generator=generator))
        theta.grad = None
        logits_BA = torch.mm(batch["zeta"], theta.t())
        if score_scale != 1.0:
            logits_BA = score_scale * logits_BA
        reference = F.cross_entropy(logits_BA, batch["action"])
        (reference + torch.zeros(())).backward()  # through an add, as in one backward
        reference_grad = theta.grad.clone()
        theta.grad = None
        loss = agent._set_knowledge_grad(batch)
        assert torch.equal(loss, reference.detach())
        assert torch.equal(theta.grad, reference_grad)


def test_q_next_online_equals_the_q_network_bit_for_bit():
    agent = _agent()
    assert agent._q_layers is not None
    batch = agent.buffer.sample(np.random.default_rng(3))
    with torch.no_grad():
        assert torch.equal(agent._q_next_online(batch["next_obs"]), agent.q_net(batch["next_obs"]))


def test_an_agent_with_a_dueling_or_scaled_network_keeps_the_module_call():
    config = default_config("CartPole-v0", "kfdqn")
    config.normalize_obs = True
    knowledge = compile_knowledge(loads((RULES_DIR / "cartpole.kfr").read_text()),
                                  n_actions=2, obs_dim=4)
    bounds = (np.full(4, -2.0, np.float32), np.full(4, 2.0, np.float32))
    agent = build_agent(config, 4, 2, np.random.default_rng(0), knowledge, obs_bounds=bounds)
    assert agent._q_layers is None
    x = torch.randn(5, 4)
    with torch.no_grad():
        assert torch.equal(agent._q_next_online(x), agent.q_net(x))


def _hybrid_action_by_lists(scores_A, q_A, score_scale, h1, h2) -> int:
    """Eq. 16 as the general path computes it (lists of any length)."""
    k_A = [score_scale * v for v in scores_A]
    q = list(q_A)
    k_top, q_top = max(k_A), max(q)
    k_exp = [math.exp(v - k_top) for v in k_A]
    q_exp = [math.exp(v - q_top) for v in q]
    k_weight, q_weight = h1 / sum(k_exp), h2 / sum(q_exp)
    mixed = [k_weight * a + q_weight * b for a, b in zip(k_exp, q_exp, strict=True)]
    return mixed.index(max(mixed))


def test_two_action_hybrid_action_equals_the_general_path_including_ties_and_nan():
    rng = np.random.default_rng(0)
    for i in range(20000):
        magnitude = [0.01, 1.0, 30.0][i % 3]
        scores_A = (rng.standard_normal(2) * magnitude).astype(np.float32)
        q_A = (rng.standard_normal(2) * [0.01, 1.0, 30.0][(i // 3) % 3]).astype(np.float32)
        if i % 7 == 0:
            scores_A[1] = scores_A[0]  # a tie in the knowledge
        if i % 11 == 0:
            q_A[1] = q_A[0]
        if i % 13 == 0:
            scores_A[i % 2] = np.nan
        args = (1.0 if i % 2 else 2.5, *((0.1, 0.08) if i % 4 < 2 else (0.4, 0.6)))
        scores, q = scores_A.tolist(), q_A.tolist()
        assert hybrid_action(scores, q, *args) == _hybrid_action_by_lists(scores, q, *args)
