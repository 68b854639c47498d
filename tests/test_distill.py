"""`kfdqn distill` on tiny real runs (a few CartPole episodes of at most 60 steps): what
is written, that it lints clean and survives `fmt`, determinism, backups and errors. How
good the distilled rules are is the benchmark's business (benchmarks/distill.sh)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import kfdqn
from kfdqn.cli.app import main
from kfdqn.distill.induce import Chosen, Favour, Selection, owes, prune, select_rules
from kfdqn.distill.render import BEGIN_MARK, END_MARK, FLAG_PREFIX, Flag, render
from kfdqn.distill.suggest import suggest_inputs
from kfdqn.dsl import ast, loads
from kfdqn.dsl.formatting import format_text
from kfdqn.dsl.parser import parse_syntax

ROOT = Path(__file__).resolve().parent.parent
PARTIAL = ROOT / "benchmarks" / "knowledge" / "CartPole-v1" / "partial.kfr"
MOUNTAINCAR = ROOT / "rules" / "mountaincar.kfr"
SMALL = ["--states", "400", "--episodes", "2"]
SHORT = {"guided_episodes": 2, "knowledge_sync": 2, "checkpoint_every": 2,
         "learning_starts": 32, "max_episode_steps": 60}

VOCABULARY = """\
# CartPole words, no rules yet.
knowledge words for CartPole-v1

input angle = obs[2] in [-0.21, 0.21] {
    left  = gaussian(-0.1, 0.09)
    right = gaussian(0.1, 0.09)
}

action push_left  = 0
action push_right = 1

output {
    small = 0
    large = 1
    default small
}
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("distill")
    source = root / "mine.kfr"
    shutil.copy(PARTIAL, source)
    kfdqn.train(source, "CartPole-v1", episodes=4, seed=0, out=root / "kf", **SHORT)
    kfdqn.train(None, "CartPole-v1", algo="dqn", episodes=4, seed=0, out=root / "dqn",
                checkpoint_every=2, learning_starts=32, max_episode_steps=60)
    (root / "words.kfr").write_text(VOCABULARY, encoding="utf-8")
    return {"root": root, "source": source, "kf": root / "kf", "dqn": root / "dqn",
            "words": root / "words.kfr"}


def _distill(capfd, *args) -> tuple[int, str, str]:
    code = main(["distill", *map(str, args)])
    out, err = capfd.readouterr()
    return code, out, err


def test_distilled_file_lints_clean_keeps_the_users_rules_and_formats(runs, capfd, tmp_path):
    out = tmp_path / "distilled.kfr"
    code, stdout, err = _distill(capfd, runs["kf"], "--new-inputs", "--out", out,
                                 "--consequents", "exported", *SMALL)
    assert code == 0, err
    assert stdout.strip() == str(out)
    text = out.read_text(encoding="utf-8")
    assert main(["export", str(runs["kf"])]) == 0
    exported = capfd.readouterr()[0]
    # the user's file with its consequents as exported, untouched but for inserted lines
    lines = text.splitlines()
    assert lines[:len(exported.splitlines())] == exported.splitlines() or all(
        line in lines for line in exported.splitlines())
    assert [r.name.text for r in loads(text).rules][:2] == ["falling_left", "falling_right"]
    assert BEGIN_MARK in text and END_MARK in text
    # how many rules a 4-episode agent teaches depends on the agent; each one is named
    # and carries its support and agreement
    new_rules = [r for r in loads(text).rules if r.name.text.startswith("distilled_")]
    assert all(r.trailing_comment.startswith("# support ") and "agreement" in r.trailing_comment
               for r in new_rules)
    if not new_rules:
        assert "No rule over this file's inputs and sets raised the fidelity" in text
    assert kfdqn.lint(out, "CartPole-v1") == []
    # fmt: the canonical text means the same, and fmt of that is a fixed point
    formatted, problems = format_text(text, str(out))
    assert problems == [] and formatted is not None
    assert parse_syntax(formatted, "f")[0] == parse_syntax(text, "t")[0]
    assert format_text(formatted, "again")[0] == formatted
    assert "fidelity on" in err and "distilled rules alone" in err

    code, diff, _ = (main(["diff", str(PARTIAL), str(out)]), *capfd.readouterr())
    assert code == 0
    assert f"{len(new_rules)} added" in diff
    assert all(r.name.text in diff for r in new_rules)


