"""`kfdqn train`: train KFDQN (or a baseline) into a run directory."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.config import MAX_SEED, parse_seeds, parse_set_options, read_toml
from kfdqn.config.algorithms import choices_text, needs_rules
from kfdqn.errors import UsageError
from kfdqn.rundir import (
    CONFIG_NAME,
    METRICS_NAME,
    is_population_dir,
    is_run_dir,
    population_seeds,
    read_run_config,
    seed_run_dir,
)


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train_command(
        rules: Annotated[Path | None, typer.Option(
            "--rules", "-r", help="The .kfr rule file (required for kfdqn).")] = None,
        env: Annotated[str | None, typer.Option(
            "--env", "-e", help="Env id (default: the rule file's `for ENV` header).")] = None,
        algo: Annotated[str | None, typer.Option(
            "--algo", "-a", help=choices_text() + ".")] = None,
        episodes: Annotated[int | None, typer.Option(
            "--episodes", "-n", help="Training episodes.")] = None,
        seed: Annotated[int | None, typer.Option(
            "--seed", "-s", min=0, max=MAX_SEED, help="Random seed (default 0).")] = None,
        seeds: Annotated[str | None, typer.Option(
            "--seeds", help="Train many seeds in one process, each into OUT/seed-K: a count "
            "(10: seeds --seed … --seed+9), a range (0-9) or a list (0,3,7).")] = None,
        config_file: Annotated[Path | None, typer.Option(
            "--config", "-c", help="A TOML file of config keys.")] = None,
        set_values: Annotated[list[str] | None, typer.Option(
            "--set", help="Override one config key: key=value (repeatable).")] = None,
        out: Annotated[Path | None, typer.Option(
            "--out", "-o", help="Run directory (default: runs/ALGO-ENV-sSEED-N).")] = None,
        resume: Annotated[bool, typer.Option(
            "--resume", help="Continue the run in --out from its last checkpoint.")] = False,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
        tensorboard: Annotated[bool, typer.Option(
            "--tensorboard", help="Also write TensorBoard logs to RUN_DIR/tensorboard: return, "
            "losses, m, trust weights, per-rule firing and consequents (needs "
            "kfdqn[tensorboard]).")] = False,
        allow_import: Annotated[bool, typer.Option(
            "--allow-import", help="Trust the files read: let the rule file's header, the "
            "--config file or the run's config.toml name module:Class, whose code is then "
            "imported and run.")] = False,
    ) -> None:
        """Train an agent; print the run directory on stdout.

        Config: the env's paper defaults, then --config, then --set, then --episodes /
        --seed. The run directory gets config.toml, rules.kfr, metrics.jsonl,
        checkpoints/ and summary.json."""
        from kfdqn.envs.trust import check_file_env
        from kfdqn.training.resolve import Spelling, resolve_config
        from kfdqn.training.run import default_run_dir

        if resume:
            if out is None:
                raise UsageError("--resume needs --out RUN_DIR", hint="name the run to resume")
            if set_values or config_file is not None:
                raise UsageError("--resume continues a run with its saved config",
                                 hint="drop --set/--config (only --episodes may change)")
            if seeds is not None:
                raise UsageError("--resume continues the seeds the population was started with",
                                 hint="drop --seeds")
            if not is_run_dir(out) and is_population_dir(out):
                _resume_population(out, episodes, quiet, allow_import)
                return
            base = read_run_config(out)
            check_file_env(base.env_id, str(out / CONFIG_NAME), allow_import)
            if episodes is not None:
                base.episodes = episodes
            summary = _train(base, None, out, resume=True, quiet=quiet,
                             tensorboard=tensorboard)
            _report(summary, out, base.knowledge_anchor)
            return

        file_values = read_toml(config_file) if config_file is not None else {}
        # --env and --set env_id are the user's own words; an env named by a file (the
        # --config TOML, the rule file's header) may not be code (kfdqn.envs.trust).
        config = resolve_config(rules, env, algo, file_values, config_file,
                                parse_set_options(set_values or []), episodes, seed,
                                allow_import, Spelling(env="--env ID", rules="--rules FILE.kfr"))
        if rules is not None and not needs_rules(config.algo):
            sys.stderr.write(f"note: {config.algo} does not use rules; {rules} is ignored\n")
            rules = None
        if seeds is not None:
            if tensorboard:
                raise UsageError("--tensorboard logs one run; it does not go with --seeds",
                                 hint="drop --tensorboard, or train one seed")
            _train_population(config, parse_seeds(seeds, config.seed), rules, out, quiet)
            return
        run_dir = out if out is not None else default_run_dir(config)
        summary = _train(config, rules, run_dir, resume=False, quiet=quiet,
                         tensorboard=tensorboard)
        _report(summary, run_dir, config.knowledge_anchor)


def _train(config, rules: Path | None, run_dir: Path, resume: bool, quiet: bool,
           tensorboard: bool = False) -> dict:
    """`kfdqn.training.run.train`, interruptible with Ctrl-C (`_interruptible`)."""
    from kfdqn.training.run import train

    return _interruptible(lambda: train(config, rules, run_dir, resume=resume,
                                        progress=not quiet, tensorboard=tensorboard),
                          str(run_dir), run_dir)


def _train_population(config, seeds: list[int], rules: Path | None, out: Path | None,
                      quiet: bool) -> None:
    """`kfdqn train --seeds`: the seeds in one process (kfdqn.training.population)."""
    from kfdqn.training.population import default_population_dir, train_population

    out_dir = out if out is not None else default_population_dir(config, seeds)
    summaries = _interruptible(lambda: train_population(config, seeds, rules, out_dir,
                                                        progress=not quiet),
                               f"every seed in {out_dir}", out_dir)
    _report_population(summaries, out_dir)


def _resume_population(out_dir: Path, episodes: int | None, quiet: bool,
                       allow_import: bool) -> None:
    from kfdqn.envs.trust import check_file_env
    from kfdqn.training.population import train_population

    seeds = population_seeds(out_dir)
    base = read_run_config(seed_run_dir(out_dir, seeds[0]))
    for seed in seeds:
        check_file_env(base.env_id, str(seed_run_dir(out_dir, seed) / CONFIG_NAME),
                       allow_import)
    if episodes is not None:
        base.episodes = episodes
    summaries = _interruptible(lambda: train_population(base, seeds, None, out_dir,
                                                        resume=True, progress=not quiet),
                               f"every seed in {out_dir}", out_dir)
    _report_population(summaries, out_dir)


def _interruptible(train_fn, kept: str, out_dir: Path):
    """`train_fn()`, with Ctrl-C turned into how to carry on: `kept` (the run
    directory, or every seed of a population) keeps its last checkpoint, and --resume
    on `out_dir` continues from it."""
    from kfdqn.errors import Interrupted

    try:
        return train_fn()
    except KeyboardInterrupt:
        raise Interrupted(f"interrupted; {kept} keeps what its last checkpoint saved",
                          hint=f"continue with `kfdqn train --out {out_dir} --resume`") from None


def _report_population(summaries: list[dict], out_dir: Path) -> None:
    """One line per seed on stderr; the seeds' run directories on stdout."""
    for summary in summaries:
        parts = [f"seed {summary['seed']}", f"{summary['episodes']} episodes",
                 f"{summary['env_steps']} steps"]
        if summary["mean_return"] is not None:
            parts.append(f"mean return {summary['mean_return']:.1f}")
        if summary.get("success_rate") is not None:
            parts.append(f"success {100 * summary['success_rate']:.1f} %")
        sys.stderr.write("done: " + ", ".join(parts) + "\n")
    sys.stderr.write(f"next: kfdqn eval {out_dir}/seed-K   kfdqn export {out_dir}/seed-K\n")
    for summary in summaries:
        typer.echo(summary["run_dir"])


