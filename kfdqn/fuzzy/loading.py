"""Load a rule file for a command: check it (against the env's spaces when there is an
env), compile it sized to the env, and say clearly when the two do not fit."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from kfdqn.dsl import ast
from kfdqn.errors import UsageError
from kfdqn.fuzzy.module import FuzzyKnowledge


@dataclass
class LoadedKnowledge:
    tree: ast.KnowledgeFile
    knowledge: FuzzyKnowledge
    env_id: str | None
    obs_dim: int | None
    """The env's observation length (None without an env)."""


def resolve_env_id(path: Path, env_id: str | None, required: bool) -> str | None:
    """`--env` if given, else the file's `knowledge NAME for ENV_ID` (read without
    checking the file: it is checked once, against the env's spaces, afterwards)."""
    from kfdqn.dsl import header_env, named_env

    if env_id:
        return env_id
    if not required:
        return header_env(path)
    named = named_env(path)
    if named is None:
        raise UsageError(
            "no env: pass --env ID (the rule file names none in its header)",
            hint="e.g. --env CartPole-v0, or write `knowledge NAME for CartPole-v0`",
        )
    return named


def load_knowledge(
    path: Path, env_id: str | None = None, *, env_required: bool = False
) -> LoadedKnowledge:
    """Read and check `path`; with an env (`env_id`, else the file's header), check the
    file against its spaces and compile for its action count and observation length."""
    from kfdqn.dsl import load_file
    from kfdqn.fuzzy import compile_knowledge

    env_id = resolve_env_id(Path(path), env_id, env_required)
    if env_id is None:
        tree = load_file(Path(path))
        return LoadedKnowledge(tree, compile_knowledge(tree), None, None)

    from kfdqn.dsl.binding import spaces_of
    from kfdqn.envs.lookup import make_env
    from kfdqn.fuzzy.play import check_fits

    env = make_env(env_id)
    try:
        spaces = spaces_of(env)
        tree = load_file(Path(path), spaces)
        knowledge = compile_knowledge(tree, n_actions=spaces.n_actions)
        check_fits(knowledge, env, rules_name=f"the rules in {path}")
        obs_dim = int(env.observation_space.shape[0])
    finally:
        env.close()
    return LoadedKnowledge(tree, knowledge, env_id, obs_dim)