def test_suggested_inputs_read_unread_indices_with_a_strong_partition():
    # the file reads obs[3]; the action follows obs[2], so obs_2 is suggested first
    rng = np.random.default_rng(0)
    states = rng.normal(size=(3000, 4)).astype(np.float32)
    labels = (states[:, 2] > 0.1).astype(np.int64)
    tree = loads(PARTIAL.read_text(encoding="utf-8"))
    inputs = suggest_inputs(tree, states, labels, limit=2, n_sets=5)
    assert [i.name.text for i in inputs] == ["obs_2", inputs[1].name.text]
    assert {i.expr.index for i in inputs} <= {0, 1, 2}
    for item in inputs:
        assert any("suggested by kfdqn distill" in c for c in item.comments)
        assert [s.name.text for s in item.sets] == ["very_low", "low", "middle", "high",
                                                     "very_high"]
    # the memberships of each suggested input add up to 1 over its universe
    with_inputs = ast.KnowledgeFile(tuple(tree.items) + tuple(inputs))
    module = kfdqn.compile(with_inputs, n_actions=2)
    probe = rng.uniform(-2, 2, size=(500, 4)).astype(np.float32)
    mu = module.memberships(torch.from_numpy(probe)).numpy()
    names = module.set_names
    for item in inputs:
        columns = [k for k, (i, _) in enumerate(names) if i == item.name.text]
        inside = (probe[:, item.expr.index] >= item.lo.value) & (
            probe[:, item.expr.index] <= item.hi.value)
        assert np.allclose(mu[inside][:, columns].sum(axis=1), 1.0, atol=1e-5)


def test_same_seed_same_file_and_report(runs, capfd, tmp_path):
    reports, texts = [], []
    for name in ("a", "b"):
        out = tmp_path / f"{name}.kfr"
        code, stdout, err = _distill(capfd, runs["kf"], "--new-inputs", "--out", out,
                                     "--json", *SMALL)
        assert code == 0, err
        report = json.loads(stdout)
        for key in ("seconds", "cpu_seconds", "out"):
            report.pop(key)
        reports.append(report)
        texts.append(out.read_bytes())
    assert texts[0] == texts[1]
    assert reports[0] == reports[1]
    report = reports[0]
    assert set(report["returns"]) == {"distilled", "agent", "written", "exported"}
    assert 0.0 <= report["fidelity"]["distilled"] <= 1.0
    assert report["rules"]["total"] == report["rules"]["user"] + report["rules"]["new"]
    assert report["rules"]["new"] <= 16


def test_in_place_keeps_backups_and_out_never_overwrites_the_users_file(runs, capfd):
    source = runs["source"]
    before = source.read_bytes()
    code, _, err = _distill(capfd, runs["kf"], "--out", source, *SMALL)
    assert code == 2 and "--in-place" in err and "Traceback" not in err
    assert source.read_bytes() == before

    code, _, err = _distill(capfd, runs["kf"], "--in-place", *SMALL)
    assert code == 0, err
    backup = source.with_name(source.name + ".bak")
    assert backup.read_bytes() == before
    assert BEGIN_MARK in source.read_text(encoding="utf-8")
    # the file now differs from what the run started from: a second --in-place refuses
    code, _, err = _distill(capfd, runs["kf"], "--in-place", *SMALL)
    assert code == 1 and "has changed" in err
    assert backup.read_bytes() == before
    source.write_bytes(before)
    code, _, err = _distill(capfd, runs["kf"], "--in-place", *SMALL)
    assert code == 0, err
    assert backup.read_bytes() == before  # never overwritten: the next goes to .bak.1
    assert source.with_name(source.name + ".bak.1").read_bytes() == before
    source.write_bytes(before)


