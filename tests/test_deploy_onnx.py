"""`kfdqn export RUN --onnx`: the greedy agent as one ONNX graph, run in onnxruntime,
takes the torch policy's actions."""

from __future__ import annotations

import builtins
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

import kfdqn
from kfdqn.cli.app import main
from kfdqn.config import TrainConfig
from kfdqn.deploy.policy import GreedyPolicy, sample_observations

ROOT = Path(__file__).resolve().parents[1]
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
FAST = {"max_episode_steps": 40, "learning_starts": 40}
HYBRID = {"trust": "fixed"} if "trust" in {f.name for f in dataclasses.fields(TrainConfig)} else {}

# Every construct of the language that changes the graph: features (min, max, mean, abs),
# the four membership functions, hedges, NOT, OR (both modes), parentheses, weights.
EVERY_CONSTRUCT = """
knowledge every_construct
option or = {or_mode}
input a = obs[0] in [-2, 2] {{ lo = triangle(-2, -1, 0.5)  hi = trapezoid(-0.5, 0.5, 1, 2) }}
input b = abs(obs[1]) in [0, 3] {{ small = sigmoid(1, -4)  big = learned gaussian(2, 0.6) }}
input c = min(obs[2:5]) in [-2, 2] {{ low = gaussian(-1, 0.8)  high = gaussian(1, 0.8) }}
input d = max(obs[2:]) in [-2, 2] {{ low = trapezoid(-2, -2, -1, 0)  high = triangle(0, 1, 1) }}
input e = mean(obs[:3]) in [-2, 2] {{ neg = sigmoid(0, -3)  pos = sigmoid(0, 3) }}
action left = 0
action stay = 1 {{ little = -0.5 much = 2 default little }}
action right = 2
output {{ small = 0 large = 1 default small }}
rule r0: IF a IS lo AND b IS very small THEN left IS large
rule r1: IF a IS hi OR c IS somewhat high THEN right IS large @ 0.75
rule r2: IF NOT (d IS low AND e IS neg) THEN stay IS much AND left IS small WITH 0.5
rule r3: IF b IS big AND (c IS low OR e IS pos) THEN right IS large AND stay IS little
IF d IS high AND a IS NOT very lo THEN left IS large WITH 0.8
IF e IS neg THEN stay IS much
"""


def _onnxruntime():
    return pytest.importorskip("onnxruntime", reason="the deploy extra is not installed")


@pytest.fixture(scope="module")
def kfdqn_run(tmp_path_factory) -> kfdqn.Run:
    out = tmp_path_factory.mktemp("onnx") / "run"
    return kfdqn.train(CARTPOLE, episodes=4, seed=1, out=out, **FAST, **HYBRID)


