"""The `kfdqn` command line: one Typer app, thin commands, one error boundary.

Each command lives in its own module under `kfdqn.cli` and exposes `register(app)`.
Command modules import heavy libraries (torch, gymnasium, pybullet) inside the command
function, and `main` loads only the module of the command it runs, so that `kfdqn
lint` starts fast.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys

import typer

# Typer 0.2x vendors its own click as typer._click (and does not depend on click);
# older Typer releases use click itself. Catch the usage errors of whichever is in use
# (typer.Exit and typer.Abort name the right classes in both).
try:
    from typer._click import exceptions as _click_exceptions
except ImportError:  # older typer
    from click import exceptions as _click_exceptions

from kfdqn.errors import DiagnosticsError, KfdqnError


def _print_version(value: bool) -> None:
    if value:
        from kfdqn import __version__

        typer.echo(f"kfdqn {__version__}")
        raise typer.Exit(0)


def _options(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """Knowledge guided fuzzy deep Q-learning: lint, plot, train and export .kfr rules."""


# Every command module, in the order `kfdqn --help` lists them; each defines
# register(app).
COMMAND_MODULES: tuple[str, ...] = ("lint_cmd", "fmt_cmd", "envs_cmd", "bench_cmd", "train_cmd",
                                    "eval_cmd", "play_cmd", "explain_cmd", "plot_cmd", "export_cmd",
                                    "diff_cmd", "rules_cmd", "interop_cmd",
                                    "lsp_cmd", "distill_cmd")

# The module of each command (tests/test_cli_text.py checks it against what the modules
# register).
COMMANDS: dict[str, str] = {
    "lint": "lint_cmd", "fmt": "fmt_cmd", "envs": "envs_cmd", "bench": "bench_cmd",
    "train": "train_cmd", "eval": "eval_cmd", "play": "play_cmd", "explain": "explain_cmd",
    "plot": "plot_cmd", "export": "export_cmd", "diff": "diff_cmd", "rules": "rules_cmd",
    "import": "interop_cmd", "convert": "interop_cmd", "lsp": "lsp_cmd",
    "distill": "distill_cmd",
}  # fmt: skip


def build_app(modules: tuple[str, ...] = COMMAND_MODULES) -> typer.Typer:
    """The `kfdqn` Typer app with the commands of `modules`."""
    app = typer.Typer(
        name="kfdqn",
        help="Knowledge guided fuzzy deep Q-learning: lint, plot, train and export .kfr rules.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        # Markdown mode reflows the commands' wrapped docstrings into paragraphs.
        rich_markup_mode="markdown",
    )
    app.callback()(_options)
    for module in modules:
        importlib.import_module(f"kfdqn.cli.{module}").register(app)
    return app


@functools.cache
def full_app() -> typer.Typer:
    """The app with every command."""
    return build_app()


def _app_for(args: list[str]) -> typer.Typer:
    """The app that runs `args`: for `kfdqn COMMAND ...` one with that command alone,
    so that a command imports no other command's modules (start-up time: `kfdqn lint`
    loads neither the bench's plan nor the training config); else (`kfdqn`, `kfdqn
    --help`, an unknown command) the app with all of them."""
    if args and args[0] in COMMANDS:
        return build_app((COMMANDS[args[0]],))
    return full_app()


def __getattr__(name: str) -> typer.Typer:
    # `kfdqn.cli.app.app` is the app with every command, made on first use (PEP 562),
    # not on import: see `_app_for`.
    if name == "app":
        return full_app()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _print_error(error: KfdqnError) -> None:
    if isinstance(error, DiagnosticsError) and error.diagnostics:
        from kfdqn.dsl.diagnostics import render_text

        sys.stderr.write(render_text(error.diagnostics, error.sources))
    sys.stderr.write(f"error: {error.message}\n")
    if error.hint:
        sys.stderr.write(f"  hint: {error.hint}\n")



def _plain_flags(command) -> None:
    """Show on/off flags without a value type. Typer 0.2x prints every option's type,
    so flags read `--strict <bool>` and users typed `--strict true` (which then is a
    stray argument); an empty metavar leaves just `--strict`."""
    for param in getattr(command, "params", ()):
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    make_help_option = command.get_help_option

    def help_option(ctx, make=make_help_option):  # --help is made per call
        option = make(ctx)
        if option is not None and option.metavar is None:
            option.metavar = ""
        return option

    command.get_help_option = help_option
    for sub in getattr(command, "commands", {}).values():
        _plain_flags(sub)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script. Known errors become a message and an exit
    code; unknown ones keep their traceback (they are bugs). KFDQN_DEBUG=1 shows the
    traceback of known errors too."""
    command = typer.main.get_command(_app_for(sys.argv[1:] if argv is None else argv))
    _plain_flags(command)
    try:
        # With standalone_mode=False, `raise typer.Exit(code)` comes back as the return
        # value; usage errors are raised as (typer's vendored) click exceptions.
        code = command.main(args=argv, prog_name="kfdqn", standalone_mode=False)
        if isinstance(code, int):
            if code == 130:  # typer turns Ctrl-C into a silent Exit(130)
                sys.stderr.write("interrupted\n")
            return code
    except KfdqnError as error:
        if os.environ.get("KFDQN_DEBUG"):
            raise
        _print_error(error)
        return error.exit_code
    except typer.Exit as done:
        return done.exit_code
    except typer.Abort:
        sys.stderr.write("aborted\n")
        return 130
    except _click_exceptions.ClickException as error:
        error.show()
        return error.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except OSError as error:
        # The file system said no (no permission, a full disk, a file where a folder
        # should be, a read-only mount): the user's environment, not a bug, so a
        # message naming the file rather than a traceback.
        if os.environ.get("KFDQN_DEBUG"):
            raise
        where = f"{error.filename}: " if error.filename else ""
        sys.stderr.write(f"error: {where}{error.strerror or error}\n")
        return 1
    return 0


def run() -> None:
    sys.exit(main())
