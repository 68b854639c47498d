"""The algorithm registry: every `--algo` name, the agent class that learns it, and what
it needs. The one place algorithm names are written; the CLI's choices (`kfdqn train
--algo`, `kfdqn bench --algos`), config validation, the bench plan and
`kfdqn.agents.build_agent` are all read from `ALGORITHMS`.

The registry is plain data in the config room, below the agents: it names each agent
class (`agent`) rather than importing it, so that reading a config or listing the
choices never imports torch. `kfdqn.agents` maps the names to its classes, and
tests/test_training_algorithms.py checks that every entry resolves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any


@dataclass(frozen=True)
class Algorithm:
    """One trainable algorithm."""

    name: str
    """The `--algo` value and the run label (`kfdqn`, `double-dqn`, …)."""

    agent: str
    """The name of the agent class in `kfdqn.agents` that learns it."""

    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """Keyword arguments for the agent class (`double=True` for double-dqn)."""

    needs_rules: bool = False
    """Trains on a rule file (the run directory then keeps `rules.kfr` and writes
    `learned.kfr`)."""

    has_q_network: bool = True
    """Has a Q-network (so `kfdqn eval --policy q` can act with it)."""


ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType({spec.name: spec for spec in (
    Algorithm("kfdqn", "KFDQNAgent", needs_rules=True),
    Algorithm("dqn", "DQNAgent"),
    Algorithm("double-dqn", "DQNAgent", MappingProxyType({"double": True})),
    Algorithm("dueling-dqn", "DQNAgent", MappingProxyType({"dueling": True})),
    Algorithm("reinforce", "ReinforceAgent", has_q_network=False),
    Algorithm("actor-critic", "ActorCriticAgent", has_q_network=False),
)})
"""Every `--algo` value, in the order the help lists them; the first is the default."""

DEFAULT_ALGORITHM: str = next(iter(ALGORITHMS))


def needs_rules(name: str) -> bool:
    """Whether the algorithm `name` trains on a rule file (False for unknown names:
    validation reports those)."""
    spec = ALGORITHMS.get(name)
    return spec is not None and spec.needs_rules


def choices_text() -> str:
    """The names for a help text: `kfdqn (default), dqn, …`."""
    first, *rest = ALGORITHMS
    return ", ".join([f"{first} (default)", *rest])
