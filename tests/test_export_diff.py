"""`kfdqn diff`: a semantic report of what two rule files say differently."""

from __future__ import annotations

import json

from kfdqn.cli.app import main
from kfdqn.dsl import loads
from kfdqn.export.diff import diff_trees, render_text

BASE = """\
knowledge d
input x = obs[0] in [-1, 1] {
    neg = gaussian(-0.5, 0.3)
    pos = gaussian(0.5, 0.3)
}
action left = 0
action right = 1
output { small = 0.0  large = 1.0  default small }
rule go_left:  IF x IS neg THEN left IS large
rule go_right: IF x IS pos THEN right IS large
IF x IS neg AND x IS pos THEN left IS small
"""


def _diff(a: str, b: str):
    return diff_trees(loads(a), loads(b), "a.kfr", "b.kfr")


def test_identical_files_have_an_empty_diff():
    diff = _diff(BASE, BASE.replace("    neg", "  neg"))  # layout only
    assert diff.empty and diff.unchanged_rules == 3


def test_scores_that_moved_and_by_how_much():
    b = BASE.replace("THEN left IS large", "THEN left IS large @ 0.75 AND right IS small @ 0.1")
    (rule,) = _diff(BASE, b).rules
    assert rule.rule == "go_left" and rule.status == "changed" and not rule.flipped
    moved = {(s.action, s.a, s.b) for s in rule.scores}
    assert moved == {("left", 1.0, 0.75), ("right", 0.0, 0.1)}
    assert [round(s.delta, 9) for s in rule.scores] == [-0.25, 0.1]
    assert rule.terms == []


def test_a_flipped_preference_and_a_changed_term():
    b = BASE.replace("THEN left IS large", "THEN left IS small @ 0.3 AND right IS large @ 0.6")
    (rule,) = _diff(BASE, b).rules
    assert rule.flipped and (rule.preferred_a, rule.preferred_b) == ("left", "right")
    assert {(t.action, t.a, t.b) for t in rule.terms} == {
        ("left", "large", "small"), ("right", "small", "large")}
    text = render_text(_diff(BASE, b))
    assert "preferred action flipped: left -> right" in text
    assert "term of left: large -> small" in text


def test_an_action_no_rule_prefers_any_more_is_named():
    # go_left flips to right: no rule prefers left now (the drift training warns of)
    b = BASE.replace("THEN left IS large", "THEN left IS small @ 0.3 AND right IS large @ 0.6")
    diff = _diff(BASE, b)
    assert diff.actions_unfavoured == ["left"]
    assert "action left: no rule prefers it any more" in render_text(diff)
    assert json.loads(json.dumps(diff.to_json()))["actions_unfavoured"] == ["left"]
    # a flip that leaves every action preferred by some rule is no such loss
    both = BASE.replace("THEN right IS large", "THEN right IS small @ 0.2 AND left IS large")
    both = both.replace("THEN left IS large", "THEN left IS small @ 0.3 AND right IS large @ 0.6")
    assert _diff(BASE, both).actions_unfavoured == []
    # as in the lint's KFR208, an action tied for a rule's top score is still favoured
    three = BASE.replace("action right = 1\n", "action right = 1\naction stay = 2\n")
    tied = three.replace("THEN right IS large", "THEN right IS large AND left IS large")
    assert _diff(three, tied).actions_unfavoured == []


def test_training_warns_when_the_learned_rules_stop_preferring_an_action(tmp_path, capsys):
    from kfdqn.cli.train_cmd import _report_drift

    run = tmp_path / "run"
    _report_drift(run, [], 0.0)
    _report_drift(run, None, 0.0)  # not a KFDQN run
    assert capsys.readouterr().err == ""
    _report_drift(run, ["left"], 0.0)
    err = capsys.readouterr().err
    assert "no learned rule prefers left any more" in err
    assert "--set knowledge_anchor=1" in err and f"kfdqn export {run} --diff" in err
    _report_drift(run, ["left"], 1.0)
    assert "a larger knowledge_anchor" in capsys.readouterr().err


def test_a_run_records_the_actions_its_learned_rules_stopped_preferring(tmp_path):
    import torch

    from kfdqn.fuzzy import compile_knowledge
    from kfdqn.training.run import actions_unfavoured, write_learned_rules

    class Agent:  # what write_learned_rules reads of a KFDQN agent: its guiding module
        guide = compile_knowledge(loads(BASE), n_actions=2, obs_dim=4)

    assert actions_unfavoured(write_learned_rules(tmp_path, Agent, BASE)) == []
    with torch.no_grad():
        Agent.guide.theta[1] += 2.0  # right now outscores left in every rule
    exported = write_learned_rules(tmp_path, Agent, BASE)
    assert actions_unfavoured(exported) == ["left"]
    assert (tmp_path / "learned.kfr").read_text(encoding="utf-8") == exported.text


