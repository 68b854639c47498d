"""IEC 61131-7 Fuzzy Control Language (`.fcl`): read into a `System`, write one out.

The exact subset: singleton outputs (`TERM large := 1.0;`) defuzzified by
`METHOD : COGS` (the centre of gravity of singletons, a weighted average), `AND : PROD`
with `OR : ASUM` (or `MAX`), and input terms that are triangles, trapezoids or
shoulders as IEC point lists (`(0, 0) (1, 1) (2, 0)`; IEC extends the first and last
degree outwards, which is exactly kfdqn's shoulder), or FuzzyLite's and jFuzzyLogic's
named terms (`Gaussian 0 1`, `gauss 0 1`, `Sigmoid 0 4`, `sigm 4 0`, `Triangle`,
`trian`, `Trapezoid`, `trape`). Rules may use NOT, parentheses and FuzzyLite's hedges
`very` and `somewhat`.

Accumulation: kfdqn adds the activations two rules give one singleton. IEC's `NSUM`
normalises the sum by one constant for the whole output, which cancels in COGS, so it
is exact; `MAX` or `BSUM` are exact only while no two rules give the same term, and
are refused otherwise. (FuzzyLite reads NSUM point by point, so FuzzyLite and IEC
disagree on files that need it; kfdqn writes `ACCU : NSUM;` only then.)

Bindings, the env and action indices travel in `(* kfdqn: ... *)` comments.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from kfdqn.dsl import ast
from kfdqn.dsl.printer import format_expr
from kfdqn.interop import model
from kfdqn.interop.fll import parse_binding
from kfdqn.interop.model import (
    FuzzySet,
    InputVar,
    OutputTerm,
    OutputVar,
    System,
    SystemRule,
    Where,
    refuse,
    spell,
)
from kfdqn.interop.rules import RuleParser, Token, format_condition

_NAMED = {"triangle": ("triangle", 3, False), "trian": ("triangle", 3, False),
          "trapezoid": ("trapezoid", 4, False), "trape": ("trapezoid", 4, False),
          "gaussian": ("gaussian", 2, False), "gauss": ("gaussian", 2, False),
          "sigmoid": ("sigmoid", 2, False), "sigm": ("sigmoid", 2, True)}
"""Named terms: kind, parameter count, and whether the order is (slope, centre)."""

_LEX = re.compile(r"""
    (?P<comment>\(\*.*?\*\)|//[^\n]*)
  | (?P<ws>\s+)
  | (?P<assign>:=)
  | (?P<range>\.\.)
  | (?P<number>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?(?![A-Za-z_]))
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<punct>[:;(),|])
  | (?P<other>\S)
