"""`kfdqn lsp`: the incremental analysis against `kfdqn lint`, and the server end to end
over stdio with pygls's own language client (a real subprocess, real JSON-RPC)."""

from __future__ import annotations

import asyncio
import json
import random
import sys
from pathlib import Path

import pytest

pytest.importorskip("pygls")

from lsprotocol import types  # noqa: E402
from pygls.lsp.client import LanguageClient  # noqa: E402

from kfdqn.cli.app import main  # noqa: E402
from kfdqn.dsl import parse  # noqa: E402
from kfdqn.lsp import document  # noqa: E402
from kfdqn.lsp.document import Document  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CARTPOLE = (ROOT / "rules" / "cartpole.kfr").read_text()
FILES = sorted((ROOT / "rules").glob("*.kfr")) + sorted((ROOT / "examples").glob("*.kfr"))


def _key(diagnostics) -> list[tuple]:
    return [(d.code, d.message, d.span.line, d.span.column, d.span.end_line, d.span.end_column,
             tuple((n.message, n.span.line, n.span.column) for n in d.notes))
            for d in diagnostics]


def _edit(rng: random.Random, text: str, step: int) -> str:
    lines = text.split("\n")
    i = rng.randrange(len(lines))
    op = rng.choice(["delete", "duplicate", "insert", "insert", "type"])
    if op == "delete":
        del lines[i]
    elif op == "duplicate":
        lines.insert(i, lines[i])
    elif op == "insert":
        lines.insert(i, rng.choice([
            "", "# a comment", f"rule extra{step}: IF pole_angle IS left THEN move_left IS large",
            "IF pole_angle IS lft THEN move_left IS large",
            "input q = obs[0] in [1, 0] { a = gaussian(0, 1) }"]))
    elif lines[i]:
        j = rng.randrange(len(lines[i]))
        lines[i] = lines[i][:j] + rng.choice(["", "x", " ", "_", "#"]) + lines[i][j + 1:]
    return "\n".join(lines)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_incremental_diagnostics_are_lints_after_random_edits(path, monkeypatch):
    # Page every few items, and never take the whole-text shortcut for small files.
    monkeypatch.setattr(document, "SMALL", 0)
    monkeypatch.setattr(document, "PAGE_MASK", 1)
    rng = random.Random(path.name)
    text = path.read_text()
    doc = Document("file:///x.kfr", str(path))
    doc.update(text)
    incremental = 0
    for step in range(60):
        edited = _edit(rng, text, step)
        before = doc.full_parses
        got = doc.update(edited)
        incremental += doc.full_parses == before
        tree, want = parse(edited, str(path))
        assert _key(got) == _key(want), f"after edit {step}"
        if tree is not None:  # a syntax error is typed away again, as people do
            text = edited
    assert incremental > 10  # the paged path did run


