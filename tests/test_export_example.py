"""examples/edit_loop.sh runs from start to end (slow: eight CLI processes, two runs)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_edit_loop_example_runs(tmp_path):
    wrapper = tmp_path / "kfdqn"
    wrapper.write_text(
        "#!/bin/sh\n"
        f'exec "{sys.executable}" -c "import sys; sys.argv[0] = \'kfdqn\'; '
        'from kfdqn.cli.app import run; run()" "$@"\n'
    )
    wrapper.chmod(0o755)
    env = {**os.environ, "KFDQN": str(wrapper), "EPISODES": "4",
           "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    work = tmp_path / "loop"
    done = subprocess.run([str(ROOT / "examples" / "edit_loop.sh"), str(work)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    edited = (work / "learned2.kfr").read_text()
    assert "THEN move_right IS large" in edited and "# hand edit" in edited
    assert "rule k3_cart_right_moving_right:" in done.stdout
