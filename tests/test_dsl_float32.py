"""Numbers the rules cannot compute with in float32 are refused by lint (issue 17,
item 6), and the training config refuses NaN and negative h1, h2, max_grad_norm."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from kfdqn.cli.app import main
from kfdqn.config import TrainConfig
from kfdqn.errors import ConfigError

RULES = """\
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


def _file(tmp_path: Path, old: str, new: str) -> Path:
    assert old in RULES
    path = tmp_path / "r.kfr"
    path.write_text(RULES.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("old", "new", "where", "code"), [
    ("large = 1.0", "large = 1e39", "10:13", "KFR113"),
    ("in [-0.2, 0.2]", "in [-0.2, 4e38]", "2:32", "KFR113"),
    ("gaussian(-0.1, 0.08)", "gaussian(-0.1, 1e-320)", "3:28", "KFR111"),
    ("gaussian(-0.1, 0.08)", "gaussian(-0.1, 1e-30)", "3:28", "KFR111"),
    ("gaussian(-0.1, 0.08)", "sigmoid(-0.1, 1e-50)", "3:27", "KFR111"),
    ("gaussian(-0.1, 0.08)", "triangle(0, 1e-40, 0.1)", "3:25", "KFR111"),
])
def test_lint_refuses_what_float32_cannot_compute(tmp_path, capsys, old, new, where, code):
    path = _file(tmp_path, old, new)
    assert main(["lint", str(path)]) == 1
    err = capsys.readouterr().err
    assert f"{path}:{where}: error[{code}]" in err, err
    # ...and so explain and play stop at the file instead of printing NaN scores.
    assert main(["explain", "--rules", str(path), "--obs=0,0,-0.1,0"]) == 1
    assert main(["play", "--rules", str(path), "-n", "1"]) == 1
    out, err = capsys.readouterr()
    assert "nan" not in out and "Traceback" not in err and code in err


def test_the_narrowest_sigma_lint_allows_still_computes(tmp_path, capsys):
    path = _file(tmp_path, "gaussian(-0.1, 0.08)", "gaussian(-0.1, 1e-19)")
    assert main(["explain", "--rules", str(path), "--obs=0,0,-0.1,0", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    values = [*report["scores"].values(), *report["probs"].values()]
    assert all(math.isfinite(v) for v in values), report


def test_a_5000_digit_number_is_not_echoed_in_full(tmp_path, capsys):
    digits = "9" * 5001
    path = _file(tmp_path, "large = 1.0", f"large = {digits}")
    assert main(["lint", str(path)]) == 1
    err = capsys.readouterr().err
    assert digits not in err and "(5,001 characters)" in err


@pytest.mark.parametrize("key", ["h1", "h2", "max_grad_norm"])
@pytest.mark.parametrize("value", [float("nan"), -0.5, float("inf")])
def test_config_refuses_nan_and_negative_weights(key, value):
    config = TrainConfig()
    setattr(config, key, value)
    with pytest.raises(ConfigError, match=f"{key} must be a finite number ≥ 0"):
        config.validate()


def test_set_h1_nan_stops_train_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--algo", "dqn", "--env", "CartPole-v0", "--set", "h2=nan",
                 "--set", "max_grad_norm=-1", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "h2 must be a finite number ≥ 0, got nan" in err
    assert "max_grad_norm must be a finite number ≥ 0, got -1.0" in err
    assert not out.exists()
