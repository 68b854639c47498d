"""The wheel ships every package, and the grammar as package data (kfdqn._grammar)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "kfdqn").rglob("__init__.py")
    }
    assert found - listed == set(), "add these packages to [tool.setuptools] packages"
    assert "kfdqn._grammar" in listed
    assert config["tool"]["setuptools"]["package-dir"]["kfdqn._grammar"] == "grammar"
    assert "*.lark" in config["tool"]["setuptools"]["package-data"]["kfdqn._grammar"]
