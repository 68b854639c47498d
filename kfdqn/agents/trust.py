"""Who acts in an episode: trust in the rules that follows the evidence.

KFDQN's stage 2 has three controllers an episode can be given to:

* ``rules`` — the rules alone, as the author wrote them: argmax kf_θ₀(s);
* ``hybrid`` — the paper's HYAS (eq. 16): the rules and Q vote together;
* ``q`` — ε-greedy on Q_ω, as a DQN explores.

The paper always lets the hybrid act, with fixed weights h1/h2: rules that are wrong
but confident win every vote and the agent never finds out that Q would do better
(docs/algorithm.md, "Earning the knowledge"). Here each controller keeps the returns
of the last `window` episodes it played within the last `span` training episodes, and
every episode goes to the controller with the highest mean return ("the leader") with
probability 1 − (k − 1)·explore, to each of the other k − 1 with probability
`explore`. A controller with no return in the span is given the next episode, so each
is tried once before the choice begins and none is judged on stale evidence: Q
improves while the rules lead, and its old episodes must not hold it back.
This is per-episode policy reuse (Fernández & Veloso, 2006) with a greedy choice: the
rules get the episodes while they earn them, and lose them to Q as soon as Q's
episodes go better. One case is set apart: when every controller that has played has
the same mean and that mean is the lowest return any episode of the run has had, the
evidence is *uninformative*, nothing has worked yet (wrong rules on MountainCar or
Acrobot: −200 or −500 whatever is tried), and Q leads: it must get the episodes it
needs to find the first success, as a DQN would. Where controllers tie at a cap
(CartPole's 500), worse episodes came before, so the usual order decides.

The leader is also the deployed agent: `kfdqn eval`'s `agent` policy acts as the
leader does, without exploration. The written rules stay one of the candidates however
the learned ones change, so the deployed agent falls back to them when nothing learned
has done better in training.

Pure Python with no torch: the state is a few numbers, saved in the checkpoint.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

CONTROLLERS: tuple[str, ...] = ("hybrid", "q", "rules")
"""Every controller, in the order that breaks a tie of mean returns: the hybrid first
(the paper's agent), then Q, then the rules alone; except that uninformative evidence
goes to Q (`ControllerTrust.uninformative`)."""


class ControllerTrust:
    """Per-controller windows of episode returns, and the choice of the next controller."""

    def __init__(self, window: int, explore: float, span: int,
                 controllers: tuple[str, ...] = CONTROLLERS) -> None:
        if window < 1 or span < 1:
            raise ValueError("window and span must be at least 1")
        if not 0.0 <= explore * (len(controllers) - 1) <= 1.0:
            raise ValueError("explore × (controllers − 1) must lie in [0, 1]")
        self.window = window
        self.explore = explore
        self.span = span
        self.controllers = controllers
        # Per controller: (episode, return) of its last `window` episodes.
        self.returns: dict[str, deque[tuple[int, float]]] = {
            name: deque(maxlen=window) for name in controllers}
        self.last_episode = -1
        # The lowest return recorded in the run: a tie at it means nothing has worked.
        self.lowest: float | None = None

    def _fresh(self, controller: str) -> list[float]:
        oldest = self.last_episode - self.span
        return [value for episode, value in self.returns[controller] if episode > oldest]

    def mean_return(self, controller: str) -> float | None:
        """The mean of the controller's fresh returns; None when it has none."""
        fresh = self._fresh(controller)
        return sum(fresh) / len(fresh) if fresh else None

    @property
    def uninformative(self) -> bool:
        """True when Q and at least one other controller have fresh returns, every
        controller with fresh returns has the same mean, and that mean is the lowest
        return of the run: no controller has ever done better or worse than the rest."""
        means = [mean for mean in map(self.mean_return, self.controllers) if mean is not None]
        return (self.mean_return("q") is not None and len(means) > 1
                and len(set(means)) == 1 and means[0] == self.lowest)

    @property
    def leader(self) -> str:
        """The controller with the highest mean of fresh returns (ties in `controllers`
        order); Q when the evidence is uninformative; the first controller while none
        has any."""
        if self.uninformative:
            return "q"
        means = {name: self.mean_return(name) for name in self.controllers}
        played = [name for name in self.controllers if means[name] is not None]
        if not played:
            return self.controllers[0]
        return max(played, key=lambda name: means[name])

    def choose(self, rng: np.random.Generator) -> str:
        """The controller of the next episode: one without fresh returns, else the
        leader, or another with probability `explore` each. Draws one number always."""
        draw = float(rng.random())
        for name in self.controllers:
            if self.mean_return(name) is None:
                return name
        leader = self.leader
        others = [name for name in self.controllers if name != leader]
        for index, name in enumerate(others):
            if draw < (index + 1) * self.explore:
                return name
        return leader

    def record(self, controller: str, episode: int, episode_return: float) -> None:
        self.returns[controller].append((int(episode), float(episode_return)))
        self.last_episode = max(self.last_episode, int(episode))
        value = float(episode_return)
        self.lowest = value if self.lowest is None else min(self.lowest, value)

    def state_dict(self) -> dict[str, Any]:
        return {"last_episode": self.last_episode, "lowest": self.lowest,
                "returns": {name: [list(item) for item in values]
                            for name, values in self.returns.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.last_episode = int(state["last_episode"])
        for name in self.controllers:
            self.returns[name] = deque(
                ((int(episode), float(value)) for episode, value in state["returns"][name]),
                maxlen=self.window)
        # Older checkpoints: the lowest of the returns they kept.
        kept = [value for values in self.returns.values() for _, value in values]
        lowest = state.get("lowest", min(kept) if kept else None)
        self.lowest = None if lowest is None else float(lowest)
