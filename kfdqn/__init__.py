"""kfdqn: knowledge guided fuzzy deep Q-learning, with a rule language for the knowledge.

Importing `kfdqn` is cheap: it imports neither torch nor gymnasium nor pybullet.
"""

__version__ = "0.1.0"
