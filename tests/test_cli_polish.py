"""The command line's small print: its version, the ingredient table, warnings, figures and progress."""

from __future__ import annotations

from importlib.metadata import version

from typer.testing import CliRunner

from toolsense.cli import app


def test_version_prints_the_installed_version_and_exits_0():
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0, result.output
    assert result.output == f"toolsense {version('toolsense')}\n"


DUMPLING = '''[[ingredient]]
name = "extra chewy rubber dumpling"
kind = "block"
block_mass = 0.03
block_size = [0.06, 0.05, 0.03]
friction = 0.6
color = [0.9, 0.85, 0.7]
amounts = [1]
'''


def test_ingredients_has_a_header_and_columns_as_wide_as_the_longest_name(tmp_path):
    own = tmp_path / "own.toml"
    own.write_text(DUMPLING)
    result = CliRunner().invoke(app, ["ingredients", "--ingredients", str(own)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].split() == ["name", "kind", "trained", "tool", "amounts"]
    dumpling = next(line for line in lines if line.startswith("extra chewy rubber dumpling"))
    assert dumpling.split("  ")[0] == "extra chewy rubber dumpling"
    for header in ("kind", "trained", "tool", "amounts"):  # every row's cells start under their header
        column = lines[0].index(header)
        for line in lines[1:]:
            assert line[column - 1] == " " and line[column] != " ", (header, line)
    assert dumpling.split()[-5:] == ["block", "untrained", "turner", "[1]", "blocks"]


RICE = '''[[ingredient]]
name = "rice"
kind = "granular"
bulk_density = 0.8
friction = 0.5
color = [1.0, 1.0, 1.0]
particle_radius = 0.008
amounts = [600]
'''


def test_a_user_file_that_redefines_a_catalogue_name_is_warned_about_in_one_line(tmp_path):
    from toolsense.world.ingredients import replaced_names

    own = tmp_path / "own.toml"
    own.write_text(RICE + "\n" + DUMPLING)
    assert replaced_names(own) == ["rice"]
    result = CliRunner().invoke(app, ["ingredients", "--ingredients", str(own)])
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [f"warning: {own}: ingredient 'rice' replaces the catalogue's entry of that name"]
    rice = next(line for line in result.stdout.splitlines() if line.startswith("rice "))
    assert rice.split()[1:3] == ["granular", "untrained"] and "warning" not in result.stdout


def test_a_user_file_of_new_names_only_gets_no_warning(tmp_path):
    own = tmp_path / "own.toml"
    own.write_text(DUMPLING)
    result = CliRunner().invoke(app, ["ingredients", "--ingredients", str(own)])
    assert result.exit_code == 0 and result.stderr == ""
