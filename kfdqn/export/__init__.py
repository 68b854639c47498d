"""Export what a run learned back into the user's own `.kfr` file, and diff two files.

    export_text(source_text, knowledge, filename) -> ExportResult   (the patched text)
    load_run_knowledge(run_dir, checkpoint)       -> RunKnowledge   (a run's guiding module)
    diff_trees(a, b, name_a, name_b)              -> KnowledgeDiff  (semantic diff, no torch)

One job per module: `numbers` (float32-exact text, nearest term), `patch` (span
patches), `plan` (which spans change), `refine` (exact texts for softplus-stored
membership parameters), `exporter` (patch, then lint and read back), `run_dir`
(checkpoints), `files` (atomic writes, backups), `diff`.
"""

from __future__ import annotations

from kfdqn.export.diff import KnowledgeDiff, diff_trees
from kfdqn.export.exporter import ExportError, ExportResult, export_text
from kfdqn.export.run_dir import RunKnowledge, load_run_knowledge

__all__ = [
    "ExportError",
    "ExportResult",
    "KnowledgeDiff",
    "RunKnowledge",
    "diff_trees",
    "export_text",
    "load_run_knowledge",
]
