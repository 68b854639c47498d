"""Command-line interface; see kfdqn.cli.app."""
