"""The bench's orchestration — planning, parallel workers, skipping finished runs,
resuming unfinished ones, the report — with a tiny deterministic trainer standing in
for `train()` so that these tests take seconds. The real training end to end is in
test_bench_end_to_end.py."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from kfdqn.bench.plan import TEST_SEED_OFFSET, parse_algos, plan_jobs
from kfdqn.bench.runner import BenchOptions, run_bench
from kfdqn.bench.worker import execute_job
from kfdqn.errors import ConfigError, UsageError

EPISODES = 12


def fake_train(config, rules_path, out_dir, resume=False, progress=True):
    """Writes a metrics.jsonl whose returns depend only on (algo, seed), like a real
    run would on CPU. Crashes halfway (after a checkpoint) when OUT/crash-<run> exists."""
    out_dir = Path(out_dir)
    if not resume and out_dir.exists() and any(out_dir.iterdir()):
        raise RuntimeError("refusing to overwrite a run dir")    # as train() does
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "config.toml").write_text(
        f"seed = {config.seed}\nablations = {json.dumps(config.ablations)}\n")
    with open(out_dir / "train_calls.txt", "a") as calls:
        calls.write(f"resume={resume}\n")
    base = {"dqn": 100, "kfdqn": 180}.get(config.algo, 50) + config.seed
    start = 0
    if resume:
        start = len((out_dir / "metrics.jsonl").read_text().splitlines())
    crash_marker = out_dir.parent.parent / f"crash-{out_dir.name}"
    with open(out_dir / "metrics.jsonl", "a") as log:
        for episode in range(start, config.episodes):
            if crash_marker.exists() and episode == config.episodes // 2:
                (out_dir / "checkpoints").mkdir(exist_ok=True)
                (out_dir / "checkpoints" / "last.pt").write_text("episode 6")
                raise RuntimeError("simulated crash")
            value = min(200, base + 3 * episode)
            log.write(json.dumps({
                "episode": episode, "return": float(value), "length": int(value),
                "success": None, "stage": "train", "env_steps": int(value) * (episode + 1),
                "loss": 0.1, "knowledge_loss": None, "m": None, "wall_time": episode + 1.0,
            }) + "\n")
    summary = {"episodes": config.episodes, "seed": config.seed}
    (out_dir / "summary.json").write_text(json.dumps(summary))
    return summary


def fake_evaluate(run_dir, episodes, seed):
    """kfdqn returns 151 in every test episode, the others 150 + i in episode i."""
    kfdqn = Path(run_dir).name.startswith("kfdqn")
    values = [151.0 if kfdqn else 150.0 + i for i in range(episodes)]
    return {"returns": values, "success_rate": None}


def fake_population(plans):
    """`train_runs` for the fake trainer: each seed of the population in turn."""
    return [fake_train(plan.config, plan.rules_path, plan.run_dir, resume=plan.resume)
            for plan in plans]


FAKE_JOB = functools.partial(execute_job, train_fn=fake_train, evaluate_fn=fake_evaluate,
                             population_fn=fake_population)


def options(out, **changes):
    values = dict(env_id="CartPole-v0", algos=["kfdqn", "dqn"], out_dir=out,
                  rules_path=out.parent / "rules.kfr", seeds=2, episodes=EPISODES,
                  test_episodes=3, workers=2, overrides=("batch_size=16",))
    values.update(changes)
    return BenchOptions(**values)


SHIPPED_RULES = Path(__file__).resolve().parents[1] / "rules" / "cartpole.kfr"


@pytest.fixture
def rules(tmp_path):
    """The shipped CartPole rules (the bench checks them; the fake trainer ignores them)."""
    path = tmp_path / "rules.kfr"
    path.write_text(SHIPPED_RULES.read_text())
    return path


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One finished 2 × 2 bench, shared by the tests that only read it or rerun it."""
    root = tmp_path_factory.mktemp("bench")
    (root / "rules.kfr").write_text(SHIPPED_RULES.read_text())
    out = root / "out"
    outcome = run_bench(options(out), job_fn=FAKE_JOB, progress=False)
    return out, outcome


