"""KFDQN: a DQN guided by a compiled fuzzy knowledge module (paper section 4).

As docs/algorithm.md states:

* stage 1 ("guided", episodes < ep_t): the knowledge acts (Algorithm 1, lines 4–5);
  each update trains Q_ω by cross-entropy on the knowledge's action a_f(s) (eq. 19);
* stage 2 ("hybrid"): each episode is given to a controller (`trust.py`): the rules
  alone as written (θ₀, frozen), the paper's HYAS (with probability e the action is
  a_f, otherwise hy_a = argmax(h1·softmax(kf_θ(s)) + h2·softmax(Q_ω(s))), eq. 16), or
  ε-greedy Q. With `trust = "evidence"` (default) the controller with the best recent
  returns gets most episodes and is the deployed agent; with `trust = "fixed"` (the
  paper) HYAS acts in every episode. Each update uses the HYL target (eq. 18)
  y = r + γ(1 − terminated)[m·max_a' Q_ω⁻(s', a') + n·Q_ω(s', a_f(s'))], n = 1 − m,
  except while Q alone has done better than the rules alone, or the evidence is
  uninformative (`ControllerTrust.uninformative`), when the rules' action loses its
  say (m = 1);
* every update, the learning copy kf_θ⁻ takes a cross-entropy step towards the
  buffer's action (eq. 13), its scores then clipped to the file's range of output
  scores if `knowledge_bounds = "terms"` (off by default); every `knowledge_sync`
  episodes θ ← θ⁻. `knowledge_anchor` λ adds (λ/2)·‖θ⁻ − θ₀‖² to that loss, pulling
  θ⁻ back to the written consequents θ₀ (the robot envs default to λ = 1);
* ω⁻ ← ω every `target_update_interval` updates.

Speed: with fixed memberships the normalised rule firing ζ(s) never changes and the
guide's θ changes only at a sync. So ζ is computed once per env step (for s'; it is the
next step's s), and the replay buffer keeps, per transition, ζ(s) and the knowledge's
actions (a_f(s), a_f(s')) under the current θ, recomputed for the whole buffer at each
sync. An update then needs no knowledge evaluation for a_f, and the knowledge step
(eq. 13) is a cross-entropy on ζ(s)·θ⁻ᵀ stepped by the same Adam (the losses share no
parameter, so this equals two separate optimisers). Its gradient is written out with
the very kernels autograd would run (`_set_knowledge_grad`; bit for bit the same), as
the graph's per-node cost was most of that step. This is the same computation as
evaluating the modules on every batch; with learned memberships (ζ changes) the
modules are evaluated in full instead, and the knowledge loss goes through the Q-loss's
backward pass.

Per env step, ζ(s') comes from `FuzzyKnowledge.zeta_one`. For a small rule base it is
plain Python floats (`zeta_one_floats`, equal to `zeta` to float32 rounding), and so are
the scores θ·ζ, a_f and the hybrid action: a numpy or torch call on a handful of numbers
costs more than the arithmetic. The HYL target's Q_ω(s') runs a plain MLP's ops without
the module calls. Every other shortcut gives exactly the numbers of the computation it
replaces (tests/test_training_kfdqn_fast_paths.py).

The knowledge's softmax is softmax(score_scale · scores), as `FuzzyKnowledge.probs`;
a_f = argmax of the scores (softmax with a positive scale keeps the argmax; ties go to
the lowest index in both).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from operator import mul
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from kfdqn.agents.base import obs_tensor
from kfdqn.agents.dqn import DQNAgent
from kfdqn.agents.trust import ControllerTrust
from kfdqn.config import TrainConfig


def hyl_target(reward_B: torch.Tensor, discount_B: torch.Tensor, target_next_BA: torch.Tensor,
               online_next_BA: torch.Tensor, af_next_B: torch.Tensor, m: float) -> torch.Tensor:
    """Eq. 18: r + γ(1 − done)·[m·max_a' Q_ω⁻(s', a') + (1 − m)·Q_ω(s', a_f(s'))],
    with `discount_B` = γ(1 − done); `af_next_B` is [B] or [B, 1]."""
    greedy_B = target_next_BA.amax(dim=1)
    af_next_B1 = af_next_B if af_next_B.dim() == 2 else af_next_B.view(-1, 1)
    guided_B = online_next_BA.gather(1, af_next_B1).view(-1)
    # lerp(guided, greedy, m) = m·greedy + (1 − m)·guided
    return torch.addcmul(reward_B, discount_B, torch.lerp(guided_B, greedy_B, m))


def hybrid_action(scores_A: Sequence[float], q_A: Sequence[float], score_scale: float,
                  h1: float, h2: float) -> int:
    """Eq. 16 for one state: argmax(h1·softmax(score_scale·kf) + h2·softmax(Q)), ties to
    the lowest index. Plain Python: for a handful of actions it beats array calls."""
    k_A = list(scores_A)
    if score_scale != 1.0:  # x·1.0 is x exactly: skip it
        k_A = [score_scale * v for v in k_A]
    q = list(q_A)
    exp = math.exp
    if len(k_A) == 2 and len(q) == 2:
        # Two actions (CartPole): the same float operations as below, unrolled.
        (k0, k1), (q0, q1) = k_A, q
        k_top, q_top = max(k0, k1), max(q0, q1)
        k0, k1 = exp(k0 - k_top), exp(k1 - k_top)
        q0, q1 = exp(q0 - q_top), exp(q1 - q_top)
        k_weight, q_weight = h1 / (k0 + k1), h2 / (q0 + q1)
        return 1 if k_weight * k1 + q_weight * q1 > k_weight * k0 + q_weight * q0 else 0
    k_top, q_top = max(k_A), max(q)
    k_exp = [exp(v - k_top) for v in k_A]
    q_exp = [exp(v - q_top) for v in q]
    k_weight, q_weight = h1 / sum(k_exp), h2 / sum(q_exp)
    mixed = [k_weight * a + q_weight * b for a, b in zip(k_exp, q_exp, strict=True)]
    return mixed.index(max(mixed))


class KFDQNAgent(DQNAgent):
    """The KFDQN learner. `knowledge` is the compiled rules (a FuzzyKnowledge); the agent
    keeps it as the guiding module θ and makes the learning copy θ⁻ from it."""

    acting_modules = ("q_net", "guide")

    def __init__(self, obs_dim: int, n_actions: int, config: TrainConfig,
                 rng: np.random.Generator, knowledge: torch.nn.Module, obs_bounds=None) -> None:
        ablations = set(config.ablations)
        self.use_hyas = "no-hyas" not in ablations
        self.use_hyl = "no-hyl" not in ablations
        self.update_knowledge = "no-update" not in ablations
        # Fixed at the start: a resumed run that trains longer keeps its stage 1
        # (`load_state_dict`), as `guided_share` would otherwise lengthen it.
        self.guided_episodes = (0 if "no-pretrain" in ablations
                                else config.guided_stage_episodes())
        self.score_scale = float(getattr(knowledge, "score_scale", 1.0))

        self.guide = knowledge
        self.learner = copy.deepcopy(knowledge)
        # The rules as written, never trained: the `rules` controller and the fallback.
        self.written = copy.deepcopy(knowledge)
        for p in (*self.guide.parameters(), *self.written.parameters()):
            p.requires_grad_(False)
        if config.knowledge_init == "random":
            theta = self.learner.theta
            with torch.no_grad():
                low, high = float(theta.min()), float(theta.max())
                if high <= low:
                    low, high = 0.0, 1.0
                generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
                theta.copy_(low + (high - low) * torch.rand(theta.shape, generator=generator))
        # θ₀ for the knowledge_anchor pull: the consequents as the author wrote them.
        self.knowledge_anchor = float(config.knowledge_anchor)
        self._theta_rules = knowledge.theta.detach().clone()
        self.n_rules = int(self.guide.theta.shape[1])
        self.cache_firing = (not config.learn_memberships) and _firing_matches(self.guide, obs_dim)
        extra = ({"zeta": self.n_rules, "af": (2, np.int64)} if self.cache_firing else None)
        super().__init__(obs_dim, n_actions, config, rng, buffer_extra_dims=extra,
                         obs_bounds=obs_bounds)
        self.stage = "guided"
        self.m = config.m_start
        # Who acts this episode (trust.py); with trust = "fixed" the hybrid always does.
        self.trust = (ControllerTrust(config.trust_window, config.trust_explore,
                                      config.trust_span)
                      if config.trust == "evidence" else None)
        self.controller = "rules"
        self._episode_return = 0.0
        # knowledge_bounds = "terms": θ⁻ stays within the scores the file wrote.
        low, high = float(self._theta_rules.min()), float(self._theta_rules.max())
        self._theta_bounds = ((low, high) if config.knowledge_bounds == "terms" and high > low
                              else None)
        # One-slot cache: (observation array, (ζ(obs), kf_θ(obs), a_f(obs))), or None.
        self._slot: tuple[np.ndarray, tuple[Sequence[float], list[float], int]] | None = None
        # θ⁻ᵀ as one long-lived view (autograd routes its gradient to θ⁻), and the running
        # sums of the Q loss and the knowledge loss of the episode.
        self._learner_theta_T = self.learner.theta.t()
        self._loss_sums_2 = torch.zeros(2)
        # ζ of one numpy observation (FuzzyKnowledge has it; other modules use `zeta`),
        # and, for a small rule base, as Python floats.
        self._zeta_one = getattr(self.guide, "zeta_one", None)
        self._zeta_one_floats = getattr(self.guide, "zeta_one_floats", None)
        self._refresh_guide_copies()
        self._written_np = self.written.theta.detach().numpy()
        self._written_rows = self._written_np.astype(np.float64).tolist()
        # Eq. 13's gradient by hand (`_set_knowledge_grad`) when θ⁻ is the only learned
        # knowledge parameter and ζ(s) comes from the buffer.
        learned = [p for p in self.learner.parameters() if p.requires_grad]
        self._explicit_knowledge_grad = (
            self.update_knowledge and self.cache_firing and len(learned) == 1
            and learned[0] is self.learner.theta)
        # Row a: the gradient of the batch-mean nll_loss w.r.t. one row of log-probs
        # whose target is a; −(1/B) computed as the kernel does, in the loss's dtype.
        dtype = self.learner.theta.dtype
        self._nll_grad_AA = torch.zeros((n_actions, n_actions), dtype=dtype)
        self._nll_grad_AA.fill_diagonal_(float(-(torch.ones((), dtype=dtype)
                                                 / torch.tensor(float(config.batch_size),
                                                                dtype=dtype))))
        # The layers of Q_ω, when it is a plain MLP, to run its no-grad forward on s'
        # without the module-call overhead (the same ops, see `_q_next_online`).
        self._q_layers = _plain_layers(self.q_net)
        self._af_next_view: tuple[torch.Tensor, torch.Tensor] | None = None
        self._learner_theta = self.learner.theta  # a module attribute lookup per use
        self._learner_theta_T_data = self.learner.theta.detach().t()

    def _make_optimizer(self) -> torch.optim.Optimizer:
        # One Adam with a group per module: Adam is per-parameter, so this is the same
        # as two optimisers, with one backward and one step per env step.
        params = list(self.q_net.parameters())
        groups = [{"params": params, "lr": self.config.learning_rate}]
        if self.update_knowledge:
            knowledge_params = [p for p in self.learner.parameters() if p.requires_grad]
            if self.config.knowledge_learning_rate == self.config.learning_rate:
                params.extend(knowledge_params)  # one group: one fused kernel call
            else:
                groups.append({"params": knowledge_params,
                               "lr": self.config.knowledge_learning_rate})
        return torch.optim.Adam(groups, fused=True)

    # -- episodes -------------------------------------------------------------------
    def begin_episode(self, episode: int) -> None:
        super().begin_episode(episode)  # ε of the q controller and the no-hyas ablation
        self._episode_return = 0.0
        if episode < self.guided_episodes:
            self.stage, self.m = "guided", self.config.m_start
            self.controller = "rules"
        else:
            i = episode - self.guided_episodes
            c = self.config
            self.stage = "hybrid"
            self.m = c.m_end + (c.m_start - c.m_end) * math.exp(-i)
            if self._q_beats_rules():
                self.m = 1.0  # the plain DQN target: see `_q_beats_rules`
            if not self.use_hyas:
                self.controller = "q"
            elif self.trust is None:
                self.controller = "hybrid"
            else:
                self.controller = self.trust.choose(self.rng)

    def observe(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray,
                terminated: bool, truncated: bool) -> None:
        self._episode_return += reward
        super().observe(obs, action, reward, next_obs, terminated, truncated)

    def end_episode(self) -> dict[str, Any]:
        q_sum, knowledge_sum = self._loss_sums_2.tolist()
        self._loss_sums_2.zero_()
        self._loss_sum = torch.tensor(q_sum)
        self._knowledge_loss_sum = knowledge_sum
        if self.trust is not None:
            self.trust.record(self.controller, self.episode, self._episode_return)
        if self.update_knowledge and (self.episode + 1) % self.config.knowledge_sync == 0:
            self.sync_knowledge()
        return {
            "stage": self.stage,
            "loss": self._take_loss(),
            "knowledge_loss": self._take_knowledge_loss(),
            "m": self.m if self.stage == "hybrid" else None,
            "controller": self.controller,
        }

    @property
    def leader(self) -> str:
        """The controller the evidence favours (always "hybrid" with fixed trust, "q"
        under the no-hyas ablation): the one the deployed agent acts as."""
        if not self.use_hyas:
            return "q"
        return "hybrid" if self.trust is None else self.trust.leader

    def greedy_weights(self) -> tuple[float, float]:
        """(h1, h2) of the greedy agent's argmax(h1·softmax(kf) + h2·softmax(Q)):
        the config's for the hybrid (kf = the learned rules, `guide`), (1, 0) for the
        rules alone (kf = the rules as written, `written`), (0, 1) for Q alone."""
        return {"hybrid": (self.config.h1, self.config.h2), "q": (0.0, 1.0),
                "rules": (1.0, 0.0)}[self.leader]

    def greedy_knowledge(self) -> torch.nn.Module:
        """The rules whose scores kf the greedy agent reads: the rules as written while
        they lead, else the learned guide."""
        return self.written if self.leader == "rules" else self.guide

    def _q_beats_rules(self) -> bool:
        """True when Q alone has done better than the rules alone on the evidence, or
        the evidence is uninformative (nothing has worked yet, and Q leads). The rules'
        action a_f(s') then loses its say in HYL's target (m = 1 for the episode), so
        that wrong rules do not bias Q towards the value of following them."""
        if self.trust is None:
            return False
        if self.trust.uninformative:
            return True
        rules_mean = self.trust.mean_return("rules")
        q_mean = self.trust.mean_return("q")
        return rules_mean is not None and q_mean is not None and q_mean > rules_mean

    def sync_knowledge(self) -> None:
        """θ ← θ⁻ (through state_dict, so the module refreshes its derived constants),
        then bring every cached a_f up to date with the new θ."""
        self.guide.load_state_dict(self.learner.state_dict())
        self._refresh_guide_copies()
        if self.cache_firing and self.buffer.size:
            with torch.no_grad():
                theta_T = self.guide.theta.T
                af_N2 = self.buffer.column("af")
                zeta_NR = torch.from_numpy(self.buffer.column("zeta"))
                next_obs_ND = torch.from_numpy(self.buffer.column("next_obs"))
                af_N2[:, 0] = (zeta_NR @ theta_T).argmax(dim=1).numpy()
                af_N2[:, 1] = (self.guide.zeta(next_obs_ND) @ theta_T).argmax(dim=1).numpy()

    # -- knowledge evaluation ---------------------------------------------------------
    def _refresh_guide_copies(self) -> None:
        """Take θ again after it changed (sync, checkpoint load): as a numpy view and as
        rows of Python floats. Forget the cached knowledge of the last observation."""
        self._theta_np = self.guide.theta.detach().numpy()
        self._theta_rows = self._theta_np.astype(np.float64).tolist()
        self._slot = None

    def _knowledge_of(self, obs: np.ndarray) -> tuple[Sequence[float], list[float], int]:
        """(ζ(obs), kf_θ(obs), a_f(obs)) for one observation: ζ as numpy or a list of
        floats, the scores as a list of floats. One slot of cache keyed by the array's
        identity: the s' of a step is the s of the next (the loop owns these arrays and
        never mutates them), so ζ is computed once per env step."""
        slot = self._slot
        if slot is not None and obs is slot[0]:
            return slot[1]
        zeta_R = self._zeta_one_floats(obs) if self._zeta_one_floats is not None else None
        if zeta_R is not None:
            # Small rule base: θ·ζ in double precision, as A dot products of R floats.
            scores_A = [sum(map(mul, row, zeta_R)) for row in self._theta_rows]
        else:
            if self._zeta_one is not None:
                zeta_R = self._zeta_one(obs)  # a fresh array: no copy
            else:
                with torch.no_grad():
                    zeta_R = self.guide.zeta(obs_tensor(obs)).numpy()[0]
            scores_A = (self._theta_np @ zeta_R).tolist()
        knowledge = (zeta_R, scores_A, _argmax(scores_A))
        self._slot = (obs, knowledge)
        return knowledge

    def _guide_scores_A(self, obs: np.ndarray) -> list[float]:
        """kf_θ(obs) for one observation, as floats (single-row work is cheaper there)."""
        if self.cache_firing:
            return self._knowledge_of(obs)[1]
        with torch.no_grad():
            return self.guide(obs_tensor(obs)).tolist()[0]

    def _written_action(self, obs: np.ndarray) -> int:
        """argmax kf_θ₀(obs): the action of the rules as written."""
        if self.cache_firing:
            zeta_R = self._knowledge_of(obs)[0]
            if isinstance(zeta_R, list):
                return _argmax([sum(map(mul, row, zeta_R)) for row in self._written_rows])
            return _argmax((self._written_np @ zeta_R).tolist())
        with torch.no_grad():
            return _argmax(self.written(obs_tensor(obs)).tolist()[0])

    def _q_values_A(self, obs: np.ndarray) -> list[float]:
        with torch.no_grad():
            return self.q_net(obs_tensor(obs)).tolist()[0]

    # -- acting ---------------------------------------------------------------------------
    def act(self, obs: np.ndarray) -> int:
        if self.controller == "q":
            # ε-greedy on Q alone, as a DQN explores. Not `DQNAgent.act`: its greedy
            # step calls `self.greedy_action`, which here acts as the leading controller,
            # so Q's episodes were the leader's until this was found (docs/algorithm.md).
            if self.rng.random() < self.epsilon:
                return int(self.rng.integers(self.n_actions))
            return _argmax(self._q_values_A(obs))
        if self.controller == "rules" and self.stage == "hybrid":
            return self._written_action(obs)
        p = self.rng.random()
        if self.cache_firing:
            _, scores_A, af = self._knowledge_of(obs)
        else:
            scores_A = self._guide_scores_A(obs)
            af = _argmax(scores_A)
        if p < self.config.hyas_eps or self.stage == "guided":  # Algorithm 1, lines 1–5
            return af
        return hybrid_action(scores_A, self._q_values_A(obs), self.score_scale,  # line 7
                             self.config.h1, self.config.h2)

    def greedy_action(self, obs: np.ndarray, policy: str = "agent") -> int:
        """`agent`: the leading controller without exploration (the hybrid action
        without HYAS's e-branch, argmax Q, or the written rules; see `greedy_weights`);
        `q`: argmax Q_ω; `knowledge`: a_f, the learned rules; `rules`: the rules as
        written."""
        leader = self.leader if policy == "agent" else policy
        if leader == "rules":
            return self._written_action(obs)
        if leader == "knowledge":
            return _argmax(self._guide_scores_A(obs))
        q_A = self._q_values_A(obs)
        if leader == "q":
            return _argmax(q_A)
        return hybrid_action(self._guide_scores_A(obs), q_A, self.score_scale, self.config.h1,
                             self.config.h2)

    # -- learning ---------------------------------------------------------------------------
    def _extra_columns(self, obs: np.ndarray,
                       next_obs: np.ndarray) -> dict[str, Sequence[float] | tuple[int, int]]:
        if not self.cache_firing:
            return {}
        zeta_R, _, af = self._knowledge_of(obs)
        # `add` writes these into the buffer's float32 / int64 rows.
        return {"zeta": zeta_R, "af": (af, self._knowledge_of(next_obs)[2])}

    def _knowledge_actions(self, batch: dict[str, torch.Tensor], which: str) -> torch.Tensor:
        """a_f of the batch's s (`which="obs"`) or s' (`"next_obs"`) under the guide's θ."""
        if self.cache_firing:
            return batch["af"][:, 0 if which == "obs" else 1]
        with torch.no_grad():
            return self.guide(batch[which]).argmax(dim=1)

    def _af_next_index(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """a_f(s') of the batch, as a [B, 1] view of the cached column when there is
        one (the buffer fills the same batch tensors on every sample, so the view is
        made once)."""
        if not self.cache_firing:
            return self._knowledge_actions(batch, "next_obs")
        af_B2 = batch["af"]
        cached = self._af_next_view
        if cached is None or cached[0] is not af_B2:
            cached = self._af_next_view = (af_B2, af_B2[:, 1:2])
        return cached[1]

    def update(self) -> None:
        batch = self.buffer.sample(self.rng)
        q_loss = self.q_loss(batch)
        if self._explicit_knowledge_grad:
            # Eq. 13 on θ⁻ with its gradient written out (see `_set_knowledge_grad`).
            knowledge_loss = self._step(q_loss, self._set_knowledge_grad, batch)
            # one op for both running sums (knowledge_loss carries no graph)
            self._loss_sums_2.add_(torch.stack((q_loss.detach(), knowledge_loss)))
            self._knowledge_loss_count += 1
        elif self.update_knowledge:
            # Eq. 13 on θ⁻ in the same backward pass (the two losses share no parameter,
            # so this is exactly two separate gradient steps).
            knowledge_loss = F.cross_entropy(self._learner_logits(batch), batch["action"])
            if self.knowledge_anchor:
                knowledge_loss = knowledge_loss + 0.5 * self.knowledge_anchor * (
                    self._learner_theta - self._theta_rules).pow(2).sum()
            self._step(q_loss + knowledge_loss)
            with torch.no_grad():  # one op for both running sums
                self._loss_sums_2.add_(torch.stack((q_loss, knowledge_loss)))
            self._knowledge_loss_count += 1
        else:
            self._step(q_loss)
            with torch.no_grad():
                self._loss_sums_2[0] += q_loss
        if self.update_knowledge and self._theta_bounds is not None:
            with torch.no_grad():
                self._learner_theta.clamp_(*self._theta_bounds)
        self._loss_count += 1

    def _set_knowledge_grad(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Eq. 13's loss CE(score_scale·ζ(s)·θ⁻ᵀ, a) and its gradient, set as θ⁻.grad.

        The same kernels autograd runs for `F.cross_entropy(mm(ζ, θ⁻ᵀ))` (log_softmax,
        nll_loss, their backward kernels, and the mm that `mm`'s backward uses for a
        column-major second operand), called directly: bit for bit the gradient
        autograd gives, without its per-node cost (this loss has no other use for the
        graph). Called by `_step` after the Q-loss's backward, before the Adam step."""
        # No autograd here: θ⁻ᵀ is read through a detached view (same storage and
        # strides as `_learner_theta_T`, so the same mm), and ζ and the actions carry none.
        zeta_BR, action_B = batch["zeta"], batch["action"]
        logits_BA = torch.mm(zeta_BR, self._learner_theta_T_data)
        if self.score_scale != 1.0:
            logits_BA = self.score_scale * logits_BA
        logp_BA = torch.log_softmax(logits_BA, 1)
        loss = torch._C._nn.nll_loss(logp_BA, action_B, None, 1, -100)  # 1: mean
        # nll_loss's backward: −1/B at each row's action, +0 elsewhere.
        grad_BA = self._nll_grad_AA.index_select(0, action_B)
        grad_BA = torch._log_softmax_backward_data(grad_BA, logp_BA, 1, logp_BA.dtype)
        if self.score_scale != 1.0:
            grad_BA = grad_BA * self.score_scale
        # mm's backward for θ⁻ᵀ (column-major) is (gᵀ·ζ)ᵀ; θ⁻'s grad is its transpose.
        grad_AR = grad_BA.t().mm(zeta_BR)
        if self.knowledge_anchor:
            # d/dθ⁻ of (λ/2)·‖θ⁻ − θ₀‖²
            offset_AR = self._learner_theta_T_data.t() - self._theta_rules
            grad_AR.add_(offset_AR, alpha=self.knowledge_anchor)
            loss = loss + 0.5 * self.knowledge_anchor * offset_AR.pow(2).sum()
        self._learner_theta.grad = grad_AR
        return loss

    def _learner_logits(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """score_scale · kf_θ⁻(s) for the batch (from the cached ζ(s) when it is valid)."""
        if self.cache_firing:
            logits_BA = torch.mm(batch["zeta"], self._learner_theta_T)
        else:
            logits_BA = self.learner(batch["obs"])
        return logits_BA if self.score_scale == 1.0 else self.score_scale * logits_BA

    def q_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.stage == "guided":
            return F.cross_entropy(self.q_net(batch["obs"]), self._knowledge_actions(batch, "obs"))
        if not self.use_hyl:
            return super().q_loss(batch)
        q_BA = self.q_net(batch["obs"])
        with torch.no_grad():
            q_next_online_BA = self._q_next_online(batch["next_obs"])  # Q_ω(s', ·)
            af_next_B = self._af_next_index(batch)
            target_B = hyl_target(batch["reward"], batch["discount"],
                                  self.target_net(batch["next_obs"]), q_next_online_BA,
                                  af_next_B, self.m)
        q_sa_B = q_BA.gather(1, batch["action"].view(-1, 1)).squeeze(1)
        return 0.5 * (q_sa_B - target_B).pow(2).mean()

    def _q_next_online(self, next_obs_BD: torch.Tensor) -> torch.Tensor:
        """Q_ω(s', ·) for the HYL target: `q_net(next_obs)`, for a plain MLP by calling
        its layers' ops directly (F.linear and relu, exactly what the modules run)."""
        if self._q_layers is None:
            return self.q_net(next_obs_BD)
        x = next_obs_BD
        for linear in self._q_layers:
            x = torch.relu(x) if linear is None else F.linear(x, *linear)
        return x

    # -- checkpoints ---------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["guide"] = self.guide.state_dict()
        state["learner"] = self.learner.state_dict()
        state["guided_episodes"] = self.guided_episodes
        if self.trust is not None:
            state["trust"] = self.trust.state_dict()
        return state

    def load_acting_state(self, state: dict[str, Any]) -> None:
        super().load_acting_state(state)
        self._load_trust(state)
        self._refresh_guide_copies()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.guide.load_state_dict(state["guide"])
        self.learner.load_state_dict(state["learner"])
        # A checkpoint from before guided_share had an uncapped stage 1.
        uncapped = 0 if "no-pretrain" in self.config.ablations else self.config.guided_episodes
        self.guided_episodes = state.get("guided_episodes", uncapped)
        self._load_trust(state)
        self._refresh_guide_copies()

    def _load_trust(self, state: dict[str, Any]) -> None:
        if self.trust is not None:
            if "trust" not in state:
                raise KeyError("trust (the checkpoint was written with trust = \"fixed\")")
            self.trust.load_state_dict(state["trust"])


def _argmax(values: list[float]) -> int:
    """The index of the largest value, ties to the lowest index (as `np.argmax`)."""
    return values.index(max(values))


def _plain_layers(net: torch.nn.Module) -> list[tuple[torch.Tensor, torch.Tensor] | None] | None:
    """The layers of an `nn.Sequential` of `nn.Linear` and (not in-place) `nn.ReLU`
    without hooks, as [(weight, bias), None (ReLU), …]; None for any other network.
    The parameters are updated in place (optimiser, `load_state_dict`), so holding
    them stays valid."""
    if not isinstance(net, torch.nn.Sequential):
        return None
    layers: list[tuple[torch.Tensor, torch.Tensor] | None] = []
    for module in [net, *net]:
        if (module._forward_hooks or module._forward_pre_hooks
                or torch.nn.modules.module._global_forward_hooks
                or torch.nn.modules.module._global_forward_pre_hooks):
            return None
    for module in net:
        if type(module) is torch.nn.Linear and module.bias is not None:
            layers.append((module.weight, module.bias))
        elif type(module) is torch.nn.ReLU and not module.inplace:
            layers.append(None)
        else:
            return None
    return layers


def _firing_matches(knowledge: torch.nn.Module, obs_dim: int) -> bool:
    """True when the module exposes `zeta(obs) -> ζ [B, R]` and its scores are
    exactly θ·ζ, so ζ may be cached (checked on a few observations)."""
    firing = getattr(knowledge, "zeta", None)
    if not callable(firing):
        return False
    generator = torch.Generator().manual_seed(0)
    obs_BD = torch.randn((16, obs_dim), generator=generator)
    with torch.no_grad():
        try:
            firing_BR = firing(obs_BD)
            scores_BA = knowledge(obs_BD)
        except Exception:  # noqa: BLE001 - any mismatch means "do not cache"
            return False
        if firing_BR.shape != (16, knowledge.theta.shape[1]):
            return False
        return bool(torch.allclose(firing_BR @ knowledge.theta.T, scores_BA, atol=1e-6))
