"""Issue 17, item 9: what the command line says is right — help text, flags, the
progress line at 80 columns, one meaning of success, and the message of a resume whose
rules were edited. (KFR113's long numbers: tests/test_dsl_float32.py; empty and
truncated checkpoints: tests/test_data_safety.py.)"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
import typer

from kfdqn.cli import app as cli
from kfdqn.cli.app import COMMAND_MODULES, COMMANDS, app, build_app, main

ROOT = Path(__file__).resolve().parents[1]
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
COMMANDS_OF_APP = sorted(typer.main.get_command(app).commands)


def _help(command: str, capsys, monkeypatch) -> str:
    monkeypatch.setenv("COLUMNS", "200")
    assert main([command, "--help"]) == 0
    return capsys.readouterr().out


def test_each_command_is_known_by_the_module_that_registers_it():
    # `kfdqn COMMAND` builds its app from the module COMMANDS names alone
    for module in COMMAND_MODULES:
        registered = set(typer.main.get_command(build_app((module,))).commands)
        assert registered == {name for name, of in COMMANDS.items() if of == module}, module
    assert set(COMMANDS) == set(COMMANDS_OF_APP)


def test_a_command_alone_says_what_the_whole_app_says(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    for args in (["lint", "--help"], ["lint"], ["lint", "--no-such-flag", "x.kfr"],
                 ["fmt", "--check", str(CARTPOLE)]):
        alone = (main(args), *capsys.readouterr())
        with monkeypatch.context() as whole:
            whole.setattr(cli, "_app_for", lambda _: cli.full_app())
            assert (main(args), *capsys.readouterr()) == alone, args


def test_default_run_directories_survive_the_help_markup(capsys, monkeypatch):
    assert "runs/ALGO-ENV-sSEED-N" in _help("train", capsys, monkeypatch)
    assert "runs/bench-ENV" in _help("bench", capsys, monkeypatch)


@pytest.mark.parametrize("command", COMMANDS_OF_APP)
def test_flags_show_no_value_type(command, capsys, monkeypatch):
    text = _help(command, capsys, monkeypatch)
    assert "<bool>" not in text
    assert "--help" in text


def test_the_progress_line_keeps_bar_count_and_times_at_80_columns():
    from rich.console import Console

    from kfdqn.training.progress import TrainingProgress

    buffer = io.StringIO()
    console = Console(file=buffer, width=80, force_terminal=True, color_system=None)
    bar = TrainingProgress(500, 0, 0, True, "kfdqn CartPole-v0 seed 0", console=console)
    with bar:
        for episode in (99, 199, 299):
            bar.update({"return": 200.0, "env_steps": 50 * episode, "stage": "hybrid",
                        "episode": episode})
    last = buffer.getvalue().split("\r\x1b[2K")[-1].splitlines()[0]
    assert len(last) <= 80
    assert "300/500" in last and "━" in last  # the count and the bar
    assert last.count(":") >= 4  # elapsed and remaining, h:mm:ss each


def test_success_means_the_same_in_play_train_and_the_bench(capsys, tmp_path):
    from kfdqn.envs.success import episode_success
    from kfdqn.metrics.log import successes_of
    from kfdqn.metrics.presets import spec_for

    assert main(["play", "--rules", str(CARTPOLE), "-n", "3", "--json"]) == 0
    played = json.loads(capsys.readouterr().out)
    flags = [e["success"] for e in played["episodes"]]
    assert flags == [e["return"] >= 200 for e in played["episodes"]]
    # The bench's figure for the same episodes, from their returns.
    log = [{"return": e["return"], "success": None} for e in played["episodes"]]
    assert list(successes_of(log, spec_for("CartPole-v0").success_return)) == flags
    assert played["summary"]["success_rate"] == sum(flags) / 3

    # Acrobot: reaching the goal ends (terminates) the episode, in play and training.
    assert episode_success("Acrobot-v1", True, False, {}, -80.0) is True
    assert episode_success("Acrobot-v1", False, True, {}, -500.0) is False
    rules = tmp_path / "acrobot.kfr"
    rules.write_text("knowledge a for Acrobot-v1\n"
                     "input v = obs[4] in [-12.6, 12.6] { neg = gaussian(-6, 4) "
                     "pos = gaussian(6, 4) }\n"
                     "action left = 0\naction none = 1\naction right = 2\n"
                     "output { small = 0 large = 1 default small }\n"
                     "IF v IS neg THEN left IS large\nIF v IS pos THEN right IS large\n"
                     "IF v IS NOT neg AND v IS NOT pos THEN none IS large\n")
    assert main(["play", "--rules", str(rules), "-n", "1", "--json"]) == 0
    acrobot = json.loads(capsys.readouterr().out)
    episode = acrobot["episodes"][0]
    assert episode["success"] is episode["terminated"]
    assert acrobot["summary"]["success_rate"] == float(episode["terminated"])
    run = tmp_path / "acrobot-run"
    assert main(["train", "--algo", "dqn", "--env", "Acrobot-v1", "--episodes", "1",
                 "--set", "max_episode_steps=20", "--quiet", "--out", str(run)]) == 0
    capsys.readouterr()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["success_rate"] == 0.0  # 20 steps cannot reach the goal; not null
    assert episode_success("MountainCar-v0", True, False, {}, -150.0) is True
    assert episode_success("robot-goal", False, True, {"success": True}, 1.0) is True


def test_a_resume_on_edited_rules_says_so(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "2", "--out", str(run),
                 "--set", "max_episode_steps=20", "--set", "learning_starts=30",
                 "--quiet"]) == 0
    rules = run / "rules.kfr"
    original = rules.read_text()
    # Same shapes: the checkpoint would load and train other knowledge than it holds.
    edited = original.replace("gaussian(-1.2, 1.0)", "gaussian(-1.1, 1.0)", 1)
    assert edited != original
    rules.write_text(edited)
    capsys.readouterr()
    assert main(["train", "--out", str(run), "--resume", "--episodes", "3", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert f"{rules} has changed since the checkpoint was written" in err
    assert "another kfdqn version" not in err
    rules.write_text(original)
    assert main(["train", "--out", str(run), "--resume", "--episodes", "3", "--quiet"]) == 0