""", re.VERBOSE | re.DOTALL)


@dataclass
class _Tok:
    kind: str
    text: str
    line: int
    column: int

    @property
    def upper(self) -> str:
        return self.text.upper() if self.kind == "name" else self.text


def _lex(text: str) -> tuple[list[_Tok], list[_Tok]]:
    """Tokens, and the `(* kfdqn: ... *)` comments (by position)."""
    tokens, meta = [], []
    line, line_start = 1, 0
    for m in _LEX.finditer(text):
        kind = m.lastgroup or "other"
        tok = _Tok(kind, m.group(), line, m.start() - line_start + 1)
        if kind == "comment":
            body = (tok.text[2:-2] if tok.text.startswith("(*") else tok.text[2:]).strip()
            if body.startswith("kfdqn:"):
                meta.append(_Tok("meta", body[len("kfdqn:"):].strip(), line, tok.column))
        elif kind != "ws":
            tokens.append(tok)
        newlines = m.group().count("\n")
        if newlines:
            line += newlines
            line_start = m.start() + m.group().rfind("\n") + 1
    return tokens, meta


class _Parser:
    def __init__(self, text: str, file: str) -> None:
        self.file = file
        self.tokens, self.meta = _lex(text)
        self.pos = 0
        self.notes: list[str] = []

    def where(self, tok: _Tok | None = None) -> Where:
        tok = tok or (self.tokens[self.pos] if self.pos < len(self.tokens) else None)
        return Where(self.file, tok.line, tok.column) if tok else Where(self.file)

    def peek(self) -> _Tok | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def next(self, what: str) -> _Tok:
        tok = self.peek()
        if tok is None:
            raise refuse(Where(self.file, self.tokens[-1].line if self.tokens else 1),
                         f"the file ends where {what} should come")
        self.pos += 1
        return tok

    def expect(self, text: str) -> _Tok:
        tok = self.next(f"'{text}'")
        if tok.upper != text:
            raise refuse(self.where(tok), f"expected '{text}', found '{tok.text}'")
        return tok

    def name(self, what: str) -> _Tok:
        tok = self.next(what)
        if tok.kind != "name":
            raise refuse(self.where(tok), f"expected {what}, found '{tok.text}'")
        return tok

    def num(self, what: str) -> tuple[float, str]:
        tok = self.next(what)
        if tok.kind == "name" and tok.upper in ("NAN", "INF"):
            return (math.nan if tok.upper == "NAN" else math.inf), tok.text
        if tok.kind != "number":
            raise refuse(self.where(tok), f"expected {what}, found '{tok.text}'")
        return float(tok.text), tok.text

    def meta_on(self, line: int) -> str | None:
        return next((m.text for m in self.meta if m.line == line), None)

    def until(self, end: str) -> list[_Tok]:
        """Tokens up to the next `end` (consumed)."""
        out = []
        while (tok := self.next(f"'{end}'")).text != end:
            out.append(tok)
        return out

    # -- the file --------------------------------------------------------------

    def read(self) -> System:
        head = self.expect("FUNCTION_BLOCK")
        name_tok = self.name("the function block's name")
        env = None
        meta = self.meta_on(name_tok.line)
        if meta and meta.startswith("for "):
            env = meta[4:].strip()
        declared_in: list[tuple[_Tok, str | None]] = []
        declared_out: list[tuple[_Tok, str | None]] = []
        fuzzify: dict[str, InputVar] = {}
        defuzzify: dict[str, tuple[OutputVar, dict[str, tuple[str, Where]]]] = {}
        blocks: list[dict[str, tuple[str, Where]]] = []
        rule_tokens: list[tuple[_Tok, list[_Tok]]] = []
        while True:
            tok = self.next("END_FUNCTION_BLOCK")
            word = tok.upper
            if word == "END_FUNCTION_BLOCK":
                break
            if word in ("VAR_INPUT", "VAR_OUTPUT"):
                target = declared_in if word == "VAR_INPUT" else declared_out
                while (t := self.next("END_VAR")).upper != "END_VAR":
                    if t.kind != "name":
                        raise refuse(self.where(t), f"expected a variable, found '{t.text}'")
                    self.expect(":")
                    kind = self.name("a type")
                    if kind.upper != "REAL":
                        raise refuse(self.where(kind), f"variable '{t.text}' is {kind.text}; "
                                     "kfdqn's inputs and outputs are REAL")
                    self.expect(";")
                    target.append((t, self.meta_on(t.line)))
            elif word == "FUZZIFY":
                var = self.name("an input")
                fuzzify[var.text] = self._fuzzify(var)
            elif word == "DEFUZZIFY":
                var = self.name("an output")
                defuzzify[var.text] = self._defuzzify(var)
            elif word == "RULEBLOCK":
                self.name("the rule block's name")
                block: dict[str, tuple[str, Where]] = {}
                blocks.append(block)
                while (t := self.next("END_RULEBLOCK")).upper != "END_RULEBLOCK":
                    if t.upper == "RULE":
                        label = self.next("the rule's name")
                        self.expect(":")
                        rule_tokens.append((label, self.until(";")))
                    elif t.upper in ("AND", "OR", "ACT", "ACCU"):
                        self.expect(":")
                        value = self.until(";")
                        block[t.upper] = (" ".join(v.text for v in value).upper(), self.where(t))
                    else:
                        raise refuse(self.where(t), f"'{t.text}' in a rule block: expected "
                                     "AND, OR, ACT, ACCU or RULE")
            else:
                raise refuse(self.where(tok), f"unexpected '{tok.text}'")
        return self._finish(head, name_tok, env, declared_in, declared_out, fuzzify, defuzzify,
                            blocks, rule_tokens)

    def _fuzzify(self, var: _Tok) -> InputVar:
        where = self.where(var)
        terms: list[tuple[_Tok, list[_Tok]]] = []
        bounds: tuple[tuple[float, str], tuple[float, str]] | None = None
        while (t := self.next("END_FUZZIFY")).upper != "END_FUZZIFY":
            if t.upper == "TERM":
                name = self.name("a term's name")
                self.expect(":=")
                terms.append((name, self.until(";")))
            elif t.upper == "RANGE":
                self.expect(":=")
                self.expect("(")
                lo = self.num("the range's lower end")
                self.expect("..")
                hi = self.num("the range's upper end")
                self.expect(")")
                self.expect(";")
                bounds = (lo, hi)
            else:
                raise refuse(self.where(t), f"'{t.text}' in FUZZIFY: expected TERM or RANGE")
        raw_sets = [(n, self._shape(n, body)) for n, body in terms]
        named = {n.text for n, body in terms if body and body[0].kind == "name"}
        if bounds is None:
            # IEC has no RANGE: the universe is the hull of the terms' points.
            points = [v for _, (kind, vals) in raw_sets for v in _extent(kind, vals)]
            finite = [v for v in points if math.isfinite(v)]
            if not finite or min(finite) == max(finite):
                raise refuse(where, f"input '{var.text}' has no RANGE and its terms do not "
                             "span one", "add RANGE := (LO .. HI);")
            lo_v, hi_v = min(finite), max(finite)
            bounds = ((lo_v, repr(lo_v)), (hi_v, repr(hi_v)))
            self.notes.append(f"{where}: input '{var.text}' has no RANGE; its universe is "
                              f"taken as [{lo_v:g}, {hi_v:g}], where its terms lie")
        (lo, lo_t), (hi, hi_t) = bounds
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise refuse(where, f"input '{var.text}' has the range ({lo_t} .. {hi_t}); kfdqn "
                         "needs a finite range, lower < upper")
        name = model.kfr_name(var.text, where, self.notes, "input")
        inp = InputVar(name, model.number(lo, lo_t), model.number(hi, hi_t), [], where)
        for tok, (kind, vals) in raw_sets:
            w = self.where(tok)
            values = [v for v, _ in vals]
            if kind in ("triangle", "trapezoid"):
                if any(b < a for a, b in zip(values, values[1:], strict=False)):
                    raise refuse(w, f"{kind} '{tok.text}' has its points out of order")
                if tok.text in named:
                    # FuzzyLite's named terms read a = b as a vertical edge; an IEC
                    # point list extends its end degree outwards, a shoulder as in kfdqn.
                    model.check_edges(w, kind, values, lo, hi, tok.text, self.notes)
                params = model.shoulder_params(w, kind, vals, tok.text)
                model.check_kind(w, kind, [p.value for p in params], tok.text)
            else:
                model.check_kind(w, kind, values, tok.text)
                params = tuple(model.number(v, t) for v, t in vals)
            inp.sets.append(FuzzySet(model.kfr_name(tok.text, w, self.notes, "set"), kind,
                                     params, w))
        return inp

    def _shape(self, name: _Tok, body: list[_Tok]) -> tuple[str, list[tuple[float, str]]]:
        """(kind, kfdqn-ordered values) of an input term's definition."""
        where = self.where(name)
        if body and body[0].kind == "name":
            word = body[0].text.lower()
            if word not in _NAMED:
                raise refuse(self.where(body[0]), f"the term kind '{body[0].text}' (set "
                             f"'{name.text}') has no kfdqn equivalent",
                             "kfdqn has triangles, trapezoids, gaussians and sigmoids")
            kind, count, swapped = _NAMED[word]
            vals = [_value(t, self.where(t)) for t in body[1:]]
            if len(vals) == count + 1 and kind != "sigmoid":
                if vals[-1][0] != 1.0:
                    raise refuse(where, f"set '{name.text}' has height {vals[-1][1]}; kfdqn's "
                                 "sets reach 1")
                vals = vals[:-1]
            if len(vals) != count:
                raise refuse(where, f"{body[0].text} '{name.text}' needs {count} parameters")
            return kind, (vals[::-1] if swapped else vals)
        points = _points(body, self.where, where)
        return _points_shape(points, name.text, where)

    def _defuzzify(self, var: _Tok) -> tuple[OutputVar, dict[str, tuple[str, Where]]]:
        where = self.where(var)
        name = model.kfr_name(var.text, where, self.notes, "output")
        out = OutputVar(name, [], where)
        props: dict[str, tuple[str, Where]] = {}
        while (t := self.next("END_DEFUZZIFY")).upper != "END_DEFUZZIFY":
            w = self.where(t)
            if t.upper == "TERM":
                term = self.name("a term's name")
                self.expect(":=")
                body = self.until(";")
                if body and body[0].kind == "name" and body[0].text.lower() == "constant":
                    body = body[1:]
                if len(body) != 1 or body[0].kind != "number":
                    raise refuse(self.where(term), f"the output term '{term.text}' is not a "
                                 "singleton: kfdqn's actions score with constants "
                                 "(zero-order Takagi-Sugeno)")
                value = _value(body[0], self.where(body[0]))
                out.terms.append(OutputTerm(model.kfr_name(term.text, w, self.notes, "term"),
                                            model.number(*value), self.where(term)))
            elif t.upper in ("METHOD", "ACCU"):
                self.expect(":")
                props[t.upper] = (" ".join(v.text for v in self.until(";")).upper(), w)
            elif t.upper in ("DEFAULT", "RANGE", "LOCK"):
                self.expect(":=") if t.upper != "LOCK" else self.expect(":")
                props[t.upper] = (" ".join(v.text for v in self.until(";")).upper(), w)
            else:
                raise refuse(w, f"'{t.text}' in DEFUZZIFY: expected TERM, METHOD, ACCU, "
                             "DEFAULT or RANGE")
        method, w = props.get("METHOD", ("", where))
        if method not in ("COGS", "WEIGHTEDAVERAGE"):
            raise refuse(w, f"output '{var.text}' defuzzifies with '{method or 'nothing'}': "
                         "kfdqn computes the centre of gravity of singletons",
                         "METHOD : COGS;")
        default, w = props.get("DEFAULT", ("NAN", where))
        if "|" in default or "NC" in default.split():
            raise refuse(w, f"output '{var.text}' keeps its previous value (NC); kfdqn's "
                         "scores have no memory")
        if default not in ("NAN", "0", "0.0") and _try_float(default) != 0.0:
            raise refuse(w, f"output '{var.text}' answers {default} where no rule fires; kfdqn "
                         "scores 0 there", "DEFAULT := 0;")
        if not out.terms:
            raise refuse(where, f"output '{var.text}' has no terms")
        return out, props

    def _finish(self, head, name_tok, env, declared_in, declared_out, fuzzify, defuzzify,
                blocks, rule_tokens) -> System:
        inputs: list[InputVar] = []
        for tok, meta in declared_in:
            if tok.text not in fuzzify:
                raise refuse(self.where(tok), f"input '{tok.text}' has no FUZZIFY block")
            inp = fuzzify[tok.text]
            if meta:
                inp.binding = parse_binding(meta, str(self.where(tok)))
            inputs.append(inp)
        outputs: list[OutputVar] = []
        not_summed: dict[str, tuple[Where, str]] = {}
        accu_block = next((b["ACCU"] for b in blocks if "ACCU" in b), None)
        for tok, meta in declared_out:
            if tok.text not in defuzzify:
                raise refuse(self.where(tok), f"output '{tok.text}' has no DEFUZZIFY block")
            out, props = defuzzify[tok.text]
            if meta and (m := re.fullmatch(r"action\s+(\d+)", meta)):
                out.index = int(m.group(1))
            accu = props.get("ACCU") or accu_block
            if accu is not None and accu[0] not in ("", "NONE", "NSUM", "UNBOUNDEDSUM"):
                not_summed[out.name] = (accu[1], accu[0])
            outputs.append(out)
        in_map = {t.text: (fuzzify[t.text].name,
                           {_src: s.name for _src, s in zip(self._src_sets(t.text),
                                                            fuzzify[t.text].sets, strict=True)})
                  for t, _ in declared_in}
        out_map = {t.text: (defuzzify[t.text][0].name,
                            {_src: term.name for _src, term in zip(
                                self._src_terms(t.text), defuzzify[t.text][0].terms, strict=True)})
                   for t, _ in declared_out}
        and_op = next((b["AND"] for b in blocks if "AND" in b), ("PROD", Where(self.file)))
        or_op = next((b["OR"] for b in blocks if "OR" in b), None)
        if or_op is None:  # IEC pairs: AND PROD goes with OR ASUM, MIN with MAX
            or_op = ({"PROD": "ASUM", "MIN": "MAX"}.get(and_op[0], and_op[0]), and_op[1])
        disjunction = {"ASUM": "probsum", "MAX": "max", "ALGEBRAICSUM": "probsum",
                       "MAXIMUM": "max"}.get(or_op[0])
        rules = []
        for label, body in rule_tokens:
            tokens = [Token(t.text, t.column, {"name": "name", "number": "number"}.get(
                t.kind, t.text if t.text in "()" else "other"), t.line) for t in body]
            parser = RuleParser(tokens, self.file, label.line, in_map, out_map, "fcl")
            antecedent, conclusions, weight = parser.rule()
            if model.uses(antecedent, ast.And) and and_op[0] not in ("PROD", "ALGEBRAICPRODUCT"):
                raise refuse(and_op[1], f"AND : {and_op[0]}: kfdqn's AND is the product",
                             "AND : PROD;")
            if model.uses(antecedent, ast.Or) and disjunction is None:
                raise refuse(or_op[1], f"OR : {or_op[0]}: kfdqn's OR is the probabilistic sum "
                             "or the maximum", "OR : ASUM;")
            name = (model.kfr_name(label.text, self.where(label), self.notes, "rule")
                    if label.kind == "name" else None)
            rules.append(SystemRule(antecedent, conclusions, self.where(label), name,
                                    model.number(*weight) if weight else None))
        system = System(model.kfr_name(name_tok.text, self.where(name_tok), self.notes,
                                       "function block"),
                        inputs, outputs, rules, Where(self.file, head.line, head.column),
                        disjunction or "probsum", env=env, notes=self.notes)  # type: ignore
        model.check_rules(system, not_summed)
        return system

    # Source names of an input's sets / an output's terms, in order (for the rule
    # parser, which reads the source's spelling).
    def _src_sets(self, var: str) -> list[str]:
        return self._src_names("FUZZIFY", var)

    def _src_terms(self, var: str) -> list[str]:
        return self._src_names("DEFUZZIFY", var)

    def _src_names(self, block: str, var: str) -> list[str]:
        names, inside = [], False
        toks = self.tokens
        for i, t in enumerate(toks):
            if t.upper == block and i + 1 < len(toks) and toks[i + 1].text == var:
                inside = True
            elif inside and t.upper == f"END_{block}":
                break
            elif inside and t.upper == "TERM" and i + 1 < len(toks):
                names.append(toks[i + 1].text)
        return names


