"""Which env names kfdqn may build when a *file* names them.

An env id typed on the command line (`--env`, `--set env_id=`) is the user's own
choice: `module:Name` there imports and calls their code, which is what they asked for.
An id read from a file — a rule file's `for ENV` header, a `--config` TOML, a run
directory's `config.toml` — is data that someone else may have written (a downloaded
`.kfr`), and reading data must never run code. So an id from a file may name only a
registered env (the project's envs and Gymnasium's registry, which holds only what
installed code registered); `module:Name` (and Gymnasium's `module:env-id`, which
imports `module`) from a file is refused unless the user passes `--allow-import`.

Nothing here imports the module an id names; `is_registered` imports gymnasium only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from kfdqn.dsl.diagnostics import Diagnostic
from kfdqn.errors import UsageError

if TYPE_CHECKING:
    from kfdqn.dsl.ast import KnowledgeFile

__all__ = ["check_file_env", "header_env_checked", "is_registered", "names_code"]

ALLOW_IMPORT_FLAG = "--allow-import"


def is_registered(env_id: str) -> bool:
    """True when `env_id` is a project env or in Gymnasium's registry (building it
    imports only installed code that registered it)."""
    import gymnasium

    from kfdqn.envs.registry import register_envs

    register_envs()
    return env_id.strip() in gymnasium.registry


def names_code(env_id: str) -> bool:
    """True when building `env_id` would import a module it names (`module:Name`)."""
    return ":" in env_id and not is_registered(env_id)


def _refusal_hint(env_id: str, where: str) -> str:
    return (f"to run your own env, pass it yourself: --env {env_id} (or add "
            f"{ALLOW_IMPORT_FLAG} if you trust {where})")


def check_file_env(env_id: str, where: str, allow_import: bool) -> str:
    """`env_id` as read from the file `where`; raises UsageError when it names code and
    the user did not pass --allow-import."""
    if names_code(env_id) and not allow_import:
        raise UsageError(
            f"{where} names env {env_id!r}, which is code (module:Name); kfdqn never "
            "imports code that a file names",
            hint=_refusal_hint(env_id, where),
        )
    return env_id


def header_env_checked(tree: KnowledgeFile, filename: str, allow_import: bool
                       ) -> tuple[str | None, list[Diagnostic]]:
    """The env a checked tree's `knowledge NAME for ENV` header names, and the
    diagnostics (KFR306 an unknown env, KFR307 code without --allow-import) that stop
    it from being built. Builds nothing and imports nothing the file names."""
    header = tree.header
    if header is None or header.env is None:
        return None, []
    name = header.env
    env_id = name.text
    if is_registered(env_id):
        return env_id, []
    if ":" in env_id:
        if allow_import:
            return env_id, []
        return None, [Diagnostic.make(
            "KFR307",
            f"the header names env '{env_id}', which is code (module:Name); a rule file "
            "may name only a registered env, and kfdqn never imports code a file names",
            name.span, filename, _refusal_hint(env_id, "this file"))]
    from kfdqn.envs.lookup import close_env_ids

    close = close_env_ids(env_id)
    help_text = ("did you mean " + ", ".join(close) + "?" if close else
                 "run `kfdqn envs` for the project's envs (`kfdqn envs --gymnasium` for all)")
    return None, [Diagnostic.make("KFR306", f"unknown env '{env_id}' in the header",
                                  name.span, filename, help_text)]
