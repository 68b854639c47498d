"""benchmarks/tune_dqn.py --algo: Double and Dueling DQN get DQN's tuning budget, in their
own run dirs and result folders, with their own labels; DQN's paths and texts stay as
they were. Real training on a tiny budget (one candidate, one seed, 2 episodes)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from benchmark_scripts import load_benchmark

from kfdqn.agents import build_agent
from kfdqn.agents.networks import DuelingQNet
from kfdqn.bench.plan import plan_jobs
from kfdqn.bench.worker import build_config
from kfdqn.config import parse_set_options
from kfdqn.config.algorithms import ALGORITHMS

ENV = "CartPole-v0"


def load_script():
    return load_benchmark("tune_dqn")


TUNE = load_script()


def tiny_args(root: Path, *extra: str) -> list[str]:
    return ["--env", ENV, "--episodes", "2", "--tuning-seeds", "1", "--seeds", "1",
            "--workers", "1", "--quiet", "--runs-root", str(root / "runs"),
            "--results-root", str(root / "results"), *extra]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """DQN and Double DQN tuned (tune-only) on the paper candidate alone; then Double
    DQN's full run, reported beside a classic bench made of the two tuning runs."""
    root = tmp_path_factory.mktemp("tune")
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(TUNE.CANDIDATES, ENV, TUNE.CANDIDATES[ENV][:1])
        codes = [TUNE.main(tiny_args(root, "--algo", algo, "--tune-only"))
                 for algo in ("dqn", "double-dqn")]
        # A classic bench's layout (<root>/<env>/runs, /jobs) holding a dqn and a
        # double-dqn run: the report must pick both up beside the tuned row.
        classic = root / "classic" / ENV
        for tuning in (root / "runs" / ENV / "tuning" / "paper",
                       root / "runs" / ENV / "double-dqn" / "tuning" / "paper"):
            for part in ("runs", "jobs"):
                shutil.copytree(tuning / part, classic / part, dirs_exist_ok=True)
        codes.append(TUNE.main(tiny_args(root, "--algo", "double-dqn", "--classic-root",
                                         str(root / "classic"))))
    return root, codes


def test_double_dqn_has_its_own_run_dirs_and_results_folder(tuned):
    root, codes = tuned
    assert codes == [0, 0, 0]
    algo_runs = root / "runs" / ENV / "double-dqn"
    assert (algo_runs / "tuning" / "paper" / "runs" / "double-dqn-seed100"
            / "summary.json").exists()
    assert (algo_runs / "reported" / "runs" / "double-dqn-seed0" / "summary.json").exists()
    text = (root / "results" / f"{ENV}-tuned-double-dqn" / "tuning.md").read_text()
    assert text.startswith(f"# Double DQN tuning on {ENV}\n")
    assert (f"Command: `PYTHONPATH=. .venv/bin/python benchmarks/tune_dqn.py --env {ENV} "
            "--algo double-dqn --tuning-seeds 1 --seeds 1 --episodes 2`") in text
    assert "Each candidate trains Double DQN on seeds 100…100" in text
    assert "the classic bench's Double DQN" in text
    assert "| paper **(chosen)** | none:" in text


def test_dqn_keeps_its_old_paths_and_texts(tuned):
    root, _ = tuned
    assert (root / "runs" / ENV / "tuning" / "paper" / "runs" / "dqn-seed100").is_dir()
    assert not (root / "runs" / ENV / "dqn").exists()
    text = (root / "results" / f"{ENV}-tuned-dqn" / "tuning.md").read_text()
    assert text.startswith(f"# DQN tuning on {ENV}\n")
    assert "--algo" not in text
    assert "Each candidate trains plain DQN on seeds" in text
    assert "the classic bench's DQN)" in text


def test_the_report_puts_the_tuned_row_beside_the_classic_rows(tuned):
    root, _ = tuned
    out = root / "results" / f"{ENV}-tuned-double-dqn"
    results = json.loads((out / "results.json").read_text())
    assert results["settings"]["algos"] == ["dqn", "double-dqn", "double-dqn-tuned"]
    assert [(run["label"], run["seed"]) for run in results["runs"]] == [
        ("dqn", 100), ("double-dqn", 100), ("double-dqn-tuned", 0)]
    assert results["settings"]["overrides"] == ["double-dqn-tuned only (paper): "]
    assert "--algo double-dqn" in results["settings"]["command"]
    # the report says how the tuned runs trained: as populations, the bench's default
    assert results["settings"]["population"] is True
    assert "seeds trained as populations" in (out / "results.md").read_text()
    assert "| double-dqn-tuned | 1 |" in (out / "results.md").read_text()
    assert (out / "moving_average.png").read_bytes()[:4] == b"\x89PNG"
    assert not out.with_name(out.name + ".tmp").exists()


def test_an_unknown_algo_is_refused_before_anything_runs(tmp_path, capsys):
    with pytest.raises(SystemExit) as caught:
        TUNE.main(tiny_args(tmp_path, "--algo", "reinforce"))
    assert caught.value.code != 0
    error = capsys.readouterr().err
    assert "--algo: invalid choice: 'reinforce'" in error
    assert "'double-dqn'" in error and "'dueling-dqn'" in error
    assert not (tmp_path / "runs").exists() and not (tmp_path / "results").exists()


@pytest.mark.parametrize("algo", list(TUNE.TUNED_ALGOS))
def test_every_candidate_applies_to_every_tuned_algo(algo, tmp_path):
    # The list was written for DQN; Double and Dueling DQN are the same agent class, so
    # each override must reach their config, and the agent must build with it.
    assert ALGORITHMS[algo].agent == "DQNAgent"
    shapes = {"CartPole-v0": (4, 2), "MountainCar-v0": (2, 3)}
    for env_id, candidates in TUNE.CANDIDATES.items():
        for candidate in candidates:
            (job,) = plan_jobs(env_id=env_id, algos=[algo], seeds=1, out_dir=tmp_path,
                               episodes=None, test_episodes=1, rules_path=None,
                               overrides=candidate.overrides)
            config = build_config(job)
            for key, value in parse_set_options(list(candidate.overrides)).items():
                assert getattr(config, key) == value, (env_id, candidate.name, key)
            agent = build_agent(config, *shapes[env_id], np.random.default_rng(0))
            if algo == "dueling-dqn":
                # net_arch is the Dueling net's shared trunk, as tuning.md says
                (net,) = [m for m in agent.q_net.modules() if isinstance(m, DuelingQNet)]
                widths = [layer.out_features for layer in net.trunk
                          if hasattr(layer, "out_features")]
                assert widths == list(config.net_arch), (env_id, candidate.name)
