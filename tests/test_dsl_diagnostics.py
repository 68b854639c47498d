"""One test per diagnostic code: the bad text triggers it, a near miss does not."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from kfdqn.dsl import check_text, loads, parse
from kfdqn.dsl.binding import EnvSpaces, check_spaces
from kfdqn.dsl.catalogue import CODES
from kfdqn.dsl.diagnostics import Diagnostic, render_json, render_text
from kfdqn.errors import DiagnosticsError

ROOT = Path(__file__).resolve().parents[1]

BASE = """\
knowledge t for CartPole-v1
input angle = obs[2] in [-0.2, 0.2] {
    left  = gaussian(-0.1, 0.08)
    right = gaussian(0.1, 0.08)
}
action push_left  = 0
action push_right = 1
output {
    small = 0.0
    large = 1.0
    default small
}
rule a: IF angle IS left THEN push_left IS large
rule b: IF angle IS right THEN push_right IS large
"""

TWO_INPUTS = """\
input x = obs[0] in [-1, 1] { neg = gaussian(-0.6, 0.45) pos = gaussian(0.6, 0.45) }
input y = obs[1] in [-1, 1] { neg = gaussian(-0.6, 0.45) pos = gaussian(0.6, 0.45) }
action l = 0
action r = 1
output { small = 0 large = 1 default small }
IF x IS neg AND y IS neg THEN l IS large
IF x IS pos AND y IS pos THEN r IS large
"""
ALL_FOUR = TWO_INPUTS + (
    "IF x IS neg AND y IS pos THEN l IS large\nIF x IS pos AND y IS neg THEN r IS large\n"
)


def diags(text: str) -> list[Diagnostic]:
    _, diagnostics = parse(text, "t.kfr")
    return diagnostics


def codes(text: str) -> set[str]:
    return {d.code for d in diags(text)}


def sub(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def nested_not(depth: int) -> str:
    cond = "NOT (" * depth + "angle IS left" + ")" * depth
    return BASE + f"rule deep: IF {cond} THEN push_right IS large\n"


def test_base_is_clean():
    assert diags(BASE) == []
    assert diags(ALL_FOUR) == []


# (code, bad text, near miss)
CASES = [
    ("KFR001", sub("IF angle IS left THEN", "IF angle IS left"), BASE),
    ("KFR002", BASE.replace("}\naction push_left", "\naction push_left"), BASE),
    ("KFR003", sub("gaussian(-0.1, 0.08)", "gaussian(-0.1, 0.0.8)"),
     sub("gaussian(-0.1, 0.08)", "gaussian(-0.1, .08)")),
    ("KFR004", nested_not(150), nested_not(90)),
    ("KFR006", sub("push_right = 1", "push_right = 1.0"), BASE),
    ("KFR007", sub("gaussian(0.1, 0.08)", "gausian(0.1, 0.08)"),
     sub("gaussian(0.1, 0.08)", "Gaussian(0.1, 0.08)")),
    ("KFR101", sub("IF angle IS left", "IF angel IS left"), BASE),
    ("KFR102", sub("IF angle IS left", "IF angle IS lft"), BASE),
    ("KFR103", sub("THEN push_left IS", "THEN push_lft IS"), BASE),
    ("KFR104", sub("push_left IS large", "push_left IS lage"),
     sub("push_left IS large", "push_left IS huge",
         sub("action push_left  = 0", "action push_left = 0 { huge = 2.0 }"))),
    ("KFR105", sub("right = gaussian", "left = gaussian"),
     sub("rule b:", "rule left:")),
    ("KFR106", sub("push_right = 1", "push_right = 0"), BASE),
    ("KFR107", sub("right = gaussian(0.1, 0.08)", "right = gaussian(0.1, 0.08) very = gaussian()"),
     sub("right = gaussian(0.1, 0.08)", "right = gaussian(0.1, 0.08) verys = gaussian()")),
    ("KFR108", "option or = maximum\n" + BASE, "option OR = MAX\n" + BASE),
    ("KFR109", "knowledge again\n" + BASE, BASE),
    ("KFR110", sub("gaussian(-0.1, 0.08)", "gaussian(-0.1, 0.08, 3)"),
     sub("gaussian(-0.1, 0.08)", "gaussian(sigma=0.08, center=-0.1)")),
    ("KFR111", sub("gaussian(-0.1, 0.08)", "gaussian(-0.1, 0)"),
     sub("gaussian(-0.1, 0.08)", "gaussian(-0.1, 0.001)")),
    ("KFR112", sub("gaussian(-0.1, 0.08)", "triangle(-0.1, -0.2, 0.1)"),
     sub("gaussian(-0.1, 0.08)", "triangle(-0.2, -0.2, 0.1)")),
    ("KFR113", sub("large = 1.0", "large = 1e999"), sub("large = 1.0", "large = 3e38")),
    ("KFR114", sub("in [-0.2, 0.2]", "in [0.2, -0.2]"), BASE),
    ("KFR115", sub("obs[2]", "mean(obs[3:1])"), sub("obs[2]", "mean(obs[1:3])")),
    ("KFR116", sub("THEN push_left IS large", "THEN push_left IS large WITH -0.5"),
     sub("THEN push_left IS large", "THEN push_left IS large WITH 0.5")),
    ("KFR120", BASE.split("rule a")[0], BASE),
    ("KFR121", sub("    default small\n", ""),
     sub("    default small\n", "",
         sub("push_left IS large", "push_left IS large AND push_right IS small",
             sub("push_right IS large", "push_right IS large AND push_left IS small")))),
    ("KFR122", sub("THEN push_left IS large", "THEN push_left IS large AND push_left IS small"),
     BASE),
    ("KFR201", sub("gaussian(0.1, 0.08)", "gaussian(0.25, 0.2)"),
     sub("gaussian(0.1, 0.08)", "gaussian(0.2, 0.2)")),
    ("KFR202", sub("right = gaussian(0.1, 0.08)", "right = gaussian(0.1, 0.08) m = gaussian(0, 1)"),
     BASE),
    ("KFR203", sub("action push_left", "input spare = obs[0] in [-1, 1] { a = gaussian(0, 1) }\n"
                   "action push_left"), BASE),
    ("KFR204", BASE + "rule c: IF angle IS left THEN push_right IS large\n",
     BASE + "rule c: IF angle IS very left THEN push_right IS large\n"),
    ("KFR205", BASE + "rule c: IF angle IS left THEN push_left IS large\n",
     BASE + "rule c: IF angle IS NOT right THEN push_left IS large\n"),
    ("KFR206", BASE.replace("0.08)", "0.02)"), BASE),
    ("KFR207", TWO_INPUTS, ALL_FOUR),
    ("KFR208", sub("action push_right = 1", "action push_right = 1\naction idle = 2"),
     sub("action push_right = 1", "action idle = 2\naction push_right = 1",
         BASE + "rule c: IF angle IS left AND angle IS right THEN idle IS large\n")),
    ("KFR209", sub("THEN push_left IS large", "THEN push_left IS large WITH 0"),
     sub("THEN push_left IS large", "THEN push_left IS large WITH 0.01")),
    ("KFR210", "# kfr: allow KFR299\n" + BASE, "# kfr: allow KFR208\n" + BASE),
]  # fmt: skip


@pytest.mark.parametrize(("code", "bad", "good"), CASES, ids=[c[0] for c in CASES])
def test_code_triggers_and_near_miss_does_not(code: str, bad: str, good: str):
    found = diags(bad)
    assert code in {d.code for d in found}, render_text(found, {"t.kfr": bad})
    assert code not in codes(good), render_text(diags(good), {"t.kfr": good})
    for d in found:
        assert d.severity == CODES[d.code][0]
        assert d.span.line >= 1 and d.span.column >= 1, d
        assert d.message and d.filename == "t.kfr"


def test_every_code_in_the_table_has_a_test():
    tested = {c[0] for c in CASES} | {"KFR005", "KFR301", "KFR302", "KFR303", "KFR304", "KFR305",
                                         # the header's env: tests/test_security_env_import.py
                                         "KFR306", "KFR307"}
    assert tested == set(CODES)


def test_did_you_mean_names_the_declared_name():
    (d,) = [d for d in diags(sub("IF angle IS left", "IF angle IS lft")) if d.code == "KFR102"]
    assert d.help == "did you mean 'left'?"
    (d,) = [d for d in diags(sub("IF angle IS left", "IF angel IS left")) if d.code == "KFR101"]
    assert "'angle'" in d.help
    (d,) = [
        d for d in diags(sub("gaussian(0.1, 0.08)", "gausian(0.1, 0.08)")) if d.code == "KFR007"
    ]
    assert "'gaussian'" in d.help


def test_all_semantic_problems_reported_in_one_run():
    text = sub("IF angle IS left", "IF angel IS left")
    text = sub("THEN push_right IS", "THEN push_rite IS", text)
    text = sub("gaussian(-0.1, 0.08)", "gaussian(-0.1, -1)", text)
    found = codes(text)
    assert {"KFR101", "KFR103", "KFR111"} <= found


def test_unknown_set_points_at_the_set_name():
    text = sub("IF angle IS left", "IF angle IS lft")
    (d,) = [d for d in diags(text) if d.code == "KFR102"]
    line = text.splitlines()[d.span.line - 1]
    assert line[d.span.column - 1 : d.span.end_column - 1] == "lft"


def test_syntax_error_position_and_expected():
    text = sub("IF angle IS left THEN", "IF angle IS left")
    (d,) = diags(text)
    assert d.code == "KFR001"
    assert (d.span.line, d.span.column) == (13, 26)  # at 'push_left'
    assert "expected" in d.message and "THEN" in d.message


def test_unexpected_eof_points_at_end_and_names_the_open_brace():
    text = "input x = obs[0] in [0, 1] {\n    a = gaussian(0, 1)\n"
    (d,) = diags(text)
    assert d.code == "KFR002"
    assert d.span.line == 2  # the last non-empty line, not past the end
    assert d.notes and d.notes[0].span.line == 1 and "never closed" in d.notes[0].message
    assert "}" in (d.help or "")


def test_malformed_numbers_all_reported():
    text = sub("gaussian(-0.1, 0.08)", "gaussian(-0.1e, 0.0.8)")
    assert [d.code for d in diags(text)] == ["KFR003", "KFR003"]


def test_loads_raises_with_diagnostics_and_source():
    bad = sub("IF angle IS left", "IF angel IS left")
    with pytest.raises(DiagnosticsError) as info:
        loads(bad, "t.kfr")
    assert "KFR101" in {d.code for d in info.value.diagnostics}
    assert info.value.sources == {"t.kfr": bad}
    # warnings alone do not raise
    assert loads(BASE + "rule c: IF angle IS left THEN push_left IS large\n")


def test_not_utf8_is_a_diagnostic_with_position(tmp_path):
    path = tmp_path / "bad.kfr"
    path.write_bytes(b"knowledge x\n# caf\xe9\n")
    text, tree, found = check_text(path)
    assert text is None and tree is None
    (d,) = found
    assert d.code == "KFR005" and (d.span.line, d.span.column) == (2, 6)
    ok = tmp_path / "ok.kfr"
    ok.write_bytes(("# café\n" + BASE).encode("utf-8"))
    assert check_text(ok)[2] == []


def test_crlf_and_bom_are_valid():
    crlf = BASE.replace("\n", "\r\n")
    assert diags(crlf) == []
    assert diags("\ufeff" + crlf) == []
    tree, _ = parse("\ufeff" + BASE)
    assert tree is not None and tree.header.span.column == 1


def test_render_text_shows_line_caret_and_help():
    text = sub("IF angle IS left", "IF angle IS lft")
    found = [d for d in diags(text) if d.code == "KFR102"]
    out = render_text(found, {"t.kfr": text})
    lines = out.splitlines()
    assert lines[0] == "t.kfr:13:21: error[KFR102]: input 'angle' has no set 'lft'"
    assert lines[1].endswith("rule a: IF angle IS lft THEN push_left IS large")
    caret = lines[2]
    assert caret.index("^") == lines[1].index("lft") and caret.count("^") == 3
    assert "help: did you mean 'left'?" in out


def test_render_text_long_line_is_windowed():
    text = "IF a IS b THEN c IS d " + "x" * 10_000 + " ?"
    found = diags(text)
    out = render_text(found, {"t.kfr": text})
    assert max(len(line) for line in out.splitlines()) < 400


def test_render_json_is_a_list_of_objects():
    text = sub("IF angle IS left", "IF angle IS lft")
    data = json.loads(render_json(diags(text)))
    assert isinstance(data, list) and data
    first = data[0]
    assert {"file", "line", "column", "severity", "code", "message", "help"} <= set(first)


# ---------------------------------------------------------------- env checks (KFR3xx)

CARTPOLE = EnvSpaces((4,), (-4.8, -float("inf"), -0.418, -float("inf")),
                     (4.8, float("inf"), 0.418, float("inf")), 2, "env 'CartPole-v1'")  # fmt: skip


def env_codes(text: str, spaces: EnvSpaces = CARTPOLE) -> set[str]:
    tree, found = parse(text, "t.kfr", spaces)
    assert tree is not None, found
    return {d.code for d in found}


def test_kfr301_index_out_of_range():
    assert "KFR301" in env_codes(sub("obs[2]", "obs[4]"))
    assert "KFR301" not in env_codes(sub("obs[2]", "obs[-4]"))


def test_kfr302_slice_out_of_range():
    assert "KFR302" in env_codes(sub("obs[2]", "max(obs[2:9])"))
    assert "KFR302" not in env_codes(sub("obs[2]", "max(obs[2:4])"))


def test_kfr303_action_index_outside_discrete():
    assert "KFR303" in env_codes(sub("push_right = 1", "push_right = 2"))
    assert "KFR303" not in env_codes(BASE)


def test_kfr304_universe_beyond_finite_bounds():
    assert "KFR304" in env_codes(sub("in [-0.2, 0.2]", "in [-0.5, 0.5]").replace("0.1,", "0.25,"))
    # an unbounded observation (obs[1], cart velocity) takes any universe
    assert "KFR304" not in env_codes(sub("obs[2] in [-0.2, 0.2]", "obs[1] in [-0.2, 0.2]"))
    # abs() of a bounded value is bounded by [0, max |bound|]
    text = sub("obs[2] in [-0.2, 0.2]", "abs(obs[2]) in [-0.2, 0.2]")
    assert "KFR304" in env_codes(text)


def test_kfr305_spaces_that_cannot_be_checked():
    image = EnvSpaces((4, 4), (), (), 2, "env 'img'")
    assert "KFR305" in env_codes(BASE, image)
    continuous = EnvSpaces((4,), CARTPOLE.obs_low, CARTPOLE.obs_high, None, "env 'c'")
    assert "KFR305" in env_codes(BASE, continuous)
    assert "KFR305" not in env_codes(BASE)


def test_check_spaces_alone_needs_no_env():
    tree, _ = parse(BASE)
    assert check_spaces(tree, CARTPOLE) == []


def test_spaces_of_a_real_env_and_shipped_files_bind_cleanly():
    gymnasium = pytest.importorskip("gymnasium")
    from pathlib import Path

    from kfdqn.dsl import load_file
    from kfdqn.dsl.binding import spaces_of

    root = Path(__file__).resolve().parents[1]
    for name, env_id in (("cartpole.kfr", "CartPole-v0"), ("mountaincar.kfr", "MountainCar-v0")):
        env = gymnasium.make(env_id)
        try:
            spaces = spaces_of(env)
        finally:
            env.close()
        assert spaces.n_actions in (2, 3)
        text, tree, found = check_text(root / "rules" / name, spaces)
        assert found == [], render_text(found, {str(root / "rules" / name): text})
        assert load_file(root / "rules" / name, spaces) == tree


def test_dead_region_check_python_and_numpy_paths_agree():
    pytest.importorskip("numpy")
    from kfdqn.dsl import coverage

    text = TWO_INPUTS + (
        "option or = max\n"
        "IF x IS very neg OR NOT (y IS somewhat pos) THEN l IS large WITH 0.5\n"
        "IF x IS NOT neg AND y IS very pos THEN r IS large WITH 0\n"
    )
    tree, _ = parse(text)
    used = list(tree.inputs)
    points = coverage.sample_points(used)
    conditions = [
        (r.antecedent, r.weight.value if r.weight is not None else 1.0) for r in tree.rules
    ]
    slow = coverage._best_python(tree, used, points, conditions, or_max=True)
    fast = coverage._best_numpy(tree, used, points, conditions, or_max=True)
    assert len(slow) == len(fast) == coverage.SAMPLES
    assert max(abs(a - b) for a, b in zip(slow, fast, strict=True)) < 1e-9


def test_huge_integers_are_diagnostics():
    for text in ("action a = " + "1" * 5000, "input x = obs[" + "9" * 20 + "] in [0, 1] {}"):
        tree, found = parse(text)
        assert tree is None and [d.code for d in found] == ["KFR006"]
    assert "KFR006" not in codes(sub("push_right = 1", "push_right = 123456789"))


def test_an_unknown_name_is_reported_once_per_rule():
    text = BASE + "rule c: IF angel IS left AND angel IS right THEN push_left IS large\n"
    assert [d.code for d in diags(text)].count("KFR101") == 1


def test_a_comment_can_allow_warnings_but_not_errors():
    warned = BASE + "rule c: IF angle IS left THEN push_left IS large\n"  # KFR205
    assert "KFR205" in codes(warned)
    assert "KFR205" not in codes("# kfr: allow KFR205\n" + warned)
    assert "KFR205" in codes("# kfr: allow KFR204\n" + warned)  # only the codes named
    broken = sub("IF angle IS left", "IF angel IS left")
    assert "KFR101" in codes("# kfr: allow KFR101 KFR202\n" + broken)
    assert "KFR202" not in codes("# kfr: allow KFR101 KFR202\n" + broken)


def test_an_allow_comment_at_the_end_of_a_line_allows_that_line_only():
    repeat = "rule c: IF angle IS left THEN push_left IS large"  # KFR205, on the last line
    assert "KFR205" in codes(BASE + repeat + "\n")
    assert "KFR205" not in codes(BASE + repeat + "  # kfr: allow KFR205\n")
    # at the end of another line it allows nothing here (and nothing file-wide)
    elsewhere = sub("action push_right = 1", "action push_right = 1  # kfr: allow KFR205")
    assert "KFR205" in codes(elsewhere + repeat + "\n")
    # errors stay, whatever the comment says
    broken = sub("THEN push_left IS large", "THEN push_left IS lrge  # kfr: allow KFR104")
    assert "KFR104" in codes(broken)


def test_an_allow_comment_names_unknown_codes_as_KFR210():
    found = diags("# kfr: allow KFR205 KFR999\n" + BASE)
    [unknown] = [d for d in found if d.code == "KFR210"]
    assert (unknown.span.line, unknown.span.column) == (1, 21)
    assert "KFR999" in unknown.message and unknown.severity == "warning"
    per_line = diags(sub("action push_left  = 0", "action push_left  = 0 # kfr: allow KFR000"))
    assert [(d.code, d.span.line) for d in per_line if d.code == "KFR210"] == [("KFR210", 6)]


def test_several_syntax_errors_in_one_run():
    text = (
        "input x = obs[0] in [0, 1] {\n"
        "    a = gaussian(0, 1)\n"  # the block is never closed
        "action l = 0\n"
        "action r 1\n"  # '=' missing
        "output { small = 0 default small }\n"
        "IF x IS a p IS l\n"  # THEN missing
        "IF x IS a THEN r IS small\n"
    )
    tree, found = parse(text, "t.kfr")
    assert tree is None
    assert [(d.code, d.span.line) for d in found] == [("KFR002", 3), ("KFR001", 4), ("KFR001", 6)]


def test_at_most_ten_syntax_errors():
    text = "action a 0\n" * 50
    tree, found = parse(text)
    assert tree is None and len(found) == 10


def grid_rules(keep=lambda combo: True) -> str:
    """Three inputs of five gaussians each and a rule for each combination of sets that
    `keep` keeps: more (sample x condition) evaluations than the plain-Python dead-region
    check takes (coverage.PYTHON_BUDGET)."""
    sets = " ".join(f"s{k} = gaussian({-1 + k * 0.5:g}, 0.25)" for k in range(5))
    lines = [f"input x{i} = obs[{i}] in [-1, 1] {{ {sets} }}" for i in range(3)]
    lines += ["action a = 0", "action b = 1", "output { small = 0 large = 1 default small }"]
    for combo in itertools.product(range(5), repeat=3):
        if keep(combo):
            condition = " AND ".join(f"x{i} IS s{k}" for i, k in enumerate(combo))
            lines.append(f"IF {condition} THEN {'ab'[sum(combo) % 2]} IS large")
    return "\n".join(lines) + "\n"


def _kfr207(text: str) -> list[Diagnostic]:
    return [d for d in diags(text) if d.code == "KFR207"]


def test_dead_region_check_of_a_covered_large_file_needs_no_numpy_figures(monkeypatch):
    from kfdqn.dsl import coverage

    text = grid_rules()
    tree, _ = parse(text)
    assert coverage.SAMPLES * 3 * len(tree.rules) > coverage.PYTHON_BUDGET
    with monkeypatch.context() as patched:
        # every sample has a rule that fires well, found without numpy's figures ...
        patched.setattr(coverage, "_best_numpy", lambda *args: pytest.fail("numpy used"))
        assert _kfr207(text) == []
    with monkeypatch.context() as patched:
        # ... which agree that no region is dead
        patched.setattr(coverage, "_all_covered", lambda *args: False)
        assert _kfr207(text) == []


def test_dead_region_check_of_a_gappy_large_file_reports_numpy_figures(monkeypatch):
    from kfdqn.dsl import coverage

    # no rule where x0 and x1 are both high: that corner of the box is dead
    text = grid_rules(keep=lambda combo: combo[0] + combo[1] < 6)
    found = _kfr207(text)
    assert [d.code for d in found] == ["KFR207"]
    with monkeypatch.context() as patched:
        patched.setattr(coverage, "_all_covered", lambda *args: False)
        assert _kfr207(text) == found


def test_lint_of_a_covered_large_file_imports_no_numpy(tmp_path):
    path = tmp_path / "grid.kfr"
    path.write_text(grid_rules(), encoding="utf-8")
    probe = (
        "import sys\n"
        "from kfdqn.cli.app import main\n"
        f"assert main(['lint', {str(path)!r}]) == 0\n"
        "print('numpy' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
