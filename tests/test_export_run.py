"""`kfdqn export` on real (short) CartPole training runs, and the edit loop through it.

Runs are a few episodes long: these tests check what is written, not how well the agent
learns (benchmarks measure that)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch

from kfdqn.cli.app import main
from kfdqn.config import default_config
from kfdqn.dsl import loads
from kfdqn.fuzzy import compile_knowledge
from kfdqn.rundir.knowledge import load_run_knowledge
from kfdqn.training.run import train

RULES = Path(__file__).resolve().parent.parent / "rules" / "cartpole.kfr"


def _config(episodes: int, **changes):
    config = default_config("CartPole-v1", "kfdqn")
    config.episodes = episodes
    config.guided_episodes = 2
    config.knowledge_sync = 2
    config.checkpoint_every = 3
    config.learning_starts = 32
    config.max_episode_steps = 60
    for key, value in changes.items():
        setattr(config, key, value)
    return config


def _source(directory: Path, crlf: bool = True) -> Path:
    """The shipped CartPole rules with CRLF line ends and one more comment."""
    text = RULES.read_bytes().decode("utf-8").replace("action move_left  = 0",
                                                      "# my note\naction move_left  = 0")
    path = directory / "mine.kfr"
    path.write_bytes((text.replace("\n", "\r\n") if crlf else text).encode("utf-8"))
    return path


def _export(capfd, *args: str) -> tuple[int, bytes, str]:
    code = main(["export", *map(str, args)])
    out, err = capfd.readouterr()
    return code, out.encode("utf-8"), err


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 6-episode run whose episode-3 checkpoint is kept as `mid.pt`."""
    root = tmp_path_factory.mktemp("export-run")
    source = _source(root)
    run_dir = root / "run"
    train(_config(3), source, run_dir, progress=False)
    shutil.copy(run_dir / "checkpoints" / "last.pt", root / "mid.pt")
    shutil.copy(run_dir / "learned.kfr", root / "mid-learned.kfr")
    train(_config(6), None, run_dir, resume=True, progress=False)
    return run_dir, source, root


def test_untrained_run_exports_the_input_byte_for_byte(tmp_path, capfd):
    source = _source(tmp_path)
    run_dir = tmp_path / "run"
    train(_config(3, ablations=["no-update"]), source, run_dir, progress=False)
    code, out, _ = _export(capfd, run_dir)
    assert code == 0 and out == source.read_bytes()
    assert (run_dir / "learned.kfr").read_bytes() == source.read_bytes()


def test_export_computes_the_learned_scores(run, capfd):
    run_dir, source, _ = run
    code, out, err = _export(capfd, run_dir)
    assert code == 0, err
    text = out.decode("utf-8")
    assert text != source.read_text() and "@" in text
    learned = load_run_knowledge(run_dir).knowledge
    exported = compile_knowledge(loads(text), n_actions=2)
    obs_BD = torch.randn(4096, 4, generator=torch.Generator().manual_seed(0))
    obs_BD *= torch.tensor([1.5, 1.5, 0.15, 1.5])
    with torch.no_grad():
        assert (exported(obs_BD) - learned(obs_BD)).abs().max() < 1e-6
    # training wrote the same file as learned.kfr, CRLF and comments kept
    assert (run_dir / "learned.kfr").read_bytes() == out
    assert out.count(b"\r\n") == source.read_bytes().count(b"\r\n")
    assert b"# my note\r\n" in out


def test_learned_memberships_export_to_the_learned_scores(tmp_path, capfd):
    source = _source(tmp_path)
    run_dir = tmp_path / "run"
    train(_config(4, learn_memberships=True), source, run_dir, progress=False)
    code, out, err = _export(capfd, run_dir)
    assert code == 0, err
    text = out.decode("utf-8")
    assert text.count("= learned gaussian(") == 8  # every set of cartpole.kfr moved
    learned = load_run_knowledge(run_dir).knowledge
    exported = compile_knowledge(loads(text), n_actions=2, learn_memberships=True)
    obs_BD = torch.randn(4096, 4, generator=torch.Generator().manual_seed(1))
    obs_BD *= torch.tensor([1.5, 1.5, 0.15, 1.5])
    with torch.no_grad():
        assert (exported(obs_BD) - learned(obs_BD)).abs().max() < 1e-6


def test_a_checkpoint_in_the_middle_of_a_run(run, capfd):
    run_dir, _, root = run
    code, mid, err = _export(capfd, run_dir, "--checkpoint", root / "mid.pt")
    assert code == 0 and "after 3 episodes" in err
    _, last, _ = _export(capfd, run_dir)
    assert mid != last
    # the 3-episode run that the resumed run continued wrote the same learned.kfr
    assert mid == (root / "mid-learned.kfr").read_bytes()