def calls(out, name):
    path = out / "runs" / name / "train_calls.txt"
    return path.read_text().splitlines() if path.exists() else []


def test_plan_gives_each_algorithm_and_seed_its_own_run_dir(tmp_path, rules):
    jobs = plan_jobs(env_id="CartPole-v0", algos=["kfdqn", "dqn"], seeds=2, out_dir=tmp_path,
                     episodes=5, test_episodes=3, rules_path=rules, ablations=True)
    names = [job.name for job in jobs]
    assert names[:6] == ["kfdqn-seed0", "dqn-seed0", "kfdqn-no-hyas-seed0",
                         "kfdqn-no-hyl-seed0", "kfdqn-no-update-seed0",
                         "kfdqn-no-pretrain-seed0"]
    assert len(set(job.run_dir for job in jobs)) == len(jobs) == 12
    assert {job.test_seed for job in jobs} == {TEST_SEED_OFFSET, TEST_SEED_OFFSET + 1}
    assert all(job.rules_sha256 for job in jobs if job.algo == "kfdqn")
    assert all(job.rules_path is None for job in jobs if job.algo == "dqn")


def test_first_seed_moves_training_and_test_seeds_together(tmp_path):
    # A tuning sweep on seeds 100.. must share no training or test seed with the
    # reported bench on seeds 0..9.
    jobs = plan_jobs(env_id="CartPole-v0", algos=["dqn"], seeds=2, out_dir=tmp_path,
                     episodes=5, test_episodes=3, rules_path=None, first_seed=100)
    assert [job.seed for job in jobs] == [100, 101]
    assert [job.name for job in jobs] == ["dqn-seed100", "dqn-seed101"]
    assert [job.test_seed for job in jobs] == [TEST_SEED_OFFSET + 100, TEST_SEED_OFFSET + 101]


def test_first_seed_that_reaches_the_test_seeds_is_refused(tmp_path):
    with pytest.raises(UsageError, match="--first-seed must be between 0 and 9998"):
        plan_jobs(env_id="CartPole-v0", algos=["dqn"], seeds=2, out_dir=tmp_path,
                  episodes=5, test_episodes=3, rules_path=None, first_seed=9999)


def test_unknown_algorithm_names_close_ones():
    with pytest.raises(UsageError, match="unknown algorithm 'dueling'") as caught:
        parse_algos("kfdqn,dueling")
    assert "dueling-dqn" in caught.value.hint


def test_one_ablation_is_named_by_its_label_in_algos(tmp_path, rules):
    # A sweep may want KFDQN without its knowledge update only, not all four ablations.
    names = parse_algos("kfdqn-no-update,kfdqn")
    jobs = plan_jobs(env_id="CartPole-v0", algos=names, seeds=1, out_dir=tmp_path,
                     episodes=5, test_episodes=3, rules_path=rules)
    assert [(job.algo, job.ablation, job.name) for job in jobs] == [
        ("kfdqn", "no-update", "kfdqn-no-update-seed0"), ("kfdqn", None, "kfdqn-seed0")]
    assert all(job.rules_sha256 for job in jobs)
    # with --ablations too, no run is planned twice
    both = plan_jobs(env_id="CartPole-v0", algos=names, seeds=1, out_dir=tmp_path,
                     episodes=5, test_episodes=3, rules_path=rules, ablations=True)
    assert len({job.name for job in both}) == len(both) == 5


@pytest.mark.parametrize("item, flag", [("ablations=no-update", "--algos kfdqn-no-update"),
                                        ("seed=3", "--first-seed"),
                                        ("episodes=20", "--episodes")])
def test_set_of_a_key_the_bench_sets_per_run_is_refused(tmp_path, rules, item, flag):
    # The bench would replace such a value for every run; it must not do so silently.
    with pytest.raises(UsageError, match="the bench sets") as caught:
        plan_jobs(env_id="CartPole-v0", algos=["kfdqn"], seeds=1, out_dir=tmp_path,
                  episodes=5, test_episodes=3, rules_path=rules, overrides=[item])
    assert flag in caught.value.hint


