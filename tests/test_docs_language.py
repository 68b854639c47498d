"""docs/language.md stays true: it names every diagnostic code the code defines (with
its severity and title), each code's example makes `kfdqn lint` report that code, and
every whole-file (`kfr`) example outside the diagnostics lints without errors."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from kfdqn.cli.app import main
from kfdqn.dsl.catalogue import CODES

DOC = Path(__file__).resolve().parents[1] / "docs" / "language.md"
TEXT = DOC.read_text(encoding="utf-8")
REFERENCE, _, DIAGNOSTICS = TEXT.partition("\n## Diagnostics\n")
HEADING = re.compile(r"^### (KFR\d{3}) — (.+) \((error|warning)\)$", re.MULTILINE)
BLOCK = re.compile(r"```(kfr|python)\n(.*?)```", re.DOTALL)


def _sections() -> dict[str, tuple[str, str, str]]:
    """code -> (title, severity, the section's text up to the next heading)."""
    found = list(HEADING.finditer(DIAGNOSTICS))
    sections = {}
    for i, match in enumerate(found):
        end = found[i + 1].start() if i + 1 < len(found) else len(DIAGNOSTICS)
        sections[match.group(1)] = (match.group(2), match.group(3),
                                    DIAGNOSTICS[match.end():end])
    return sections


SECTIONS = _sections()


def _lint_codes(path: Path, capsys) -> list[str]:
    main(["lint", "--env-from-header", "--format", "json", str(path)])
    return [d["code"] for d in json.loads(capsys.readouterr().out)]


def test_the_doc_names_every_code_the_code_defines_and_no_other():
    assert len(HEADING.findall(DIAGNOSTICS)) == len(SECTIONS)  # no code twice
    assert sorted(SECTIONS) == sorted(CODES)
    for code, (title, severity, _) in SECTIONS.items():
        assert (severity, title) == CODES[code], code


@pytest.mark.parametrize("code", sorted(CODES))
def test_each_codes_example_reports_it(code, tmp_path, monkeypatch, capsys):
    if code not in SECTIONS:
        pytest.fail(f"docs/language.md has no section for {code}")
    example = BLOCK.search(SECTIONS[code][2])
    assert example is not None, f"{code} has no kfr or python example"
    language, body = example.groups()
    path = tmp_path / "demo.kfr"
    if language == "kfr":
        path.write_text(body, encoding="utf-8")
    else:  # a snippet that writes demo.kfr (bytes that are not text, a huge line)
        monkeypatch.chdir(tmp_path)
        exec(compile(body, f"{DOC.name}:{code}", "exec"), {"__name__": "doc_example"})
    assert code in _lint_codes(path, capsys)


def test_every_whole_file_example_of_the_reference_lints_without_errors(tmp_path, capsys):
    examples = [body for language, body in BLOCK.findall(REFERENCE) if language == "kfr"]
    assert len(examples) >= 5
    for i, body in enumerate(examples):
        path = tmp_path / f"example{i}.kfr"
        path.write_text(body, encoding="utf-8")
        main(["lint", "--env-from-header", "--format", "json", str(path)])
        diagnostics = json.loads(capsys.readouterr().out)
        assert [d for d in diagnostics if d["severity"] == "error"] == [], body
