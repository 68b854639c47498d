"""Write a knowledge module's learned values into the text of the file it came from.

`export_text` parses the original text (spans on every node), works out what the file
itself says (the baseline: θ as `kfdqn.dsl.semantics.initial_theta` gives it in the
module's float type, each membership set as the compiler stores it), patches only the
values the module has changed, and then checks its own output before anyone writes it:
the text must lint clean and read back to the module's values exactly (a membership
parameter no decimal text reaches exactly may sit within float32 rounding).

The baseline and the check avoid compiling the whole file into a module: for a
10,000-rule file that is seconds, and the training run exports at every checkpoint.
"""

from __future__ import annotations

import functools
import gc
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from kfdqn.dsl import ast, parse
from kfdqn.dsl.analysis import bind_params
from kfdqn.dsl.diagnostics import has_errors, summary
from kfdqn.dsl.semantics import initial_theta
from kfdqn.dsl.source import BOM
from kfdqn.errors import DiagnosticsError, KfdqnError
from kfdqn.export.patch import apply_patches
from kfdqn.export.plan import param_slots, plan_export
from kfdqn.export.refine import compiled_params, exact_texts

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
    declared_actions: int = 0
    """Env actions the file did not declare, declared to hold their learned scores."""

    @property
    def changed(self) -> bool:
        return bool(self.changed_consequents or self.added_consequents or self.changed_sets
                    or self.declared_actions)


@dataclass
class FileValues:
    """What a file says, in the shape of `kfdqn.fuzzy.module.LearnedValues`."""

    theta: dict[tuple[str, str], float]
    memberships: dict[tuple[str, str], dict[str, float]]


def action_names_of(tree: ast.KnowledgeFile, n_actions: int) -> list[str]:
    """The module's action names: declared names by index, `action_i` for the rest."""
    names = [f"action_{i}" for i in range(n_actions)]
    for action in tree.actions:
        if 0 <= action.index < n_actions:
            names[action.index] = action.name.text
    return names


def file_values(tree: ast.KnowledgeFile, n_actions: int, dtype) -> FileValues:
    """θ and the membership parameters a module compiled from `tree` starts from."""
    import torch

    names = action_names_of(tree, n_actions)
    labels = [ast.rule_label(r, k) for k, r in enumerate(tree.rules)]
    theta_AR = torch.tensor(initial_theta(tree, n_actions), dtype=dtype).tolist()
    theta = {(names[a], label): theta_AR[a][k]
             for a in range(n_actions) for k, label in enumerate(labels)}
    memberships = {
        (inp.name.text, s.name.text): compiled_params(s.mf.kind, bind_params(s.mf) or {}, dtype)
        for inp in tree.inputs for s in inp.sets
    }
    return FileValues(theta, memberships)


def _check_same_file(tree: ast.KnowledgeFile, knowledge: FuzzyKnowledge, filename: str) -> None:
    labels = [ast.rule_label(r, k) for k, r in enumerate(tree.rules)]
    sets = [(i.name.text, s.name.text) for i in tree.inputs for s in i.sets]
    if (labels != knowledge.rule_labels or sets != knowledge.set_names
            or action_names_of(tree, len(knowledge.action_names)) != knowledge.action_names):
        raise ExportError(
            f"the knowledge module was not compiled from {filename}",
            hint="export a run with the rules.kfr saved in its own run directory",
        )


def _warnings(diagnostics: list[Diagnostic]) -> set[tuple[str, str]]:
    return {(d.code, d.message) for d in diagnostics if not d.is_error}


def export_text(
    source_text: str, knowledge: FuzzyKnowledge, filename: str = "<rules>"
) -> ExportResult:
    """The original `source_text` with `knowledge`'s learned values written in. Raises
    DiagnosticsError when the source does not lint clean, ExportError when `knowledge`
    was not compiled from it or the result would not read back faithfully."""
    # Two parsed trees of a big file are hundreds of thousands of small acyclic objects;
    # the cyclic collector would only rescan them (the parser pauses it the same way).
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _export_text(source_text, knowledge, filename)
    finally:
        if gc_was_enabled:
            gc.enable()


def _export_text(source_text: str, knowledge: FuzzyKnowledge, filename: str) -> ExportResult:
    bom = BOM if source_text.startswith(BOM) else ""
    text = source_text[len(bom):]
    tree, before = _parsed_source(text, filename)
    if tree is None or has_errors(before):
        raise DiagnosticsError(f"{filename}: {summary(before)}", list(before),
                               {filename: text})
    import torch

    if knowledge.theta.dtype != torch.float32:
        raise ExportError("the exporter writes float32 knowledge modules (as training makes)")
    _check_same_file(tree, knowledge, filename)
    learned = knowledge.learned_values()
    values = [*learned.theta.values(),
              *(v for params in learned.memberships.values() for v in params.values())]
    if not all(math.isfinite(v) for v in values):
        raise ExportError("the learned values hold NaN or infinity; nothing to export",
                          hint="export an earlier checkpoint of the run")
    n_actions, dtype = len(knowledge.action_names), knowledge.theta.dtype
    baseline = file_values(tree, n_actions, dtype)
    plan = plan_export(tree, text, learned, baseline)
    out, exported, diagnostics = _patched(text, plan, filename)
    reread = file_values(exported, n_actions, dtype)
    exact = _exact_membership_texts(exported, reread, learned, dtype)
    if exact:
        plan = plan_export(tree, text, learned, baseline, exact)
        out, exported, diagnostics = _patched(text, plan, filename)
        reread = file_values(exported, n_actions, dtype)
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
        plan.declared_actions,
    )


@functools.lru_cache(maxsize=4)
def _parsed_source(text: str, filename: str):
    """`parse(text, filename)`, kept for the last few texts: training exports the same
    rules.kfr at every checkpoint, and the tree is immutable (frozen nodes) and only
    read here."""
    tree, diagnostics = parse(text, filename)
    return tree, tuple(diagnostics)


def _patched(text: str, plan, filename: str):
    """The patched text, its tree and diagnostics; DiagnosticsError unless it lints clean."""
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
