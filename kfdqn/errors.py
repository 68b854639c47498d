"""The errors a user can cause, each with a hint and an exit code.

Library code raises these and never prints or exits; the CLI's single error boundary
(`kfdqn.cli.app.main`) turns them into one message (plus hint) on stderr and the exit
code. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class KfdqnError(Exception):
    """A problem with the user's input. Exit code 1."""

    exit_code = 1

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint


class UsageError(KfdqnError):
    """The command line itself is wrong (bad flag combination, bad value). Exit code 2."""

    exit_code = 2


class UnreadableFileError(KfdqnError):
    """A file that cannot be read at all (missing, a directory, no permission). Exit 2."""

    exit_code = 2


class DiagnosticsError(KfdqnError):
    """A rule file has errors; `diagnostics` holds them (kfdqn.dsl.diagnostics values)
    so the CLI can render them with source lines and carets. Exit code 1."""

    def __init__(self, message: str, diagnostics: list, sources: dict[str, str] | None = None):
        super().__init__(message)
        self.diagnostics = diagnostics
        self.sources = sources or {}


class UnknownEnvError(KfdqnError):
    """`--env` names no env we can build; the hint lists close names."""


class ConfigError(KfdqnError):
    """A bad training configuration (unknown `--set` key, a value of the wrong type)."""


class TrainingDiverged(KfdqnError):
    """Training produced a NaN/inf loss; the last good checkpoint is kept."""


class Interrupted(KfdqnError):
    """The user stopped a long command (Ctrl-C); the hint says how to pick it up.
    Exit code 130, the shell's code for an interrupt."""

    exit_code = 130
