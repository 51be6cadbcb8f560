"""The command line's small print: its version, the ingredient table, warnings, figures and progress."""

from __future__ import annotations

from importlib.metadata import version

from typer.testing import CliRunner

from toolsense.cli import app


def test_version_prints_the_installed_version_and_exits_0():
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0, result.output
    assert result.output == f"toolsense {version('toolsense')}\n"
