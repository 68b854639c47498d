"""The knowledge as users meet it: shipped rule files compile, and `kfdqn play`,
`kfdqn explain` and `kfdqn plot` work and fail cleanly."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest
import torch

from kfdqn.cli.app import main
from kfdqn.dsl import load_file
from kfdqn.fuzzy import compile_knowledge
from kfdqn.fuzzy.play import play_episodes, summarize
from kfdqn.fuzzy.plot import membership_png_size, surface_png_size
from kfdqn.fuzzy.reference import evaluate

ROOT = Path(__file__).resolve().parents[1]
# The shipped rules and the example rule files.
RULES = sorted([*(ROOT / "rules").glob("*.kfr"), *(ROOT / "examples").glob("*.kfr")])
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
MOUNTAINCAR = ROOT / "rules" / "mountaincar.kfr"


def test_the_shipped_rule_files_are_there() -> None:
    names = {p.name for p in RULES}
    assert {"cartpole.kfr", "mountaincar.kfr"} <= names


@pytest.mark.parametrize("path", RULES, ids=lambda p: p.name)
def test_every_shipped_rule_file_compiles_and_matches_the_reference(path: Path) -> None:
    tree = load_file(path)
    knowledge = compile_knowledge(tree, dtype=torch.float64)
    dim = knowledge.spec.min_obs_dim
    generator = torch.Generator().manual_seed(0)
    obs = torch.randn(8, dim, generator=generator, dtype=torch.float64)
    # Spread each input's observation column over its universe where we can.
    for feature, (lo, hi) in zip(knowledge.spec.features, knowledge.spec.input_ranges,
                                 strict=True):
        if feature.kind == "index" and not feature.absolute:
            obs[:, feature.index] = lo + (hi - lo) * torch.rand(8, generator=generator,
                                                                 dtype=torch.float64)
    scores = knowledge(obs)
    assert torch.isfinite(scores).all()
    for b in range(obs.shape[0]):
        ref = evaluate(tree, obs[b].tolist())
        assert scores[b].tolist() == pytest.approx(ref.scores, abs=1e-9, rel=0)


def test_scores_from_inputs_equal_forward_for_plain_inputs() -> None:
    knowledge = compile_knowledge(load_file(CARTPOLE))
    obs = torch.randn(32, 4) * 0.1
    assert torch.allclose(knowledge.scores_from_inputs(knowledge.features(obs)),
                          knowledge(obs), atol=1e-6)


# --- play --------------------------------------------------------------------


def test_play_episodes_is_reproducible_and_reports_each_episode() -> None:
    knowledge = compile_knowledge(load_file(CARTPOLE), n_actions=2)
    first = play_episodes(knowledge, "CartPole-v0", 3, seed=5)
    again = play_episodes(knowledge, "CartPole-v0", 3, seed=5)
    assert first == again
    assert [r["seed"] for r in first] == [5, 6, 7]
    for result in first:
        assert result["length"] == result["return"] > 0  # CartPole pays 1 per step
        # The paper's CartPole-v0 success, as the bench counts it: the full 200 steps.
        assert result["success"] is (result["return"] >= 200)
    summary = summarize(first)
    assert summary["episodes"] == 3
    assert summary["success_rate"] == sum(r["success"] for r in first) / 3
    assert summary["return"]["min"] <= summary["return"]["median"] <= summary["return"]["max"]


def test_play_json_reports_mountaincar_success(capsys) -> None:
    code = main(["play", "--rules", str(MOUNTAINCAR), "--env", "MountainCar-v0",
                 "--episodes", "2", "--seed", "3", "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["env"] == "MountainCar-v0" and len(report["episodes"]) == 2
    for episode in report["episodes"]:
        # MountainCar: reaching the flag terminates the episode, and that is success.
        assert episode["success"] is episode["terminated"]
        assert episode["return"] == -episode["length"]
    rate = report["summary"]["success_rate"]
    assert rate == sum(e["success"] for e in report["episodes"]) / 2


def test_play_text_uses_the_files_env_by_default(capsys) -> None:
    assert main(["play", "--rules", str(CARTPOLE), "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert "on CartPole-v0" in out and "return" in out and "median" in out


def _bad_file(tmp_path: Path, old: str, new: str) -> Path:
    path = tmp_path / "bad.kfr"
    path.write_text(CARTPOLE.read_text().replace(old, new))
    return path


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("obs[3]", "obs[7]", "obs[7]"),
        ("move_right = 1", "move_right = 5", "5"),
    ],
    ids=["index beyond obs", "action beyond env"],
)
def test_play_with_rules_that_do_not_fit_the_env_fails_cleanly(
    tmp_path: Path, capsys, old: str, new: str, needle: str
) -> None:
    path = _bad_file(tmp_path, old, new)
    assert main(["play", "--rules", str(path), "--env", "CartPole-v0", "--episodes", "1"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert needle in captured.err and "Traceback" not in captured.err


def test_play_with_an_unknown_env_fails_cleanly(capsys) -> None:
    assert main(["play", "--rules", str(CARTPOLE), "--env", "CartPol-v0"]) == 1
    captured = capsys.readouterr()
    assert "CartPole" in captured.err and "Traceback" not in captured.err


def test_play_without_an_env_anywhere_asks_for_one_or_reports_the_broken_file(
    tmp_path: Path, capsys
) -> None:
    headerless = tmp_path / "plain.kfr"
    headerless.write_text(CARTPOLE.read_text().replace(" for CartPole-v0", "", 1))
    assert main(["play", "--rules", str(headerless), "--episodes", "1"]) == 2
    assert "no env: pass --env ID" in capsys.readouterr().err

    broken = tmp_path / "broken.kfr"
    broken.write_text(headerless.read_text() + "rule oops: IF pole_angle IS THEN\n")
    line = len(broken.read_text().splitlines())
    assert main(["play", "--rules", str(broken), "--episodes", "1"]) == 1
    err = capsys.readouterr().err
    assert f"broken.kfr:{line}:" in err and "no env" not in err and "Traceback" not in err


# --- explain -----------------------------------------------------------------


def test_explain_json_accounts_for_the_scores(capsys) -> None:
    obs = [0.1, -0.2, 0.03, 0.1]
    assert main(["explain", "--rules", str(CARTPOLE), "--obs", ",".join(map(str, obs)),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    knowledge = compile_knowledge(load_file(CARTPOLE), n_actions=2)
    scores = knowledge(torch.tensor(obs)).tolist()
    assert list(report["scores"].values()) == pytest.approx(scores, abs=1e-6)
    assert len(report["rules"]) == 16
    assert sum(r["zeta"] for r in report["rules"]) == pytest.approx(1.0, abs=1e-6)
    for action, score in report["scores"].items():
        contributed = sum(r["contributions"][action] for r in report["rules"])
        assert contributed == pytest.approx(score, abs=1e-6)
    rule = report["rules"][0]
    assert [a["input"] for a in rule["antecedents"]] == [
        "cart_position", "cart_velocity", "pole_angle", "pole_velocity"]
    product = 1.0
    for antecedent in rule["antecedents"]:
        product *= antecedent["value"]
    assert rule["firing"] == pytest.approx(product, rel=1e-6)
    assert report["action"]["name"] == ("move_right" if scores[1] > scores[0] else "move_left")


def test_explain_text_names_rules_and_the_chosen_action(capsys) -> None:
    assert main(["explain", "--rules", str(MOUNTAINCAR), "--obs=-0.5,0.01"]) == 0
    out = capsys.readouterr().out
    assert "rule left_stopped:" in out and "velocity IS stop" in out
    assert "action: push_right (2)" in out


@pytest.mark.parametrize(
    ("obs", "needle"),
    [("0.1,0.2,0.3", "3 value(s)"), ("0.1,nan,0.3,0.4", "NaN"),
     ("0.1,zero,0.3,0.4", "'zero'"), ("0.1,0.2,inf,0.4", "finite")],
    ids=["wrong length", "nan", "not a number", "inf"],
)
def test_explain_rejects_bad_observations(capsys, obs: str, needle: str) -> None:
    assert main(["explain", "--rules", str(CARTPOLE), f"--obs={obs}"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert needle.lower() in captured.err.lower() and "Traceback" not in captured.err


def test_explain_without_env_needs_every_index_the_rules_read(tmp_path: Path, capsys) -> None:
    path = tmp_path / "no_env.kfr"
    path.write_text(CARTPOLE.read_text().replace("knowledge cartpole for CartPole-v0",
                                                 "knowledge cartpole"))
    assert main(["explain", "--rules", str(path), "--obs=0.1,0.2"]) == 1
    assert "obs[3]" in capsys.readouterr().err
    assert main(["explain", "--rules", str(path), "--obs=0.1,0.2,0.3,0.4"]) == 0


# --- plot --------------------------------------------------------------------


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_plot_in_the_terminal_draws_every_input(capsys) -> None:
    assert main(["plot", str(MOUNTAINCAR)]) == 0
    out = capsys.readouterr().out
    assert "position  [-1.2, 0.6]" in out and "velocity  [-0.07, 0.07]" in out
    assert "stop = gaussian(0, 0.004)" in out
    assert main(["plot", str(MOUNTAINCAR), "--input", "velocity"]) == 0
    out = capsys.readouterr().out
    assert "velocity" in out and "position  [" not in out


def test_plot_png_is_a_real_image_of_the_expected_size(tmp_path: Path, capsys) -> None:
    from PIL import Image

    out = tmp_path / "memberships.png"
    assert main(["plot", str(CARTPOLE), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert _png_size(out) == membership_png_size(4)
    with Image.open(out) as image:
        image.load()
        assert image.size == membership_png_size(4)
        assert len(image.convert("RGB").getcolors(maxcolors=1 << 24)) > 10  # not a blank canvas
    single = tmp_path / "one.png"
    assert main(["plot", str(CARTPOLE), "--input", "pole_angle", "--out", str(single)]) == 0
    assert _png_size(single) == membership_png_size(1)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_plot_surface_terminal_and_png(tmp_path: Path, capsys) -> None:
    assert main(["plot", str(CARTPOLE), "--surface", "pole_angle", "pole_velocity",
                 "--at", "cart_position=0.5"]) == 0
    out = capsys.readouterr().out
    assert "held: cart_position=0.5, cart_velocity=0" in out
    assert "0 move_left, 1 move_right" in out
    rows = [line for line in out.splitlines() if line.count("│") == 4]
    # Falling left (negative pole velocity, bottom rows) -> move left (0); up -> right (1).
    assert set(rows[-1].split("│")[1]) == {"0"} and set(rows[0].split("│")[1]) == {"1"}
    png = tmp_path / "surface.png"
    assert main(["plot", str(CARTPOLE), "--surface", "pole_angle", "pole_velocity",
                 "--out", str(png)]) == 0
    assert _png_size(png) == surface_png_size()


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
        (["--input", "pole_angel"], 1, "pole_angle"),
        (["--surface", "pole_angle", "pole_velocity", "--at", "cart_positon=1"], 1,
         "cart_position"),
        (["--surface", "pole_angle", "pole_velocity", "--at", "cart_position=x"], 1, "'x'"),
        (["--surface", "pole_angle", "nope"], 1, "nope"),
        (["--out", "plot.jpg"], 2, "PNG"),
    ],
    ids=["misspelt input", "misspelt --at", "bad --at value", "unknown surface input", "jpg"],
)
def test_plot_bad_options_fail_cleanly(capsys, args: list[str], code: int, needle: str) -> None:
    assert main(["plot", str(CARTPOLE), *args]) == code
    captured = capsys.readouterr()
    assert captured.out == ""
    assert needle in captured.err and "Traceback" not in captured.err


def test_play_render_without_its_dependencies_fails_cleanly(monkeypatch, capsys) -> None:
    import gymnasium

    import kfdqn.envs.lookup as lookup
    import kfdqn.fuzzy.play as play

    real_make_env = lookup.make_env

    def make_env(env_id, render_mode=None, **kwargs):
        env = real_make_env(env_id, **kwargs)

        def reset(*args, **kw):
            raise gymnasium.error.DependencyNotInstalled("pygame is not installed")

        env.reset = reset
        return env

    monkeypatch.setattr(play, "make_env", make_env)  # the name play_episodes calls
    assert main(["play", "--rules", str(CARTPOLE), "--episodes", "1", "--render"]) == 1
    captured = capsys.readouterr()
    assert "pygame" in captured.err and "without --render" in captured.err
    assert "Traceback" not in captured.err and captured.out == ""


COMPLEX = """\
knowledge complex
option or = max
input x = abs(obs[0]) in [0, 2] {
    near = triangle(0, 0, 1)
    far  = trapezoid(0.5, 1.5, 2, 2)
}
input y = mean(obs[1:3]) in [-1, 1] {
    low  = sigmoid(0, -5)
    high = sigmoid(center=0, slope=5)
}
action a = 0
action b = 1 { push = 2.0  default push }
output { no = 0.0  yes = 1.0  default no }
rule r0: IF x IS very near AND NOT (y IS low OR y IS somewhat high) THEN a IS yes
rule r1: IF x IS NOT far OR y IS high THEN b IS push @ 1.5 WITH 0.5
IF x IS far THEN a IS no AND b IS push
"""


def test_explain_follows_hedges_not_or_weights_and_own_terms(tmp_path: Path, capsys) -> None:
    path = tmp_path / "complex.kfr"
    path.write_text(COMPLEX)
    assert main(["explain", "--rules", str(path), "--obs=-0.3,0.2,0.4", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["inputs"] == pytest.approx({"x": 0.3, "y": 0.3})
    r0, r1, r2 = report["rules"]
    assert r0["condition"] == "x IS very near AND NOT (y IS low OR y IS somewhat high)"
    near, low, high = (a["value"] for a in r0["antecedents"])
    assert near == pytest.approx(0.7**2)
    assert r0["firing"] == pytest.approx(near * (1 - max(low, high)))  # option or = max
    assert r1["weight"] == 0.5 and r1["firing"] == pytest.approx(0.5)  # NOT far = 1
    assert r2["rule"] == "#2" and r2["firing"] == 0.0
    # b's own default (push = 2) for r0; r1's learned 1.5 wins over push.
    assert r0["contributions"]["b"] == pytest.approx(2.0 * r0["zeta"])
    assert r1["contributions"]["b"] == pytest.approx(1.5 * r1["zeta"])
    assert report["action"] == {"index": 1, "name": "b"}
