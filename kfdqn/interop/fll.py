"""FuzzyLite Language (`.fll`): read into a `System`, write one out.

The reader is a line reader of its own (FuzzyLite's importer gives no line numbers,
and nothing in a model file is ever run). It takes the Takagi–Sugeno subset kfdqn
computes exactly and refuses the rest at its line: Mamdani defuzzifiers, other norms,
terms other than Triangle/Trapezoid/Gaussian/Sigmoid (inputs) and Constant (outputs),
heights other than 1, locked previous values.

What `.kfr` says beyond the model travels in places FuzzyLite keeps but ignores:

* `description: kfdqn: obs[0]` (an input's binding, and `; learned a b` for learned
  sets), `description: kfdqn: action 2` (an output's action index) and
  `description: kfdqn: for CartPole-v0` (the env) survive FuzzyLite re-saving a file;
* comments: the `.kfr` comments, `#kfdqn: option ...`, `#kfdqn: rule NAME`, and the
  action and output declarations as `#kfdqn> ` lines (they say which term is each
  action's default). The reader uses the declarations only when they mean exactly the
  model's output terms, so an edited model is never overridden by stale comments.

A shoulder (kfdqn's zero-width side) is written with FuzzyLite's infinite end
(`Triangle -inf 0 1`), which FuzzyLite evaluates as the same function everywhere.
"""

from __future__ import annotations

import math
import re

