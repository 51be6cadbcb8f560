"""Configurations: presets as the paper says, JSON round trips, one-line errors naming fields."""

from __future__ import annotations

import dataclasses
import json

import pytest

from toolsense.model.config import (EXPERIMENT_2_INPUT_SETS, LATER_FIELDS, CAEConfig, ConfigError, Modalities,
                                    ModelConfig, MTRNNConfig, RunConfig, TrainConfig)
from toolsense.model.presets import PRESET_NAMES, preset


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_presets_round_trip_through_json(name: str) -> None:
    config = preset(name)
    assert RunConfig.from_json(config.to_json()) == config
    assert json.loads(config.to_json())["model"]["cae"]["channels"] == list(
        config.model.cae.channels)


def test_paper_preset_has_table_i_and_ii_and_the_papers_training() -> None:
    config = preset("paper")
    cae, mtrnn, train = config.model.cae, config.model.mtrnn, config.train
    assert (cae.image_height, cae.image_width, cae.channels) == (96, 128, (32, 64, 128, 256, 512))
    assert (cae.kernel_size, cae.stride, cae.padding) == (4, 2, 1)
    assert (cae.hidden_size, cae.feature_size, cae.bottleneck_shape) == (254, 15, (512, 3, 4))
    assert config.model.io_size == 33
    assert (mtrnn.fast_size, mtrnn.slow_size) == (100, 10)
    assert (mtrnn.io_tau, mtrnn.fast_tau, mtrnn.slow_tau) == (2.0, 5.0, 70.0)
    assert (mtrnn.feedback_rate_train, mtrnn.feedback_rate_perception,
            mtrnn.feedback_rate_generation) == (0.9, 1.0, 0.8)
    assert (train.mtrnn_optimizer, train.mtrnn_learning_rate) == ("sgd", 1e-4)
    assert train.mtrnn_gradient_clip == 0.0
    assert (train.cae_optimizer, train.cae_epochs, train.cae_momentum) == ("sgd", 1000, 0.0)
    assert train.device == "auto"


def test_quick_preset_narrows_the_cae_and_subsamples_frames_but_keeps_the_mtrnn() -> None:
    import dataclasses

    quick, paper = preset("quick"), preset("paper")
    # the same network and training feedback; only motion generation takes less live data
    assert dataclasses.replace(quick.model.mtrnn, feedback_rate_generation=0.8) == paper.model.mtrnn
    assert paper.model.mtrnn.feedback_rate_generation == 0.8 < quick.model.mtrnn.feedback_rate_generation
    assert max(quick.model.cae.channels) < max(paper.model.cae.channels)
    assert quick.train.cae_frame_stride > 1
    assert quick.train.mtrnn_optimizer == quick.train.cae_optimizer == "adam"
    assert quick.train.mtrnn_gradient_clip > 0


def test_io_layout_follows_table_ii_and_drops_disabled_modalities() -> None:
    full = Modalities().io_layout(15)
    assert [(b.name, b.start, b.stop) for b in full] == [
        ("image", 0, 15), ("motor", 15, 22), ("tactile", 22, 26), ("force", 26, 32),
        ("grip", 32, 33)]
    assert Modalities().sensor_indices(15) == tuple(range(15)) + tuple(range(22, 32))
    force_tactile = Modalities(image=False, force=True, tactile=True)
    assert [b.name for b in force_tactile.io_layout(15)] == ["motor", "tactile", "force", "grip"]
    assert force_tactile.sensor_indices(15) == tuple(range(7, 17))


def test_experiment_2_has_the_five_input_sets() -> None:
    labels = [m.label for m in EXPERIMENT_2_INPUT_SETS]
    assert labels == ["image+force+tactile", "image+force", "image+tactile", "image",
                      "force+tactile"]
    assert [m.io_size(15) for m in EXPERIMENT_2_INPUT_SETS] == [33, 29, 27, 23, 18]
    assert [Modalities.parse(label) for label in labels] == list(EXPERIMENT_2_INPUT_SETS)
    assert Modalities.parse("tactile, image,force") == Modalities()


