"""What the language server answers, as plain values (no pygls here): the names in a
document and where they occur, hover text, completions, definitions, references,
renames, the outline and formatting.

Positions are 1-based lines and columns counted in characters, as `ast.Span` has them;
the server converts to and from the client's (0-based, UTF-16) positions.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from kfdqn.dsl import ast
from kfdqn.lsp.document import Document, moved

KINDS = ("gaussian", "triangle", "trapezoid", "sigmoid")
HEDGES = ("very", "somewhat")
ITEM_KEYWORDS = ("knowledge", "option", "input", "action", "output", "rule", "IF")
SHARED = ""
"""The owner of a term declared in the shared `output { }` block."""


@dataclass
class Occurrence:
    kind: str
    """input, set, action, term, rule or knowledge."""
    key: tuple[str, ...]
    """Which name: (input,), (input, set), (action,), (owner, term), (rule,), (name,)."""
    span: ast.Span
    declaration: bool
    node: object = None
    """For a declaration: its node (Input, SetDef, Action, OutputTerm, Rule, Header)."""


@dataclass
class Index:
    """Every name of one analysed text, by line, and the declarations."""

    occurrences: list[Occurrence] = field(default_factory=list)
    by_line: dict[int, list[Occurrence]] = field(default_factory=dict)
    declarations: dict[tuple[str, tuple[str, ...]], Occurrence] = field(default_factory=dict)
    inputs: dict[str, ast.Input] = field(default_factory=dict)
    actions: dict[str, ast.Action] = field(default_factory=dict)
    shared: ast.OutputBlock | None = None
    rules: list[tuple[ast.Rule, int, int]] = field(default_factory=list)
    """(rule, its index among the rules, line delta)."""
    items: list[tuple[ast.Item, int]] = field(default_factory=list)

    def add(self, occ: Occurrence) -> None:
        if occ.span.line <= 0:
            return
        self.occurrences.append(occ)
        for line in range(occ.span.line, occ.span.end_line + 1):
            self.by_line.setdefault(line, []).append(occ)
        if occ.declaration:
            self.declarations.setdefault((occ.kind, occ.key), occ)

    def at(self, line: int, column: int) -> Occurrence | None:
        for occ in self.by_line.get(line, ()):
            s = occ.span
            if (s.line, s.column) <= (line, column) <= (s.end_line, s.end_column):
                return occ
        return None

    def same(self, occ: Occurrence) -> list[Occurrence]:
        return [o for o in self.occurrences if o.kind == occ.kind and o.key == occ.key]

    def term_owner(self, action: str, term: str) -> str:
        """Whose declaration a consequent's term is: the action's own, else shared."""
        own = self.actions.get(action)
        if own is not None and own.terms is not None and any(
                t.name.text == term for t in own.terms.terms):
            return action
        return SHARED

    def terms_of(self, action: str) -> dict[str, ast.OutputTerm]:
        terms = {t.name.text: t for t in (self.shared.terms if self.shared else ())}
        own = self.actions.get(action)
        if own is not None and own.terms is not None:
            terms.update({t.name.text: t for t in own.terms.terms})
        return terms


def build_index(doc: Document) -> Index:
    index = Index()
    items = list(doc.items())
    index.items = items
    for item, _ in items:
        if isinstance(item, ast.Input):
            index.inputs.setdefault(item.name.text, item)
        elif isinstance(item, ast.Action):
            index.actions.setdefault(item.name.text, item)
        elif isinstance(item, ast.OutputBlock) and index.shared is None:
            index.shared = item
    k = 0
    for item, delta in items:
        def occ(kind, key, name, declaration=False, node=None, _d=delta):
            index.add(Occurrence(kind, key, moved(name.span, _d), declaration, node))

        if isinstance(item, ast.Header):
            occ("knowledge", (item.name.text,), item.name, True, item)
        elif isinstance(item, ast.Input):
            occ("input", (item.name.text,), item.name, True, item)
            for s in item.sets:
                occ("set", (item.name.text, s.name.text), s.name, True, s)
        elif isinstance(item, ast.Action):
            occ("action", (item.name.text,), item.name, True, item)
            if item.terms is not None:
                for t in item.terms.terms:
                    occ("term", (item.name.text, t.name.text), t.name, True, t)
                if item.terms.default is not None:
                    owner = index.term_owner(item.name.text, item.terms.default.text)
                    occ("term", (owner, item.terms.default.text), item.terms.default)
        elif isinstance(item, ast.OutputBlock):
            for t in item.terms:
                occ("term", (SHARED, t.name.text), t.name, True, t)
            if item.default is not None:
                occ("term", (SHARED, item.default.text), item.default)
        elif isinstance(item, ast.Rule):
            index.rules.append((item, k, delta))
            if item.name is not None:
                occ("rule", (item.name.text,), item.name, True, item)
            for atom in _atoms(item.antecedent):
                occ("input", (atom.input.text,), atom.input)
                occ("set", (atom.input.text, atom.set.text), atom.set)
            for c in item.consequents:
                occ("action", (c.action.text,), c.action)
                occ("term", (index.term_owner(c.action.text, c.term.text), c.term.text), c.term)
            k += 1
    return index


def _atoms(a: ast.Antecedent) -> list[ast.Is]:
    if isinstance(a, ast.Is):
        return [a]
    if isinstance(a, ast.Not):
        return _atoms(a.operand)
    return [x for o in a.operands for x in _atoms(o)]  # type: ignore[union-attr]


# ---------------------------------------------------------------------------
# Hover


def _params(mf: ast.MembershipFn) -> list[tuple[str, float]]:
    from kfdqn.dsl.analysis import bind_params

    bound = bind_params(mf) or {}
    return [(name, bound[name]) for name in ast.MEMBERSHIP_PARAMS[mf.kind] if name in bound]


def plot(inp: ast.Input, s: ast.SetDef, width: int = 40) -> str:
    """A one-line plot of a set over its input's universe, with the ends labelled."""
    from kfdqn.dsl.coverage import membership_scalar
    from kfdqn.dsl.printer import format_number

    bars = " ▁▂▃▄▅▆▇█"
    lo, hi = inp.lo.value, inp.hi.value
    try:
        values = [membership_scalar(s.mf, lo + (hi - lo) * i / (width - 1))
                  for i in range(width)]
    except (AssertionError, ZeroDivisionError, ValueError, OverflowError):
        return ""
    line = "".join(bars[min(8, max(0, round(v * 8)))] for v in values)
    return f"{format_number(inp.lo)} {line} {format_number(inp.hi)}"