def _try_float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _value(tok: _Tok, where: Where) -> tuple[float, str]:
    if tok.kind == "name" and tok.upper in ("INF", "NAN"):
        return (math.inf if tok.upper == "INF" else math.nan), tok.text
    if tok.kind != "number":
        raise refuse(where, f"expected a number, found '{tok.text}'")
    return float(tok.text), tok.text


def _points(body: list[_Tok], where_of, where: Where) -> list[tuple[tuple[float, str], float]]:
    points = []
    i = 0
    while i < len(body):
        if body[i].text != "(" or i + 4 >= len(body) or body[i + 2].text != ",":
            raise refuse(where_of(body[i]) if i < len(body) else where,
                         "expected a point list '(x, degree) (x, degree) ...', a number, or "
                         "a named term")
        x = _value(body[i + 1], where_of(body[i + 1]))
        y = _value(body[i + 3], where_of(body[i + 3]))
        if body[i + 4].text != ")":
            raise refuse(where_of(body[i + 4]), "expected ')' after a point")
        points.append((x, y[0]))
        i += 5
    return points


def _points_shape(points, name: str, where: Where) -> tuple[str, list[tuple[float, str]]]:
    """An IEC point list as a kfdqn triangle or trapezoid (shoulders included)."""
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    shapes = {(0, 1, 0): "triangle", (1, 0): "left", (0, 1): "right", (1,): "one",
              (0, 1, 1, 0): "trapezoid", (1, 1, 0): "left4", (0, 1, 1): "right4"}
    shape = shapes.get(tuple(ys))  # type: ignore[arg-type]
    if shape is None:
        raise refuse(where, f"the point list of '{name}' is not a triangle, trapezoid or "
                     "shoulder (degrees 0-1-0, 0-1-1-0, 1-0, 0-1, 1-1-0, 0-1-1)")
    layout = {"triangle": ("triangle", (0, 1, 2)), "left": ("triangle", (0, 0, 1)),
              "right": ("triangle", (0, 1, 1)), "one": ("triangle", (0, 0, 0)),
              "trapezoid": ("trapezoid", (0, 1, 2, 3)), "left4": ("trapezoid", (0, 0, 1, 2)),
              "right4": ("trapezoid", (0, 1, 2, 2))}
    kind, picks = layout[shape]
    return kind, [xs[i] for i in picks]


