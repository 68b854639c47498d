"""`export_text` writes learned values into the original text and nothing else.

No training here: the learned values are set by hand on a compiled module, so each test
knows exactly what must change. (Exports of real training runs: test_export_run.py.)
"""

from __future__ import annotations

import difflib
from pathlib import Path

import pytest
import torch

from kfdqn.dsl import loads
from kfdqn.errors import DiagnosticsError
from kfdqn.export import export_text
from kfdqn.export.exporter import ExportError
from kfdqn.export.numbers import format_float32, nearest_term
from kfdqn.fuzzy import compile_knowledge

RULES = Path(__file__).resolve().parent.parent / "rules"

# Every construct the exporter has to step around: comments in odd places, a BOM-less
# file with lowercase keywords in one rule, per-action terms, a learned consequent and a
# learned set already present, keyword parameters, all four membership kinds.
RICH = """\
# A hand-written file.   Odd   spacing is kept.
knowledge rich for CartPole-v1
option or = max

input angle = obs[2] in [-0.21, 0.21] {   # opening comment
    left  = gaussian(-0.1, 0.07)      # gaussian(center, sigma)
    right = gaussian(sigma=0.07, center=0.1)
}
input speed = abs(obs[3]) in [0, 3] {
    slow = triangle(0, 0, 1.5)
    fast = learned trapezoid(0.5, 1.5, 3, 3)
}
input cart = obs[0] in [-2.4, 2.4] {
    away = sigmoid(0.5, 4)
}

action push_left  = 0
action push_right = 1 {
    weak   = 0.25
    strong = 0.75
    default weak
}

output {
    small = 0.0
    large = 1.0
    default small
}

rule lean_left: IF angle IS left AND speed IS fast THEN push_left IS large
rule lean_right:
    IF angle IS right   # a comment inside a rule
    THEN push_right IS strong @ 0.8
if angle is left and speed is slow then push_left is large
rule away: IF cart IS away OR NOT angle IS very right THEN push_right IS weak WITH 0.5
# the end
"""


def _module(text: str, learn: bool = True, n_actions: int | None = 2):
    return compile_knowledge(loads(text), n_actions=n_actions, learn_memberships=learn)


def _changed_lines(a: str, b: str) -> list[tuple[str, str]]:
    la, lb = a.splitlines(keepends=True), b.splitlines(keepends=True)
    assert len(la) == len(lb)
    return [(x, y) for x, y in zip(la, lb, strict=True) if x != y]


@pytest.mark.parametrize("learn", [False, True])
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
@pytest.mark.parametrize("bom", ["", "\ufeff"])
def test_untrained_module_exports_the_input_byte_for_byte(learn, newline, bom):
    text = bom + RICH.replace("\n", newline)
    result = export_text(text, _module(text.lstrip("\ufeff"), learn))
    assert result.text == text
    assert not result.changed


@pytest.mark.parametrize("path", sorted(RULES.glob("*.kfr")), ids=lambda p: p.name)
def test_shipped_rule_files_export_unchanged(path):
    text = path.read_bytes().decode("utf-8")
    assert export_text(text, _module(text, n_actions=None)).text == text


def test_the_baseline_is_what_the_compiler_starts_from():
    """The exporter reads a file's θ without compiling it (fast on big files); it must be
    the compiler's θ bit for bit, or an untrained export would not be the input."""
    from kfdqn.export.exporter import file_values

    knowledge = _module(RICH, n_actions=3)
    with torch.no_grad():
        knowledge.theta.add_(0.125)
    exported = export_text(RICH, knowledge).text
    shipped = [(RULES / n).read_text() for n in ("cartpole.kfr", "mountaincar.kfr")]
    texts = [RICH, exported, *shipped]
    for text in texts:
        tree = loads(text)
        module = compile_knowledge(tree, n_actions=3, learn_memberships=True)
        values = file_values(tree, 3, torch.float32)
        assert values.theta == module.learned_values().theta
        assert values.memberships == module.learned_values().memberships


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_an_undeclared_env_action_that_moved_gets_declared(newline):
    text = RICH.replace("\n", newline)
    knowledge = _module(RICH, n_actions=3)  # the env has an action the file does not name
    with torch.no_grad():
        knowledge.theta[2, 0] = 0.5
    result = export_text(text, knowledge)
    assert result.declared_actions == 1 and result.added_consequents == 1
    lines = result.text.split(newline)
    closing = lines.index("    default weak") + 1  # push_right's term block ends here
    assert lines[closing:closing + 2] == ["}", "action action_2 = 2"]
    assert "THEN push_left IS large AND action_2 IS small @ 0.5" in result.text
    reread = compile_knowledge(result.tree, n_actions=3)
    assert torch.equal(reread.theta, knowledge.theta)