def _report(summary: dict, run_dir: Path, knowledge_anchor: float) -> None:
    parts = [f"{summary['episodes']} episodes", f"{summary['env_steps']} steps",
             f"mean return {summary['mean_return']:.1f}" if summary["mean_return"] is not None
             else "no episodes"]
    if summary.get("success_rate") is not None:
        parts.append(f"success {100 * summary['success_rate']:.1f} %")
    if summary.get("steps_per_second"):
        parts.append(f"{summary['steps_per_second']:.0f} steps/s")
    sys.stderr.write("done: " + ", ".join(parts) + "\n")
    _report_outcome(summary, run_dir)
    _report_drift(run_dir, summary.get("actions_unfavoured"), knowledge_anchor)
    typer.echo(str(run_dir))


def _report_outcome(summary: dict, run_dir: Path) -> None:
    """What the run achieved beside the rules alone (from its own metrics.jsonl), then
    the commands to go on with (kfdqn.training.outcome)."""
    import json

    from kfdqn.envs.trust import names_code
    from kfdqn.training.outcome import next_commands, outcome_lines

    try:
        text = (run_dir / METRICS_NAME).read_text(encoding="utf-8")
        records = [json.loads(line) for line in text.splitlines() if line.strip()]
    except (OSError, ValueError):
        records = []  # the summary above stands; no comparison made up
    algo = str(summary.get("algo"))
    for line in outcome_lines(records, has_rules=needs_rules(algo)):
        sys.stderr.write(line + "\n")
    sys.stderr.write("next:\n")
    for line in next_commands(run_dir, algo, names_code(str(summary.get("env_id", "")))):
        sys.stderr.write(line + "\n")


def _report_drift(run_dir: Path, unfavoured: list[str] | None, knowledge_anchor: float) -> None:
    """Say so when the learned rules no longer prefer actions the written ones did (the
    run finds them as it writes learned.kfr: `summary["actions_unfavoured"]`): the
    knowledge update imitating the agent's most frequent action, not learning."""
    if not unfavoured:
        return
    names = ", ".join(unfavoured)
    stronger = "a larger knowledge_anchor" if knowledge_anchor else "--set knowledge_anchor=1"
    sys.stderr.write(
        f"note: no learned rule prefers {names} any more, though your rules did: the "
        "knowledge update may have drifted towards the agent's most frequent action.\n"
        f"  hint: see `kfdqn export {run_dir} --diff`; {stronger} keeps the learned rules "
        "nearer to yours\n")
