"""Bad presets, settings and configuration files end in one line naming the field."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from refusals import (FUZZ, edited, garbage, json_text, json_values, loaded_or_refused,
                      refused, scalars)

from toolsense.model.config import CAEConfig, ConfigError, Modalities, MTRNNConfig, RunConfig, TrainConfig
from toolsense.model.presets import PRESET_NAMES, preset
from toolsense.world.config import WORLD_PRESETS, WorldConfig, WorldConfigError, world_preset

WORLD_FIELDS = [f.name for f in dataclasses.fields(WorldConfig)]
WHERE = "runs/world.json"


# --- world settings ------------------------------------------------------------------------

@settings(FUZZ, max_examples=30)
@given(name=st.one_of(st.text(max_size=12), scalars, st.lists(st.integers(), max_size=2)))
def test_an_unknown_world_preset_is_refused_naming_it(name: Any) -> None:
    if isinstance(name, str) and name in WORLD_PRESETS:
        return
    refused(WorldConfigError, lambda: world_preset(name), "world preset")


@settings(FUZZ, max_examples=200)
@given(field=st.sampled_from(WORLD_FIELDS), value=json_values)
def test_any_value_in_any_world_setting_is_checked(field: str, value: Any) -> None:
    config = loaded_or_refused(WorldConfigError, lambda: WorldConfig(**{field: value}),
                               "world config", "field '")
    if config is not None:
        _check_usable_world(config)


@settings(FUZZ, max_examples=80)
@given(changes=st.dictionaries(st.sampled_from(WORLD_FIELDS), json_values, min_size=1, max_size=3))
def test_overrides_of_a_preset_are_checked(changes: dict[str, Any]) -> None:
    config = loaded_or_refused(WorldConfigError, lambda: world_preset("tiny").replace(**changes),
                               "world config", "field '")
    if config is not None:
        _check_usable_world(config)


@settings(FUZZ, max_examples=20)
@given(name=st.text(min_size=1, max_size=10).filter(lambda n: n not in WORLD_FIELDS),
       value=json_values)
def test_an_unknown_override_is_refused_naming_it(name: str, value: Any) -> None:
    refused(WorldConfigError, lambda: world_preset("quick").replace(**{name: value}),
            "unknown field")


@settings(FUZZ, max_examples=80)
@given(document=st.one_of(json_values, st.dictionaries(
    st.sampled_from(WORLD_FIELDS + ["colour", ""]), json_values, max_size=4)))
def test_a_world_config_document_is_checked_naming_its_source(document: Any) -> None:
    config = loaded_or_refused(WorldConfigError, lambda: WorldConfig.from_dict(document, WHERE),
                               WHERE)
    if config is not None:
        _check_usable_world(config)
        assert WorldConfig.from_dict(config.to_dict(), WHERE) == config


def _check_usable_world(config: WorldConfig) -> None:
    assert config.physics_steps_per_sample >= 1 and config.samples_per_control >= 1
    assert math.isfinite(config.settle_seconds) and config.settle_seconds >= 0
    assert isinstance(config.render, bool) and isinstance(config.noslip_iterations, int)


# --- model configuration ---------------------------------------------------------------------

@settings(FUZZ, max_examples=30)
@given(name=st.text(max_size=12).filter(lambda n: n not in PRESET_NAMES))
def test_an_unknown_model_preset_is_refused(name: str) -> None:
    refused(ConfigError, lambda: preset(name), "'preset'")


@settings(FUZZ, max_examples=40)
@given(text=st.one_of(st.text(max_size=30), st.lists(
    st.sampled_from(["image", "force", "tactile", "smell", "", " ", "+", "IMAGE"]),
    max_size=4).map(",".join)))
def test_a_modalities_option_parses_or_names_the_field(text: str) -> None:
    modalities = loaded_or_refused(ConfigError, lambda: Modalities.parse(text), "'modalities'")
    if modalities is not None:
        assert modalities.names and set(modalities.names) <= {"image", "force", "tactile"}


SECTIONS = {"cae": CAEConfig, "mtrnn": MTRNNConfig, "train": TrainConfig}


@settings(FUZZ, max_examples=150)
@given(data=st.data(), value=json_values)
def test_any_value_in_any_model_setting_is_checked(data, value: Any) -> None:
    section = data.draw(st.sampled_from(sorted(SECTIONS)))
    field = data.draw(st.sampled_from([f.name for f in dataclasses.fields(SECTIONS[section])]))
    document = preset("tiny").to_dict()
    (document["train"] if section == "train" else document["model"][section])[field] = value
    config = loaded_or_refused(ConfigError, lambda: RunConfig.from_json(json_text(document)),
                               "config field '")
    if config is not None:
        _check_usable_run(config)


@settings(FUZZ, max_examples=120)
@given(data=st.data())
def test_an_edited_config_document_loads_or_names_the_field(data) -> None:
    document = edited(preset(data.draw(st.sampled_from(PRESET_NAMES))).to_dict(), data)
    config = loaded_or_refused(ConfigError, lambda: RunConfig.from_json(json_text(document)),
                               "config")
    if config is not None:
        _check_usable_run(config)


@settings(FUZZ, max_examples=40)
@given(content=garbage)
def test_config_text_that_is_not_json_is_refused(content: bytes) -> None:
    text = content.decode("utf-8", "replace")
    loaded_or_refused(ConfigError, lambda: RunConfig.from_json(text), "config")


def test_deeply_nested_json_is_refused() -> None:
    refused(ConfigError, lambda: RunConfig.from_json("[" * 100_000), "config", "JSON")
    deep: Any = 0
    for _ in range(500):
        deep = [deep]
    document = preset("tiny").to_dict()
    document["model"]["cae"]["channels"] = deep
    refused(ConfigError, lambda: RunConfig.from_json(json.dumps(document)), "'cae.channels'")


def _check_usable_run(config: RunConfig) -> None:
    cae, mtrnn, train = config.model.cae, config.model.mtrnn, config.train
    assert all(isinstance(c, int) and c >= 1 for c in cae.channels)
    for value in (cae.pixel_scale, mtrnn.io_tau, mtrnn.fast_tau, mtrnn.slow_tau,
                  train.cae_learning_rate, train.mtrnn_learning_rate, train.mtrnn_gradient_clip,
                  train.checkpoint_every_s, train.mtrnn_motor_weight, train.mtrnn_focus_weight):
        assert isinstance(value, (int, float)) and math.isfinite(value)
    final = train.mtrnn_final_learning_rate
    assert final is None or (isinstance(final, (int, float)) and not isinstance(final, bool)
                             and 0.0 <= final <= train.mtrnn_learning_rate)
    assert RunConfig.from_json(config.to_json()) == config