def hover(doc: Document, index: Index, line: int, column: int) -> tuple[str, ast.Span] | None:
    """Markdown for what is at (line, column), and the span it covers."""
    from kfdqn.dsl.printer import format_expr, format_mf, format_number

    occ = index.at(line, column)
    if occ is not None:
        decl = index.declarations.get((occ.kind, occ.key))
        node = decl.node if decl else None
        if occ.kind == "input" and isinstance(node, ast.Input):
            sets = ", ".join(f"`{s.name.text}`" for s in node.sets)
            return (f"**input** `{node.name.text}` = `{format_expr(node.expr)}` in "
                    f"[{format_number(node.lo)}, {format_number(node.hi)}]\n\nsets: {sets}",
                    occ.span)
        if occ.kind == "set" and isinstance(node, ast.SetDef):
            inp = index.inputs.get(occ.key[0])
            params = ", ".join(f"{n} = {v:g}" for n, v in _params(node.mf))
            text = (f"**set** `{node.name.text}` of input `{occ.key[0]}`: "
                    f"{'learned ' if node.learned else ''}{node.mf.kind} ({params})\n\n"
                    f"`{format_mf(node.mf)}`")
            picture = plot(inp, node) if inp is not None else ""
            if picture:
                text += f"\n\n```text\n{picture}\n```"
            return text, occ.span
        if occ.kind == "action" and isinstance(node, ast.Action):
            terms = index.terms_of(node.name.text)
            default = (node.terms.default.text if node.terms and node.terms.default else
                       index.shared.default.text if index.shared and index.shared.default
                       else None)
            listed = ", ".join(f"`{n}` = {format_number(t.value)}" for n, t in terms.items())
            text = f"**action** `{node.name.text}` = {node.index}\n\nterms: {listed or 'none'}"
            if default:
                text += f"; default `{default}`"
            return text, occ.span
        if occ.kind == "term" and isinstance(node, ast.OutputTerm):
            owner = f"action `{occ.key[0]}`" if occ.key[0] else "the shared output block"
            return (f"**term** `{node.name.text}` = {format_number(node.value)} ({owner})",
                    occ.span)
        if occ.kind == "rule" and isinstance(node, ast.Rule):
            k = next((j for r, j, _ in index.rules if r is node), 0)
            return _rule_text(node, k), occ.span
        if occ.kind == "knowledge" and isinstance(node, ast.Header):
            env = f" for `{node.env.text}`" if node.env else ""
            return f"**knowledge** `{node.name.text}`{env}", occ.span
    # Not on a name: a learned value, or a rule as a whole.
    for rule, k, delta in index.rules:
        span = moved(rule.span, delta)
        if not (span.line <= line <= span.end_line):
            continue
        for c in rule.consequents:
            if c.value is None:
                continue
            v = moved(c.value.span, delta)
            if (v.line, v.column) <= (line, column) <= (v.end_line, v.end_column):
                written = index.terms_of(c.action.text).get(c.term.text)
                text = (f"**learned score** {format_number(c.value)} for `{c.action.text}` "
                        f"in rule {ast.rule_label(rule, k)}")
                if written is not None:
                    text += (f"\n\nthe term `{c.term.text}` is written "
                             f"{format_number(written.value)}")
                return text, v
        if (span.line, span.column) <= (line, column) <= (span.end_line, span.end_column):
            return _rule_text(rule, k), span
    return None


