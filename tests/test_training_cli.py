"""`kfdqn train` / `kfdqn eval` from the command line: products on stdout, bad input
refused before any training with a message and the right exit code."""

from __future__ import annotations

import json
from pathlib import Path

from kfdqn.cli.app import main

ROOT = Path(__file__).resolve().parents[1]
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
MOUNTAINCAR = ROOT / "rules" / "mountaincar.kfr"
FAST = ["--set", "max_episode_steps=30", "--set", "learning_starts=40", "--quiet"]


def test_train_uses_the_rule_files_env_and_eval_reads_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "3", "--out", str(out),
                 *FAST]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out)
    assert "Traceback" not in captured.err
    config = (out / "config.toml").read_text()
    assert 'env_id = "CartPole-v0"' in config and 'algo = "kfdqn"' in config
    assert "max_episode_steps = 30" in config
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 3

    assert main(["eval", str(out), "--episodes", "4", "--seed", "7", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 4 and result["seed"] == 7 and len(result["returns"]) == 4
    # CartPole-v0 success is a return of 200, out of reach of these 30-step episodes.
    assert result["policy"] == "agent" and result["success_rate"] == 0.0


def test_existing_run_dir_is_refused_without_resume(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--out", str(out),
                 *FAST]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--resume" in err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_unknown_set_key_lists_the_valid_keys(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--out", str(out),
                 "--set", "gamm=0.9"]) == 1
    err = capsys.readouterr().err
    assert "unknown config key 'gamm'" in err and "did you mean gamma" in err
    assert "learning_rate" in err and "target_update_interval" in err
    assert not out.exists()


def test_bad_set_value_is_a_config_error(tmp_path, capsys):
    assert main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--out",
                 str(tmp_path / "r"), "--set", "batch_size=lots"]) == 1
    assert "batch_size" in capsys.readouterr().err


def test_rules_that_do_not_fit_the_env_stop_before_training(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--rules", str(MOUNTAINCAR), "--env", "CartPole-v0",
                 "--out", str(out), *FAST]) == 1
    err = capsys.readouterr().err
    assert "mountaincar.kfr:" in err and "Traceback" not in err
    assert not out.exists()


def test_rules_without_an_env_in_the_header_need_env_or_say_what_is_broken(tmp_path, capsys):
    # A file that names no env: a sound one asks for --env; a broken one reports its
    # diagnostics (file, line, column) rather than "no env".
    headerless = tmp_path / "plain.kfr"
    headerless.write_text(CARTPOLE.read_text().replace(" for CartPole-v0", "", 1))
    assert main(["train", "--rules", str(headerless), "--out", str(tmp_path / "r")]) == 2
    assert "no env given" in capsys.readouterr().err

    broken = tmp_path / "broken.kfr"
    broken.write_text(headerless.read_text() + "rule oops: IF pole_angle IS THEN\n")
    line = len(broken.read_text().splitlines())
    assert main(["train", "--rules", str(broken), "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    assert f"broken.kfr:{line}:" in err and "no env" not in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_unknown_env_names_close_ones(tmp_path, capsys):
    assert main(["train", "--algo", "dqn", "--env", "CartPol-v0", "--out",
                 str(tmp_path / "r")]) == 1
    assert "CartPole-v0" in capsys.readouterr().err


def test_kfdqn_needs_rules_and_baselines_do_not(tmp_path, capsys):
    assert main(["train", "--env", "CartPole-v0", "--out", str(tmp_path / "r")]) == 2
    assert "--rules" in capsys.readouterr().err
    assert main(["train", "--algo", "dueling-dqn", "--env", "CartPole-v0", "--episodes", "2",
                 "--out", str(tmp_path / "d"), *FAST]) == 0


def test_config_file_and_set_layer_over_the_env_defaults(tmp_path, capsys):
    config_file = tmp_path / "c.toml"
    config_file.write_text("gamma = 0.9\nnet_arch = [32, 32]\nh1 = 0.2\n")
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--config", str(config_file),
                 "--set", "h1=0.3", "--seed", "5", "--episodes", "2", "--out", str(out),
                 *FAST]) == 0
    from kfdqn.config import TrainConfig, load_config_file

    saved = load_config_file(out / "config.toml", base=TrainConfig())
    assert (saved.gamma, saved.net_arch, saved.h1, saved.seed) == (0.9, [32, 32], 0.3, 5)
    assert saved.learning_rate == 2e-3  # the paper's CartPole default stayed


def test_resume_needs_out_and_keeps_the_saved_config(tmp_path, capsys):
    assert main(["train", "--resume", "--env", "CartPole-v0"]) == 2
    out = tmp_path / "run"
    assert main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--episodes", "2",
                 "--out", str(out), *FAST]) == 0
    assert main(["train", "--resume", "--out", str(out), "--set", "gamma=0.5"]) == 2
    assert main(["train", "--resume", "--out", str(out), "--episodes", "4", "--quiet"]) == 0
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 4


def test_resuming_a_kfdqn_run_whose_rule_file_is_gone_says_which_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--episodes", "2", "--out", str(out),
                 *FAST]) == 0
    metrics = (out / "metrics.jsonl").read_text()
    (out / "rules.kfr").unlink()
    capsys.readouterr()
    assert main(["train", "--resume", "--out", str(out), "--episodes", "3", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'rules.kfr'}: no such file" in err and "Traceback" not in err
    assert (out / "metrics.jsonl").read_text() == metrics  # nothing ran, nothing lost


def test_ctrl_c_during_training_says_how_to_resume(tmp_path, capsys, monkeypatch):
    import kfdqn.training.run as run

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "train", interrupted)
    out = tmp_path / "run"
    assert main(["train", "--rules", str(CARTPOLE), "--out", str(out), *FAST]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and f"kfdqn train --out {out} --resume" in err
    assert "Traceback" not in err
