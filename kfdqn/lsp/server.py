"""The pygls server behind `kfdqn lsp` (stdio).

Diagnostics are published after every open, change and save, as `kfdqn lint` reports
them (codes, spans, messages; help lines and notes as related information). Changes
arriving while one is being analysed are coalesced: only the newest text is analysed.
"""

from __future__ import annotations

import asyncio
import logging
from urllib.parse import unquote, urlparse

from lsprotocol import types
from pygls.lsp.server import LanguageServer

from kfdqn.dsl import ast
from kfdqn.dsl.diagnostics import Diagnostic
from kfdqn.lsp import features
from kfdqn.lsp.document import Document
from kfdqn.version import __version__

NAME = "kfdqn"
_SYMBOL_KINDS = {
    "module": types.SymbolKind.Module, "class": types.SymbolKind.Class,
    "field": types.SymbolKind.Field, "function": types.SymbolKind.Function,
    "struct": types.SymbolKind.Struct, "constant": types.SymbolKind.Constant,
    "method": types.SymbolKind.Method, "property": types.SymbolKind.Property,
}
_COMPLETION_KINDS = {
    "keyword": types.CompletionItemKind.Keyword, "input": types.CompletionItemKind.Variable,
    "set": types.CompletionItemKind.EnumMember, "action": types.CompletionItemKind.Function,
    "term": types.CompletionItemKind.Constant, "hedge": types.CompletionItemKind.Operator,
    "function": types.CompletionItemKind.Function,
}


def _utf16(line: str, column: int) -> int:
    """0-based UTF-16 offset of the 1-based character column `column` of `line`."""
    head = line[: max(0, column - 1)]
    if head.isascii():
        return len(head)
    return len(head.encode("utf-16-le")) // 2


def _column(line: str, character: int) -> int:
    """1-based character column of a 0-based UTF-16 offset."""
    if line.isascii():
        return character + 1
    units = 0
    for i, ch in enumerate(line):
        if units >= character:
            return i + 1
        units += 2 if ord(ch) > 0xFFFF else 1
    return len(line) + 1


class KfrServer(LanguageServer):
    def __init__(self) -> None:
        super().__init__(NAME, __version__)
        self.documents: dict[str, Document] = {}
        self.indexes: dict[str, tuple[int, features.Index]] = {}
        self.pending: dict[str, int] = {}

    # -- documents ---------------------------------------------------------------

    def document(self, uri: str) -> Document:
        doc = self.documents.get(uri)
        if doc is None:
            parsed = urlparse(uri)
            filename = unquote(parsed.path) if parsed.scheme == "file" else uri
            doc = self.documents[uri] = Document(uri, filename)
        return doc

    def index(self, uri: str) -> tuple[Document, features.Index]:
        doc = self.document(uri)
        cached = self.indexes.get(uri)
        if cached is None or cached[0] != doc.generation:
            cached = self.indexes[uri] = (doc.generation, features.build_index(doc))
        return doc, cached[1]

    def lines(self, doc: Document) -> list[str]:
        return doc.text.split("\n")

    def range(self, doc: Document, span: ast.Span, lines: list[str] | None = None
              ) -> types.Range:
        lines = lines if lines is not None else self.lines(doc)

        def position(line: int, column: int) -> types.Position:
            text = lines[line - 1].rstrip("\r") if 0 < line <= len(lines) else ""
            return types.Position(max(0, line - 1), _utf16(text, column))

        return types.Range(position(span.line, span.column),
                           position(span.end_line, span.end_column))

    def where(self, doc: Document, position: types.Position) -> tuple[int, int, str]:
        """(1-based line, 1-based column, the line's text) of a client position."""
        lines = self.lines(doc)
        text = lines[position.line].rstrip("\r") if position.line < len(lines) else ""
        return position.line + 1, _column(text, position.character), text

    # -- diagnostics -------------------------------------------------------------

    def analyse(self, uri: str) -> None:
        text_document = self.workspace.get_text_document(uri)
        doc = self.document(uri)
        diagnostics = doc.update(text_document.source, text_document.version)
        self.publish(doc, diagnostics)

    def schedule(self, uri: str) -> None:
        """Analyse soon; a change that arrives first replaces this one."""
        ticket = self.pending.get(uri, 0) + 1
        self.pending[uri] = ticket

        def run() -> None:
            if self.pending.get(uri) == ticket:
                self.analyse(uri)

        asyncio.get_running_loop().call_soon(run)

    def publish(self, doc: Document, diagnostics: list[Diagnostic]) -> None:
        lines = self.lines(doc)
        out = []
        for d in diagnostics:
            message = d.message + (f"\nhelp: {d.help}" if d.help else "")
            related = [types.DiagnosticRelatedInformation(
                types.Location(doc.uri, self.range(doc, n.span, lines)), n.message)
                for n in d.notes if n.span.line > 0]
            out.append(types.Diagnostic(
                range=self.range(doc, d.span, lines), message=message,
                severity=(types.DiagnosticSeverity.Error if d.is_error
                          else types.DiagnosticSeverity.Warning),
                code=d.code, source=NAME, related_information=related or None))
        self.text_document_publish_diagnostics(
            types.PublishDiagnosticsParams(uri=doc.uri, diagnostics=out, version=doc.version))


server = KfrServer()


@server.feature(types.TEXT_DOCUMENT_DID_OPEN)
def did_open(ls: KfrServer, params: types.DidOpenTextDocumentParams) -> None:
    ls.analyse(params.text_document.uri)