def test_rules_match_by_name_whatever_their_order():
    lines = BASE.splitlines(keepends=True)
    swapped = "".join(lines[:8] + [lines[9], lines[8]] + lines[10:])
    diff = _diff(BASE, swapped)
    assert diff.rules == [] and diff.unchanged_rules == 3


def test_an_edited_unnamed_rule_matches_by_position():
    b = BASE.replace("IF x IS neg AND x IS pos THEN left IS small",
                     "IF x IS NOT neg AND x IS pos THEN left IS small")
    (rule,) = _diff(BASE, b).rules
    assert (rule.label_a, rule.label_b, rule.condition_changed) == ("#2", "#2", True)


def test_naming_a_rule_is_not_a_removal():
    b = BASE.replace("IF x IS neg AND x IS pos THEN left IS small",
                     "rule both: IF x IS neg AND x IS pos THEN left IS small @ 0.2")
    (rule,) = _diff(BASE, b).rules
    assert (rule.label_a, rule.label_b, rule.status) == ("#2", "both", "changed")
    assert [(s.action, s.a, s.b) for s in rule.scores] == [("left", 0.0, 0.2)]


def test_added_and_removed_rules_and_changed_conditions():
    b = BASE.replace("rule go_right: IF x IS pos THEN right IS large\n", "")
    b = b.replace("rule go_left:  IF x IS neg", "rule go_left:  IF x IS very neg")
    b += "rule stay: IF x IS NOT pos THEN left IS small\n"
    diff = _diff(BASE, b)
    status = {r.rule: r.status for r in diff.rules}
    assert status == {"go_left": "changed", "go_right": "removed", "stay": "added"}
    go_left = next(r for r in diff.rules if r.rule == "go_left")
    assert go_left.condition_changed and go_left.scores == []
    counts = diff.counts()
    assert (counts["rules_added"], counts["rules_removed"], counts["rules_changed"]) == (1, 1, 1)
    assert counts["rules_unchanged"] == 1  # the unnamed rule, now #1 instead of #2


def test_membership_sets_that_moved():
    b = BASE.replace("neg = gaussian(-0.5, 0.3)", "neg = learned gaussian(-0.45, 0.3)")
    b = b.replace("    pos = gaussian(0.5, 0.3)\n", "    pos = gaussian(0.5, 0.3)\n"
                  "    zero = triangle(-0.2, 0, 0.2)\n")
    diff = _diff(BASE, b)
    moved = {(s.input, s.set): s for s in diff.sets}
    assert moved[("x", "neg")].status == "moved"
    assert [(p.name, p.a, p.b) for p in moved[("x", "neg")].params] == [("center", -0.5, -0.45)]
    assert moved[("x", "zero")].status == "added"
    assert "set x.neg moved: center -0.5 -> -0.45 (+0.05)" in render_text(diff)


def test_cli_text_and_json(tmp_path, capsys):
    a, b = tmp_path / "a.kfr", tmp_path / "b.kfr"
    a.write_text(BASE)
    b.write_text(BASE.replace("THEN right IS large", "THEN right IS small @ -0.2"))
    assert main(["diff", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "rule go_right:" in out and "right  1 -> -0.2  (-1.2)" in out
    assert main(["diff", str(a), str(b), "--format", "json"]) == 0
    report = json.loads(capsys.readouterr().out)
    (rule,) = report["rules"]
    assert rule["rule"] == "go_right" and rule["flipped"] is True
    assert rule["scores"] == [{"action": "right", "a": 1.0, "b": -0.2, "delta": -0.2 - 1.0}]
    assert report["summary"]["rules_flipped"] == 1


def test_cli_bad_input_exit_codes(tmp_path, capsys):
    a, bad = tmp_path / "a.kfr", tmp_path / "bad.kfr"
    a.write_text(BASE)
    bad.write_text(BASE.replace("left IS large", "left IS larg"))
    assert main(["diff", str(a), str(bad)]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and "larg" in captured.err and "Traceback" not in captured.err
    assert main(["diff", str(a), str(tmp_path / "missing.kfr")]) == 2
    assert main(["diff", str(a), str(a), "--format", "yaml"]) == 2