def test_kfdqn_without_rules_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="need rules"):
        run_bench(options(tmp_path / "out", rules_path=None), job_fn=FAKE_JOB, progress=False)


def test_bad_set_fails_before_any_run(tmp_path, rules):
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match="bach_size"):
        run_bench(options(out, overrides=("bach_size=3",)), job_fn=FAKE_JOB, progress=False)
    assert not (out / "runs").exists()


def test_bench_runs_every_job_and_reports_over_seeds(finished):
    out, outcome = finished
    assert sorted(outcome.ran) == ["dqn-seed0", "dqn-seed1", "kfdqn-seed0", "kfdqn-seed1"]
    assert not outcome.failed and not outcome.skipped
    results = json.loads((out / "results.json").read_text())
    kfdqn = results["algorithms"]["kfdqn"]
    assert kfdqn["seeds"] == [0, 1]
    # kfdqn seed s returns 180+s+3e capped at 200: seed 0 sums to 2,323, seed 1 to 2,330.
    assert kfdqn["figures"]["total_return"]["median"] == pytest.approx((2323 + 2330) / 2)
    assert kfdqn["figures"]["test_mean_return"]["min"] == 151.0
    # paired test episodes: kfdqn's 151 beats dqn's 150, 151, 152 once in three
    assert results["algorithms"]["dqn"]["figures"]["test_share_kfdqn_higher"]["median"] \
        == pytest.approx(1 / 3)
    assert "test_share_kfdqn_higher" not in kfdqn["figures"]
    # the bench's own --set reached the config of every run
    stored = json.loads((out / "jobs" / "dqn-seed1.json").read_text())
    assert stored["overrides"] == ["batch_size=16"] and stored["seed"] == 1
    # CartPole success is return 200: kfdqn seed 0 reaches it from episode 7 on
    run = next(r for r in results["runs"] if r["name"] == "kfdqn-seed0")
    assert run["success_per_block"] == [5 / 12]
    markdown = (out / "results.md").read_text()
    assert "| kfdqn | 2 |" in markdown and "python" in markdown and "torch" in markdown
    assert "env steps/s" in markdown
    for name in ("moving_average.png", "efficiency.png", "mad.png", "total_return.png",
                 "return_bands.png", "success_rate.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG", name
        assert f"]({name})" in markdown


def test_rerun_skips_finished_runs(finished):
    out, _ = finished
    outcome = run_bench(options(out), job_fn=FAKE_JOB, progress=False)
    assert outcome.ran == [] and len(outcome.skipped) == 4
    assert calls(out, "kfdqn-seed0") == ["resume=False"]


def test_interrupted_bench_resumes_only_unfinished_runs(tmp_path, rules):
    out = tmp_path / "out"
    out.mkdir()
    (out / "crash-dqn-seed1").touch()
    # and kfdqn-seed0 was killed before its first checkpoint in an earlier attempt
    partial = out / "runs" / "kfdqn-seed0"
    (partial / "checkpoints").mkdir(parents=True)    # train() makes it before episode 0
    (partial / "config.toml").write_text("seed = 0\n")
    (partial / "metrics.jsonl").write_text('{"episode": 0, "return": 1.0}\n')
    first = run_bench(options(out), job_fn=FAKE_JOB, progress=False)
    # nothing to resume from: it started over, and its log is whole
    assert calls(out, "kfdqn-seed0") == ["resume=False"]
    assert len((partial / "metrics.jsonl").read_text().splitlines()) == EPISODES
    assert [r.job.name for r in first.failed] == ["dqn-seed1"]
    assert "simulated crash" in first.failed[0].error
    report = (out / "results.md").read_text()
    assert "dqn-seed1: failed" in report
    assert json.loads((out / "results.json").read_text())["algorithms"]["dqn"]["seeds"] == [0]

    (out / "crash-dqn-seed1").unlink()
    second = run_bench(options(out), job_fn=FAKE_JOB, progress=False)
    assert second.ran == ["dqn-seed1"] and not second.failed
    assert calls(out, "dqn-seed1") == ["resume=False", "resume=True"]
    for name in ("kfdqn-seed0", "kfdqn-seed1", "dqn-seed0"):
        assert calls(out, name) == ["resume=False"], name
    # the resumed run's log is whole: every episode once
    lines = (out / "runs" / "dqn-seed1" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["episode"] for line in lines] == list(range(EPISODES))
    results = json.loads((out / "results.json").read_text())
    assert results["algorithms"]["dqn"]["seeds"] == [0, 1]


def test_a_run_dir_of_another_bench_is_refused(finished, tmp_path):
    out, _ = finished
    with pytest.raises(UsageError, match="different bench .*episodes"):
        run_bench(options(out, episodes=EPISODES + 1), job_fn=FAKE_JOB, progress=False)
    edited = tmp_path / "edited.kfr"
    edited.write_text(SHIPPED_RULES.read_text() + "# edited\n")
    with pytest.raises(UsageError, match="rules_sha256"):
        run_bench(options(out, rules_path=edited), job_fn=FAKE_JOB, progress=False)


def test_same_seeds_same_results_with_one_or_two_workers(finished, tmp_path, rules):
    _, two = finished
    one = run_bench(options(tmp_path / "one", workers=1), job_fn=FAKE_JOB, progress=False)
    assert one.results["algorithms"] == two.results["algorithms"]


def test_ablations_run_as_their_own_labels_with_a_plot_each(tmp_path, rules):
    out = tmp_path / "out"
    outcome = run_bench(options(out, algos=["kfdqn", "dqn"], seeds=1, ablations=True),
                        job_fn=FAKE_JOB, progress=False)
    assert sorted(outcome.ran) == sorted(
        ["kfdqn-seed0", "dqn-seed0", "kfdqn-no-hyas-seed0", "kfdqn-no-hyl-seed0",
         "kfdqn-no-update-seed0", "kfdqn-no-pretrain-seed0"])
    stored = json.loads((out / "jobs" / "kfdqn-no-hyl-seed0.json").read_text())
    assert stored["algo"] == "kfdqn" and stored["ablation"] == "no-hyl"
    config = (out / "runs" / "kfdqn-no-hyl-seed0" / "config.toml").read_text()
    assert 'ablations = ["no-hyl"]' in config     # what train() was given
    assert "ablations = []" in (out / "runs" / "kfdqn-seed0" / "config.toml").read_text()
    results = json.loads((out / "results.json").read_text())
    assert "kfdqn-no-pretrain" in results["algorithms"]
    for ablation in ("no-hyas", "no-hyl", "no-update", "no-pretrain"):
        assert (out / f"ablation_{ablation}.png").read_bytes()[:4] == b"\x89PNG"
    # the tables list each ablation as its own row
    assert "kfdqn-no-hyas | 1 |" in (out / "results.md").read_text()


def test_one_bench_at_a_time_per_out_dir(finished):
    out, _ = finished
    (out / ".bench.lock").write_text(str(os.getpid()))    # a live bench holds it
    try:
        with pytest.raises(UsageError, match="another bench .* is running"):
            run_bench(options(out), job_fn=FAKE_JOB, progress=False)
    finally:
        (out / ".bench.lock").unlink()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    (out / ".bench.lock").write_text(str(gone.pid))       # left by a killed bench
    outcome = run_bench(options(out), job_fn=FAKE_JOB, progress=False)
    assert len(outcome.skipped) == 4 and not (out / ".bench.lock").exists()


def test_a_run_that_cannot_be_read_is_reported_not_fatal(tmp_path, rules):
    out = tmp_path / "out"
    run_bench(options(out, algos=["dqn"]), job_fn=FAKE_JOB, progress=False)
    with open(out / "runs" / "dqn-seed1" / "metrics.jsonl", "a") as log:
        log.write("garbage\n{}\n")
    outcome = run_bench(options(out, algos=["dqn"]), job_fn=FAKE_JOB, progress=False)
    runs = {r["name"]: r for r in outcome.results["runs"]}
    assert runs["dqn-seed1"]["status"] == "failed"
    assert "metrics.jsonl:13:" in runs["dqn-seed1"]["error"]
    assert outcome.results["algorithms"]["dqn"]["seeds"] == [0]


def test_a_ray_address_nothing_listens_at_fails_fast_with_a_hint():
    import socket

    from kfdqn.bench.backends import check_reachable

    with socket.socket() as server:  # a port that was just free: nothing listens there
        server.bind(("127.0.0.1", 0))
        port = server.getsockname()[1]
    with pytest.raises(UsageError) as caught:
        check_reachable(f"127.0.0.1:{port}", timeout=2.0)
    assert f"127.0.0.1:{port}" in str(caught.value) and "ray start --head" in caught.value.hint
    with socket.socket() as server:  # something listening: accepted
        server.bind(("127.0.0.1", 0))
        server.listen()
        check_reachable(f"127.0.0.1:{server.getsockname()[1]}", timeout=2.0)
        check_reachable(f"ray://127.0.0.1:{server.getsockname()[1]}", timeout=2.0)
    check_reachable("auto")  # left to Ray


def test_results_label_runs_by_their_group(tmp_path):
    # A report may group runs under its own names (benchmarks/tune_dqn.py reports a
    # tuned DQN as "dqn-tuned" beside the paper-settings DQN); the per-run entries that
    # RESULTS.md reads must carry that name, not the job's algorithm.
    from kfdqn.bench.collect import RunRecord, aggregate_groups
    from kfdqn.bench.report import write_results
    from kfdqn.metrics.presets import spec_for

    jobs = plan_jobs(env_id="CartPole-v0", algos=["dqn"], seeds=1, out_dir=tmp_path,
                     episodes=5, test_episodes=3, rules_path=None)
    groups = {"dqn": [RunRecord(jobs[0], "done", figures={"total_return": 1.0})],
              "dqn-tuned": [RunRecord(jobs[0], "done", figures={"total_return": 2.0})]}
    results = write_results(tmp_path, settings={"command": "x", "env_id": "CartPole-v0",
                                                "seeds": 1, "episodes": 5,
                                                "test_episodes": 3, "test_seed_offset": 0,
                                                "rules": None, "overrides": [],
                                                "backend": "local", "workers": 1},
                            spec=spec_for("CartPole-v0"), groups=groups,
                            aggregated=aggregate_groups(groups), plot_paths=[],
                            wall_time=0.0)
    assert [(r["label"], r["figures"]["total_return"]) for r in results["runs"]] == [
        ("dqn", 1.0), ("dqn-tuned", 2.0)]
    assert json.loads((tmp_path / "results.json").read_text())["runs"][1]["label"] == \
        "dqn-tuned"


def test_seeds_of_an_algorithm_are_grouped_into_one_population_per_worker(tmp_path):
    from kfdqn.bench.plan import PopulationJob, as_populations

    jobs = plan_jobs(env_id="CartPole-v0", algos=["kfdqn", "dqn", "knowledge"], seeds=5,
                     out_dir=tmp_path, episodes=3, test_episodes=2,
                     rules_path=SHIPPED_RULES)
    units = as_populations(jobs, workers=2)
    populations = [unit for unit in units if isinstance(unit, PopulationJob)]
    assert [unit.name for unit in populations] == [
        "kfdqn-seeds0-2", "kfdqn-seeds3-4", "dqn-seeds0-2", "dqn-seeds3-4"]
    assert sum(unit.size for unit in populations) == 10
    # the rules alone have nothing to batch: one job per seed
    assert sorted(unit.name for unit in units if not isinstance(unit, PopulationJob)) == [
        f"knowledge-seed{seed}" for seed in range(5)]


def test_one_run_per_process_gives_the_same_report(finished, tmp_path, rules):
    _, populations = finished
    separate = run_bench(options(tmp_path / "separate", population=False), job_fn=FAKE_JOB,
                         progress=False)
    assert separate.results["algorithms"] == populations.results["algorithms"]
    assert separate.results["settings"]["population"] is False