def _rule_text(rule: ast.Rule, k: int) -> str:
    label = ast.rule_label(rule, k)
    weight = f", weight {rule.weight.value:g}" if rule.weight is not None else ""
    return f"**rule** `{label}` (rule {k} of the file, θ column {k}{weight})"


# ---------------------------------------------------------------------------
# Completion


@dataclass(frozen=True)
class Completion:
    label: str
    kind: str
    """keyword, input, set, action, term, hedge, function."""
    detail: str = ""


_AFTER_IS = re.compile(r"([A-Za-z_]\w*)\s+is\s+(not\s+)?((?:(?:very|somewhat)\s+)*)(\w*)$",
                       re.IGNORECASE)
_WORD = re.compile(r"(\w*)$")


def completions(index: Index, line_text: str, column: int) -> list[Completion]:
    """What may come at `column` (1-based) of a line, from the names the last text that
    parsed declares."""
    prefix = line_text[: column - 1]
    stripped = prefix.strip()
    m = _AFTER_IS.search(prefix)
    if m is not None:
        name = m.group(1)
        if name in index.inputs and not re.search(r"\bthen\b", prefix[: m.start()],
                                                  re.IGNORECASE):
            out = [Completion(s.name.text, "set", f"{s.mf.kind} of {name}")
                   for s in index.inputs[name].sets]
            out += [Completion(h, "hedge", "very = x², somewhat = √x") for h in HEDGES]
            if not m.group(2) and not m.group(3):
                out.append(Completion("NOT", "keyword"))
            return out
        if name in index.actions:
            return [Completion(t, "term", f"= {v.value.value:g}")
                    for t, v in index.terms_of(name).items()]
    if re.search(r"=\s*(learned\s+)?\w*$", prefix) and not re.search(
            r"\b(input|action|option)\b", prefix, re.IGNORECASE):
        out = [Completion(k, "function", ", ".join(ast.MEMBERSHIP_PARAMS[k])) for k in KINDS]
        if "learned" not in prefix:
            out.append(Completion("learned", "keyword"))
        return out
    if re.match(r"\s*option\s+or\s*=\s*\w*$", prefix, re.IGNORECASE):
        return [Completion("probsum", "keyword"), Completion("max", "keyword")]
    if re.match(r"\s*input\s+\w+\s*=\s*\w*$", prefix, re.IGNORECASE):
        return [Completion(f, "function") for f in ("obs[", "abs(", "min(", "max(", "mean(")]
    in_rule = re.search(r"\b(if|then|and|or|not)\b|\(", prefix, re.IGNORECASE)
    if in_rule:
        if re.search(r"\bthen\b", prefix, re.IGNORECASE) or re.match(r"\s*then\b", prefix,
                                                                       re.IGNORECASE):
            if re.search(r"\b(then|and)\s+\w*$", prefix, re.IGNORECASE):
                return [Completion(a, "action", f"action {n.index}")
                        for a, n in index.actions.items()]
            if re.search(r"\bis\s+\w+\s+\w*$", prefix, re.IGNORECASE):
                return [Completion(w, "keyword") for w in ("AND", "WITH", "@")]
            return []
        if re.search(r"(\b(if|and|or|not)|\()\s*\w*$", prefix, re.IGNORECASE):
            out = [Completion(n, "input", f"input {i.name.text}") for n, i in index.inputs.items()]
            return out + [Completion("NOT", "keyword")]
        if re.search(r"\bis\s+(not\s+)?((very|somewhat)\s+)*\w+\s+\w*$", prefix, re.IGNORECASE):
            return [Completion(w, "keyword") for w in ("AND", "OR", "THEN")]
        return []
    if not stripped or _WORD.search(prefix).group(1) == stripped:  # type: ignore[union-attr]
        return [Completion(k, "keyword") for k in ITEM_KEYWORDS]
    return []


# ---------------------------------------------------------------------------
# Definition, references, rename