def test_exported_agent_takes_the_torch_policys_actions(kfdqn_run, tmp_path, capsys):
    _onnxruntime()
    from kfdqn.deploy.onnx import run_onnx

    path = tmp_path / "policy.onnx"
    assert main(["export", str(kfdqn_run.dir), "--onnx", str(path)]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(path)
    assert "same actions as torch on 10,000 random observations" in captured.err

    policy = kfdqn.load(kfdqn_run.dir)
    obs = sample_observations(*policy.observation_bounds(), 10_000, np.random.default_rng(42))
    expected = policy.predict(obs)
    got = run_onnx(path.read_bytes(), obs)
    assert got.dtype == np.int64 and got.shape == (10_000,)
    assert np.array_equal(got, expected)
    assert len(set(expected.tolist())) == 2  # both actions occur: not a constant graph
    assert np.array_equal(run_onnx(path.read_bytes(), obs[:1]), expected[:1])  # any batch

    import onnx

    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert meta["env_id"] == "CartPole-v0" and meta["policy"] == "agent"
    assert meta["action_names"] == "move_left,move_right"


@pytest.mark.parametrize("which", ["q", "knowledge"])
def test_the_other_policies_export_too(kfdqn_run, tmp_path, which):
    _onnxruntime()
    from kfdqn.deploy.onnx import run_onnx

    policy = kfdqn.load(kfdqn_run.dir)
    result = policy.export_onnx(tmp_path / f"{which}.onnx", which, check_samples=2000)
    assert result.checked == 2000 and result.policy == which
    obs = sample_observations(*policy.observation_bounds(), 2000, np.random.default_rng(7))
    assert np.array_equal(run_onnx(result.path.read_bytes(), obs), policy.predict(obs, which))


@pytest.mark.parametrize("or_mode", ["probsum", "max"])
def test_every_language_construct_exports_exactly(tmp_path, or_mode):
    _onnxruntime()
    from kfdqn.deploy.onnx import onnx_bytes, run_onnx
    from kfdqn.dsl import loads
    from kfdqn.fuzzy import compile_knowledge

    tree = loads(EVERY_CONSTRUCT.format(or_mode=or_mode))
    knowledge = compile_knowledge(tree, n_actions=3, obs_dim=6)
    torch.manual_seed(0)
    q_net = torch.nn.Sequential(torch.nn.Linear(6, 16), torch.nn.ReLU(), torch.nn.Linear(16, 3))
    obs = np.random.default_rng(3).uniform(-3, 3, size=(10_000, 6)).astype(np.float32)
    for module in (GreedyPolicy("hybrid", q_net, knowledge, h1=0.6, h2=0.4, score_scale=3.0),
                   GreedyPolicy("knowledge", knowledge=knowledge),
                   GreedyPolicy("hybrid", q_net, knowledge, h1=0.5, h2=0.5,
                                knowledge_dtype=torch.float64)):
        with torch.no_grad():
            expected = module(torch.from_numpy(obs)).numpy()
        assert len(set(expected.tolist())) == 3
        got = run_onnx(onnx_bytes(module, 6), obs)
        assert np.array_equal(got, expected), module.kind


def test_without_onnx_the_export_says_what_to_install(kfdqn_run, tmp_path, capsys, monkeypatch):
    real_import = builtins.__import__

    def no_onnx(name, *args, **kwargs):
        if name == "onnx" or name.startswith("onnx."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_onnx)
    path = tmp_path / "policy.onnx"
    assert main(["export", str(kfdqn_run.dir), "--onnx", str(path)]) == 2
    err = capsys.readouterr().err
    assert "--onnx needs the onnx package" in err and "kfdqn[deploy]" in err
    assert "Traceback" not in err and not path.exists()


def test_onnx_export_refuses_options_it_does_not_take(kfdqn_run, tmp_path, capsys):
    path = tmp_path / "p.onnx"
    assert main(["export", str(kfdqn_run.dir), "--onnx", str(path), "--diff"]) == 2
    assert "--onnx exports the run's last checkpoint on its own" in capsys.readouterr().err
    assert main(["export", str(kfdqn_run.dir), "--policy", "q"]) == 2
    assert "--policy chooses what --onnx exports" in capsys.readouterr().err
    assert main(["export", str(kfdqn_run.dir), "--onnx", str(tmp_path / "no" / "p.onnx")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not path.exists()


def test_a_graph_that_disagrees_with_torch_is_not_written(kfdqn_run, tmp_path, capsys,
                                                          monkeypatch):
    _onnxruntime()
    from kfdqn.deploy import onnx as deploy_onnx

    real = deploy_onnx.run_onnx
    monkeypatch.setattr(deploy_onnx, "run_onnx", lambda data, obs: 1 - real(data, obs))
    path = tmp_path / "policy.onnx"
    assert main(["export", str(kfdqn_run.dir), "--onnx", str(path)]) == 1
    err = capsys.readouterr().err
    assert "disagrees with the torch policy on 10000 of 10000" in err
    assert not path.exists()


@pytest.mark.parametrize("algo", ["dueling-dqn", "actor-critic"])
def test_baselines_export_their_greedy_action(tmp_path, algo, capsys):
    _onnxruntime()
    from kfdqn.deploy.onnx import run_onnx

    run = kfdqn.train(env="CartPole-v0", algo=algo, episodes=2, out=tmp_path / algo,
                      max_episode_steps=40, normalize_obs=True)
    path = tmp_path / "policy.onnx"
    assert main(["export", str(run.dir), "--onnx", str(path)]) == 0
    assert "same actions as torch on 10,000" in capsys.readouterr().err
    policy = run.load()
    obs = sample_observations(*policy.observation_bounds(), 2000, np.random.default_rng(5))
    assert np.array_equal(run_onnx(path.read_bytes(), obs), policy.predict(obs))
