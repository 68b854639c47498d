"""Which of the paper's figures apply to which env, and with which bars.

The paper states these for CartPole-v0 (cumulative-return bar 50,000; MAD bar and max
return 200; bands =200 / 100–199 / <100; success = return 200) and MountainCar-v0
(250 successes; bands by steps to the flag). For the robot envs it uses the success rate
over a window and the episodes/time until it reaches 75 %; the window (50) is ours.
Any other env gets the generic figures (total and mean return, stability, success when
the log has it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from kfdqn.metrics.episodes import Band

INF = math.inf


@dataclass(frozen=True)
class MetricSpec:
    """The bars and bands for one env's figures; None = that figure does not apply."""

    window: int = 50
    """Episodes in the moving average and the windowed success rate."""
    cumulative_return_bar: float | None = None
    """Efficiency: episodes until the cumulative training return reaches this."""
    mad_bar: float | None = None
    """Stability: mean |bar - moving average|."""
    max_return: float | None = None
    """The best possible return; the share of episodes reaching it is reported."""
    success_count: int | None = None
    """Efficiency: episodes until this many successful episodes."""
    success_rate_target: float | None = None
    """Efficiency: episodes and wall time until the windowed success rate reaches this."""
    success_return: float | None = None
    """A return at or above this is a success where the log records none."""
    bands: tuple[Band, ...] = field(default_factory=tuple)
    """Return bands for the reward-distribution figures."""


CARTPOLE_V0 = MetricSpec(
    cumulative_return_bar=50_000.0,
    mad_bar=200.0,
    max_return=200.0,
    success_return=200.0,
    bands=(Band("<100", -INF, 100.0), Band("100–199", 100.0, 200.0), Band("=200", 200.0, INF)),
)

# MountainCar-v0 gives -1 a step and stops at 200 steps: -200 is a failure.
MOUNTAINCAR_V0 = MetricSpec(
    success_count=250,
    success_return=-199.5,
    bands=(
        Band("=-200", -INF, -199.5),
        Band("-199…-151", -199.5, -150.0),
        Band("-150…-101", -150.0, -100.0),
        Band("≥-100", -100.0, INF),
    ),
)

ROBOT = MetricSpec(success_rate_target=0.75)

GENERIC = MetricSpec()

_BY_ENV = {
    "CartPole-v0": CARTPOLE_V0,
    "MountainCar-v0": MOUNTAINCAR_V0,
    "robot-goal": ROBOT,
    "robot-obstacle": ROBOT,
}


def spec_for(env_id: str) -> MetricSpec:
    """The paper's figure set for `env_id`; the generic set for envs it does not cover."""
    return _BY_ENV.get(env_id, GENERIC)