def definition(index: Index, line: int, column: int) -> Occurrence | None:
    occ = index.at(line, column)
    if occ is None:
        return None
    return index.declarations.get((occ.kind, occ.key))


def references(index: Index, line: int, column: int, include_declaration: bool = True
               ) -> list[Occurrence]:
    occ = index.at(line, column)
    if occ is None:
        return []
    return [o for o in index.same(occ) if include_declaration or not o.declaration]


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class RenameError(ValueError):
    """A rename that would break the file; the message says why."""


def rename(index: Index, line: int, column: int, new_name: str) -> list[Occurrence]:
    """Every occurrence to rewrite as `new_name`; raises RenameError for a bad name, a
    name already taken, or a place that is not a name."""
    from kfdqn.dsl.analysis import RESERVED

    occ = index.at(line, column)
    if occ is None:
        raise RenameError("no name here to rename")
    if not _NAME.match(new_name):
        raise RenameError(f"'{new_name}' is not a name (a letter or _, then letters, "
                          "digits, _)")
    if new_name.lower() in RESERVED:
        raise RenameError(f"'{new_name}' is a keyword")
    taken = {
        "input": lambda: new_name in index.inputs,
        "set": lambda: any(s.name.text == new_name for s in index.inputs[occ.key[0]].sets)
        if occ.key[0] in index.inputs else False,
        "action": lambda: new_name in index.actions,
        "term": lambda: _term_taken(index, occ.key[0], new_name),
        "rule": lambda: any(r.name is not None and r.name.text == new_name
                            for r, _, _ in index.rules),
        "knowledge": lambda: False,
    }[occ.kind]()
    if taken and new_name != occ.key[-1]:
        raise RenameError(f"'{new_name}' is already declared there")
    return index.same(occ)


def _term_taken(index: Index, owner: str, name: str) -> bool:
    if owner == SHARED:
        return (index.shared is not None and any(t.name.text == name for t in index.shared.terms)
                or any(a.terms is not None and any(t.name.text == name for t in a.terms.terms)
                       for a in index.actions.values()))
    return name in index.terms_of(owner)


# ---------------------------------------------------------------------------
# Outline


@dataclass
class Symbol:
    name: str
    kind: str
    """module, class (input), field (set), function (action), struct (output block),
    constant (term), method (rule), property (option)."""
    detail: str
    span: ast.Span
    selection: ast.Span
    children: list[Symbol] = field(default_factory=list)


def symbols(index: Index) -> list[Symbol]:
    from kfdqn.dsl.printer import format_expr, format_mf, format_number

    out: list[Symbol] = []
    k = 0
    for item, d in index.items:
        span = moved(item.span, d)
        if isinstance(item, ast.Header):
            out.append(Symbol(item.name.text, "module", item.env.text if item.env else "",
                              span, moved(item.name.span, d)))
        elif isinstance(item, ast.Option):
            out.append(Symbol(f"option {item.name.text}", "property", item.value.text, span,
                              moved(item.name.span, d)))
        elif isinstance(item, ast.Input):
            sym = Symbol(item.name.text, "class", format_expr(item.expr), span,
                         moved(item.name.span, d))
            sym.children = [Symbol(s.name.text, "field", format_mf(s.mf), moved(s.span, d),
                                   moved(s.name.span, d)) for s in item.sets]
            out.append(sym)
        elif isinstance(item, ast.Action):
            sym = Symbol(item.name.text, "function", f"= {item.index}", span,
                         moved(item.name.span, d))
            if item.terms is not None:
                sym.children = [Symbol(t.name.text, "constant", format_number(t.value),
                                       moved(t.span, d), moved(t.name.span, d))
                                for t in item.terms.terms]
            out.append(sym)
        elif isinstance(item, ast.OutputBlock):
            sym = Symbol("output", "struct", "shared terms", span, span)
            sym.children = [Symbol(t.name.text, "constant", format_number(t.value),
                                   moved(t.span, d), moved(t.name.span, d)) for t in item.terms]
            out.append(sym)
        elif isinstance(item, ast.Rule):
            selection = moved(item.name.span, d) if item.name else span
            out.append(Symbol(ast.rule_label(item, k), "method", f"rule {k}", span, selection))
            k += 1
    return out


# ---------------------------------------------------------------------------
# Formatting


def formatted(doc: Document) -> str | None:
    """The text `kfdqn fmt` would write, or None when it does not parse."""
    from kfdqn.dsl.formatting import format_text
    from kfdqn.dsl.source import strip_bom

    new, _ = format_text(doc.text, doc.filename)
    if new is None:
        return None
    return new if new != strip_bom(doc.text) else doc.text
