"""CLI: the ``edrm`` command (typer)."""

from edrm.cli._app import app, main

__all__ = ["app", "main"]
