"""The ``hydroilqr`` command line: one module per command over shared parser pieces."""

from hydroilqr.cli.app import build_parser, main

__all__ = ["build_parser", "main"]
