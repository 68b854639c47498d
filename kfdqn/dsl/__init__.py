"""The .kfr knowledge language: syntax tree, parser, printer and checks. Imports no torch."""