def test_only_the_moved_value_changes():
    knowledge = _module(RICH)
    k = knowledge.rule_labels.index("lean_left")
    with torch.no_grad():
        knowledge.theta[0, k] = 0.9132
    out = export_text(RICH, knowledge).text
    assert _changed_lines(RICH, out) == [(
        "rule lean_left: IF angle IS left AND speed IS fast THEN push_left IS large\n",
        "rule lean_left: IF angle IS left AND speed IS fast THEN push_left IS large @ 0.9132\n",
    )]


def test_learned_values_take_the_nearest_term_and_drop_exact_ones():
    knowledge = _module(RICH)
    labels = knowledge.rule_labels
    with torch.no_grad():
        knowledge.theta[0, labels.index("lean_left")] = 0.1      # large -> small @ 0.1
        knowledge.theta[1, labels.index("lean_right")] = 0.75    # strong @ 0.8 -> strong
        knowledge.theta[1, labels.index("away")] = 0.7           # per-action: weak -> strong
        knowledge.theta[1, labels.index("#2")] = 0.3             # unnamed, default weak moved
    out = export_text(RICH, knowledge).text
    changed = [b for _, b in _changed_lines(RICH, out)]
    assert changed == [
        "rule lean_left: IF angle IS left AND speed IS fast THEN push_left IS small @ 0.1\n",
        "    THEN push_right IS strong\n",
        # the rule spells its keywords in lower case; the appended consequent does too
        "if angle is left and speed is slow then push_left is large and push_right is weak"
        " @ 0.3\n",
        "rule away: IF cart IS away OR NOT angle IS very right THEN push_right IS strong @ 0.7"
        " WITH 0.5\n",
    ]


def test_exported_file_computes_the_learned_scores():
    knowledge = _module(RICH)
    generator = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in knowledge.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=generator))
    result = export_text(RICH, knowledge)
    assert result.changed_sets == 5  # every set moved; only the new ones gain `learned`
    assert result.text.count("learned") == RICH.count("learned") + 4
    reread = compile_knowledge(result.tree, n_actions=2, learn_memberships=True)
    obs_BD = torch.randn(4096, 4, generator=generator) * torch.tensor([2.0, 2.0, 0.2, 2.0])
    with torch.no_grad():
        assert torch.equal(reread.theta, knowledge.theta)
        assert (reread(obs_BD) - knowledge(obs_BD)).abs().max() < 1e-6
    # and exporting the exported file's own module changes nothing more
    assert export_text(result.text, reread).text == result.text