def _extent(kind: str, vals: list[tuple[float, str]]) -> list[float]:
    v = [a for a, _ in vals]
    if kind == "gaussian":
        return [v[0] - 3 * abs(v[1]), v[0] + 3 * abs(v[1])]
    if kind == "sigmoid":
        return [v[0] - 4 / abs(v[1] or 1), v[0] + 4 / abs(v[1] or 1)]
    return v


def read(text: str, file: str) -> System:
    return _Parser(text, file).read()


# ---------------------------------------------------------------------------
# Writing


def _term(s: FuzzySet) -> str:
    p = [spell(n) for n in s.params]
    v = [n.value for n in s.params]
    if s.kind == "gaussian":
        return f"Gaussian {p[0]} {p[1]}"
    if s.kind == "sigmoid":
        return f"Sigmoid {p[0]} {p[1]}"
    if s.kind == "triangle":
        v, p = [v[0], v[1], v[1], v[2]], [p[0], p[1], p[1], p[2]]
    # IEC points: a zero-width side is left out, and IEC extends the end degree.
    pts = []
    if v[0] != v[1]:
        pts.append(f"({p[0]}, 0)")
    pts.append(f"({p[1]}, 1)")
    if v[2] != v[1]:
        pts.append(f"({p[2]}, 1)")
    if v[3] != v[2]:
        pts.append(f"({p[3]}, 0)")
    return " ".join(pts)


