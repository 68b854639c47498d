"""`kfdqn bench`: every (algorithm, seed) as its own training run, then the paper's
figures over seeds in OUT/results.md, OUT/results.json and PNG plots."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.bench.plan import ALGOS, DEFAULT_ALGOS, NEEDS_RULES, parse_algos, variant_of
from kfdqn.errors import KfdqnError

# The shipped rules per env, used when --rules is not given: package data of the
# installed kfdqn (kfdqn.shipped_rules), so a non-editable install finds them too.
from kfdqn.shipped_rules import DEFAULT_RULES
from kfdqn.shipped_rules import default_rules as _default_rules

__all__ = ["DEFAULT_RULES", "register"]


def register(app: typer.Typer) -> None:
    @app.command("bench")
    def bench_command(
        env: Annotated[str, typer.Option(
            "--env", help="Env id (Gymnasium id, module:Class, robot-goal, robot-obstacle).")],
        rules: Annotated[Path | None, typer.Option(
            "--rules", help="The .kfr rules for kfdqn and knowledge (default: the shipped "
            "rules of the env).")] = None,
        algos: Annotated[str, typer.Option(
            "--algos", help=f"Comma-separated: {', '.join(ALGOS)}; or one KFDQN ablation, "
            "e.g. kfdqn-no-update.")] = ",".join(DEFAULT_ALGOS),
        seeds: Annotated[int, typer.Option(
            "--seeds", min=1, help="Seeds per algorithm (0…N-1, or from --first-seed).")] = 10,
        first_seed: Annotated[int, typer.Option(
            "--first-seed", min=0, help="Start the seeds here (S…S+N-1), e.g. to tune on seeds "
            "that the reported bench does not use.")] = 0,
        episodes: Annotated[int | None, typer.Option(
            "--episodes", help="Training episodes (default: the env's config).")] = None,
        test_episodes: Annotated[int, typer.Option(
            "--test-episodes", help="Greedy test episodes per run, on unseen seeds.")] = 100,
        ablations: Annotated[bool, typer.Option(
            "--ablations", help="Also run KFDQN without HYAS, HYL, knowledge update, "
            "pretraining.")] = False,
        workers: Annotated[int, typer.Option(
            "--workers", help="Runs at once (local backend; local Ray's CPUs).")] = 2,
        backend: Annotated[str, typer.Option("--backend", help="local or ray.")] = "local",
        address: Annotated[str | None, typer.Option(
            "--address", help="Ray cluster address (default: a local Ray).")] = None,
        out: Annotated[Path | None, typer.Option(
            "--out", help="Output directory (default: runs/bench-ENV).")] = None,
        set_values: Annotated[list[str] | None, typer.Option(
            "--set", help="Config key=value for every run (repeatable).")] = None,
        success_return: Annotated[float | None, typer.Option(
            "--success-return", help="Count an episode with at least this return as a "
            "success (envs that define none, e.g. Acrobot-v1: -100).")] = None,
        quiet: Annotated[bool, typer.Option("--quiet", help="No progress display.")] = False,
        population: Annotated[bool, typer.Option(
            "--population/--one-per-process", help="Train each algorithm's seeds as "
            "populations, one per worker (kfdqn train --seeds; default), or every run in "
            "a process of its own (the numbers of benches before populations).")] = True,
    ) -> None:
        """Benchmark algorithms over seeds; rerun the same command to resume."""
        from kfdqn.bench.runner import BenchOptions, run_bench

        names = parse_algos(algos)
        if out is None:
            safe_env = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in env)
            out = Path("runs") / f"bench-{safe_env}"
        if rules is None and (ablations or any(variant_of(n)[0] in NEEDS_RULES
                                               for n in names)):
            rules = _default_rules(env)
            if rules is not None:
                sys.stderr.write(f"using rules {rules}\n")
        options = BenchOptions(
            env_id=env, algos=names, out_dir=out, rules_path=rules, seeds=seeds,
            first_seed=first_seed,
            episodes=episodes, test_episodes=test_episodes, ablations=ablations,
            workers=workers, backend=backend, address=address,
            overrides=tuple(set_values or ()), success_return=success_return,
            population=population,
        )
        options.command = _command_line(options)
        outcome = run_bench(options, progress=not quiet)
        sys.stderr.write(
            f"{len(outcome.ran)} runs ran, {len(outcome.skipped)} already finished\n")
        typer.echo(str(out / "results.md"))
        if outcome.failed:
            names_failed = ", ".join(r.job.name for r in outcome.failed)
            raise KfdqnError(
                f"{len(outcome.failed)} of {len(outcome.ran)} runs failed: {names_failed}",
                hint="results.md covers the finished runs; rerun the same command to "
                     "retry the others")


def _command_line(options) -> str:
    """The bench as one command line (recorded in results.md so it can be rerun)."""
    parts = ["kfdqn", "bench", "--env", options.env_id, "--algos", ",".join(options.algos),
             "--seeds", str(options.seeds)]
    if options.first_seed:
        parts += ["--first-seed", str(options.first_seed)]
    if options.rules_path is not None:
        parts += ["--rules", str(options.rules_path)]
    if options.episodes is not None:
        parts += ["--episodes", str(options.episodes)]
    if options.success_return is not None:
        parts += ["--success-return", repr(options.success_return)]
    parts += ["--test-episodes", str(options.test_episodes)]
    if options.ablations:
        parts.append("--ablations")
    parts += ["--workers", str(options.workers), "--backend", options.backend]
    if not options.population:
        parts.append("--one-per-process")
    if options.address:
        parts += ["--address", options.address]
    parts += ["--out", str(options.out_dir)]
    for item in options.overrides:
        parts += ["--set", item]
    return shlex.join(parts)