@pytest.mark.parametrize("seed", range(12))
def test_random_learned_values_read_back(seed):
    """Random subsets of θ moved to random values, to term numbers exactly, or left alone;
    memberships nudged or not: the export always compiles to the same module."""
    generator = torch.Generator().manual_seed(seed)
    knowledge = _module(RICH, learn=seed % 2 == 0)
    with torch.no_grad():
        theta = knowledge.theta
        pick = torch.rand(theta.shape, generator=generator)
        noise = torch.randn(theta.shape, generator=generator) * 10.0 ** (seed % 5 - 2)
        theta.copy_(torch.where(pick < 0.4, theta + noise, theta))
        terms = torch.tensor([0.0, 1.0, 0.25, 0.75])
        exact = terms[torch.randint(0, 4, theta.shape, generator=generator)]
        theta.copy_(torch.where(pick > 0.8, exact, theta))
        if knowledge.learn_memberships:
            for p in knowledge.parameters():
                if p is not theta:
                    p.add_(0.02 * torch.randn(p.shape, generator=generator))
    result = export_text(RICH, knowledge)
    reread = compile_knowledge(result.tree, n_actions=2,
                               learn_memberships=knowledge.learn_memberships)
    obs_BD = torch.randn(2048, 4, generator=generator) * torch.tensor([2.0, 2.0, 0.2, 2.0])
    with torch.no_grad():
        assert torch.equal(reread.theta, knowledge.theta)
        assert (reread(obs_BD) - knowledge(obs_BD)).abs().max() < 1e-6
    assert export_text(result.text, reread).text == result.text


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_large_membership_moves_keep_shoulders_and_scores(seed):
    """Big moves of every membership parameter (the trapezoid's right shoulder and the
    triangle's left one must stay shoulders) still export to the very same scores."""
    generator = torch.Generator().manual_seed(seed)
    knowledge = _module(RICH)
    with torch.no_grad():
        for p in knowledge.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=generator))
    result = export_text(RICH, knowledge)
    fast = next(s for i in result.tree.inputs for s in i.sets if s.name.text == "fast")
    slow = next(s for i in result.tree.inputs for s in i.sets if s.name.text == "slow")
    assert fast.mf.params[2].value.text == fast.mf.params[3].value.text
    assert slow.mf.params[0].value.text == slow.mf.params[1].value.text
    reread = compile_knowledge(result.tree, n_actions=2, learn_memberships=True)
    obs_BD = torch.randn(4096, 4, generator=generator) * torch.tensor([2.0, 2.0, 0.2, 4.0])
    with torch.no_grad():
        assert (reread(obs_BD) - knowledge(obs_BD)).abs().max() < 1e-6
        assert reread.learned_values().memberships == knowledge.learned_values().memberships


def test_comments_and_crlf_survive_a_real_change():
    text = RICH.replace("\n", "\r\n")
    knowledge = _module(RICH)
    with torch.no_grad():
        knowledge.theta.add_(0.01)
        knowledge.gaussian_center.add_(0.01)
    out = export_text(text, knowledge).text
    assert out.count("\r\n") == text.count("\r\n") and "\n" not in out.replace("\r\n", "")
    comments = [line[line.index("#"):] for line in text.splitlines() if "#" in line]
    for comment in comments:
        assert comment in out


def test_a_module_from_another_file_is_refused():
    other = RICH.replace("rule away:", "rule elsewhere:")
    with pytest.raises(ExportError, match="not compiled from"):
        export_text(RICH, _module(other))


def test_diverged_values_are_refused():
    knowledge = _module(RICH)
    with torch.no_grad():
        knowledge.gaussian_center[0] = float("nan")
    with pytest.raises(ExportError, match="NaN or infinity"):
        export_text(RICH, knowledge)


def test_a_source_with_errors_is_refused():
    with pytest.raises(DiagnosticsError):
        export_text(RICH.replace("push_left IS large\n", "push_left IS larg\n", 1), _module(RICH))


def test_output_that_would_not_lint_is_never_returned(monkeypatch):
    from kfdqn.export import exporter

    monkeypatch.setattr(exporter, "apply_patches", lambda text, patches: text + "rule broken:\n")
    knowledge = _module(RICH)
    with torch.no_grad():
        knowledge.theta[0, 0] = 0.5
    with pytest.raises(DiagnosticsError, match="does not lint clean"):
        export_text(RICH, knowledge)


def test_numbers_read_back_to_the_same_float32():
    generator = torch.Generator().manual_seed(0)
    values = torch.cat([torch.randn(2000, generator=generator) * 10 ** k for k in range(-8, 9, 4)])
    for value in values.tolist():
        text = format_float32(value)
        assert torch.tensor(float(text), dtype=torch.float32).item() == value
    assert format_float32(0.9100000262260437) == "0.91"


def test_nearest_term_prefers_the_written_term_on_a_tie():
    terms = {"small": 0.0, "large": 1.0}
    assert nearest_term(terms, 0.5) == "small"
    assert nearest_term(terms, 0.5, prefer="large") == "large"
    assert nearest_term(terms, 0.51, prefer="small") == "large"


def test_diff_of_the_patch_is_what_a_reviewer_sees():
    knowledge = _module(RICH)
    with torch.no_grad():
        knowledge.theta[0, 0] = 0.9
    out = export_text(RICH, knowledge).text
    hunks = [line for line in difflib.unified_diff(RICH.splitlines(), out.splitlines(),
                                                   lineterm="", n=0)
             if line[:1] in "+-" and not line.startswith(("+++", "---"))]
    assert len(hunks) == 2