def write(system: System) -> str:
    file = system.where.file
    head = f"FUNCTION_BLOCK {system.name}"
    if system.env:
        head += f"  (* kfdqn: for {system.env} *)"
    lines = [head, "", "VAR_INPUT"]
    for inp in system.inputs:
        line = f"    {inp.name} : REAL;"
        if inp.binding is not None:
            line += f"  (* kfdqn: {format_expr(inp.binding)} *)"
        lines.append(line)
    lines += ["END_VAR", "", "VAR_OUTPUT"]
    for out in system.outputs:
        line = f"    {out.name} : REAL;"
        if out.index is not None:
            line += f"  (* kfdqn: action {out.index} *)"
        lines.append(line)
    lines += ["END_VAR", ""]
    for inp in system.inputs:
        lines += [f"FUZZIFY {inp.name}", f"    RANGE := ({spell(inp.lo)} .. {spell(inp.hi)});"]
        lines += [f"    TERM {s.name} := {_term(s)};" for s in inp.sets]
        lines += ["END_FUZZIFY", ""]
    for out in system.outputs:
        lines.append(f"DEFUZZIFY {out.name}")
        lines += [f"    TERM {t.name} := {spell(t.value)};" for t in out.terms]
        # Where no rule fires kfdqn scores 0 (zeta = 0 / (0 + eps)).
        lines += ["    METHOD : COGS;", "    DEFAULT := 0;", "END_DEFUZZIFY", ""]
    lines += ["RULEBLOCK rules", "    AND : PROD;",
              "    OR : " + ("MAX;" if system.disjunction == "max" else "ASUM;")]
    given = [(c.output, c.term) for r in system.rules for c in r.conclusions]
    if len(given) != len(set(given)):
        lines.append("    ACCU : NSUM;")
    for k, rule in enumerate(system.rules, start=1):
        text = "IF " + format_condition(rule.antecedent, file, "fcl", upper=True)
        text += " THEN " + " AND ".join(f"{c.output} IS {c.term}" for c in rule.conclusions)
        if rule.weight is not None:
            text += f" WITH {spell(rule.weight)}"
        lines.append(f"    RULE {rule.name or k} : {text};")
    lines += ["END_RULEBLOCK", "", "END_FUNCTION_BLOCK"]
    return "\n".join(lines) + "\n"