def test_vocabulary_distils_a_dqn_run(runs, capfd, tmp_path):
    out = tmp_path / "words-distilled.kfr"
    code, stdout, err = _distill(capfd, runs["dqn"], "--vocabulary", runs["words"],
                                 "--out", out, "--json", *SMALL)
    assert code == 0, err
    report = json.loads(stdout)
    assert report["algo"] == "dqn" and report["rules"]["user"] == 0
    assert report["returns"]["written"] is None  # a file of words has no rules to play
    assert report["rules"]["new"] >= 1
    assert kfdqn.lint(out, "CartPole-v1") == []
    text = out.read_text(encoding="utf-8")
    assert text.startswith(VOCABULARY)
    # a file of words gets a rule for every set and every action
    assert "rule distilled_1:" in text and "# support " in text
    rules = loads(text).rules
    assert {r.antecedent.set.text for r in rules if isinstance(r.antecedent, ast.Is)} | {
        o.set.text for r in rules if isinstance(r.antecedent, ast.And)
        for o in r.antecedent.operands} == {"left", "right"}
    assert {c.action.text for r in rules for c in r.consequents} == {"push_left", "push_right"}


@pytest.mark.parametrize("case, code, words", [
    ("missing", 2, "no such run directory"),
    ("no-checkpoint", 1, "checkpoint"),
    ("dqn-without-vocabulary", 2, "--vocabulary"),
    ("other-env", 2, "MountainCar-v0"),
    ("wrong-obs-size", 1, "obs[7]"),
    ("json-to-stdout", 2, "--json"),
    ("bad-consequents", 2, "--consequents"),
])
def test_bad_input_is_a_message_and_an_exit_code(runs, capfd, tmp_path, case, code, words):
    args: list = []
    if case == "missing":
        args = [tmp_path / "nothing"]
    elif case == "no-checkpoint":
        broken = tmp_path / "broken"
        shutil.copytree(runs["kf"], broken)
        shutil.rmtree(broken / "checkpoints")
        args = [broken]
    elif case == "dqn-without-vocabulary":
        args = [runs["dqn"]]
    elif case == "other-env":
        args = [runs["dqn"], "--vocabulary", MOUNTAINCAR]
    elif case == "wrong-obs-size":
        bad = tmp_path / "bad.kfr"
        bad.write_text(VOCABULARY.replace("obs[2]", "obs[7]"), encoding="utf-8")
        args = [runs["dqn"], "--vocabulary", bad]
    elif case == "json-to-stdout":
        args = [runs["kf"], "--json"]
    elif case == "bad-consequents":
        args = [runs["kf"], "--consequents", "learned"]
    got, stdout, err = _distill(capfd, *args, *SMALL)
    assert got == code, err
    assert words in err and "Traceback" not in err
    assert stdout == ""


def test_consequents_as_written_keep_the_users_text_and_say_so(runs, capfd, tmp_path):
    out = tmp_path / "written.kfr"
    code, stdout, err = _distill(capfd, runs["kf"], "--consequents", "written", "--out", out,
                                 "--json", *SMALL)
    assert code == 0, err
    report = json.loads(stdout)
    assert report["consequents"]["kept"] == "written"
    text = out.read_text(encoding="utf-8")
    # every line of the user's file, in order, untouched (flags and the block inserted)
    remaining = iter(text.splitlines())
    assert all(line in remaining for line in PARTIAL.read_text(encoding="utf-8").splitlines())
    assert "keep their consequents as written" in text
    assert "consequents as written" in err
    assert kfdqn.lint(out, "CartPole-v1") == []


def test_auto_keeps_the_consequents_that_agree_with_the_agent():
    from kfdqn.distill.run import _Vocabulary, keep_consequents

    written = loads(PARTIAL.read_text(encoding="utf-8"))
    swapped = loads((ROOT / "benchmarks" / "knowledge" / "CartPole-v1" / "wrong.kfr")
                    .read_text(encoding="utf-8"))
    vocab = _Vocabulary("exported text", swapped, written, "mine.kfr", None,
                        "written text", swapped)
    states = np.random.default_rng(0).normal(scale=[1, 1, 0.1, 1], size=(500, 4))
    states = states.astype(np.float32)
    compiled = kfdqn.fuzzy.compile_knowledge(written, n_actions=2, obs_dim=4)
    compiled_swapped = kfdqn.fuzzy.compile_knowledge(swapped, n_actions=2, obs_dim=4)
    with torch.no_grad():
        as_written = compiled.greedy_action(torch.from_numpy(states)).numpy()
    kept, record = keep_consequents(vocab, "auto", compiled_swapped, compiled, states,
                                    as_written)
    assert (kept.text, kept.tree, record["kept"]) == ("written text", written, "written")
    assert record["agreement"]["written"] == 1.0 > record["agreement"]["exported"]
    kept, record = keep_consequents(vocab, "auto", compiled_swapped, compiled, states,
                                    1 - as_written)
    assert (kept.text, record["kept"]) == ("exported text", "exported")
    # a tie keeps the export (the file as `kfdqn export` writes it)
    vocab_same = _Vocabulary("exported text", written, written, "mine.kfr", None,
                             "written text", written)
    tie = keep_consequents(vocab_same, "auto", compiled, compiled, states, as_written)
    assert tie[1]["kept"] == "exported"


