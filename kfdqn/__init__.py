"""kfdqn: knowledge guided fuzzy deep Q-learning, with a rule language for the knowledge.

Importing `kfdqn` is cheap: it imports neither torch nor gymnasium nor pybullet. It
does arrange for the project's envs (`robot-goal`, `robot-obstacle`) to be registered
with Gymnasium when Gymnasium is imported (see kfdqn.envs.autoregister).
"""

from kfdqn.envs.autoregister import install as _install_env_registration

__version__ = "0.1.0"

_install_env_registration()