@pytest.mark.parametrize("build, field", [
    (lambda: CAEConfig(image_height=100), "cae.image_height"),
    (lambda: CAEConfig(channels=()), "cae.channels"),
    (lambda: CAEConfig(feature_size=0), "cae.feature_size"),
    (lambda: CAEConfig(pixel_scale=0.0), "cae.pixel_scale"),
    (lambda: MTRNNConfig(slow_tau=0.5), "mtrnn.slow_tau"),
    (lambda: MTRNNConfig(feedback_rate_generation=1.2), "mtrnn.feedback_rate_generation"),
    (lambda: MTRNNConfig(fast_size=2.5), "mtrnn.fast_size"),
    (lambda: TrainConfig(cae_optimizer="rmsprop"), "train.cae_optimizer"),
    (lambda: TrainConfig(device="tpu"), "train.device"),
    (lambda: TrainConfig(mtrnn_learning_rate=-1.0), "train.mtrnn_learning_rate"),
    (lambda: TrainConfig(mtrnn_focus_weight=0.0), "train.mtrnn_focus_weight"),
    (lambda: TrainConfig(mtrnn_input_noise=-0.1), "train.mtrnn_input_noise"),
    (lambda: TrainConfig(mtrnn_input_noise_blocks=("image", "smell")), "train.mtrnn_input_noise_blocks"),
    (lambda: CAEConfig(encoder="vit"), "cae.encoder"),
    (lambda: CAEConfig(keypoints=0), "cae.keypoints"),
    (lambda: CAEConfig(keypoint_sigma=0.0), "cae.keypoint_sigma"),
    (lambda: ModelConfig(motor_space="cartesian"), "model.motor_space"),
    (lambda: ModelConfig(scaled_bound=0.95), "model.scaled_bound"),
    (lambda: ModelConfig(scaled_bound=0.0), "model.scaled_bound"),
    (lambda: Modalities(image=False, force=False, tactile=False), "modalities"),
    (lambda: Modalities.parse("image,smell"), "modalities"),
    (lambda: preset("huge"), "preset"),
])
def test_invalid_values_give_one_line_errors_naming_the_field(build, field: str) -> None:
    with pytest.raises(ConfigError) as error:
        build()
    message = str(error.value)
    assert f"'{field}'" in message and "\n" not in message


def test_json_with_unknown_missing_or_mistyped_fields_is_refused() -> None:
    document = preset("tiny").to_dict()
    unknown = json.loads(json.dumps(document))
    unknown["model"]["mtrnn"]["slow_units"] = 10
    missing = json.loads(json.dumps(document))
    del missing["train"]["seed"]
    mistyped = json.loads(json.dumps(document))
    mistyped["model"]["mtrnn"]["fast_size"] = "100"
    for bad, field in ((unknown, "model.mtrnn.slow_units"), (missing, "train.seed"),
                       (mistyped, "model.mtrnn.fast_size")):
        with pytest.raises(ConfigError, match=f"'{field}'"):
            RunConfig.from_dict(bad)
    with pytest.raises(ConfigError, match="JSON"):
        RunConfig.from_json("{not json")


def test_a_file_written_before_the_later_fields_takes_their_defaults() -> None:
    document = preset("quick").to_dict()
    for name in LATER_FIELDS:
        section = next(part for part in (document["model"], document["model"]["cae"], document["train"])
                       if name in part)
        del section[name]
    config = RunConfig.from_dict(document)
    train = config.train
    assert train.mtrnn_final_learning_rate is None and train.mtrnn_motor_weight == 1.0
    assert train.mtrnn_focus_weight == 1.0 and train.mtrnn_input_noise == 0.0
    assert config.model.motor_space == "joints" and config.model.cae.encoder == "cae"
    assert config.model.scaled_bound == 0.9
    assert config == preset("quick")


def test_with_modalities_changes_only_the_modalities() -> None:
    config = preset("quick")
    changed = config.with_modalities(Modalities(image=True, force=False, tactile=False))
    assert changed.model.io_size == 23
    assert dataclasses.replace(changed.model, modalities=Modalities()) == config.model


def test_the_model_package_never_imports_mujoco() -> None:
    import subprocess
    import sys

    code = ("import sys, toolsense.model, toolsense.model.training; "
            "sys.exit('mujoco' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