from kfdqn.dsl import ast
from kfdqn.dsl.parser import parse_syntax
from kfdqn.dsl.printer import dumps, format_expr
from kfdqn.interop import model
from kfdqn.interop.model import (
    ConversionError,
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
from kfdqn.interop.rules import FOREIGN_HEDGES, RuleParser, format_condition, tokenize

META = "#kfdqn:"
DECL = "#kfdqn>"

_TERMS_IN = {"Triangle": ("triangle", 3), "Trapezoid": ("trapezoid", 4),
             "Gaussian": ("gaussian", 2), "Sigmoid": ("sigmoid", 2)}
_TERMS_OUT = {v[0]: k for k, v in _TERMS_IN.items()}


# ---------------------------------------------------------------------------
# Lines


class _Line:
    def __init__(self, number: int, raw: str) -> None:
        self.number = number
        cut = raw.find("#")
        self.content = (raw if cut < 0 else raw[:cut]).rstrip()
        self.comment = None if cut < 0 else raw[cut:].rstrip()
        self.indent = len(raw) - len(raw.lstrip())
        key, sep, value = self.content.strip().partition(":")
        self.key = key.strip() if sep else ""
        self.value = value.strip()
        self.value_column = (raw.find(":") + 2 + (len(value) - len(value.lstrip()))) if sep else 1

    @property
    def blank(self) -> bool:
        return not self.content.strip()


def _float(text: str, where: Where, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise refuse(where, f"{what}: '{text}' is not a number") from None


# ---------------------------------------------------------------------------
# Reading


class _Reader:
    def __init__(self, text: str, file: str) -> None:
        self.file = file
        self.lines = [_Line(i + 1, raw) for i, raw in enumerate(text.splitlines())]
        self.notes: list[str] = []
        self.name = "knowledge"
        self.name_where = Where(file, 1, 1)
        self.env: str | None = None
        self.has_header = True
        self.header_comments: tuple[str, ...] = ()
        self.header_trailing: str | None = None
        self.options: list[ast.Option] = []
        self.inputs: list[tuple[InputVar, dict[str, str]]] = []
        self.input_names: dict[str, tuple[str, dict[str, str]]] = {}
        self.outputs: list[OutputVar] = []
        self.output_names: dict[str, tuple[str, dict[str, str]]] = {}
        self.output_props: dict[str, dict[str, tuple[str, Where]]] = {}
        self.blocks: list[dict[str, tuple[str, Where]]] = []
        self.rule_lines: list[tuple[_Line, tuple[str, ...], str | None, str | None]] = []
        self.decl_lines: list[str] = []
        self.decl_where: Where | None = None
        self.trailing: list[str] = []
        # Reader state per variable, by id (InputVar and OutputVar stay plain values).
        self._ranged: set[int] = set()
        self._learned: dict[int, set[str]] = {}
        self._sets: dict[int, dict[str, str]] = {}
        self._source_name: dict[int, str] = {}

    def where(self, line: _Line, column: int = 1) -> Where:
        return Where(self.file, line.number, column)

    def read(self) -> System:
        section: str | None = None
        current: object = None
        pending: list[tuple[int, str]] = []  # (indent, comment)
        rule_meta: str | None = None

        def take() -> tuple[str, ...]:
            picked = tuple(c for _, c in pending)
            pending.clear()
            return picked

        for line in self.lines:
            if line.blank and line.comment is None:
                continue
            if line.blank:
                assert line.comment is not None
                comment = line.comment
                if comment.startswith(DECL):
                    self.decl_where = self.decl_where or self.where(line)
                    self.decl_lines.append(comment[len(DECL) + 1:] if len(comment) > len(DECL)
                                           else "")
                    continue
                if comment.startswith(META):
                    body = comment[len(META):].strip()
                    if body.startswith("option"):
                        self._option(body, line, take())
                    elif body.startswith("rule"):
                        rule_meta = body
                    continue
                pending.append((line.indent, comment))
                continue

            key = line.key
            if key in ("Engine", "InputVariable", "OutputVariable", "RuleBlock"):
                # Indented comments after a block's last line close that block.
                if isinstance(current, InputVar):
                    current.end_comments = tuple(c for i, c in pending if i > 0)
                    pending[:] = [(i, c) for i, c in pending if i == 0]
                section = key
                if key == "Engine":
                    self.name_where = self.where(line, line.value_column)
                    self.name = line.value
                    self.header_comments = take()
                    self.header_trailing = line.comment
                    current = None
                elif key == "InputVariable":
                    current = self._new_input(line, take())
                elif key == "OutputVariable":
                    take()
                    current = self._new_output(line)
                else:
                    # Comments before the rule block (none in kfdqn's own files) go
                    # with the first rule.
                    current = {}
                    self.blocks.append(current)  # type: ignore[arg-type]
                continue
            if section is None:
                raise refuse(self.where(line),
                             f"expected 'Engine:', found '{line.content.strip()}'")
            if not key:
                raise refuse(self.where(line), f"expected 'key: value', found "
                             f"'{line.content.strip()}'")
            if section == "Engine":
                self._engine_key(line)
            elif section == "InputVariable":
                assert isinstance(current, InputVar)
                self._input_key(current, line, take())
            elif section == "OutputVariable":
                assert isinstance(current, OutputVar)
                self._output_key(current, line)
            else:
                assert isinstance(current, dict)
                if key == "rule":
                    self.rule_lines.append((line, take(), line.comment, rule_meta))
                    rule_meta = None
                else:
                    take()
                    current[key] = (line.value, self.where(line, line.value_column))
        self.trailing = [c for _, c in pending]
        if isinstance(current, InputVar) and not self.rule_lines:
            current.end_comments = tuple(self.trailing)
            self.trailing = []
        return self._finish()

    # -- parts ---------------------------------------------------------------

    def _option(self, body: str, line: _Line, comments: tuple[str, ...]) -> None:
        m = re.match(r"option\s+([A-Za-z_]\w*)\s*=\s*([A-Za-z_]\w*)\s*(#.*)?$", body)
        if m is None:
            self.notes.append(f"{self.where(line)}: unreadable kfdqn option comment ignored")
            return
        self.options.append(ast.Option(ast.Name(m.group(1)), ast.Name(m.group(2)), comments,
                                       m.group(3)))

    def _engine_key(self, line: _Line) -> None:
        if line.key == "description":
            m = re.match(r"kfdqn:\s*(?:for\s+(\S+)|(no header))\s*$", line.value)
            if m:
                self.env = m.group(1)
                self.has_header = m.group(2) is None
            elif line.value:
                self.header_comments += (f"# {line.value}",)
            return
        raise refuse(self.where(line), f"'{line.key}' is not a key of Engine")

    def _new_input(self, line: _Line, comments: tuple[str, ...]) -> InputVar:
        where = self.where(line, line.value_column)
        name = model.kfr_name(line.value, where, self.notes, "input")
        inp = InputVar(name, model.number(math.nan), model.number(math.nan), [], where,
                       comments=comments, trailing=line.comment)
        sets: dict[str, str] = {}
        self._learned[id(inp)] = set()
        self._sets[id(inp)] = sets
        self.inputs.append((inp, sets))
        self.input_names[line.value] = (name, sets)
        return inp

    def _input_key(self, inp: InputVar, line: _Line, comments: tuple[str, ...]) -> None:
        where = self.where(line, line.value_column)
        key, value = line.key, line.value
        if key == "description":
            m = re.match(r"kfdqn:\s*([^;]+?)\s*(?:;\s*learned\s+(.*))?$", value)
            if m:
                inp.binding = _binding(m.group(1), where)
                self._learned[id(inp)] = set((m.group(2) or "").split())
            elif value:
                inp.comments += (f"# {value}",)
        elif key == "enabled":
            if value != "true":
                raise refuse(where, f"input '{inp.name}' is disabled (enabled: {value}); "
                             "kfdqn has no disabled inputs")
        elif key == "range":
            parts = value.split()
            if len(parts) != 2:
                raise refuse(where, f"range of input '{inp.name}' needs two numbers")
            lo, hi = (_float(p, where, "range") for p in parts)
            if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
                raise refuse(where, f"input '{inp.name}' has the range [{parts[0]}, {parts[1]}]; "
                             "kfdqn needs a finite range with lower < upper")
            inp.lo, inp.hi = model.number(lo, parts[0]), model.number(hi, parts[1])
            self._ranged.add(id(inp))
        elif key == "lock-range":
            if value == "true":
                self.notes.append(f"{where}: input '{inp.name}' clips its value to its range in "
                                  "FuzzyLite (lock-range: true); kfdqn does not: the two agree "
                                  "on the range")
        elif key == "term":
            self._input_term(inp, line, comments)
        else:
            raise refuse(where, f"'{key}' is not a key of InputVariable")

    def _input_term(self, inp: InputVar, line: _Line, comments: tuple[str, ...]) -> None:
        where = self.where(line, line.value_column)
        parts = line.value.split()
        if len(parts) < 2:
            raise refuse(where, "expected 'term: NAME KIND PARAMETERS'")
        raw_name, kind_name, params = parts[0], parts[1], parts[2:]
        if kind_name not in _TERMS_IN:
            raise refuse(Where(self.file, line.number, line.value_column + len(raw_name) + 1),
                         f"the term kind '{kind_name}' (set '{raw_name}') has no kfdqn "
                         "equivalent", "kfdqn has Triangle, Trapezoid, Gaussian and Sigmoid")
        kind, count = _TERMS_IN[kind_name]
        if len(params) == count + 1:
            height = _float(params[-1], where, "height")
            if height != 1.0:
                raise refuse(where, f"set '{raw_name}' has height {params[-1]}; kfdqn's sets "
                             "reach 1")
            params = params[:-1]
        if len(params) != count:
            raise refuse(where, f"{kind_name} '{raw_name}' needs {count} parameters")
        values = [(_float(p, where, kind_name), p) for p in params]
        if id(inp) not in self._ranged:
            raise refuse(where, f"input '{inp.name}' declares a term before its range")
        name = model.kfr_name(raw_name, where, self.notes, "set")
        numbers = [v for v, _ in values]
        if kind in ("triangle", "trapezoid"):
            model.check_kind(where, kind, [v for v in numbers if math.isfinite(v)] or [0.0],
                             raw_name)
            if any(b < a for a, b in zip(numbers, numbers[1:], strict=False)):
                raise refuse(where, f"{kind_name} '{raw_name}' has its points out of order")
            model.check_edges(where, kind, numbers, inp.lo.value, inp.hi.value, raw_name,
                              self.notes)
            kfr_params = model.shoulder_params(where, kind, values, raw_name)
        else:
            model.check_kind(where, kind, numbers, raw_name)
            kfr_params = tuple(model.number(v, t) for v, t in values)
        learned = raw_name in self._learned[id(inp)]
        inp.sets.append(FuzzySet(name, kind, kfr_params, where, learned, comments, line.comment))
        self._sets[id(inp)][raw_name] = name

    def _new_output(self, line: _Line) -> OutputVar:
        where = self.where(line, line.value_column)
        name = model.kfr_name(line.value, where, self.notes, "output")
        out = OutputVar(name, [], where)
        self._source_name[id(out)] = line.value
        self.outputs.append(out)
        self.output_names[line.value] = (name, {})
        self.output_props[name] = {}
        return out

    def _output_key(self, out: OutputVar, line: _Line) -> None:
        where = self.where(line, line.value_column)
        key, value = line.key, line.value
        terms = self.output_names[self._source_name[id(out)]][1]
        if key == "term":
            parts = value.split()
            if len(parts) < 2:
                raise refuse(where, "expected 'term: NAME Constant VALUE'")
            if parts[1] != "Constant":
                raise refuse(Where(self.file, line.number, line.value_column + len(parts[0]) + 1),
                             f"the output term '{parts[0]}' is a {parts[1]}: kfdqn's actions "
                             "score with constants (zero-order Takagi-Sugeno)",
                             "a Mamdani output (a fuzzy set defuzzified by its centroid) or a "
                             "Linear term has no exact kfdqn form")
            if len(parts) != 3:
                raise refuse(where, f"Constant '{parts[0]}' needs one value")
            v = _float(parts[2], where, "Constant")
            if not math.isfinite(v):
                raise refuse(where, f"Constant '{parts[0]}' is not finite")
            name = model.kfr_name(parts[0], where, self.notes, "term")
            terms[parts[0]] = name
            out.terms.append(OutputTerm(name, model.number(v, parts[2]), where))
        elif key == "description":
            m = re.match(r"kfdqn:\s*action\s+(\d+)\s*$", value)
            if m:
                out.index = int(m.group(1))
        elif key in ("enabled", "range", "lock-range", "aggregation", "defuzzifier", "default",
                     "lock-previous"):
            self.output_props[out.name][key] = (value, where)
        else:
            raise refuse(where, f"'{key}' is not a key of OutputVariable")

    def _check_output(self, out: OutputVar) -> tuple[Where, str] | None:
        props = self.output_props[out.name]
        value, where = props.get("enabled", ("true", out.where))
        if value != "true":
            raise refuse(where, f"output '{out.name}' is disabled")
        value, where = props.get("defuzzifier", ("none", out.where))
        kind = value.split()
        if not kind or kind[0] != "WeightedAverage" or (
                len(kind) > 1 and kind[1] not in ("TakagiSugeno", "Automatic")):
            raise refuse(where, f"output '{out.name}' defuzzifies with '{value}': kfdqn "
                         "computes a weighted average of constant terms",
                         "use 'defuzzifier: WeightedAverage TakagiSugeno'")
        value, where = props.get("lock-previous", ("false", out.where))
        if value != "false":
            raise refuse(where, f"output '{out.name}' keeps its previous value (lock-previous: "
                         f"{value}); kfdqn's scores have no memory")
        value, where = props.get("default", ("nan", out.where))
        default = _float(value, where, "default")
        if not math.isnan(default) and default != 0.0:
            raise refuse(where, f"output '{out.name}' answers {value} where no rule fires; "
                         "kfdqn scores 0 there", "use 'default: 0' (or nan)")
        if math.isnan(default):
            self.notes.append(f"{where}: where no rule fires FuzzyLite answers nan for "
                              f"'{out.name}' and kfdqn scores 0")
        value, where = props.get("lock-range", ("false", out.where))
        if value == "true":
            lo_hi = props.get("range", ("", out.where))[0].split()
            if len(lo_hi) == 2:
                lo, hi = (_float(p, where, "range") for p in lo_hi)
                if not all(lo <= t.value.value <= hi for t in out.terms):
                    raise refuse(where, f"output '{out.name}' clips its value to [{lo:g}, {hi:g}] "
                                 "and has a term outside it; kfdqn does not clip")
        value, where = props.get("aggregation", ("none", out.where))
        if value not in ("none", "UnboundedSum"):
            return where, value
        return None

    def _finish(self) -> System:
        if not self.inputs:
            raise refuse(Where(self.file, 1, 1), "the model has no input variable")
        not_summed: dict[str, tuple[Where, str]] = {}
        for out in self.outputs:
            agg = self._check_output(out)
            if agg is not None:
                not_summed[out.name] = agg
            if not out.terms:
                raise refuse(out.where, f"output '{out.name}' has no terms")
        for inp, _ in self.inputs:
            if id(inp) not in self._ranged:
                raise refuse(inp.where, f"input '{inp.name}' has no range")
            if not inp.sets:
                raise refuse(inp.where, f"input '{inp.name}' has no terms")

        disjunction = self._rule_blocks()
        rules = [self._rule(*entry) for entry in self.rule_lines]
        for rule in rules:
            if model.uses(rule.antecedent, ast.And) and self.conjunction != "AlgebraicProduct":
                raise refuse(self.conjunction_where, f"conjunction: {self.conjunction}: "
                             "kfdqn's AND is the product", "use 'conjunction: AlgebraicProduct'")
            if model.uses(rule.antecedent, ast.Or) and disjunction is None:
                raise refuse(self.disjunction_where, f"disjunction: {self.disjunction_text}: "
                             "kfdqn's OR is the probabilistic sum or the maximum",
                             "use 'disjunction: AlgebraicSum' or 'Maximum'")
        system = System(
            name=model.kfr_name(self.name or "knowledge", self.name_where, self.notes, "engine"),
            inputs=[i for i, _ in self.inputs], outputs=self.outputs, rules=rules,
            where=Where(self.file, 1, 1), disjunction=disjunction or "probsum", env=self.env,
            has_header=self.has_header, header_comments=self.header_comments,
            header_trailing=self.header_trailing, options=self.options,
            trailing_comments=tuple(self.trailing), notes=self.notes,
        )
        if self.decl_lines:
            system.declarations = _declarations(self.decl_lines, self.decl_where, self.notes)
            system.declarations_where = self.decl_where
        model.check_rules(system, not_summed)
        return system

    def _rule_blocks(self) -> model.OrMode | None:
        self.conjunction, self.conjunction_where = "none", Where(self.file)
        self.disjunction_text, self.disjunction_where = "none", Where(self.file)
        if not self.blocks:
            raise refuse(Where(self.file, len(self.lines)), "the model has no RuleBlock")
        seen: tuple[str, str] | None = None
        for block in self.blocks:
            for key, (value, where) in block.items():
                if key == "enabled" and value != "true":
                    raise refuse(where, "a disabled rule block; kfdqn has no disabled rules")
                if key == "activation" and value not in ("General", "none"):
                    raise refuse(where, f"activation: {value}: kfdqn fires every rule "
                                 "(General)")
                if key not in ("enabled", "conjunction", "disjunction", "implication",
                               "activation", "description"):
                    raise refuse(where, f"'{key}' is not a key of RuleBlock")
            norms = (block.get("conjunction", ("none", None))[0],
                     block.get("disjunction", ("none", None))[0])
            if seen is not None and norms != seen:
                raise refuse(block.get("conjunction", ("", Where(self.file)))[1],
                             "rule blocks with different norms; kfdqn has one AND and one OR")
            seen = norms
            if "conjunction" in block:
                self.conjunction, self.conjunction_where = block["conjunction"]
            if "disjunction" in block:
                self.disjunction_text, self.disjunction_where = block["disjunction"]
        return {"AlgebraicSum": "probsum", "Maximum": "max"}.get(  # type: ignore[return-value]
            self.disjunction_text)

    def _rule(self, line: _Line, comments: tuple[str, ...], trailing: str | None,
              meta: str | None) -> SystemRule:
        tokens = tokenize(line.value, line.value_column)
        parser = RuleParser(tokens, self.file, line.number, self.input_names,
                            self.output_names, "fll")
        antecedent, conclusions, weight = parser.rule()
        name = explicit = None
        if meta is not None:
            m = re.match(r"rule(?:\s+([A-Za-z_]\w*))?(?:\s+then\s+(\d+))?\s*$", meta)
            if m and m.group(1) != "then":
                name = m.group(1)
                explicit = int(m.group(2)) if m.group(2) else None
        return SystemRule(antecedent, conclusions, self.where(line, line.value_column), name,
                          model.number(*weight) if weight else None, comments, trailing,
                          explicit)


def _binding(text: str, where: Where) -> ast.InputExpr:
    return parse_binding(text, str(where))


def parse_binding(text: str, where: str) -> ast.InputExpr:
    """`obs[3]`, `abs(obs[1])`, `min(obs[0:4])` ... read by the `.kfr` parser itself."""
    tree, diagnostics = parse_syntax(f"input x = {text} in [0, 1] {{ a = gaussian(0, 1) }}\n")
    if tree is None or not tree.inputs:
        raise ConversionError(f"{where}: '{text}' is not an input expression",
                              "write obs[i], abs(obs[i]) or min/max/mean(obs[a:b])")
    return tree.inputs[0].expr


def _declarations(lines: list[str], where: Where | None, notes: list[str]
                  ) -> list[ast.Action | ast.OutputBlock]:
    tree, _ = parse_syntax("\n".join(lines) + "\n")
    items = [] if tree is None else list(tree.items)
    if tree is None or not all(isinstance(i, (ast.Action, ast.OutputBlock)) for i in items):
        notes.append(f"{where}: the kfdqn declarations in the comments do not parse; ignored")
        return []
    return items  # type: ignore[return-value]


def read(text: str, file: str) -> System:
    return _Reader(text, file).read()


# ---------------------------------------------------------------------------
# Writing


def _check_comment(comment: str | None, where: Where) -> None:
    if comment is not None and (comment.startswith(META) or comment.startswith(DECL)):
        raise refuse(where, f"the comment '{comment[:20]}' starts like kfdqn's own metadata "
                     "in FuzzyLite files", "reword it")


def _check_name(name: str, where: Where) -> None:
    if name.lower() in FOREIGN_HEDGES or name.lower() == "any":
        raise refuse(where, f"'{name}' is a FuzzyLite hedge and cannot name a set or term there")


def _set_term(s: FuzzySet) -> str:
    p = [spell(n) for n in s.params]
    v = [n.value for n in s.params]
    if s.kind == "triangle":
        if v[0] == v[1]:
            p[0] = "-inf"
        if v[2] == v[1]:
            p[2] = "inf"
    elif s.kind == "trapezoid":
        if v[0] == v[1]:
            p[0] = "-inf"
        if v[3] == v[2]:
            p[3] = "inf"
    return f"{_TERMS_OUT[s.kind]} {' '.join(p)}"


def write(system: System) -> str:
    """The `.fll` text of a system (FuzzyLite's own layout, two-space indents)."""
    out: list[str] = []
    file = system.where.file

    def comments(lines: tuple[str, ...], indent: str, where: Where) -> None:
        for c in lines:
            _check_comment(c, where)
            out.append(indent + c)

    def with_trailing(line: str, trailing: str | None, where: Where) -> str:
        _check_comment(trailing, where)
        return f"{line}  {trailing}" if trailing else line

    comments(system.header_comments, "", system.where)
    out.append(with_trailing(f"Engine: {system.name}", system.header_trailing, system.where))
    if system.env:
        out.append(f"  description: kfdqn: for {system.env}")
    elif not system.has_header:
        out.append("  description: kfdqn: no header")
    for option in system.options:
        where = Where.of(file, option.span)
        comments(option.comments, "", where)
        out.append(with_trailing(f"{META} option {option.name.text} = {option.value.text}",
                                 option.trailing_comment, where))

    for inp in system.inputs:
        comments(inp.comments, "", inp.where)
        out.append(with_trailing(f"InputVariable: {inp.name}", inp.trailing, inp.where))
        if inp.binding is not None:
            learned = [s.name for s in inp.sets if s.learned]
            extra = f"; learned {' '.join(learned)}" if learned else ""
            out.append(f"  description: kfdqn: {format_expr(inp.binding)}{extra}")
        out += ["  enabled: true", f"  range: {spell(inp.lo)} {spell(inp.hi)}",
                "  lock-range: false"]
        for s in inp.sets:
            _check_name(s.name, s.where)
            comments(s.comments, "  ", s.where)
            out.append(with_trailing(f"  term: {s.name} {_set_term(s)}", s.trailing, s.where))
        comments(inp.end_comments, "  ", inp.where)

    if system.declarations:
        text = dumps(ast.KnowledgeFile(tuple(system.declarations)))
        for line in text.splitlines():
            out.append(f"{DECL} {line}" if line else DECL)

    for o in system.outputs:
        values = [t.value.value for t in o.terms]
        lo, hi = min(values), max(values)
        out += [f"OutputVariable: {o.name}"]
        if o.index is not None:
            out.append(f"  description: kfdqn: action {o.index}")
        out += ["  enabled: true",
                f"  range: {model.spell(model.number(lo))} {model.spell(model.number(hi))}",
                "  lock-range: false", "  aggregation: none",
                "  defuzzifier: WeightedAverage TakagiSugeno",
                # Where no rule fires kfdqn scores 0 (zeta = 0 / (0 + eps)).
                "  default: 0", "  lock-previous: false"]
        for t in o.terms:
            _check_name(t.name, t.where)
            out.append(f"  term: {t.name} Constant {spell(t.value)}")

    out += ["RuleBlock: rules", "  enabled: true", "  conjunction: AlgebraicProduct",
            "  disjunction: " + ("Maximum" if system.disjunction == "max" else "AlgebraicSum"),
            "  implication: AlgebraicProduct", "  activation: General"]
    defaults = _defaults(system)
    for rule in system.rules:
        comments(rule.comments, "  ", rule.where)
        meta = f"{META} rule {rule.name}" if rule.name else None
        if rule.explicit is not None and _inferred(rule, defaults) != rule.explicit:
            meta = (meta or f"{META} rule") + f" then {rule.explicit}"
        if meta:
            out.append("  " + meta)
        text = "if " + format_condition(rule.antecedent, file, "fll") + " then " + " and ".join(
            f"{c.output} is {c.term}" for c in rule.conclusions)
        if rule.weight is not None:
            text += f" with {spell(rule.weight)}"
        out.append(with_trailing(f"  rule: {text}", rule.trailing, rule.where))
    comments(system.trailing_comments, "", system.where)
    return "\n".join(out) + "\n"


def _defaults(system: System) -> dict[str, str | None]:
    """Each action's default term, as the carried declarations say."""
    tree = ast.KnowledgeFile(tuple(system.declarations))
    return {a: d for a, (_, d) in model._effective_terms(tree).items()}


def _inferred(rule: SystemRule, defaults: dict[str, str | None]) -> int:
    """How many conclusions a reader would take as the rule's own (those that are not
    the default); the writer says `then K` only when that is not the truth."""
    own = [c.term != defaults.get(c.output) for c in rule.conclusions]
    # The reader keeps a conclusion when it is not the default; the writer puts the
    # rule's own first, so this matches when no own conclusion names the default.
    return sum(own) if all(own[: sum(own)]) else -1
