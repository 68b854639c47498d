"""FuzzyLite / MATLAB / FCL import and export, checked against pyfuzzylite itself.

pyfuzzylite (a test-only dependency) loads each model with its own FLL importer and
evaluates it on 10,000 random points of the inputs' ranges; kfdqn's compiled module
(float64, the default eps) must give the same scores within 1e-9. The FIS and FCL
samples are hand-written twins of the FLL one, so each reader is checked against an
engine that never went through kfdqn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

fl = pytest.importorskip("fuzzylite")

from kfdqn.cli.app import main  # noqa: E402
from kfdqn.dsl import load_file, loads  # noqa: E402
from kfdqn.dsl.formatting import format_text  # noqa: E402
from kfdqn.fuzzy import compile_knowledge  # noqa: E402
from kfdqn.interop import (  # noqa: E402
    ConversionError,
    read_model,
    read_text,
    system_of_tree,
    to_kfr,
    write_model,
)

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "examples" / "interop"
RULE_FILES = sorted((ROOT / "rules").glob("*.kfr")) + sorted((ROOT / "examples").glob("*.kfr"))
BIND = {"pole_angle": "obs[2]", "pole_velocity": "obs[3]"}
N = 10_000
TOLERANCE = 1e-9


def _points(tree, n: int = N, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(i.lo.value, i.hi.value, n) for i in tree.inputs], axis=1)


def _fuzzylite(fll_text: str, x: np.ndarray) -> dict[str, np.ndarray]:
    engine = fl.FllImporter().from_string(fll_text)
    for i, variable in enumerate(engine.input_variables):
        variable.value = x[:, i]
    engine.process()
    return {o.name: np.asarray(o.value, dtype=float) for o in engine.output_variables}


def _kfdqn(tree, x: np.ndarray) -> dict[str, np.ndarray]:
    module = compile_knowledge(tree, dtype=torch.float64)
    with torch.no_grad():
        scores = module.scores_from_inputs(torch.from_numpy(x)).numpy()
    return {a.name.text: scores[:, a.index] for a in tree.actions}


def _max_difference(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    assert set(a) == set(b)
    return max(float(np.max(np.abs(a[k] - b[k]))) for k in a)


def _bindings():
    from kfdqn.interop.fll import parse_binding

    return {k: parse_binding(v, "test") for k, v in BIND.items()}


# ---------------------------------------------------------------------------
# Import: each sample against pyfuzzylite's own reading of balance.fll


@pytest.mark.parametrize("fmt", ["fll", "fis", "fcl"])
def test_each_sample_imports_to_what_fuzzylite_computes(fmt):
    system = read_model(SAMPLES / f"balance.{fmt}")
    _, tree = to_kfr(system, _bindings())
    x = _points(tree)
    oracle = _fuzzylite((SAMPLES / "balance.fll").read_text(), x)
    assert _max_difference(_kfdqn(tree, x), oracle) <= TOLERANCE


def test_the_three_samples_are_one_model():
    texts = {fmt: to_kfr(read_model(SAMPLES / f"balance.{fmt}"), _bindings())[1]
             for fmt in ("fll", "fis", "fcl")}
    x = _points(texts["fll"])
    reference = _kfdqn(texts["fll"], x)
    for tree in texts.values():
        assert _max_difference(_kfdqn(tree, x), reference) <= 1e-12


# ---------------------------------------------------------------------------
# Export: every shipped rule file as FuzzyLite computes it, and back byte for byte


def _export_or_skip(tree_or_system, path: Path, fmt: str) -> str:
    """The file in `fmt`; a rule file using what the format cannot say (an example
    written for another purpose) is skipped with the refusal as the reason."""
    system = (tree_or_system if not hasattr(tree_or_system, "items")
              else system_of_tree(tree_or_system, str(path)))
    try:
        return write_model(system, fmt)
    except ConversionError as error:
        pytest.skip(f"{path.name} has no .{fmt} form: {error.message}")


@pytest.mark.parametrize("path", RULE_FILES, ids=lambda p: p.name)
def test_shipped_rules_export_to_fuzzylite_exactly(path):
    tree = load_file(path)
    fll_text = _export_or_skip(tree, path, "fll")
    x = _points(tree)
    assert _max_difference(_kfdqn(tree, x), _fuzzylite(fll_text, x)) <= TOLERANCE


@pytest.mark.parametrize("path", RULE_FILES, ids=lambda p: p.name)
def test_kfr_to_fll_to_kfr_is_byte_stable_after_fmt(path):
    canonical, _ = format_text(path.read_text(encoding="utf-8"), str(path))
    system = system_of_tree(loads(canonical, str(path)), str(path))
    back = read_text(_export_or_skip(system, path, "fll"), "fll", "x.fll")
    text, _ = to_kfr(back)
    assert text == canonical


@pytest.mark.parametrize("fmt", ["fis", "fcl"])
@pytest.mark.parametrize("path", RULE_FILES, ids=lambda p: p.name)
def test_fis_and_fcl_round_trips_keep_the_numbers(path, fmt):
    tree = load_file(path)
    text = _export_or_skip(tree, path, fmt)
    back = read_text(text, fmt, f"x.{fmt}")
    for out in back.outputs:  # .fis carries no action index: bind them as the CLI does
        out.index = next(a.index for a in tree.actions if a.name.text == out.name)
    bindings = {i.name.text: i.expr for i in tree.inputs} if fmt == "fis" else None
    _, again = to_kfr(back, bindings)
    x = _points(tree)
    assert _max_difference(_kfdqn(again, x), _kfdqn(tree, x)) <= 1e-12
    # ... and FuzzyLite agrees with the model as the other format wrote it.
    fll_text = write_model(back, "fll")
    assert _max_difference(_fuzzylite(fll_text, x), _kfdqn(tree, x)) <= TOLERANCE


RICH = """\
# Every construct the FuzzyLite mapping carries.
knowledge rich for CartPole-v1

