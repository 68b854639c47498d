"""Register the project's envs with Gymnasium as soon as Gymnasium is imported.

`import kfdqn` must stay cheap (the lint path imports neither gymnasium nor torch), yet
`gymnasium.make("robot-goal")` should work in any program that has imported kfdqn,
whichever of the two it imported first. Gymnasium 1.x no longer loads plugin entry
points, so we hook its import instead: if gymnasium is already loaded we register at
once; otherwise a one-shot import finder registers right after gymnasium's own module
body has run. Registration itself imports no PyBullet (string entry points).
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

from kfdqn.envs.registry import register_envs


def _register() -> None:
    register_envs()


class _AfterGymnasiumImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself; wraps gymnasium's own loader so that registration runs
    once gymnasium has finished importing, then removes itself."""

    def find_spec(self, fullname: str, path=None, target=None):
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_then_register(module: ModuleType) -> None:
            exec_module(module)
            _register()

        spec.loader.exec_module = exec_then_register  # type: ignore[method-assign]
        return spec


def install() -> None:
    """Make the project's envs visible to gymnasium.make (idempotent)."""
    if "gymnasium" in sys.modules:
        _register()
    elif not any(isinstance(f, _AfterGymnasiumImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasiumImport())
