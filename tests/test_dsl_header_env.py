"""`header_env`: the env a rule file's header names, read without a full check (the
commands that pick their env from the file then check it once, against that env)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from kfdqn.dsl import dumps, header_env, load_file, parse
from kfdqn.errors import UnreadableFileError

RULES_DIR = Path(__file__).resolve().parent.parent / "rules"


@pytest.mark.parametrize("name", ["cartpole", "mountaincar", "goal", "obstacle"])
def test_shipped_files_name_the_env_their_full_parse_finds(name):
    path = RULES_DIR / f"{name}.kfr"
    assert header_env(path) == load_file(path).header.env.text


@pytest.mark.parametrize("text, env", [
    ("knowledge k for CartPole-v0\n", "CartPole-v0"),
    ("\ufeff# comment\n\n  knowledge k   for   my_pkg.envs:Make\n", "my_pkg.envs:Make"),
    ("knowledge k\ninput x = obs[0] in [0, 1] { a = triangle(0, 0.5, 1) }\n", None),
    ("input x = obs[0] in [0, 1] { a = triangle(0, 0.5, 1) }\n", None),
    ("input x = obs[0] in [0, 1] { a = triangle(0, 0.5, 1) }\nknowledge k for Acrobot-v1\n",
     "Acrobot-v1"),
    ("knowledge for\n", None),        # broken before the env: the full check says why
    ("knowledge k for\n", None),
    ("", None),
])
def test_header_env_reads_the_header_wherever_it_is(tmp_path, text, env):
    path = tmp_path / "k.kfr"
    path.write_text(text, encoding="utf-8")
    assert header_env(path) == env


def test_header_env_does_not_disturb_a_later_full_parse():
    text = (RULES_DIR / "cartpole.kfr").read_text(encoding="utf-8")
    before = parse(text, "cartpole.kfr")
    header_env(RULES_DIR / "cartpole.kfr")
    after = parse(text, "cartpole.kfr")
    assert after[0] == before[0] and after[1] == before[1]
    assert dumps(after[0]) == dumps(before[0])  # the comments too


def test_header_env_stops_at_the_header_of_a_big_file(tmp_path):
    rule = "rule r{i}: IF x IS a THEN go IS large\n"
    head = ("knowledge big for CartPole-v0\n"
            "input x = obs[0] in [0, 1] { a = triangle(0, 0.5, 1) }\n"
            "action go = 0\noutput { large = 1.0 }\n")
    path = tmp_path / "big.kfr"
    path.write_text(head + "".join(rule.format(i=i) for i in range(20_000)), encoding="utf-8")
    start = time.perf_counter()
    assert header_env(path) == "CartPole-v0"
    # a full parse of this file takes seconds; reading to the header, milliseconds
    assert time.perf_counter() - start < 0.5


def test_header_env_of_a_missing_file_is_an_unreadable_file_error(tmp_path):
    with pytest.raises(UnreadableFileError):
        header_env(tmp_path / "nope.kfr")
