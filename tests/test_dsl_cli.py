"""`kfdqn lint` and `kfdqn fmt`: exit codes, which stream carries what, no tracebacks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from kfdqn.cli.app import main

ROOT = Path(__file__).resolve().parents[1]
CARTPOLE = ROOT / "rules" / "cartpole.kfr"
MOUNTAINCAR = ROOT / "rules" / "mountaincar.kfr"

GOOD = """\
input x = obs[0] in [-1, 1] { neg = gaussian(-0.5, 0.5) pos = gaussian(0.5, 0.5) }
action l = 0
action r = 1
output { small = 0 large = 1 default small }
IF x IS neg THEN l IS large
IF x IS pos THEN r IS large
"""
WARNING_ONLY = GOOD + "IF x IS neg THEN l IS large\n"  # KFR205, a repeated rule
ERROR = GOOD.replace("IF x IS pos", "IF x IS pso")


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_shipped_rules_lint_clean_strict(capsys):
    code, out, err = run(capsys, "lint", CARTPOLE, MOUNTAINCAR, "--strict")
    assert code == 0, err
    assert out == ""
    assert "checked 2 files: 0 errors, 0 warnings" in err


def test_shipped_rules_lint_clean_strict_against_their_envs(capsys):
    pytest.importorskip("gymnasium")
    code, _, err = run(capsys, "lint", CARTPOLE, MOUNTAINCAR, "--strict", "--env-from-header")
    assert code == 0, err
    code, _, err = run(capsys, "lint", CARTPOLE, "--strict", "--env", "CartPole-v0")
    assert code == 0, err
    code, _, err = run(capsys, "lint", MOUNTAINCAR, "--strict", "--env", "MountainCar-v0")
    assert code == 0, err


def test_errors_exit_1_with_position_caret_and_help_on_stderr(tmp_path, capsys):
    path = write(tmp_path, "bad.kfr", ERROR)
    code, out, err = run(capsys, "lint", path)
    assert code == 1 and out == ""
    assert f"{path}:6:9: error[KFR102]: input 'x' has no set 'pso'" in err
    assert "IF x IS pso THEN r IS large" in err and "^^^" in err
    assert "did you mean 'pos'?" in err
    assert "Traceback" not in err


def test_warnings_pass_unless_strict(tmp_path, capsys):
    path = write(tmp_path, "warn.kfr", WARNING_ONLY)
    code, _, err = run(capsys, "lint", path)
    assert code == 0 and "warning[KFR205]" in err
    code, _, _ = run(capsys, "lint", path, "--strict")
    assert code == 1


def test_unreadable_files_exit_2(tmp_path, capsys):
    code, out, err = run(capsys, "lint", tmp_path / "missing.kfr")
    assert code == 2 and out == "" and "no such file" in err
    code, _, err = run(capsys, "lint", tmp_path)
    assert code == 2 and "directory" in err
    # an unreadable file among good ones still exits 2
    code, _, _ = run(capsys, "lint", CARTPOLE, tmp_path / "missing.kfr")
    assert code == 2


def test_usage_errors_exit_2(capsys):
    code, _, _ = run(capsys, "lint")
    assert code == 2
    code, _, _ = run(capsys, "lint", CARTPOLE, "--format", "xml")
    assert code == 2
    code, _, err = run(capsys, "lint", CARTPOLE, "--env", "CartPole-v1", "--env-from-header")
    assert code == 2 and "not both" in err


def test_json_goes_to_stdout(tmp_path, capsys):
    path = write(tmp_path, "bad.kfr", ERROR)
    code, out, err = run(capsys, "lint", path, CARTPOLE, "--format", "json")
    assert code == 1
    data = json.loads(out)
    assert sorted(d["code"] for d in data) == ["KFR102", "KFR202"]  # the typo leaves 'pos' unused
    (typo,) = [d for d in data if d["code"] == "KFR102"]
    assert typo["file"] == str(path) and (typo["line"], typo["column"]) == (6, 9)
    assert typo["severity"] == "error" and typo["help"] == "did you mean 'pos'?"
    assert "error[" not in err  # no text diagnostics alongside the JSON
    code, out, _ = run(capsys, "lint", CARTPOLE, "--format", "json")
    assert code == 0 and json.loads(out) == []


def test_env_checks(capsys):
    pytest.importorskip("gymnasium")
    code, _, err = run(capsys, "lint", MOUNTAINCAR, "--env", "CartPole-v1")
    assert code == 1 and "error[KFR303]" in err
    code, _, err = run(capsys, "lint", CARTPOLE, "--env", "NoSuchEnv-v9")
    assert code == 1 and "unknown env" in err and "Traceback" not in err


def test_fmt_rewrites_and_check_reports(tmp_path, capsys):
    messy = "input x = obs[0] in [-1,1] {neg=gaussian(-0.5,0.5)   # n\n pos = gaussian(0.5, 0.5)}\n"
    messy += "action l=0\naction r=1 output{small=0 large=1 default small}\n"
    messy += "IF x IS neg THEN l IS large IF x IS pos\n THEN r IS large\n"
    path = write(tmp_path, "messy.kfr", messy)
    code, out, err = run(capsys, "fmt", path, "--check")
    assert code == 1 and "would reformat" in err and path.read_text() == messy
    code, out, err = run(capsys, "fmt", path)
    assert code == 0 and out.strip() == str(path)
    formatted = path.read_text()
    assert "# n" in formatted and formatted != messy
    code, _, _ = run(capsys, "fmt", path, "--check")
    assert code == 0
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_fmt_leaves_a_file_with_syntax_errors_alone(tmp_path, capsys):
    broken = "IF x IS a THEN p IS\n"
    path = write(tmp_path, "broken.kfr", broken)
    code, out, err = run(capsys, "fmt", path)
    assert code == 1 and out == "" and "error[KFR002]: unexpected end of file" in err
    assert path.read_text() == broken


def test_fmt_missing_file_exits_2(tmp_path, capsys):
    code, _, _ = run(capsys, "fmt", tmp_path / "nope.kfr")
    assert code == 2


# ---------------------------------------------------------------- real processes


def lint_process(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", "from kfdqn.cli.app import run; run()", "lint", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


HOSTILE = {
    "binary.kfr": bytes(range(256)) * 8,
    "latin1.kfr": "# caf\xe9\n".encode("latin-1"),
    "nested.kfr": ("IF " + "(" * 5000 + "x IS a" + ")" * 5000 + " THEN p IS l\n").encode(),
    "not_nested.kfr": ("IF " + "NOT (" * 5000 + "x IS a" + ")" * 5000 + " THEN p IS l\n").encode(),
    "long_line.kfr": b"x" * 10_000_000,
    "crlf_bom.kfr": ("\ufeff" + GOOD.replace("\n", "\r\n")).encode("utf-8"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_bytes_never_give_a_traceback(tmp_path, name):
    path = write(tmp_path, name, HOSTILE[name])
    done = lint_process(str(path), cwd=tmp_path)
    assert "Traceback" not in done.stderr
    assert done.stdout == ""
    if name == "crlf_bom.kfr":
        assert done.returncode == 0, done.stderr
    elif name == "nested.kfr":
        assert done.returncode == 1 and "KFR101" in done.stderr  # parses; names unknown
    else:
        assert done.returncode == 1 and "error[KFR" in done.stderr


def test_lint_imports_no_torch(tmp_path):
    probe = (
        "import sys\n"
        "from kfdqn.cli.app import main\n"
        f"code = main(['lint', {str(CARTPOLE)!r}])\n"
        "assert code == 0, code\n"
        # nor the modules of other commands (the bench's plan, the training config)
        "names = ('torch', 'gymnasium', 'pybullet', 'matplotlib', 'kfdqn.bench', 'kfdqn.config')\n"
        "heavy = [m for m in names if m in sys.modules]\n"
        "print(heavy)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_installed_console_script_lints_from_any_folder(tmp_path):
    script = Path(sys.executable).parent / "kfdqn"
    if not script.exists():
        pytest.skip("kfdqn is not installed in this environment (no bin/kfdqn)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    copy = write(tmp_path, "cartpole.kfr", CARTPOLE.read_text(encoding="utf-8"))
    done = subprocess.run([str(script), "lint", "--strict", str(copy)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    where = subprocess.run(
        [sys.executable, "-c", "import kfdqn.dsl.grammar as g; print(len(g.grammar_text()))"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert where.returncode == 0 and int(where.stdout) > 1000, where.stderr
