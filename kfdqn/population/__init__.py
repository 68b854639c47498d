"""Many seeds of one algorithm learning in one process (`kfdqn train --seeds`).

`stacked.py` packs every seed's learnable numbers as rows of one table and runs the
networks and Adam over all rows at once; `replay.py` keeps one replay buffer per seed
side by side; `learners.py` holds the population learners (batched DQN and KFDQN, and
any other algorithm as single agents side by side) that kfdqn.training.population
drives. docs/population.md says how it works and what it guarantees.
"""

from kfdqn.population.learners import (
    PopulationLearner,
    SeparateAgents,
    StackedDQN,
    StackedKFDQN,
    build_population,
)

__all__ = ["PopulationLearner", "SeparateAgents", "StackedDQN", "StackedKFDQN",
           "build_population"]
