"""`kfdqn distill`: rules the trained agent teaches back, in the vocabulary of a `.kfr` file.

    distill(run_dir, settings) -> DistillResult   (the distilled text and its report)

A trained run's greedy policy labels states (its replay buffer, its own greedy roll-outs,
and the states the distilled rules themselves reach); rules over the file's own inputs
and sets are induced from those labels by greedy forward selection; the user's file
keeps its rules, gets the agent's disagreements as comments, and the new rules in one
marked block. One job per module: `states` (gathering and labelling states), `suggest`
(new inputs over observation values the file does not read), `induce` (the candidate
conditions and the selection), `render` (the text), `run` (the whole command's work).
"""

from __future__ import annotations

from kfdqn.distill.run import DistillResult, DistillSettings, distill

__all__ = ["DistillResult", "DistillSettings", "distill"]
