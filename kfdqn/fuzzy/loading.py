"""Load a rule file for a command: check it (against the env's spaces when there is an
env), compile it sized to the env, and say clearly when the two do not fit."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from kfdqn.dsl import ast, check_spaces_of, check_text, raise_on_errors
from kfdqn.dsl.binding import spaces_of
from kfdqn.envs.lookup import make_env
from kfdqn.envs.trust import header_env_checked
from kfdqn.errors import UsageError
from kfdqn.fuzzy import compile_knowledge
from kfdqn.fuzzy.module import FuzzyKnowledge
from kfdqn.fuzzy.play import check_fits


@dataclass
class LoadedKnowledge:
    tree: ast.KnowledgeFile
    knowledge: FuzzyKnowledge
    env_id: str | None
    obs_dim: int | None
    """The env's observation length (None without an env)."""


def rule_file_env(path: Path, allow_import: bool = False
                  ) -> tuple[str | None, str, ast.KnowledgeFile]:
    """(env id, text, tree) of a rule file whose env comes from its own header: the file
    is checked in full first (a file with errors never gets as far as an env), then the
    header's env must be a registered one — a file never makes kfdqn import code, unless
    the user passed --allow-import. Raises UnreadableFileError or DiagnosticsError (the
    header's KFR306/KFR307 with file:line:col)."""
    text, tree, diagnostics = check_text(path)
    tree = raise_on_errors(path, text, tree, diagnostics)
    assert text is not None  # a tree implies the text decoded
    env_id, problems = header_env_checked(tree, str(path), allow_import)
    raise_on_errors(path, text, tree, problems)
    return env_id, text, tree


def load_knowledge(
    path: Path, env_id: str | None = None, *, env_required: bool = False,
    allow_import: bool = False,
) -> LoadedKnowledge:
    """Read and check `path`; with an env (`env_id` from the command line, else the
    file's header, which may name only a registered env unless `allow_import`), check the
    file against its spaces and compile for its action count and observation length."""
    path = Path(path)
    header_env, text, tree = rule_file_env(path, allow_import)
    env_id = env_id or header_env
    if env_id is None:
        if env_required:
            raise UsageError(
                "no env: pass --env ID (the rule file names none in its header)",
                hint="e.g. --env CartPole-v0, or write `knowledge NAME for CartPole-v0`",
            )
        return LoadedKnowledge(tree, compile_knowledge(tree), None, None)

    env = make_env(env_id)
    try:
        spaces = spaces_of(env)
        raise_on_errors(path, text, tree, check_spaces_of(tree, text, str(path), spaces))
        knowledge = compile_knowledge(tree, n_actions=spaces.n_actions)
        check_fits(knowledge, env, rules_name=f"the rules in {path}")
        obs_dim = int(env.observation_space.shape[0])
    finally:
        env.close()
    return LoadedKnowledge(tree, knowledge, env_id, obs_dim)