def test_training_writes_learned_kfr_at_every_checkpoint(tmp_path, monkeypatch):
    from kfdqn.export import export_text
    from kfdqn.training import loop
    from kfdqn.training import run as training_run

    source = _source(tmp_path)
    run_dir = tmp_path / "run"
    real_run_episodes = loop.run_episodes
    seen: list[tuple[int, bytes, bytes]] = []

    def spy(*args, on_checkpoint, **kwargs):
        def checkpoint(next_episode, steps, wall):
            on_checkpoint(next_episode, steps, wall)
            now = load_run_knowledge(run_dir)  # what last.pt holds right now
            exported = export_text(now.rules_text, now.knowledge).text.encode("utf-8")
            seen.append((next_episode, (run_dir / "learned.kfr").read_bytes(), exported))

        return real_run_episodes(*args, on_checkpoint=checkpoint, **kwargs)

    monkeypatch.setattr(training_run, "run_episodes", spy)  # the name train() calls
    train(_config(6), source, run_dir, progress=False)
    assert [episode for episode, _, _ in seen] == [3, 6]
    for _, written, exported in seen:
        assert written == exported
    assert seen[0][1] != seen[1][1]


def test_export_out_and_diff(run, tmp_path, capfd):
    run_dir, source, _ = run
    out = tmp_path / "learned.kfr"
    code, stdout, err = _export(capfd, run_dir, "--out", out, "--diff")
    assert code == 0 and stdout.decode().strip() == str(out)
    assert out.read_bytes() == (run_dir / "learned.kfr").read_bytes()
    assert "rule k0_cart_left_moving_left:" in err and "move_left   1 -> " in err


def test_a_hand_edit_survives_training_from_the_edited_file(run, tmp_path, capfd):
    run_dir, _, _ = run
    first = (run_dir / "learned.kfr").read_bytes().decode("utf-8")
    lines = first.split("\r\n")
    head = lines.index("rule k3_cart_right_moving_right:")
    at = next(i for i in range(head, len(lines)) if lines[i].lstrip().startswith("THEN "))
    assert lines[at].startswith("    THEN move_left IS large @ ")
    # the user decides this rule should not push left at all, and says why
    lines[at] = "    THEN move_right IS large  # hand edit: push right here"
    edited = tmp_path / "edited.kfr"
    edited.write_bytes("\r\n".join(lines).encode("utf-8"))

    second_run = tmp_path / "run2"
    # a small knowledge step size keeps this short run close to the edited file
    train(_config(6, knowledge_learning_rate=1e-4), edited, second_run, progress=False)
    code, out, err = _export(capfd, second_run)
    assert code == 0, err
    again = out.decode("utf-8").split("\r\n")
    assert again[at].startswith("    THEN move_right IS large")
    assert again[at].endswith("  # hand edit: push right here")
    assert " move_left IS small" in again[at]  # its learned score sits near small, not large
    code = main(["diff", str(edited), str(second_run / "learned.kfr"), "--format", "json"])
    import json

    report = json.loads(capfd.readouterr().out)
    edited_rule = next(r for r in report["rules"] if r["rule"] == "k3_cart_right_moving_right")
    assert not edited_rule["flipped"]
    assert all(abs(s["delta"]) < 0.1 for s in edited_rule["scores"])


def test_in_place_keeps_a_backup(tmp_path, capfd):
    source = _source(tmp_path, crlf=False)
    original = source.read_bytes()
    run_dir = tmp_path / "run"
    train(_config(3), source, run_dir, progress=False)
    code, out, err = _export(capfd, run_dir, "--in-place")
    assert code == 0, err
    assert out.decode().strip() == str(source.resolve())
    assert source.read_bytes() == (run_dir / "learned.kfr").read_bytes() != original
    assert Path(str(source) + ".bak").read_bytes() == original
    # a file edited since the run started is never overwritten
    source.write_bytes(original + b"# edited later\n")
    code, _, err = _export(capfd, run_dir, "--in-place")
    assert code == 1 and "has changed since the run started" in err
    assert source.read_bytes() == original + b"# edited later\n"


def test_nothing_is_written_when_the_export_would_not_lint(run, tmp_path, capfd, monkeypatch):
    from kfdqn.export import exporter

    run_dir, _, _ = run
    monkeypatch.setattr(exporter, "apply_patches", lambda text, patches: text + "rule x:\n")
    out = tmp_path / "learned.kfr"
    code, stdout, err = _export(capfd, run_dir, "--out", out)
    assert code == 1 and stdout == b"" and "does not lint clean" in err
    assert not out.exists() and "Traceback" not in err


def test_a_failed_write_leaves_the_old_file(run, tmp_path, capfd, monkeypatch):
    run_dir, _, _ = run
    out = tmp_path / "learned.kfr"
    out.write_bytes(b"precious\n")

    def refuse(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", refuse)
    code, _, err = _export(capfd, run_dir, "--out", out)
    assert code == 2 and "No space left on device" in err
    assert out.read_bytes() == b"precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["learned.kfr"]  # no temp file left


def test_usage_errors(run, tmp_path, capfd):
    run_dir, _, _ = run
    assert _export(capfd, tmp_path)[0] == 2  # not a run directory
    assert _export(capfd, run_dir, "--in-place", "--out", tmp_path / "x.kfr")[0] == 2
    assert _export(capfd, run_dir, "--out", run_dir / "rules.kfr")[0] == 2
    assert _export(capfd, run_dir, "--checkpoint", tmp_path / "none.pt")[0] == 2
    dqn = tmp_path / "dqn"
    dqn.mkdir()
    (dqn / "config.toml").write_text('algo = "dqn"\nenv_id = "CartPole-v1"\n')
    code, _, err = _export(capfd, dqn)
    assert code == 1 and "no knowledge to export" in err
