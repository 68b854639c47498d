"""kfdqn: knowledge guided fuzzy deep Q-learning, with a rule language for the knowledge.

Importing `kfdqn` is cheap: it imports neither torch nor gymnasium nor pybullet. It
does arrange for the project's envs (`robot-goal`, `robot-obstacle`) to be registered
with Gymnasium when Gymnasium is imported (see kfdqn.envs.autoregister).

The Python API (kfdqn.api; the README's "Python API" section):

    kfdqn.lint(path, env=None)         the diagnostics of a rule file
    kfdqn.load_rules(path, env=None)   its checked tree (DiagnosticsError on errors)
    kfdqn.compile(rules, env=None)     the rules as a FuzzyKnowledge torch module
    kfdqn.train(rules, env, ...)       a training run -> kfdqn.Run
    kfdqn.load(run_dir)                a trained policy -> kfdqn.Policy (predict(obs))
"""

from kfdqn.envs.autoregister import install as _install_env_registration
from kfdqn.version import __version__

_install_env_registration()

_API = ("Policy", "Run", "compile", "lint", "load", "load_rules", "train")
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    # The API is looked up on first use (PEP 562), not imported here: kfdqn.api is light
    # itself, but what its functions import (torch, gymnasium) is not, and `kfdqn lint`
    # and every `import kfdqn` must not pay for it.
    if name in _API:
        from kfdqn import api

        return getattr(api, name)
    raise AttributeError(f"module 'kfdqn' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
