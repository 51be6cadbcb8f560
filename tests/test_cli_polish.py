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


def _traces(steps: int = 40) -> dict:
    import numpy as np

    rng = np.random.default_rng(0)
    return {"joints": rng.normal(size=(steps, 7)), "force": rng.normal(size=(steps, 6)),
            "tactile": rng.random((steps, 4)), "grip": np.full((steps, 1), 40.0)}


def test_the_sensor_figure_names_every_trace_and_unit_and_keeps_the_grip_panel_thin(tmp_path):
    import matplotlib.pyplot as plt

    from toolsense.data.media import plot_sensors, sensor_figure

    fig = sensor_figure(_traces(), title="rice", phase_boundary=20)
    try:
        axes = fig.axes
        labels = [axis.get_ylabel() for axis in axes]
        assert labels == ["arm joints (rad)\ngripper (m)", "wrist force (N)", "wrist torque (N m)", "touch (N)",
                          "grip (N)"]
        legends = [[text.get_text() for text in axis.get_legend().get_texts()] if axis.get_legend() else []
                   for axis in axes]
        assert legends[0] == [f"joint {i}" for i in range(1, 7)] + ["gripper"]
        assert legends[1] == legends[2] == ["x", "y", "z"]
        assert legends[3] == ["left upper", "left lower", "right upper", "right lower"] and legends[4] == []
        heights = [axis.get_position().height for axis in axes]
        assert 0.07 < heights[-1] / sum(heights) < 0.13
        assert axes[-1].get_xlabel() == "time (s)"
    finally:
        plt.close(fig)
    png = plot_sensors(_traces(), tmp_path / "sensors.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_small_print_beside_the_camera_draws_at_every_size():
    from toolsense.data.media import _traces_canvas

    for height in (144, 288):
        canvas, (left, right) = _traces_canvas(_traces(), height, int(height * 1.6), 10.0, 20, "rice")
        assert canvas.shape[:2] == (height, int(height * 1.6)) and 0 < left < right < canvas.shape[1]


def test_reproduce_shows_its_steps_as_bars_and_plain_lines_without_a_terminal(tmp_path, monkeypatch):
    import toolsense.experiments.reproduce as reproduce_module
    from toolsense.model import ProgressEvent

    def fake_reproduce(run_dir, preset_name, *, workers, with_ablation, progress, display):
        with display.step("collect", 4) as advance:
            advance("rice_300_rep0")
        progress("collect: 1 recorded, 3 already there, 0 given up (0 s)")
        with display.step("train", None):
            display.training(ProgressEvent("mtrnn", 5, 5, 0.0123))
        progress("train: 4 sequences (0 s)")
        return run_dir / "report.md"

    monkeypatch.setattr(reproduce_module, "reproduce", fake_reproduce)
    result = CliRunner().invoke(app, ["reproduce", "--preset", "smoke", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert "\x1b" not in result.output  # no terminal: no cursor movements, no colours
    assert lines[:2] == ["collect: 1 recorded, 3 already there, 0 given up (0 s)", "train: 4 sequences (0 s)"]
    bars = {line.split()[0]: line for line in lines[2:-1]}
    assert "4/4" in bars["collect"] and "1/1" in bars["train"] and "loss 0.0123" in bars["mtrnn"]
    assert lines[-1] == f"report: {tmp_path / 'report.md'}"


def test_a_reader_that_stops_early_ends_the_command_quietly():
    """``toolsense ingredients | head -c 10``: no error line, the exit status of a program the pipe ended."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    command = [sys.executable, "-c", "from toolsense.cli import main; main()", "ingredients"]
    process = subprocess.Popen(command, stdout=write, stderr=subprocess.PIPE)
    os.close(write)
    os.close(read)  # the reader is gone before anything is written
    _, stderr = process.communicate(timeout=120)
    assert process.returncode in (0, 141) and b"error" not in stderr and b"Traceback" not in stderr, stderr


def test_one_block_is_said_in_the_singular():
    from toolsense.world.ingredients import amount_text

    assert [amount_text(1, "blocks"), amount_text(2, "blocks"), amount_text(600, "ml")] == [
        "1 block", "2 blocks", "600 ml"]