def test_render_keeps_bom_crlf_and_flags_above_the_rule():
    text = "\ufeff" + PARTIAL.read_text(encoding="utf-8").replace("\n", "\r\n")
    tree = loads(text[1:])
    rule = tree.rules[0]
    flag = Flag(rule, f"{FLAG_PREFIX} the agent contradicts this rule")
    out = render(text, tree, [flag], [], ["# a note"], [])
    assert out.startswith("\ufeff") and "\n" not in out.replace("\r\n", "")
    lines = out[1:].split("\r\n")
    at = lines.index(f"{FLAG_PREFIX} the agent contradicts this rule")
    assert lines[at + 1].startswith("rule falling_left:")
    assert loads(out[1:]).rules[0].comments == (f"{FLAG_PREFIX} the agent contradicts this rule",)


def test_selection_finds_the_agents_boundary_and_stops():
    # one input with sets low/high; the agent takes action 1 exactly where x is high
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, 2000)
    mu = np.stack([np.clip(0.5 - x, 0, 1), np.clip(0.5 + x, 0, 1)], axis=1)
    labels = (x > 0).astype(np.int64)
    favours = [Favour(a, f"a{a}", "large", np.eye(2)[a]) for a in (0, 1)]
    selection = select_rules(mu, [("x", "low"), ("x", "high")], labels, np.zeros((2000, 2)),
                             favours, set(), {}, max_rules=8, max_length=2, min_gain=0.001,
                             min_support=0.005)
    assert selection.fidelity_after == 1.0
    assert len(selection.chosen) <= 2
    assert {(c.conditions, c.favour.action_index) for c in selection.chosen} <= {
        ((("x", "high"),), 1), ((("x", "low"),), 0)}


def test_prune_cuts_the_steps_that_only_fit_the_selection_states():
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, 1000)
    mu = np.stack([np.clip(0.5 - x, 0, 1), np.clip(0.5 + x, 0, 1)], axis=1)
    keys = [("x", "low"), ("x", "high")]
    favours = [Favour(a, f"a{a}", "large", np.eye(2)[a]) for a in (0, 1)]
    good = Chosen(((("x", "high")),), favours[1], 0.5, 0.9, 0.4)
    bad = Chosen(((("x", "high")),), favours[0], 0.5, 0.1, 0.01)  # undoes the good rule
    labels = (x > 0).astype(np.int64)
    kept = prune(Selection([good, bad, bad], 0.5, 0.9), mu, keys, labels, np.zeros((1000, 2)),
                 {}, frozenset(), frozenset())
    assert kept.chosen == [good] and kept.cut == 2
    # a prefix that leaves a suggested set unread is never the one kept
    required = {"x": ["low", "high"]}
    assert owes([good], required, frozenset(), frozenset())
    kept = prune(Selection([good, bad], 0.5, 0.9), mu, keys, labels, np.zeros((1000, 2)),
                 required, frozenset(), frozenset())
    assert kept.chosen == []  # every longer prefix leaves x's `low` unread


def test_an_action_only_the_export_declares_keeps_the_file_lint_clean(tmp_path, capfd):
    # MountainCar's rules leave action 1 (no push) to the default; its learned scores
    # make the export declare `action action_1 = 1`, which the distilled file keeps
    kfdqn.train(MOUNTAINCAR, "MountainCar-v0", episodes=4, seed=0, out=tmp_path / "mc", **SHORT)
    out = tmp_path / "d.kfr"
    code, _, err = _distill(capfd, tmp_path / "mc", "--out", out, "--consequents", "exported",
                            *SMALL)
    assert code == 0, err
    tree = loads(out.read_text(encoding="utf-8"))
    assert "action_1" in {a.name.text for a in tree.actions}
    assert kfdqn.lint(out, "MountainCar-v0") == []