def test_a_big_file_is_reparsed_only_where_it_changed():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from lint_speed import big_rule_file

    text = big_rule_file(2_000, seed=3)
    doc = Document("file:///big.kfr", "big.kfr")
    doc.update(text)
    lines = text.split("\n")
    k = next(i for i in range(len(lines) // 2, len(lines)) if " IS s" in lines[i])
    broken = lines[:k] + [lines[k].replace(" IS s", " IS nosuch", 1)] + lines[k + 1:]
    for new in (broken, ["# one more line"] + broken, lines):
        new_text = "\n".join(new)
        got = doc.update(new_text)
        assert _key(got) == _key(parse(new_text, "big.kfr")[1])
    assert doc.full_parses == 1


# ---------------------------------------------------------------------------
# End to end over stdio


def _server_command() -> list[str]:
    script = Path(sys.executable).with_name("kfdqn")
    if script.exists():
        return [str(script), "lsp"]
    return [sys.executable, "-c", "from kfdqn.cli.app import run; run()", "lsp"]


class _Session:
    def __init__(self) -> None:
        self.client = LanguageClient("kfdqn-test", "1")
        self.published: dict[str, types.PublishDiagnosticsParams] = {}
        self.arrived = asyncio.Event()

        @self.client.feature(types.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
        def on_diagnostics(params: types.PublishDiagnosticsParams) -> None:
            self.published[params.uri] = params
            self.arrived.set()

    async def start(self) -> None:
        await self.client.start_io(*_server_command())
        await self.client.initialize_async(types.InitializeParams(
            capabilities=types.ClientCapabilities(), process_id=None, root_uri=None))
        self.client.initialized(types.InitializedParams())

    async def diagnostics(self, uri: str, send) -> list[types.Diagnostic]:
        self.arrived.clear()
        send()
        await asyncio.wait_for(self.arrived.wait(), timeout=60)
        return self.published[uri].diagnostics

    async def stop(self) -> None:
        try:
            await asyncio.wait_for(self.client.shutdown_async(None), timeout=20)
            self.client.exit(None)
            await asyncio.wait_for(self.client.stop(), timeout=20)
        except TimeoutError:
            server = getattr(self.client, "_server", None)
            if server is not None and server.returncode is None:
                server.kill()  # the server we started, by its own handle
            raise


def _lint_json(tmp_path: Path, text: str) -> list[dict]:
    path = tmp_path / "lint_me.kfr"
    path.write_text(text)
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        main(["lint", "--format", "json", str(path)])
    return json.loads(out.getvalue())


def _position(text: str, needle: str, offset: int = 0, nth: int = 0) -> types.Position:
    start = -1
    for _ in range(nth + 1):
        start = text.index(needle, start + 1)
    at = start + offset
    line = text.count("\n", 0, at)
    return types.Position(line, at - (text.rfind("\n", 0, at) + 1))


def _apply(text: str, edits: list[types.TextEdit]) -> str:
    lines = text.split("\n")
    offsets = [0]
    for line in lines:
        offsets.append(offsets[-1] + len(line) + 1)

    def at(p: types.Position) -> int:
        return offsets[p.line] + p.character

    for e in sorted(edits, key=lambda e: at(e.range.start), reverse=True):
        text = text[: at(e.range.start)] + e.new_text + text[at(e.range.end):]
    return text


def test_the_server_end_to_end(tmp_path):
    asyncio.run(asyncio.wait_for(_end_to_end(tmp_path), timeout=300))


async def _end_to_end(tmp_path: Path) -> None:
    session = _Session()
    await session.start()
    client = session.client
    uri = (tmp_path / "cartpole.kfr").as_uri()
    doc_id = types.TextDocumentIdentifier(uri=uri)
    broken = CARTPOLE.replace("pole_angle IS left AND pole_velocity IS left\n",
                              "pole_angle IS lft AND pole_velocity IS left\n", 1)
    try:
        # 1. Open a file with an error: lint's code at lint's range.
        got = await session.diagnostics(uri, lambda: client.text_document_did_open(
            types.DidOpenTextDocumentParams(text_document=types.TextDocumentItem(
                uri=uri, language_id="kfr", version=1, text=broken))))
        expected = _lint_json(tmp_path, broken)
        assert [(d.code, d.range.start.line, d.range.start.character, d.range.end.line,
                 d.range.end.character) for d in got] == [
            (e["code"], e["line"] - 1, e["column"] - 1, e["end_line"] - 1, e["end_column"] - 1)
            for e in expected]
        assert got[0].code == "KFR102" and "did you mean 'left'" in got[0].message
        assert got[0].severity == types.DiagnosticSeverity.Error

        # 2. Fix it with an incremental edit: the diagnostics are cleared.
        typo = _position(broken, "lft")
        end = types.Position(typo.line, typo.character + 3)
        got = await session.diagnostics(uri, lambda: client.text_document_did_change(
            types.DidChangeTextDocumentParams(
                text_document=types.VersionedTextDocumentIdentifier(uri=uri, version=2),
                content_changes=[types.TextDocumentContentChangePartial(
                    range=types.Range(start=typo, end=end), text="left")])))
        assert len(got) == 0

        # 3. Hover: an input's binding and universe; a set's kind, parameters and plot.
        hover = await client.text_document_hover_async(types.HoverParams(
            text_document=doc_id, position=_position(CARTPOLE, "pole_angle IS left", 2)))
        assert "obs[2]" in hover.contents.value and "[-0.21, 0.21]" in hover.contents.value
        hover = await client.text_document_hover_async(types.HoverParams(
            text_document=doc_id, position=_position(CARTPOLE, "pole_angle IS left", 15)))
        text = hover.contents.value
        assert "gaussian" in text and "sigma = 0.09" in text and "█" in text
        hover = await client.text_document_hover_async(types.HoverParams(
            text_document=doc_id, position=_position(CARTPOLE, "k0_cart_left_moving_left", 3)))
        assert "rule" in hover.contents.value and "k0_cart_left_moving_left" in hover.contents.value

        # 4. Completion: the sets of the input before IS; the actions after THEN.
        await session.diagnostics(uri, lambda: client.text_document_did_change(
            types.DidChangeTextDocumentParams(
                text_document=types.VersionedTextDocumentIdentifier(uri=uri, version=3),
                content_changes=[types.TextDocumentContentChangeWholeDocument(text=
                    CARTPOLE + "IF pole_angle IS \n")])))
        last = CARTPOLE.count("\n")
        items = await client.text_document_completion_async(types.CompletionParams(
            text_document=doc_id, position=types.Position(last, len("IF pole_angle IS "))))
        labels = {i.label for i in items.items}
        assert {"left", "right", "very", "somewhat", "NOT"} <= labels
        await session.diagnostics(uri, lambda: client.text_document_did_change(
            types.DidChangeTextDocumentParams(
                text_document=types.VersionedTextDocumentIdentifier(uri=uri, version=4),
                content_changes=[types.TextDocumentContentChangeWholeDocument(text=
                    CARTPOLE + "IF pole_angle IS left THEN \n")])))
        items = await client.text_document_completion_async(types.CompletionParams(
            text_document=doc_id,
            position=types.Position(last, len("IF pole_angle IS left THEN "))))
        assert {i.label for i in items.items} == {"move_left", "move_right"}
        items = await client.text_document_completion_async(types.CompletionParams(
            text_document=doc_id, position=types.Position(last, len("IF "))))
        assert {"cart_position", "pole_angle"} <= {i.label for i in items.items}
        await session.diagnostics(uri, lambda: client.text_document_did_change(
            types.DidChangeTextDocumentParams(
                text_document=types.VersionedTextDocumentIdentifier(uri=uri, version=5),
                content_changes=[types.TextDocumentContentChangeWholeDocument(text=CARTPOLE)])))

        # 5. Definition and references.
        use = _position(CARTPOLE, "pole_angle IS left", 15)
        found = await client.text_document_definition_async(
            types.DefinitionParams(text_document=doc_id, position=use))
        declared = _position(CARTPOLE, "left  = gaussian(-0.1", 0)
        assert found.range.start == declared
        refs = await client.text_document_references_async(types.ReferenceParams(
            text_document=doc_id, position=use,
            context=types.ReferenceContext(include_declaration=True)))
        assert len(refs) == 1 + CARTPOLE.count("pole_angle IS left")

        # 6. Rename that set: every use follows, and the result lints clean.
        edit = await client.text_document_rename_async(types.RenameParams(
            text_document=doc_id, position=use, new_name="leaning_left"))
        renamed = _apply(CARTPOLE, edit.changes[uri])
        assert "pole_angle IS leaning_left" in renamed and "pole_angle IS left" not in renamed
        assert "cart_position IS left" in renamed  # another input's set of the same name
        _, diagnostics = parse(renamed, "renamed.kfr")
        assert not [d for d in diagnostics if d.is_error]

        # 7. The outline.
        symbols = await client.text_document_document_symbol_async(
            types.DocumentSymbolParams(text_document=doc_id))
        names = [s.name for s in symbols]
        assert names[:2] == ["cartpole", "cart_position"] and "k0_cart_left_moving_left" in names
        angle = next(s for s in symbols if s.name == "pole_angle")
        assert [c.name for c in angle.children] == ["left", "right"]

        # 8. Formatting goes through `kfdqn fmt`'s printer.
        messy = CARTPOLE.replace("action move_left  = 0", "action   move_left=0")
        await session.diagnostics(uri, lambda: client.text_document_did_change(
            types.DidChangeTextDocumentParams(
                text_document=types.VersionedTextDocumentIdentifier(uri=uri, version=6),
                content_changes=[types.TextDocumentContentChangeWholeDocument(text=messy)])))
        edits = await client.text_document_formatting_async(types.DocumentFormattingParams(
            text_document=doc_id,
            options=types.FormattingOptions(tab_size=4, insert_spaces=True)))
        assert _apply(messy, edits) == CARTPOLE
    finally:
        await session.stop()


# ---------------------------------------------------------------------------
# The features, in process

LEARNED = """\
knowledge t
input x = obs[0] in [0.0, 1.0] {
    low  = triangle(0.0, 0.0, 0.5)
    high = learned sigmoid(0.5, 8.0)
}
input y = obs[1] in [-1.0, 1.0] {
    low = gaussian(-1.0, 0.5)
}
action a = 0 {
    off = 0.0
    on  = 1.0
    default off
}
action b = 1
output {
    off = 0.0
    on  = 2.0
    default off
}
rule r1: IF x IS low AND y IS low THEN a IS on @ 0.75 AND b IS on
IF x IS high THEN b IS on
"""


def _features(text: str = LEARNED):
    from kfdqn.lsp import features

    doc = Document("file:///t.kfr", "t.kfr")
    doc.update(text)
    return features, doc, features.build_index(doc)


def _at(text: str, needle: str, offset: int = 0, nth: int = 0) -> tuple[int, int]:
    p = _position(text, needle, offset, nth)
    return p.line + 1, p.character + 1


def test_hover_on_a_learned_value_shows_the_written_one():
    features, doc, index = _features()
    text, _ = features.hover(doc, index, *_at(LEARNED, "@ 0.75", 3))
    assert "learned score** 0.75" in text and "`on` is written 1.0" in text
    text, _ = features.hover(doc, index, *_at(LEARNED, "high = learned", 0))
    assert "learned sigmoid" in text and "slope = 8" in text
    text, _ = features.hover(doc, index, *_at(LEARNED, "IF x IS high", 1))
    assert "rule** `#1`" in text


def test_terms_resolve_to_their_own_block_or_the_shared_one():
    features, doc, index = _features()
    own = features.definition(index, *_at(LEARNED, "a IS on", 5))
    assert own.span.line == 11  # action a's own `on`
    shared = features.definition(index, *_at(LEARNED, "b IS on", 5))
    assert shared.span.line == 17  # the output block's `on`
    refs = features.references(index, *_at(LEARNED, "b IS on", 5))
    assert len(refs) == 3  # its declaration and the two rules' uses by b


def test_rename_refuses_what_would_break_the_file():
    features, doc, index = _features()
    where = _at(LEARNED, "x IS low", 5)
    for bad, reason in (("not", "keyword"), ("2x", "not a name"), ("high", "already")):
        with pytest.raises(features.RenameError, match=reason):
            features.rename(index, *where, bad)
    edits = features.rename(index, *where, "bottom")
    assert len(edits) == 2  # x's low: declared, and used once; y's low is another set
    with pytest.raises(features.RenameError, match="no name"):
        features.rename(index, 1, 100, "z")


def test_completion_in_context():
    features, _, index = _features()

    def labels(line: str) -> set[str]:
        return {c.label for c in features.completions(index, line, len(line) + 1)}

    assert labels("IF x IS very ") == {"low", "high", "very", "somewhat"}
    assert labels("IF x IS low AND ") >= {"x", "y"}
    assert labels("IF x IS low THEN b IS ") == {"off", "on"}
    assert labels("    mid = ") >= {"gaussian", "triangle", "trapezoid", "sigmoid", "learned"}
    assert labels("option or = ") == {"probsum", "max"}
    assert "input" in labels("")


def test_the_outline_and_formatting():
    features, doc, index = _features()
    names = [s.name for s in features.symbols(index)]
    assert names == ["t", "x", "y", "a", "b", "output", "r1", "#1"]
    from kfdqn.dsl.formatting import format_text

    assert features.formatted(doc) == format_text(LEARNED, "t.kfr")[0]
    doc.update("IF x IS")
    assert features.formatted(doc) is None  # a file that does not parse is left alone
