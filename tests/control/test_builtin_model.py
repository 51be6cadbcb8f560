"""The model that ships with the package: it loads, fits the world it names, runs a trial, and a
misfit or an unknown name is refused in one line."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

import toolsense  # noqa: F401
from toolsense.cli import app
from toolsense.control.closed_loop import ClosedLoop, LoopError
from toolsense.model import ModelFormatError, load_model
from toolsense.model.builtin import BUILTIN_MODELS, builtin_model_dir
from toolsense.world import Kitchen, default_catalogue, world_preset


@pytest.fixture(scope="module")
def shipped():
    return load_model("builtin:quick")


def test_the_shipped_model_fits_the_world_it_names_and_has_its_card(shipped):
    world = world_preset(BUILTIN_MODELS["quick"].world)
    cae = shipped.config.model.cae
    assert (cae.image_height, cae.image_width) == (world.image_height, world.image_width)
    ClosedLoop(shipped).check_world(world)
    with pytest.raises(LoopError) as refused:
        ClosedLoop(shipped).check_world(world.replace(image_width=64, image_height=48))
    assert "\n" not in str(refused.value)
    card = (builtin_model_dir("quick") / "README.md").read_text()
    assert "## Rebuild" in card and "toolsense train" in card and "## Measured" in card and "Licence" in card


def test_the_shipped_model_runs_a_short_trial(shipped):
    world = world_preset("quick").replace(render=True, stir_steps=12, motion_steps=15)
    kitchen = Kitchen(default_catalogue()["tofu"], 1, world)
    record = ClosedLoop(shipped).run(kitchen, 0)
    assert record.stages["ingredient"] == "tofu" and len(record.slow_state) == shipped.config.model.mtrnn.slow_size


def test_an_unknown_builtin_is_refused_and_the_known_ones_are_listed(tmp_path):
    with pytest.raises(ModelFormatError, match="builtin:huge: no such built-in model; known: builtin:quick"):
        load_model("builtin:huge")
    runner = CliRunner()
    listed = runner.invoke(app, ["models"])
    assert listed.exit_code == 0 and "builtin:quick" in listed.output and "quick" in listed.output
    refused = runner.invoke(app, ["run", "--model", "builtin:huge", "--ingredient", "milk", "--out", str(tmp_path)])
    assert refused.exit_code == 2 and "no such built-in model" in refused.output and "Traceback" not in refused.output
