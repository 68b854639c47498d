"""Population learners: N seeds of one algorithm, each learning as its single run would.

The loop (kfdqn.training.population) steps every seed's env once per population step
and talks to a learner through five calls, all over *rows* (row k is the k-th seed
still training):

* `begin_episode(row, episode)`, `end_episode(row)` at a seed's episode boundaries;
* `act(obs_ND)` → one action per row; `observe(...)` with every row's transition;
* `seed_agent(row)` → the seed as a single-run agent (kfdqn.agents), holding its whole
  state, for its checkpoint, `learned.kfr` and summary; `load_seed(row, state)` the
  reverse, for `--resume`; `keep_rows(rows)` when seeds finish.

Each seed keeps a single-run agent object (`agents[row]`): it owns the seed's numpy
RNG, its episode-level decisions (ε, and for KFDQN the stage, m and the controller the
trust picks: the single run's own `begin_episode`, so those rules live in one place)
and, at checkpoints, a copy of its tensors in the single-run format, so that a
population seed's run directory is read by `kfdqn eval`, `export`, `diff` and
`distill` exactly as a single run's. The RNG draws of a seed happen in the order its
single run makes them (episode start, act, batch sample).

`StackedDQN` and `StackedKFDQN` batch the per-step work over seeds: one forward pass
for every seed's action, one gathered batch, one backward and one Adam step for all
(kfdqn.population.stacked). `SeparateAgents` runs any other algorithm (REINFORCE,
actor-critic, KFDQN with learned memberships) as N single agents side by side: every
algorithm trains as a population, these ones without the batching's speed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from kfdqn.agents.base import Agent
from kfdqn.agents.dqn import DQNAgent
from kfdqn.agents.kfdqn import KFDQNAgent
from kfdqn.config import TrainConfig
from kfdqn.population.replay import StackedReplay
from kfdqn.population.stacked import (
    RowAdam,
    RowParameters,
    StackedNetwork,
    UnsupportedNetwork,
    network_program,
)

KNOWLEDGE = "knowledge.theta"
"""The name of θ⁻ (the learning rules' consequents) in a KFDQN seed's parameter row."""


class PopulationLearner:
    """What the population loop needs from a learner (see the module docstring)."""

    agents: list[Agent]

    @property
    def n_rows(self) -> int:
        return len(self.agents)

    def begin_episode(self, row: int, episode: int) -> None:
        raise NotImplementedError

    def act(self, obs_ND: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def observe(self, obs_ND: np.ndarray, action_N: np.ndarray, reward_N: np.ndarray,
                next_obs_ND: np.ndarray, terminated_N: np.ndarray,
                truncated_N: np.ndarray) -> None:
        raise NotImplementedError

    def end_episode(self, row: int) -> dict[str, Any]:
        raise NotImplementedError

    def seed_agent(self, row: int) -> Agent:
        raise NotImplementedError

    def load_seed(self, row: int, state: dict[str, Any]) -> None:
        raise NotImplementedError

    def keep_rows(self, rows: Sequence[int]) -> None:
        raise NotImplementedError


class SeparateAgents(PopulationLearner):
    """N single-run agents side by side: any algorithm, no batching."""

    def __init__(self, agents: list[Agent]) -> None:
        self.agents = list(agents)

    def begin_episode(self, row: int, episode: int) -> None:
        self.agents[row].begin_episode(episode)

    def act(self, obs_ND: np.ndarray) -> np.ndarray:
        return np.array([agent.act(obs) for agent, obs in zip(self.agents, obs_ND, strict=True)],
                        dtype=np.int64)

    def observe(self, obs_ND, action_N, reward_N, next_obs_ND, terminated_N, truncated_N):
        for row, agent in enumerate(self.agents):
            # Own copies: a single agent keeps references to the arrays it is given.
            agent.observe(obs_ND[row].copy(), int(action_N[row]), float(reward_N[row]),
                          next_obs_ND[row].copy(), bool(terminated_N[row]),
                          bool(truncated_N[row]))

    def end_episode(self, row: int) -> dict[str, Any]:
        return self.agents[row].end_episode()

    def seed_agent(self, row: int) -> Agent:
        return self.agents[row]

    def load_seed(self, row: int, state: dict[str, Any]) -> None:
        self.agents[row].load_state_dict(state)

    def keep_rows(self, rows: Sequence[int]) -> None:
        self.agents = [self.agents[row] for row in rows]


class StackedDQN(PopulationLearner):
    """DQN, Double DQN and Dueling DQN for N seeds, batched (kfdqn.agents.dqn's
    algorithm: one update per env step once a seed's buffer holds `learning_starts`)."""

    def __init__(self, agents: list[DQNAgent], config: TrainConfig) -> None:
        self.agents = list(agents)
        self.config = config
        first = agents[0]
        self.n_actions = first.n_actions
        self.double = first.double
        self.network = StackedNetwork(first.q_net)
        self.q_names = [name for name, _ in first.q_net.named_parameters()]
        rows = [self._learnable(agent) for agent in agents]
        self.params = RowParameters(rows, requires_grad=True, groups=self._groups())
        self.target = RowParameters([dict(agent.target_net.named_parameters())
                                     for agent in agents], requires_grad=False)
        # The Q-network's columns of a row (alignment padding included): the target's.
        self.q_width = self.target.width
        self.replay = StackedReplay(len(agents), config.buffer_size, first.obs_dim,
                                    config.batch_size, *self._extra_columns())
        self.adam = RowAdam(len(agents), self.params.width, self._adam_groups())
        n = len(agents)
        self.env_steps_N = np.zeros(n, dtype=np.int64)
        self.updates_N = np.zeros(n, dtype=np.int64)
        self.loss_sum_N = torch.zeros(n)
        self.loss_count_N = np.zeros(n, dtype=np.int64)
        self.gamma = np.float32(config.gamma)

    # -- what a seed's row holds ---------------------------------------------------------
    def _learnable(self, agent: DQNAgent) -> dict[str, torch.Tensor]:
        return dict(agent.q_net.named_parameters())

    def _groups(self) -> list[list[str]]:
        """The row's parameter groups (each starts aligned): the Q-network's."""
        return [self.q_names]

    def _adam_groups(self) -> list[tuple[int, int, float]]:
        """(start, end, learning rate) of the columns Adam steps."""
        return [(0, self.params.width, float(self.config.learning_rate))]

    def _extra_columns(self) -> tuple[dict[str, int], dict[str, int]]:
        return {}, {}

    # -- episodes --------------------------------------------------------------------------
    def begin_episode(self, row: int, episode: int) -> None:
        self.agents[row].begin_episode(episode)

    def end_episode(self, row: int) -> dict[str, Any]:
        return {"stage": self.agents[row].stage_name, "loss": self._take_loss(row),
                "knowledge_loss": None, "m": None}

    def _take_loss(self, row: int) -> float | None:
        count = int(self.loss_count_N[row])
        if count == 0:
            return None
        value = float(self.loss_sum_N[row]) / count
        self.loss_sum_N[row] = 0.0
        self.loss_count_N[row] = 0
        return value

    # -- acting ----------------------------------------------------------------------------
    def _q_values(self, obs_ND: np.ndarray) -> torch.Tensor:
        """Q_ω(s, ·) of every row's observation, [N, A]."""
        with torch.no_grad():
            obs_N1D = torch.from_numpy(obs_ND).unsqueeze(1)
            return self.network(self.params.views(), obs_N1D)[:, 0]

    def act(self, obs_ND: np.ndarray) -> np.ndarray:
        greedy_N = self._q_values(obs_ND).argmax(dim=1).numpy()
        return np.array([_epsilon_greedy(agent, int(greedy))
                         for agent, greedy in zip(self.agents, greedy_N, strict=True)],
                        dtype=np.int64)

    # -- learning --------------------------------------------------------------------------
    def observe(self, obs_ND, action_N, reward_N, next_obs_ND, terminated_N, truncated_N):
        done_N = terminated_N | (truncated_N & self.config.terminal_on_truncation)
        discount_N = np.where(done_N, np.float32(0.0), self.gamma).astype(np.float32)
        extra_floats, extra_ints = self._extra_values(obs_ND, next_obs_ND)
        floats = np.concatenate([obs_ND, next_obs_ND, reward_N.reshape(-1, 1).astype(np.float32),
                                 discount_N.reshape(-1, 1), *extra_floats], axis=1)
        ints = np.concatenate([action_N.reshape(-1, 1), *extra_ints], axis=1)
        self.replay.add(np.arange(self.n_rows), floats, ints)
        self.env_steps_N += 1
        ready_N = ((self.replay.size_N >= self.config.learning_starts)
                   & (self.env_steps_N % self.config.train_freq == 0))
        if ready_N.any():
            self.update(ready_N)

    def _extra_values(self, obs_ND, next_obs_ND) -> tuple[list[np.ndarray], list[np.ndarray]]:
        return [], []

    def update(self, ready_N: np.ndarray) -> None:
        """One gradient step for every row where `ready_N`, on a batch of its own buffer
        drawn with its own RNG (rows not ready draw nothing and do not move)."""
        batch_size = self.config.batch_size
        rows = np.flatnonzero(ready_N).tolist()
        index_NB = np.zeros((self.n_rows, batch_size), dtype=np.int64)
        for row in rows:
            index_NB[row] = self.agents[row].rng.integers(0, self.replay.size_N[row],
                                                          size=batch_size)
        batch = self.replay.sample(index_NB)
        ready_t = None if len(rows) == self.n_rows else torch.from_numpy(ready_N)
        losses = self.losses(self.params.views(), batch)
        total_N = sum(losses.values())
        if ready_t is not None:
            total_N = torch.where(ready_t, total_N, torch.zeros(()))
        grad_NP = self.params.gradient(total_N.sum())
        if self.config.max_grad_norm > 0:
            _clip_rows(grad_NP[:, :self.q_width], self.config.max_grad_norm)
        self.adam.step(self.params.table_NP, grad_NP, rows)
        self.after_step()
        self.updates_N += ready_N
        sync_N = ready_N & (self.updates_N % self.config.target_update_interval == 0)
        if sync_N.any():
            synced = torch.from_numpy(np.flatnonzero(sync_N))
            with torch.no_grad():
                self.target.table_NP[synced] = self.params.table_NP[synced, :self.q_width]
        self.record_losses({name: loss.detach() for name, loss in losses.items()}, ready_N)

    def after_step(self) -> None:
        """Anything the algorithm does after the Adam step (KFDQN: the score bounds)."""

    def record_losses(self, losses: dict[str, torch.Tensor], ready_N: np.ndarray) -> None:
        ready_float = torch.from_numpy(ready_N.astype(np.float32))
        self.loss_sum_N += losses["q"] * ready_float
        self.loss_count_N += ready_N

    def losses(self, views: dict[str, torch.Tensor],
               batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Every row's losses, [N] each, by name (`q` here)."""
        return {"q": self._dqn_loss(views, batch)}

    def _next_q(self, next_obs_NBD: torch.Tensor, online: bool
                ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(Q_ω⁻(s', ·), Q_ω(s', ·) when `online`), [N, B, A] each, without gradient:
        both networks in one pass, the target and the online rows stacked on the seed
        axis (2N networks)."""
        n = self.n_rows
        with torch.no_grad():
            if not online:
                return self.network(self.target.views(), next_obs_NBD), None
            both_MP = torch.cat((self.target.table_NP, self.params.table_NP[:, :self.q_width]))
            q_next_MBA = self.network(self.target.views(both_MP), next_obs_NBD.repeat(2, 1, 1))
            return q_next_MBA[:n], q_next_MBA[n:]

    def _dqn_loss(self, views, batch) -> torch.Tensor:
        """½ (Q_ω(s, a) − y)², mean over each row's batch; y from the target network,
        through the online argmax for Double DQN."""
        q_NBA = self.network(views, batch["obs"])
        target_next_NBA, online_next_NBA = self._next_q(batch["next_obs"], self.double)
        with torch.no_grad():
            if online_next_NBA is not None:
                best_NB1 = online_next_NBA.argmax(dim=2, keepdim=True)
                next_value_NB = target_next_NBA.gather(2, best_NB1).squeeze(2)
            else:
                next_value_NB = target_next_NBA.amax(dim=2)
            target_NB = torch.addcmul(batch["reward"], batch["discount"], next_value_NB)
        q_sa_NB = q_NBA.gather(2, batch["action"].unsqueeze(2)).squeeze(2)
        return 0.5 * (q_sa_NB - target_NB).pow(2).mean(dim=1)

    # -- one seed as a single run -----------------------------------------------------------
    def seed_agent(self, row: int) -> DQNAgent:
        """The row's single-run agent with every tensor of the row copied into it (its
        RNG and counters are its own already)."""
        agent = self.agents[row]
        values = self.params.row(row)
        with torch.no_grad():
            for name, parameter in agent.q_net.named_parameters():
                parameter.copy_(values[name])
            target_values = self.target.row(row)
            for name, parameter in agent.target_net.named_parameters():
                parameter.copy_(target_values[name])
        self._seed_extra(row, agent, values)
        agent.buffer.load_state_dict(self.replay.seed_state(row))
        self._write_optimizer(row, agent)
        agent.env_steps = int(self.env_steps_N[row])
        agent.updates = int(self.updates_N[row])
        return agent

    def _seed_extra(self, row: int, agent: DQNAgent, values: dict[str, torch.Tensor]) -> None:
        """Copy the algorithm's other row values into the agent (KFDQN: θ, θ⁻)."""

    def _optimizer_names(self, agent: DQNAgent) -> list[tuple[str, torch.Tensor]]:
        """(row name, parameter) of every tensor the agent's optimizer steps, in order."""
        return list(agent.q_net.named_parameters())

    def _write_optimizer(self, row: int, agent: DQNAgent) -> None:
        """The row's Adam moments as the agent's torch Adam state (its state_dict format)."""
        steps = float(self.adam.steps_N[row])
        moments = self.params.views(self.adam.exp_avg_NP)
        squares = self.params.views(self.adam.exp_avg_sq_NP)
        agent.optimizer.state.clear()
        if steps == 0:
            return
        for name, parameter in self._optimizer_names(agent):
            agent.optimizer.state[parameter] = {
                "step": torch.tensor(steps, dtype=torch.float32),
                "exp_avg": moments[name][row].clone(),
                "exp_avg_sq": squares[name][row].clone()}

    def load_seed(self, row: int, state: dict[str, Any]) -> None:
        """Continue a seed from its checkpoint (a single run's agent state)."""
        agent = self.agents[row]
        agent.load_state_dict(state)
        self.params.set_row(row, self._learnable(agent))
        self.target.set_row(row, dict(agent.target_net.named_parameters()))
        self.replay.load_seed_state(row, state["buffer"])
        named = self._optimizer_names(agent)
        saved = [agent.optimizer.state.get(parameter) for _, parameter in named]
        with torch.no_grad():
            moments = self.params.views(self.adam.exp_avg_NP)
            squares = self.params.views(self.adam.exp_avg_sq_NP)
            for (name, _), entry in zip(named, saved, strict=True):
                moments[name][row] = 0.0 if entry is None else entry["exp_avg"]
                squares[name][row] = 0.0 if entry is None else entry["exp_avg_sq"]
            self.adam.steps_GN[:, row] = (float(saved[0]["step"]) if saved[0] is not None
                                          else 0.0)
        self.env_steps_N[row] = agent.env_steps
        self.updates_N[row] = agent.updates
        self._load_extra(row, agent)

    def _load_extra(self, row: int, agent: DQNAgent) -> None:
        """Read the algorithm's other row state back from the agent (KFDQN: θ)."""

    def keep_rows(self, rows: Sequence[int]) -> None:
        index = torch.tensor(list(rows), dtype=torch.int64)
        self.agents = [self.agents[row] for row in rows]
        self.params.keep_rows(index)
        self.target.keep_rows(index)
        self.adam.keep_rows(index)
        self.replay.keep_rows(index.numpy())
        self.env_steps_N = self.env_steps_N[index.numpy()]
        self.updates_N = self.updates_N[index.numpy()]
        self.loss_sum_N = self.loss_sum_N.index_select(0, index)
        self.loss_count_N = self.loss_count_N[index.numpy()]


class StackedKFDQN(StackedDQN):
    """KFDQN for N seeds, batched: kfdqn.agents.kfdqn's algorithm (docs/algorithm.md),
    with each seed's stage, m and controller decided by its own agent, and the fuzzy
    rule firing ζ(s) of every seed's observation computed in one call (the memberships
    are the file's, the same for every seed; each seed has its own consequents θ)."""

    def __init__(self, agents: list[KFDQNAgent], config: TrainConfig) -> None:
        first = agents[0]
        self.knowledge = first.written  # ζ only: the memberships every seed shares
        self.n_rules = first.n_rules
        self.use_hyl = first.use_hyl
        self.update_knowledge = first.update_knowledge
        self.score_scale = first.score_scale
        super().__init__(agents, config)
        with torch.no_grad():
            self.guide_NAR = torch.stack([agent.guide.theta.detach().clone()
                                          for agent in agents])
        self.written_AR = first.written.theta.detach().clone()
        self.theta_bounds = first._theta_bounds
        self.anchor = float(config.knowledge_anchor)
        self.knowledge_sum_N = torch.zeros(len(agents))
        self._zeta_one = first.written.zeta_one
        # (the last step's s' [N, D], its ζ [N, R]): the next step's s, mostly
        self._next_zeta: tuple[np.ndarray, np.ndarray] | None = None
        self._zeta_obs_NR: np.ndarray | None = None
        self._af_obs_N: np.ndarray | None = None
        self.returns_N = np.zeros(len(agents))
        self._refresh_episode_state()

    def _learnable(self, agent: KFDQNAgent) -> dict[str, torch.Tensor]:
        values = dict(agent.q_net.named_parameters())
        values[KNOWLEDGE] = agent.learner.theta
        return values

    def _groups(self) -> list[list[str]]:
        return [self.q_names, [KNOWLEDGE]]

    def _adam_groups(self) -> list[tuple[int, int, float]]:
        q_rate = float(self.config.learning_rate)
        knowledge_rate = float(self.config.knowledge_learning_rate)
        if knowledge_rate == q_rate:  # one call (the padding between stays zero)
            return [(0, self.params.width, q_rate)]
        return [(0, self.q_width, q_rate), (self.q_width, self.params.width, knowledge_rate)]

    def _extra_columns(self) -> tuple[dict[str, int], dict[str, int]]:
        return {"zeta": self.n_rules}, {"af": 2}

    # -- episodes ----------------------------------------------------------------------------
    def begin_episode(self, row: int, episode: int) -> None:
        self.agents[row].begin_episode(episode)
        self._refresh_episode_state()

    def _refresh_episode_state(self) -> None:
        """Per-row copies of what an episode fixes: guided or not, and m."""
        guided = [agent.stage == "guided" for agent in self.agents]
        self.guided_N = torch.tensor(guided)
        self.any_guided, self.all_guided = any(guided), all(guided)
        # Which acting values some row may need (`act`): its controller's.
        hybrid_stage = [(agent.controller, agent.stage == "hybrid") for agent in self.agents]
        self.uses = {"q": any(name == "q" for name, _ in hybrid_stage),
                     "rules": any(name == "rules" and late for name, late in hybrid_stage),
                     "hybrid": any(name != "q" and late for name, late in hybrid_stage)}
        self.m_N1 = torch.tensor([[float(agent.m)] for agent in self.agents])

    def end_episode(self, row: int) -> dict[str, Any]:
        agent = self.agents[row]
        if agent.trust is not None:
            agent.trust.record(agent.controller, agent.episode, float(self.returns_N[row]))
        self.returns_N[row] = 0.0
        knowledge_loss = self._take_knowledge_loss(row)
        if self.update_knowledge and (agent.episode + 1) % self.config.knowledge_sync == 0:
            self._sync_knowledge(row)
        return {"stage": agent.stage, "loss": self._take_loss(row),
                "knowledge_loss": knowledge_loss,
                "m": agent.m if agent.stage == "hybrid" else None,
                "controller": agent.controller}

    def _take_knowledge_loss(self, row: int) -> float | None:
        # The knowledge learns at every update the Q-network does (when it learns at all).
        count = int(self.loss_count_N[row])
        if count == 0 or not self.update_knowledge:
            return None
        value = float(self.knowledge_sum_N[row]) / count
        self.knowledge_sum_N[row] = 0.0
        return value

    def _sync_knowledge(self, row: int) -> None:
        """θ ← θ⁻ for one seed, and its buffer's cached a_f(s), a_f(s') under the new θ."""
        with torch.no_grad():
            theta_AR = self.params.views()[KNOWLEDGE][row].detach().clone()
            self.guide_NAR[row] = theta_AR
            if self.replay.size_N[row]:
                zeta_SR = torch.from_numpy(np.ascontiguousarray(self.replay.column(row, "zeta")))
                next_obs_SD = torch.from_numpy(
                    np.ascontiguousarray(self.replay.column(row, "next_obs")))
                af_S2 = self.replay.column(row, "af")
                af_S2[:, 0] = (zeta_SR @ theta_AR.T).argmax(dim=1).numpy()
                af_S2[:, 1] = (self.knowledge.zeta(next_obs_SD) @ theta_AR.T).argmax(dim=1).numpy()

    # -- acting ------------------------------------------------------------------------------
    def _zeta_rows(self, obs_ND: np.ndarray) -> np.ndarray:
        """ζ(s) of every row's observation, [N, R]: row by row with the module's
        one-observation path (`zeta_one`, what a single run computes), so that a seed's
        values never depend on the other rows (a batched call's matmul rounds a row
        differently with the batch around it). A row whose observation is the s' of the
        last step reuses that step's ζ(s')."""
        zeta_NR = np.empty((len(obs_ND), self.n_rules), dtype=np.float32)
        cached = self._next_zeta
        for row, obs in enumerate(obs_ND):
            if cached is not None and np.array_equal(cached[0][row], obs):
                zeta_NR[row] = cached[1][row]
            else:
                zeta_NR[row] = self._zeta_one(obs)
        return zeta_NR

    def act(self, obs_ND: np.ndarray) -> np.ndarray:
        zeta_NR = self._zeta_rows(obs_ND)
        # Only what some row's controller may use this episode is computed (in the
        # guided stage, no row needs Q at all).
        written_N = hybrid_N = greedy_N = None
        with torch.no_grad():
            zeta_t = torch.from_numpy(zeta_NR)
            scores_NA = torch.bmm(self.guide_NAR, zeta_t.unsqueeze(2)).squeeze(2)
            af_N = scores_NA.argmax(dim=1).numpy()
            if self.uses["rules"]:
                written_N = (zeta_t @ self.written_AR.T).argmax(dim=1).numpy()
            if self.uses["q"] or self.uses["hybrid"]:
                q_NA = self._q_values(obs_ND)
                greedy_N = q_NA.argmax(dim=1).numpy()
            if self.uses["hybrid"]:
                h1, h2 = self.config.h1, self.config.h2
                mixed_NA = (h1 * torch.softmax(self.score_scale * scores_NA, dim=1)
                            + h2 * torch.softmax(q_NA, dim=1))
                hybrid_N = mixed_NA.argmax(dim=1).numpy()
        self._zeta_obs_NR, self._af_obs_N = zeta_NR, af_N
        actions = np.empty(self.n_rows, dtype=np.int64)
        for row, agent in enumerate(self.agents):
            if agent.controller == "q":
                actions[row] = _epsilon_greedy(agent, int(greedy_N[row]))
            elif agent.controller == "rules" and agent.stage == "hybrid":
                actions[row] = written_N[row]
            elif agent.rng.random() < self.config.hyas_eps or agent.stage == "guided":
                actions[row] = af_N[row]  # Algorithm 1, lines 1–5
            else:
                actions[row] = hybrid_N[row]  # line 7, eq. 16
        return actions

    def _extra_values(self, obs_ND, next_obs_ND) -> tuple[list[np.ndarray], list[np.ndarray]]:
        self._next_zeta = None
        zeta_next_NR = self._zeta_rows(next_obs_ND)
        self._next_zeta = (next_obs_ND, zeta_next_NR)
        with torch.no_grad():
            af_next_N = torch.bmm(self.guide_NAR,
                                  torch.from_numpy(zeta_next_NR).unsqueeze(2)).argmax(dim=1)
        af_N2 = np.stack([self._af_obs_N, af_next_N.view(-1).numpy()], axis=1)
        return [self._zeta_obs_NR], [af_N2]

    def observe(self, obs_ND, action_N, reward_N, next_obs_ND, terminated_N, truncated_N):
        self.returns_N += reward_N
        super().observe(obs_ND, action_N, reward_N, next_obs_ND, terminated_N, truncated_N)

    # -- learning ------------------------------------------------------------------------------
    def losses(self, views, batch) -> dict[str, torch.Tensor]:
        losses = {"q": self._q_loss(views, batch)}
        if self.update_knowledge:
            losses["knowledge"] = self._knowledge_loss(views, batch)
        return losses

    def _q_loss(self, views, batch) -> torch.Tensor:
        """Per row: cross-entropy towards a_f(s) in the guided stage (eq. 19), else the
        HYL loss (eq. 18) with the row's m, or DQN's under the no-hyl ablation."""
        af_NB2 = batch["af"]
        q_NBA = self.network(views, batch["obs"])
        if self.all_guided:
            return self._guided_loss(q_NBA, af_NB2)
        if not self.use_hyl:
            td_N = self._dqn_loss(views, batch)
        else:
            target_next_NBA, online_next_NBA = self._next_q(batch["next_obs"], online=True)
            with torch.no_grad():
                greedy_NB = target_next_NBA.amax(dim=2)
                guided_NB = online_next_NBA.gather(2, af_NB2[:, :, 1:2]).squeeze(2)
                # lerp(guided, greedy, m) = m·greedy + (1 − m)·guided
                target_NB = torch.addcmul(batch["reward"], batch["discount"],
                                          torch.lerp(guided_NB, greedy_NB, self.m_N1))
            q_sa_NB = q_NBA.gather(2, batch["action"].unsqueeze(2)).squeeze(2)
            td_N = 0.5 * (q_sa_NB - target_NB).pow(2).mean(dim=1)
        if not self.any_guided:
            return td_N
        return torch.where(self.guided_N, self._guided_loss(q_NBA, af_NB2), td_N)

    def _guided_loss(self, q_NBA: torch.Tensor, af_NB2: torch.Tensor) -> torch.Tensor:
        """Eq. 19 per row: cross-entropy of Q_ω(s, ·) towards the rules' a_f(s)."""
        n, batch_size = q_NBA.shape[:2]
        return F.cross_entropy(q_NBA.reshape(n * batch_size, -1), af_NB2[:, :, 0].reshape(-1),
                               reduction="none").view(n, batch_size).mean(dim=1)

    def _knowledge_loss(self, views, batch) -> torch.Tensor:
        """Eq. 13 per row: CE(score_scale·ζ(s)·θ⁻ᵀ, a) over its batch, plus the anchor
        (λ/2)·‖θ⁻ − θ₀‖² when `knowledge_anchor` is set."""
        n, batch_size = self.n_rows, self.config.batch_size
        theta_NAR = views[KNOWLEDGE]
        logits_NBA = torch.bmm(batch["zeta"], theta_NAR.transpose(1, 2))
        if self.score_scale != 1.0:
            logits_NBA = self.score_scale * logits_NBA
        loss_N = F.cross_entropy(logits_NBA.reshape(n * batch_size, -1),
                                 batch["action"].reshape(-1),
                                 reduction="none").view(n, batch_size).mean(dim=1)
        if self.anchor:
            offset_NAR = theta_NAR - self.written_AR
            loss_N = loss_N + 0.5 * self.anchor * offset_NAR.pow(2).sum(dim=(1, 2))
        return loss_N

    def after_step(self) -> None:
        if self.update_knowledge and self.theta_bounds is not None:
            with torch.no_grad():
                self.params.table_NP[:, self.q_width:].clamp_(*self.theta_bounds)

    def record_losses(self, losses: dict[str, torch.Tensor], ready_N: np.ndarray) -> None:
        super().record_losses(losses, ready_N)
        if "knowledge" in losses:
            self.knowledge_sum_N += losses["knowledge"] * torch.from_numpy(
                ready_N.astype(np.float32))

    # -- one seed as a single run --------------------------------------------------------------
    def _seed_extra(self, row: int, agent: KFDQNAgent, values: dict[str, torch.Tensor]) -> None:
        for module, theta in ((agent.learner, values[KNOWLEDGE]),
                              (agent.guide, self.guide_NAR[row])):
            state = module.state_dict()
            state["theta"] = theta.clone()
            module.load_state_dict(state)  # refreshes the module's derived constants
        agent._refresh_guide_copies()

    def _optimizer_names(self, agent: KFDQNAgent) -> list[tuple[str, torch.Tensor]]:
        names = super()._optimizer_names(agent)
        if self.update_knowledge:
            names.append((KNOWLEDGE, agent.learner.theta))
        return names

    def _load_extra(self, row: int, agent: KFDQNAgent) -> None:
        with torch.no_grad():
            self.guide_NAR[row] = agent.guide.theta.detach()
        self._refresh_episode_state()

    def keep_rows(self, rows: Sequence[int]) -> None:
        super().keep_rows(rows)
        index = torch.tensor(list(rows), dtype=torch.int64)
        self.guide_NAR = self.guide_NAR.index_select(0, index)
        self.knowledge_sum_N = self.knowledge_sum_N.index_select(0, index)
        self.returns_N = self.returns_N[index.numpy()]
        self._next_zeta = None
        self._refresh_episode_state()


def _epsilon_greedy(agent: DQNAgent, greedy: int) -> int:
    """DQN's ε-greedy choice with the seed's own RNG, drawn as its single run draws."""
    if agent.rng.random() < agent.epsilon:
        return int(agent.rng.integers(agent.n_actions))
    return greedy


def _clip_rows(grad_NP: torch.Tensor, max_norm: float) -> None:
    """Scale each row's gradient to a norm of at most `max_norm`, as
    `torch.nn.utils.clip_grad_norm_` does for one seed's Q-network."""
    norm_N1 = grad_NP.pow(2).sum(dim=1, keepdim=True).sqrt()
    grad_NP.mul_(torch.clamp(max_norm / (norm_N1 + 1e-6), max=1.0))


def build_population(agents: list[Agent], config: TrainConfig) -> PopulationLearner:
    """The batched learner for the agents' algorithm where there is one, else the agents
    side by side (`SeparateAgents`)."""
    first = agents[0]
    try:
        if type(first) is KFDQNAgent and first.cache_firing and _float32(first):
            network_program(first.q_net)
            return StackedKFDQN(agents, config)  # type: ignore[arg-type]
        if type(first) is DQNAgent:
            network_program(first.q_net)
            return StackedDQN(agents, config)  # type: ignore[arg-type]
    except UnsupportedNetwork:
        pass
    return SeparateAgents(agents)


def _float32(agent: KFDQNAgent) -> bool:
    return all(p.dtype == torch.float32 for p in agent.learner.parameters()) and math.isfinite(
        agent.score_scale)