option or = max  # FuzzyLite's Maximum

input angle = obs[2] in [-0.2, 0.2] {
    # a left shoulder
    left  = triangle(-0.1, -0.1, 0.0)
    mid   = learned gaussian(0.0, 0.05)  # learned
    right = trapezoid(0.0, 0.1, 0.2, 0.2)
    # the end of the block
}

input speed = abs(obs[3]) in [0.0, 2.0] {
    slow = sigmoid(0.5, -6.0)
    fast = sigmoid(0.5, 6.0)
}

action left_push = 0 {
    none  = 0.0
    some  = 0.40
    lots  = 1.0
    default none
}
action right_push = 1 {
    none = 0.0
    lots = 1.25
    default none
}

rule a: IF angle IS very left AND speed IS NOT somewhat slow THEN left_push IS lots
rule b: IF (angle IS right OR speed IS fast) AND angle IS NOT mid THEN right_push IS lots WITH 0.5
IF angle IS mid THEN left_push IS some @ 0.4375 AND right_push IS none
IF angle IS very very right OR angle IS somewhat left THEN right_push IS lots @ 0.93
"""


def test_every_carried_construct_round_trips_and_matches_fuzzylite():
    canonical, _ = format_text(RICH, "rich.kfr")
    tree = loads(canonical, "rich.kfr")
    fll_text = write_model(system_of_tree(tree, "rich.kfr"), "fll")
    text, _ = to_kfr(read_text(fll_text, "fll", "rich.fll"))
    assert text == canonical
    x = _points(tree)
    assert _max_difference(_kfdqn(tree, x), _fuzzylite(fll_text, x)) <= TOLERANCE


def test_an_fll_file_fuzzylite_rewrote_still_converts_exactly():
    """FuzzyLite drops comments when it saves a file: the bindings (in descriptions)
    survive, the layout falls back to explicit consequents, the numbers are the same."""
    tree = load_file(ROOT / "rules" / "cartpole.kfr")
    ours = write_model(system_of_tree(tree, "cartpole.kfr"), "fll")
    resaved = fl.FllExporter().to_string(fl.FllImporter().from_string(ours))
    system = read_text(resaved, "fll", "resaved.fll")
    _, again = to_kfr(system)
    x = _points(tree)
    # FuzzyLite writes 3 decimals by default; the shipped rules have at most that many.
    assert _max_difference(_kfdqn(again, x), _kfdqn(tree, x)) <= 1e-12


def test_the_cartpole_sample_is_the_shipped_rules():
    tree = load_file(ROOT / "rules" / "cartpole.kfr")
    written = write_model(system_of_tree(tree, "rules/cartpole.kfr"), "fll")
    assert (SAMPLES / "cartpole.fll").read_text() == written


# ---------------------------------------------------------------------------
# Refusals: file:line:col and the construct, never an approximation

ENGINE = """\
Engine: e
InputVariable: x
  enabled: true
  range: 0 1
  lock-range: false
  term: a {A}
  term: b Triangle 0 0.5 1
