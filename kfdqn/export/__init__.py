"""Export learned values back into the user's own `.kfr` text, and diff two files:
text + knowledge → text. This room knows nothing of runs or training; reading a run's
knowledge out of its checkpoint is kfdqn.rundir.knowledge's job.

    export_text(source_text, knowledge, filename) -> ExportResult   (the patched text)
    diff_trees(a, b, name_a, name_b)              -> KnowledgeDiff  (semantic diff, no torch)

One job per module: `numbers` (float32-exact text, nearest term), `patch` (span
patches), `plan` (which spans change), `refine` (exact texts for softplus-stored
membership parameters), `exporter` (patch, then lint and read back), `files` (atomic
writes, backups), `diff`.
"""

from __future__ import annotations

from kfdqn.export.diff import KnowledgeDiff, diff_trees
from kfdqn.export.exporter import ExportError, ExportResult, export_text

__all__ = [
    "ExportError",
    "ExportResult",
    "KnowledgeDiff",
    "diff_trees",
    "export_text",
]
