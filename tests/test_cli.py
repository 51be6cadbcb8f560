"""The command line, end to end on the tiny preset."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from toolsense.cli import app


def test_stir_writes_video_plot_and_summary(tmp_path):
    result = CliRunner().invoke(app, ["stir", "--ingredient", "rice", "--amount", "300", "--preset", "tiny",
                                      "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "rice_300_seed0.json").read_text())
    assert summary["bodies_in_pot_after"] == summary["bodies_in_pot_before"] > 0
    assert (tmp_path / "rice_300_seed0.mp4").stat().st_size > 1000
    assert (tmp_path / "rice_300_seed0_sensors.png").stat().st_size > 1000


def test_bad_ingredient_file_is_one_clean_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[ingredient]]\nname = "goo"\nkind = "slime"\n')
    result = CliRunner().invoke(app, ["ingredients", "--ingredients", str(bad)])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "bad.toml" in lines[0] and "'kind'" in lines[0]
    assert "Traceback" not in result.output


def test_ingredients_lists_the_catalogue():
    result = CliRunner().invoke(app, ["ingredients"])
    assert result.exit_code == 0
    assert "rice" in result.output and "turner" in result.output


def test_a_liquid_too_shallow_to_serve_is_warned_about_in_one_line(tmp_path):
    from toolsense.world import default_catalogue
    from toolsense.world.ingredients import serving_warning

    milk = default_catalogue()["milk"]
    assert serving_warning(milk, 600) is None and "600 ml" in serving_warning(milk, 300)
    result = CliRunner().invoke(app, ["stir", "--ingredient", "milk", "--amount", "300", "--preset", "tiny",
                                      "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.output.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "milk" in warnings[0] and "50 ml" in warnings[0]
