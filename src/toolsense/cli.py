"""The ``toolsense`` command line: a thin layer over the package's public functions."""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Active perception for tool use.")


@app.callback()
def _root() -> None:
    """toolsense: stir, perceive, choose a tool, serve."""


def main() -> None:
    app()