OutputVariable: y
  enabled: true
  range: 0 1
  lock-range: false
  aggregation: none
  defuzzifier: {D}
  default: nan
  lock-previous: false
  term: c {C}
  term: d Constant 1
RuleBlock: r
  enabled: true
  conjunction: {AND}
  disjunction: AlgebraicSum
  implication: none
  activation: General
  rule: if x is a and x is b then y is c
  rule: {RULE}
"""

OK = {"A": "Gaussian 0.5 0.2", "D": "WeightedAverage TakagiSugeno", "C": "Constant 0",
      "AND": "AlgebraicProduct", "RULE": "if x is b then y is d"}


@pytest.mark.parametrize("change,where,construct", [
    ({"D": "Centroid 100"}, "e.fll:13:", "Centroid"),
    ({"C": "Linear 1 0"}, "e.fll:16:", "Linear"),
    ({"A": "Bell 0.5 0.2 2"}, "e.fll:6:", "Bell"),
    ({"A": "Gaussian 0.5 0.2 0.5"}, "e.fll:6:", "height"),
    ({"A": "Triangle 0.3 0.3 1"}, "e.fll:6:", "straight up at 0.3"),
    ({"AND": "Minimum"}, "e.fll:20:", "Minimum"),
    ({"RULE": "if x is extremely b then y is d"}, "e.fll:25:", "extremely"),
    ({"RULE": "if x is b then y is very d"}, "e.fll:25:", "hedge in a consequent"),
    ({"RULE": "if x is very not b then y is d"}, "e.fll:25:", "'not' after a hedge"),
])
def test_fll_constructs_outside_the_subset_are_refused_at_their_line(change, where, construct):
    text = ENGINE.format(**{**OK, **change})
    with pytest.raises(ConversionError) as error:
        read_text(text, "fll", "e.fll")
    assert error.value.message.startswith(where)
    assert construct in error.value.message


def test_a_rule_that_leaves_an_output_out_is_refused():
    text = ENGINE.format(**OK).replace("then y is d", "then y is d") + (
        "OutputVariable: z\n  defuzzifier: WeightedAverage\n  term: k Constant 2\n")
    # z comes after the rule block here; the rules give it nothing.
    with pytest.raises(ConversionError, match=r"e\.fll:24:\d+: rule 1 gives no term to output 'z'"):
        read_text(text, "fll", "e.fll")


def test_the_fuzzylite_vertical_edge_at_a_range_end_is_accepted_with_a_note():
    system = read_text(ENGINE.format(**{**OK, "A": "Triangle 0 0 1"}), "fll", "e.fll")
    assert any("vertical edge at 0" in n for n in system.notes)


@pytest.mark.parametrize("replace,construct", [
    (("Type='sugeno'", "Type='mamdani'"), "Type='mamdani'"),
    (("'gaussmf',[0.5 0.0]", "'gbellmf',[0.5 2 0.0]"), "gbellmf"),
    (("'constant',[0.5]", "'linear',[1 0 0.5]"), "linear"),
    (("AndMethod='prod'", "AndMethod='min'"), "AndMethod='min'"),
])
def test_fis_constructs_outside_the_subset_are_refused(replace, construct):
    text = (SAMPLES / "balance.fis").read_text().replace(*replace, 1)
    with pytest.raises(ConversionError) as error:
        read_text(text, "fis", "b.fis")
    assert error.value.message.startswith("b.fis:") and construct in error.value.message


@pytest.mark.parametrize("replace,construct", [
    (("METHOD : COGS;", "METHOD : COG;"), "COG"),
    (("AND : PROD;", "AND : MIN;"), "MIN"),
    (("left := (-0.1, 1) (0.0, 0);", "left := (-0.1, 1) (0.0, 0.5);"), "point list"),
    (("ACCU : NSUM;", "ACCU : MAX;"), "MAX"),
])
def test_fcl_constructs_outside_the_subset_are_refused(replace, construct):
    text = (SAMPLES / "balance.fcl").read_text().replace(*replace, 1)
    with pytest.raises(ConversionError) as error:
        read_text(text, "fcl", "b.fcl")
    assert error.value.message.startswith("b.fcl:") and construct in error.value.message


def test_what_a_format_cannot_say_is_refused_on_export():
    tree = loads("input x = obs[0] in [0, 1] { a = gaussian(0.5, 0.1) b = gaussian(0, 1) }\n"
                 "action p = 0 { lo = 0 hi = 1 default lo }\n"
                 "IF NOT (x IS a AND x IS b) THEN p IS hi\n"
                 "IF x IS very a THEN p IS hi\n", "n.kfr")
    system = system_of_tree(tree, "n.kfr")
    with pytest.raises(ConversionError, match=r"n\.kfr:3:4: NOT over a compound condition"):
        write_model(system, "fll")
    with pytest.raises(ConversionError, match=r"n\.kfr:3:\d+: NOT over a compound"):
        write_model(system, "fis")
    assert "NOT (x IS a AND x IS b)" in write_model(system, "fcl")


# ---------------------------------------------------------------------------
# The commands


def _run(capfd, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capfd.readouterr()
    return code, out, err


def test_import_writes_a_checked_rule_file(tmp_path, capfd):
    out = tmp_path / "balance.kfr"
    code, stdout, err = _run(capfd, "import", SAMPLES / "balance.fis", "--out", out,
                             "--bind-file", SAMPLES / "balance.bind", "--env", "CartPole-v1")
    assert code == 0, err
    assert stdout.strip() == str(out)
    assert "vertical edge" in err  # the .fis shoulders sit on the range's ends
    tree = load_file(out)
    assert tree.header.env.text == "CartPole-v1"
    assert [i.expr.index for i in tree.inputs] == [2, 3]


def test_import_names_the_inputs_it_cannot_bind(tmp_path, capfd):
    code, _, err = _run(capfd, "import", SAMPLES / "balance.fll", "--out", tmp_path / "b.kfr")
    assert code == 1
    assert "pole_angle, pole_velocity" in err and "Traceback" not in err
    assert not (tmp_path / "b.kfr").exists()


def test_import_never_replaces_a_file_without_force(tmp_path, capfd):
    out = tmp_path / "b.kfr"
    out.write_text("mine\n")
    args = ["import", SAMPLES / "balance.fll", "--out", out, "--bind-file",
            SAMPLES / "balance.bind"]
    code, _, err = _run(capfd, *args)
    assert code == 2 and "--force" in err and out.read_text() == "mine\n"
    assert _run(capfd, *args, "--force")[0] == 0
    assert out.read_text().startswith("# A pole-balancing")


def test_refusals_reach_the_user_as_one_message(tmp_path, capfd):
    model = tmp_path / "m.fll"
    model.write_text(ENGINE.format(**{**OK, "D": "Centroid 100"}))
    code, _, err = _run(capfd, "convert", model, tmp_path / "m.kfr")
    assert code == 1
    assert err.startswith(f"error: {model}:13:")
    assert "Traceback" not in err


def test_convert_between_every_pair(tmp_path, capfd):
    kfr = ROOT / "rules" / "cartpole.kfr"
    assert _run(capfd, "convert", kfr, tmp_path / "c.fll")[0] == 0
    assert _run(capfd, "convert", tmp_path / "c.fll", tmp_path / "c.fcl")[0] == 0
    assert _run(capfd, "convert", tmp_path / "c.fcl", tmp_path / "c.fis")[0] == 0
    code, _, err = _run(capfd, "convert", tmp_path / "c.fis", tmp_path / "c.kfr",
                        "--bind", "cart_position=obs[0]", "--bind", "cart_velocity=obs[1]",
                        "--bind", "pole_angle=obs[2]", "--bind", "pole_velocity=obs[3]")
    assert code == 0, err
    tree, original = load_file(tmp_path / "c.kfr"), load_file(kfr)
    x = _points(original)
    assert _max_difference(_kfdqn(tree, x), _kfdqn(original, x)) <= 1e-12
    assert _run(capfd, "convert", tmp_path / "c.fll", tmp_path / "back.kfr")[0] == 0
    assert (tmp_path / "back.kfr").read_text() == kfr.read_text()
    code, _, err = _run(capfd, "convert", kfr, tmp_path / "c.txt")
    assert code == 2 and "unknown model format" in err


def test_export_writes_a_runs_learned_rules_as_a_model(tmp_path, capfd):
    from kfdqn.config import default_config
    from kfdqn.training.run import train

    config = default_config("CartPole-v1", "kfdqn")
    config.episodes, config.guided_episodes, config.knowledge_sync = 3, 2, 2
    config.learning_starts, config.max_episode_steps = 32, 40
    run_dir = tmp_path / "run"
    train(config, ROOT / "rules" / "cartpole.kfr", run_dir, progress=False)
    code, _, err = _run(capfd, "export", run_dir, "--out", tmp_path / "learned.kfr")
    assert code == 0, err
    code, _, err = _run(capfd, "export", run_dir, "--to", "fll", "--out", tmp_path / "l.fll")
    assert code == 0, err
    learned = load_file(tmp_path / "learned.kfr")
    fll_text = (tmp_path / "l.fll").read_text()
    x = _points(learned)
    # The learned scores (θ) reach FuzzyLite exactly, each as a constant of its own.
    assert _max_difference(_kfdqn(learned, x), _fuzzylite(fll_text, x)) <= TOLERANCE
    text, _ = to_kfr(read_text(fll_text, "fll", "l.fll"))
    assert text == format_text((tmp_path / "learned.kfr").read_text(), "l")[0]
    code, _, err = _run(capfd, "export", run_dir, "--to", "fis", "--in-place")
    assert code == 2 and "--in-place" in err


def test_bind_gives_an_output_its_action_index(tmp_path, capfd):
    out = tmp_path / "b.kfr"
    code, _, err = _run(capfd, "import", SAMPLES / "balance.fcl", "--out", out,
                        "--bind-file", SAMPLES / "balance.bind", "--bind", "push_right=2")
    assert code == 0, err
    assert {a.name.text: a.index for a in load_file(out).actions} == {
        "push_left": 0, "push_right": 2}
    code, _, err = _run(capfd, "import", SAMPLES / "balance.fcl", "--out", tmp_path / "c.kfr",
                        "--bind-file", SAMPLES / "balance.bind", "--bind", "nothing=2")
    assert code == 2 and "nothing" in err
