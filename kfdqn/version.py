"""The package version, in a module of its own: any room can read it without importing
the package facade (`kfdqn/__init__.py`, which reaches up to the Python API).
pyproject.toml's `version` must match (tests/test_api.py checks it)."""

__version__ = "0.1.0"