@server.feature(types.TEXT_DOCUMENT_DID_CHANGE)
def did_change(ls: KfrServer, params: types.DidChangeTextDocumentParams) -> None:
    ls.schedule(params.text_document.uri)


@server.feature(types.TEXT_DOCUMENT_DID_SAVE)
def did_save(ls: KfrServer, params: types.DidSaveTextDocumentParams) -> None:
    ls.schedule(params.text_document.uri)


@server.feature(types.TEXT_DOCUMENT_DID_CLOSE)
def did_close(ls: KfrServer, params: types.DidCloseTextDocumentParams) -> None:
    uri = params.text_document.uri
    ls.documents.pop(uri, None)
    ls.indexes.pop(uri, None)
    ls.pending.pop(uri, None)
    ls.text_document_publish_diagnostics(types.PublishDiagnosticsParams(uri=uri, diagnostics=[]))


@server.feature(types.TEXT_DOCUMENT_HOVER)
def hover(ls: KfrServer, params: types.HoverParams) -> types.Hover | None:
    doc, index = ls.index(params.text_document.uri)
    line, column, _ = ls.where(doc, params.position)
    found = features.hover(doc, index, line, column)
    if found is None:
        return None
    text, span = found
    return types.Hover(types.MarkupContent(types.MarkupKind.Markdown, text),
                       ls.range(doc, span))


@server.feature(types.TEXT_DOCUMENT_COMPLETION,
                types.CompletionOptions(trigger_characters=[" ", "("]))
def completion(ls: KfrServer, params: types.CompletionParams) -> types.CompletionList:
    doc, index = ls.index(params.text_document.uri)
    _, column, text = ls.where(doc, params.position)
    items = [types.CompletionItem(c.label, kind=_COMPLETION_KINDS.get(c.kind),
                                  detail=c.detail or None)
             for c in features.completions(index, text, column)]
    return types.CompletionList(is_incomplete=False, items=items)


@server.feature(types.TEXT_DOCUMENT_DEFINITION)
def definition(ls: KfrServer, params: types.DefinitionParams) -> types.Location | None:
    doc, index = ls.index(params.text_document.uri)
    line, column, _ = ls.where(doc, params.position)
    found = features.definition(index, line, column)
    return None if found is None else types.Location(doc.uri, ls.range(doc, found.span))


@server.feature(types.TEXT_DOCUMENT_REFERENCES)
def references(ls: KfrServer, params: types.ReferenceParams) -> list[types.Location]:
    doc, index = ls.index(params.text_document.uri)
    line, column, _ = ls.where(doc, params.position)
    lines = ls.lines(doc)
    return [types.Location(doc.uri, ls.range(doc, o.span, lines))
            for o in features.references(index, line, column,
                                         params.context.include_declaration)]


@server.feature(types.TEXT_DOCUMENT_PREPARE_RENAME)
def prepare_rename(ls: KfrServer, params: types.PrepareRenameParams) -> types.Range | None:
    doc, index = ls.index(params.text_document.uri)
    line, column, _ = ls.where(doc, params.position)
    occ = index.at(line, column)
    return None if occ is None else ls.range(doc, occ.span)


@server.feature(types.TEXT_DOCUMENT_RENAME)
def rename(ls: KfrServer, params: types.RenameParams) -> types.WorkspaceEdit:
    from pygls.exceptions import JsonRpcInvalidParams

    doc, index = ls.index(params.text_document.uri)
    line, column, _ = ls.where(doc, params.position)
    try:
        found = features.rename(index, line, column, params.new_name)
    except features.RenameError as error:
        raise JsonRpcInvalidParams(str(error)) from None
    lines = ls.lines(doc)
    edits = [types.TextEdit(ls.range(doc, o.span, lines), params.new_name) for o in found]
    return types.WorkspaceEdit(changes={doc.uri: edits})


@server.feature(types.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
def document_symbol(ls: KfrServer, params: types.DocumentSymbolParams
                    ) -> list[types.DocumentSymbol]:
    doc, index = ls.index(params.text_document.uri)
    lines = ls.lines(doc)

    def convert(sym: features.Symbol) -> types.DocumentSymbol:
        return types.DocumentSymbol(
            name=sym.name, kind=_SYMBOL_KINDS[sym.kind], detail=sym.detail or None,
            range=ls.range(doc, sym.span, lines),
            selection_range=ls.range(doc, sym.selection, lines),
            children=[convert(c) for c in sym.children] or None)

    return [convert(s) for s in features.symbols(index)]


@server.feature(types.TEXT_DOCUMENT_FORMATTING)
def formatting(ls: KfrServer, params: types.DocumentFormattingParams
               ) -> list[types.TextEdit] | None:
    from kfdqn.errors import KfdqnError

    doc = ls.document(params.text_document.uri)
    doc.text = ls.workspace.get_text_document(doc.uri).source
    try:
        new = features.formatted(doc)
    except KfdqnError as error:
        ls.window_show_message(types.ShowMessageParams(types.MessageType.Error, error.message))
        return None
    if new is None or new == doc.text:
        return [] if new is not None else None
    lines = ls.lines(doc)
    end = types.Position(len(lines) - 1, _utf16(lines[-1], len(lines[-1]) + 1))
    return [types.TextEdit(types.Range(types.Position(0, 0), end), new)]


def serve() -> None:
    """Run the server on stdin/stdout until the client says exit."""
    logging.basicConfig(level=logging.WARNING)
    # The coverage check evaluates big rule bases with numpy: import it now, not on the
    # first keystroke in a big file.
    import numpy  # noqa: F401

    server.start_io()
