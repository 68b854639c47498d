"""The compiled knowledge: a `.kfr` tree as a trainable fuzzy module, and ways to see
what it does (play it, explain it, plot it).

`compile_knowledge` imports torch; the CLI imports this package inside its commands.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from kfdqn.fuzzy.spec import (
    DEFAULT_OR,
    FuzzySpec,
    KnowledgeCompileError,
    ObservationError,
    lower_knowledge,
)

if TYPE_CHECKING:
    import torch

    from kfdqn.dsl.ast import KnowledgeFile
    from kfdqn.fuzzy.module import FuzzyKnowledge

__all__ = [
    "DEFAULT_OR",
    "FuzzyKnowledge",
    "FuzzySpec",
    "KnowledgeCompileError",
    "ObservationError",
    "compile_knowledge",
    "lower_knowledge",
]


def compile_knowledge(
    tree: KnowledgeFile,
    n_actions: int | None = None,
    learn_memberships: bool = False,
    *,
    obs_dim: int | None = None,
    score_scale: float = 1.0,
    eps: float | None = None,
    dtype: torch.dtype | None = None,
) -> FuzzyKnowledge:
    """Compile a checked knowledge file into a `FuzzyKnowledge` module.

    `n_actions`: the env's action count (default: highest declared index + 1); an
    action index beyond it raises `KnowledgeCompileError`. `learn_memberships` makes the
    membership parameters trainable (θ always is). `obs_dim` fixes the observation
    length now (otherwise it is bound on the first forward, and an observation too short
    for the rules raises `ObservationError`). `score_scale` is the softmax temperature of
    `probs`. `eps` is the normaliser's ε (default `module.DEFAULT_EPS`); `dtype` is
    float32 unless asked (tests use float64).
    """
    import torch

    from kfdqn.fuzzy.module import DEFAULT_EPS, FuzzyKnowledge

    spec = lower_knowledge(tree, n_actions)
    return FuzzyKnowledge(
        spec,
        learn_memberships=learn_memberships,
        obs_dim=obs_dim,
        score_scale=score_scale,
        eps=DEFAULT_EPS if eps is None else eps,
        dtype=torch.float32 if dtype is None else dtype,
    )


def __getattr__(name: str):
    if name == "FuzzyKnowledge":
        from kfdqn.fuzzy.module import FuzzyKnowledge

        return FuzzyKnowledge
    raise AttributeError(name)
