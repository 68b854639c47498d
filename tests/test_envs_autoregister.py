"""`import kfdqn` makes the robot envs visible to gymnasium.make, whichever of the two a
program imports first, without importing gymnasium, torch or pybullet itself."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_import_kfdqn_imports_no_heavy_library():
    out = _run("import sys, kfdqn; print(sorted(m for m in ('gymnasium', 'torch', 'pybullet')"
               " if m in sys.modules))")
    assert out == "[]"


@pytest.mark.parametrize("order", ["import kfdqn, gymnasium", "import gymnasium, kfdqn"])
def test_gymnasium_make_finds_robot_envs_in_either_import_order(order):
    out = _run(f"{order}\nenv = gymnasium.make('robot-goal')\nprint(env.observation_space.shape)")
    assert out.splitlines()[-1] == "(93,)"


def test_without_kfdqn_the_robot_ids_are_unknown():
    # The hook is what registers them: plain gymnasium does not know the names.
    out = _run("import gymnasium\nprint('robot-goal' in gymnasium.registry)")
    assert out == "False"
