"""Write a knowledge module's learned values into the text of the file it came from.

`export_text` parses the original text (spans on every node), compiles it once more to
know what the file itself says (the baseline), patches only the values the module has
changed, and then checks its own output before anyone writes it: the text must lint
clean and compile back to the module's values (θ exactly; membership parameters to
float32 rounding, since some are stored through a softplus).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from kfdqn.dsl import ast
from kfdqn.dsl.source import BOM
from kfdqn.errors import DiagnosticsError, KfdqnError
from kfdqn.export.patch import apply_patches
from kfdqn.export.plan import plan_export

if TYPE_CHECKING:
    from kfdqn.dsl.diagnostics import Diagnostic
    from kfdqn.fuzzy.module import FuzzyKnowledge

MEMBERSHIP_RTOL = 1e-5
"""How far a re-read membership parameter may sit from the learned one (relative, float32
rounding through softplus and its inverse is ~1e-7)."""


class ExportError(KfdqnError):
    """The learned values cannot be written back (the module does not belong to the
    file, or the exported text would not read back as the learned values)."""


@dataclass
class ExportResult:
    text: str
    """The exported file's text (with the original's BOM, line ends and comments)."""
    tree: ast.KnowledgeFile
    """The exported text, parsed."""
    source_tree: ast.KnowledgeFile
    """The original text, parsed."""
    notes: list[str] = field(default_factory=list)
    """Learned values the file could not hold, and new lint warnings; for stderr."""
    changed_consequents: int = 0
    added_consequents: int = 0
    changed_sets: int = 0

    @property
    def changed(self) -> bool:
        return bool(self.changed_consequents or self.added_consequents or self.changed_sets)


def _compile_like(tree: ast.KnowledgeFile, knowledge: FuzzyKnowledge) -> FuzzyKnowledge:
    from kfdqn.fuzzy import compile_knowledge

    return compile_knowledge(
        tree,
        n_actions=len(knowledge.action_names),
        learn_memberships=knowledge.learn_memberships,
        dtype=knowledge.theta.dtype,
    )


def _warnings(diagnostics: list[Diagnostic]) -> set[tuple[str, str]]:
    return {(d.code, d.message) for d in diagnostics if not d.is_error}


def export_text(
    source_text: str, knowledge: FuzzyKnowledge, filename: str = "<rules>"
) -> ExportResult:
    """The original `source_text` with `knowledge`'s learned values written in. Raises
    DiagnosticsError when the source does not lint clean, ExportError when `knowledge`
    was not compiled from it or the result would not read back faithfully."""
    from kfdqn.dsl import parse
    from kfdqn.dsl.diagnostics import has_errors, summary

    bom = BOM if source_text.startswith(BOM) else ""
    text = source_text[len(bom):]
    tree, before = parse(text, filename)
    if tree is None or has_errors(before):
        raise DiagnosticsError(f"{filename}: {summary(before)}", before, {filename: text})
    baseline_module = _compile_like(tree, knowledge)
    if (baseline_module.rule_labels != knowledge.rule_labels
            or baseline_module.action_names != knowledge.action_names
            or baseline_module.set_names != knowledge.set_names):
        raise ExportError(
            f"the knowledge module was not compiled from {filename}",
            hint="export a run with the rules.kfr saved in its own run directory",
        )
    learned = knowledge.learned_values()
    values = [*learned.theta.values(),
              *(v for params in learned.memberships.values() for v in params.values())]
    if not all(math.isfinite(v) for v in values):
        raise ExportError("the learned values hold NaN or infinity; nothing to export",
                          hint="export an earlier checkpoint of the run")
    baseline = baseline_module.learned_values()
    plan = plan_export(tree, text, learned, baseline)
    out, exported, diagnostics = _patched(text, plan, filename)
    reread = _compile_like(exported, knowledge).learned_values()
    exact = _exact_membership_texts(exported, reread, learned, knowledge.theta.dtype)
    if exact:
        plan = plan_export(tree, text, learned, baseline, exact)
        out, exported, diagnostics = _patched(text, plan, filename)
        reread = _compile_like(exported, knowledge).learned_values()
    if _corner_pattern(exported) != _corner_pattern(tree):
        raise ExportError(
            f"exporting {filename}: a learned triangle/trapezoid corner cannot be written "
            "apart from (or onto) its neighbour in decimal; nothing was written",
            hint="export another checkpoint of the run")
    _check_reads_back(exported, reread, learned, filename)
    notes = list(plan.notes)
    for code, message in sorted(_warnings(diagnostics) - _warnings(before)):
        notes.append(f"the exported file has a new lint warning {code}: {message}")
    return ExportResult(
        bom + out, exported, tree, notes,
        plan.changed_consequents, plan.added_consequents, plan.changed_sets,
    )


def _patched(text: str, plan, filename: str):
    """The patched text, its tree and diagnostics; DiagnosticsError unless it lints clean."""
    from kfdqn.dsl import parse
    from kfdqn.dsl.diagnostics import has_errors

    out = apply_patches(text, plan.patches)
    exported, diagnostics = parse(out, filename)
    if exported is None or has_errors(diagnostics):
        raise DiagnosticsError(
            f"the exported text of {filename} does not lint clean (a bug in kfdqn export); "
            "nothing was written",
            diagnostics,
            {filename: out},
        )
    return out, exported, diagnostics


def _exact_membership_texts(exported, reread, learned, dtype) -> dict:
    """For the sets whose written parameters compile one float step away from the
    learned ones: texts that compile to them exactly (`kfdqn.export.refine`)."""
    from kfdqn.dsl.analysis import bind_params
    from kfdqn.export.plan import param_slots
    from kfdqn.export.refine import exact_texts

    out = {}
    for inp in exported.inputs:
        for set_def in inp.sets:
            key = (inp.name.text, set_def.name.text)
            if reread.memberships[key] == learned.memberships[key]:
                continue
            slots = param_slots(set_def.mf)
            texts = {name: slot.value.text for name, slot in slots.items()}
            changed = exact_texts(set_def.mf.kind, bind_params(set_def.mf) or {}, texts,
                                  learned.memberships[key], dtype)
            if changed:
                out[key] = changed
    return out


def _corner_pattern(tree: ast.KnowledgeFile) -> dict[tuple[str, str], tuple[bool, ...]]:
    """Which neighbouring corners of each triangle/trapezoid coincide: a shoulder or a
    peak is structure (its width never learns), so the export must keep the pattern."""
    from kfdqn.dsl.analysis import bind_params

    out = {}
    for inp in tree.inputs:
        for set_def in inp.sets:
            if set_def.mf.kind in ("triangle", "trapezoid"):
                values = list((bind_params(set_def.mf) or {}).values())
                out[(inp.name.text, set_def.name.text)] = tuple(
                    a == b for a, b in zip(values, values[1:], strict=False))
    return out


def _check_reads_back(exported, reread, learned, filename) -> None:
    """The exported text compiles to the learned values, or ExportError."""
    declared = {a.name.text for a in exported.actions}
    for key, value in learned.theta.items():
        if key[0] in declared and reread.theta[key] != value:
            raise ExportError(
                f"exporting {filename}: rule {key[1]}, action {key[0]} reads back as "
                f"{reread.theta[key]!r} instead of {value!r} (a bug in kfdqn export); "
                "nothing was written")
    for key, params in learned.memberships.items():
        for name, value in params.items():
            got = reread.memberships[key][name]
            if not math.isclose(got, value, rel_tol=MEMBERSHIP_RTOL, abs_tol=1e-7):
                raise ExportError(
                    f"exporting {filename}: set {key[0]}.{key[1]} parameter {name} reads "
                    f"back as {got!r} instead of {value!r} (a bug in kfdqn export); "
                    "nothing was written")


def export_learned(tree: ast.KnowledgeFile, knowledge: FuzzyKnowledge, source_text: str) -> str:
    """The training run's hook (`kfdqn.training.run.write_learned_rules`): the text of
    `learned.kfr`. `tree` is the checked tree of `source_text`; the exporter parses the
    text again itself, because it patches by the spans of that very text."""
    del tree
    return export_text(source_text, knowledge, "rules.kfr").text
