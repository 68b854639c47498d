"""`kfdqn bench` end to end with the real training: 2 algorithms × 2 seeds × a few
episodes of CartPole with a tiny network, through the CLI; a rerun after a run lost its
summary (as if killed after its last checkpoint); the same bench on a local Ray
instance (skipped when Ray, the optional extra `kfdqn[ray]`, is not installed)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from kfdqn.cli.app import main

RULES = Path(__file__).resolve().parents[1] / "rules" / "cartpole.kfr"
TINY = ["--set", "net_arch=[16]", "--set", "learning_starts=32", "--set", "batch_size=16",
        "--set", "guided_episodes=2", "--set", "checkpoint_every=2"]


def bench_args(out: Path, algos: str = "kfdqn,dqn,knowledge", seeds: int = 2) -> list[str]:
    return ["bench", "--env", "CartPole-v0", "--rules", str(RULES), "--algos", algos,
            "--seeds", str(seeds), "--episodes", "4", "--test-episodes", "2",
            "--workers", "2", "--out", str(out), *TINY]


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "out"
    code = main(bench_args(out))
    return out, code


def test_bench_trains_every_run_and_writes_the_report(bench, capsys):
    out, code = bench
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    assert set(results["algorithms"]) == {"kfdqn", "dqn", "knowledge"}
    for label in ("kfdqn", "dqn", "knowledge"):
        row = results["algorithms"][label]
        assert row["seeds"] == [0, 1] and row["unfinished_seeds"] == []
        figures = row["figures"]
        assert figures["episodes"]["median"] == 4
        assert figures["test_episodes"]["median"] == 2
        assert figures["env_steps_per_s"]["min"] > 0
    for run in results["runs"]:
        run_dir = Path(run["run_dir"])
        assert (run_dir / "summary.json").exists() and (run_dir / "test.json").exists()
        log = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
        assert len(log) == 4
        # the figures in results.json are those of the run's own log
        assert run["figures"]["total_return"] == sum(e["return"] for e in log)
    assert results["versions"]["torch"] and results["versions"]["gymnasium"]
    markdown = (out / "results.md").read_text()
    assert "| kfdqn | 2 |" in markdown and "| dqn | 2 |" in markdown
    assert "| knowledge | 2 |" in markdown
    assert (out / "moving_average.png").read_bytes()[:4] == b"\x89PNG"


def test_each_run_trains_with_its_seed_and_the_bench_settings(bench):
    out, _ = bench
    for name, seed in (("kfdqn-seed0", 0), ("kfdqn-seed1", 1), ("dqn-seed1", 1)):
        config = tomllib.loads((out / "runs" / name / "config.toml").read_text())
        assert config["seed"] == seed and config["episodes"] == 4
        assert config["net_arch"] == [16] and config["guided_episodes"] == 2
        assert config["algo"] == name.split("-seed")[0]
    test = json.loads((out / "runs" / "dqn-seed1" / "test.json").read_text())
    assert test["seed"] == 10_001 and len(test["result"]["returns"]) == 2


def test_rerun_resumes_only_the_unfinished_run(bench, capsys):
    out, _ = bench
    before = json.loads((out / "results.json").read_text())
    lost = out / "runs" / "dqn-seed1"
    (lost / "summary.json").unlink()
    (lost / "test.json").unlink()
    kept = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/metrics.jsonl")
            if p.parent != lost}
    capsys.readouterr()
    assert main(bench_args(out)) == 0
    err = capsys.readouterr().err
    assert "1 runs ran, 5 already finished" in err
    assert "6/6 done, 0 running, 0 left" in err          # the progress display
    assert all(p.stat().st_mtime_ns == mtime for p, mtime in kept.items())
    after = json.loads((out / "results.json").read_text())
    timing = ("wall_time", "env_steps_per_s", "seconds_to_success_rate")

    def numbers(results, name):
        figures = next(r["figures"] for r in results["runs"] if r["name"] == name)
        return {k: v for k, v in figures.items() if k not in timing}

    # resumed from its last checkpoint: the same log and the same test as before
    assert numbers(after, "dqn-seed1") == numbers(before, "dqn-seed1")


def test_knowledge_alone_plays_the_rules(bench):
    out, _ = bench
    results = json.loads((out / "results.json").read_text())
    row = results["algorithms"]["knowledge"]
    assert row["seeds"] == [0, 1]
    assert row["figures"]["episodes"]["median"] == 4
    assert row["figures"]["test_episodes"]["median"] == 2
    # each seed plays its own episodes (its own reset seeds), none seen in the test
    seeds = [{json.loads(line)["seed"] for line in
              (out / "runs" / f"knowledge-seed{s}" / "metrics.jsonl").read_text().splitlines()}
             for s in (0, 1)]
    assert len(seeds[0]) == len(seeds[1]) == 4 and not seeds[0] & seeds[1]
    test = json.loads((out / "runs" / "knowledge-seed0" / "test.json").read_text())
    assert not {e["seed"] for e in test["result"]["episodes"]} & (seeds[0] | seeds[1])


def test_bad_input_exits_1_without_a_traceback(tmp_path, capsys):
    assert main(["bench", "--env", "CartPol-v0", "--algos", "dqn", "--out",
                 str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "CartPole" in err
    assert main(["bench", "--env", "CartPole-v0", "--algos", "dqn,dqq", "--out",
                 str(tmp_path / "o")]) == 2
    assert "unknown algorithm 'dqq'" in capsys.readouterr().err
    # rules that do not fit the env: one diagnostic with file:line:col, before any run
    bad = tmp_path / "bad.kfr"
    bad.write_text(RULES.read_text().replace("= obs[3]", "= obs[9]"))
    assert main(["bench", "--env", "CartPole-v0", "--rules", str(bad), "--algos", "kfdqn",
                 "--out", str(tmp_path / "o2")]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "Traceback" not in err
    assert not (tmp_path / "o2" / "runs").exists()


TIMING = ("wall_time", "env_steps_per_s", "seconds_to_success_rate")


def figures_without_timing(out: Path) -> dict:
    runs = json.loads((out / "results.json").read_text())["runs"]
    return {run["name"]: {k: v for k, v in run["figures"].items() if k not in TIMING}
            for run in runs}


def test_ray_backend_gives_the_local_backend_numbers(bench, tmp_path):
    ray = pytest.importorskip("ray")
    local, _ = bench
    on_ray = tmp_path / "ray"
    assert main([*bench_args(on_ray), "--backend", "ray", "--quiet"]) == 0
    assert not ray.is_initialized(), "the bench shuts down the Ray instance it started"
    ours, theirs = figures_without_timing(local), figures_without_timing(on_ray)
    assert sorted(ours) == ["dqn-seed0", "dqn-seed1", "kfdqn-seed0", "kfdqn-seed1",
                            "knowledge-seed0", "knowledge-seed1"]
    assert theirs == ours
    assert json.loads((on_ray / "results.json").read_text())["settings"]["backend"] == "ray"


def test_address_needs_the_ray_backend(tmp_path, capsys):
    assert main([*bench_args(tmp_path / "o"), "--address", "127.0.0.1:6379"]) == 2
    assert "--address only applies to --backend ray" in capsys.readouterr().err
