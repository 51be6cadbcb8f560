"""Training on two synthetic families: Cs(0) self-organises, and runs resume exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from toolsense.model.checkpoint import load_model
from toolsense.model.config import Modalities
from toolsense.model.mtrnn import MTRNN
from toolsense.model.presets import preset
from toolsense.model.sequences import SequenceFormatError
from toolsense.model.training import (ProgressEvent, TrainingStateError, annealed_learning_rate,
                                      focus_step_weights, input_noise_scale, motor_loss_weights,
                                      noisy_inputs, rich_progress, train_model)


class _Interrupt(Exception):
    pass


def test_training_separates_the_two_families_in_cs0(tiny_trained) -> None:
    codes = tiny_trained.model.latent_codes
    assert [c.ingredient for c in codes] == [s.ingredient for s in tiny_trained.sequences]
    table = np.array([c.initial_slow_state for c in codes])
    families = [table[[c.ingredient == name for c in codes]] for name in ("rice", "bacon")]
    centroids = [f.mean(axis=0) for f in families]
    between = np.linalg.norm(centroids[0] - centroids[1])
    within = max(np.linalg.norm(f - c, axis=1).max() for f, c in zip(families, centroids))
    print(f"Cs(0): centroid distance {between:.3f}, largest spread {within:.3f}")
    # Margin: the families' centres are more than 5 times the largest spread apart.
    assert between > 0.1 and between > 5 * within


def test_both_losses_fall(tiny_trained) -> None:
    curves = tiny_trained.model.curves
    assert len(curves.cae_loss) == 3 and len(curves.mtrnn_loss) == 300
    assert curves.cae_loss[-1] < curves.cae_loss[0]
    assert curves.mtrnn_loss_per_value[-1] < 0.1 * curves.mtrnn_loss_per_value[0]


def test_a_reloaded_model_predicts_identically(tiny_trained) -> None:
    trained = tiny_trained.model
    loaded = load_model(tiny_trained.directory, device="cpu")
    sequence = tiny_trained.sequences[1]
    io_trained, io_loaded = trained.io_matrix(sequence), loaded.io_matrix(sequence)
    np.testing.assert_array_equal(io_trained, io_loaded)
    table = trained.initial_slow_states()
    assert torch.equal(loaded.initial_slow_states(), table)
    for alpha in (0.8, 1.0):
        first = trained.rollout(table[1:2], io_trained, alpha).predictions
        second = loaded.rollout(table[1:2], io_loaded, alpha).predictions
        assert torch.equal(first, second)
    assert torch.equal(trained.perception_losses(table, io_trained[:15]),
                       loaded.perception_losses(table, io_loaded[:15]))
    restored = loaded.split_io(io_loaded)
    np.testing.assert_allclose(restored["motor"], sequence.joints, atol=1e-5)


def test_the_learned_cs0_of_a_sequence_explains_it_best(tiny_trained) -> None:
    model = tiny_trained.model
    table = model.initial_slow_states()
    for index in (0, 1):
        observed = model.io_matrix(tiny_trained.sequences[index])[:20]
        losses = model.perception_losses(table, observed)
        own_family = [i for i, c in enumerate(model.latent_codes)
                      if c.ingredient == model.latent_codes[index].ingredient]
        assert int(losses.argmin()) in own_family


def test_a_finished_model_is_returned_without_training_again(tiny_trained) -> None:
    events: list[ProgressEvent] = []
    again = train_model(tiny_trained.sequences, preset("tiny"), tiny_trained.directory,
                        events.append)
    assert events == []
    assert torch.equal(again.mtrnn.weight, tiny_trained.model.mtrnn.weight)
    other = dataclasses.replace(preset("tiny"), train=dataclasses.replace(
        preset("tiny").train, seed=1))
    with pytest.raises(TrainingStateError, match="another configuration"):
        train_model(tiny_trained.sequences, other, tiny_trained.directory)


def test_interrupted_training_resumes_to_the_same_model(tmp_path, make_sequences) -> None:
    base = preset("tiny")
    config = dataclasses.replace(base, train=dataclasses.replace(  # with every MTRNN training setting in play
        base.train, mtrnn_epochs=60, checkpoint_every_s=0.0, mtrnn_final_learning_rate=1e-4,
        mtrnn_motor_weight=3.0, mtrnn_input_noise=0.1))
    sequences = make_sequences(config.model.cae, per_family=2, length=24)
    reference = train_model(sequences, config, tmp_path / "uninterrupted")

    def interrupt_at(stage: str, epoch: int):
        def callback(event: ProgressEvent) -> None:
            if event.stage == stage and event.completed == epoch:
                raise _Interrupt
        return callback

    out = tmp_path / "interrupted"
    for stage, epoch in (("cae", 2), ("mtrnn", 25)):
        with pytest.raises(_Interrupt):
            train_model(sequences, config, out, interrupt_at(stage, epoch))
    events: list[ProgressEvent] = []
    resumed = train_model(sequences, config, out, events.append)
    assert events[0] == ProgressEvent("encode", 1, len(sequences))
    assert [e.completed for e in events if e.stage == "mtrnn"][0] == 26
    assert torch.equal(resumed.mtrnn.weight, reference.mtrnn.weight)
    assert torch.equal(resumed.initial_slow_states(), reference.initial_slow_states())
    for a, b in zip(resumed.cae.state_dict().values(), reference.cae.state_dict().values()):
        assert torch.equal(a, b)
    assert resumed.curves == reference.curves

    changed = dataclasses.replace(config, train=dataclasses.replace(config.train,
                                                                    mtrnn_epochs=61))
    (out / "model.json").unlink()
    with pytest.raises(TrainingStateError, match="cae.safetensors: field 'config'"):
        train_model(sequences, changed, out)


def test_training_continues_from_a_finished_model(tmp_path, tiny_trained, make_sequences) -> None:
    start = tiny_trained.model
    config = dataclasses.replace(start.config, train=dataclasses.replace(
        start.config.train, mtrnn_epochs=40, mtrnn_learning_rate=1e-3, mtrnn_motor_weight=2.0))
    continued = train_model(tiny_trained.sequences, config, tmp_path / "continued", start_from=start)
    # it starts where the start model ended, not afresh: its first loss is Eq. 5 at the start
    # model's weights and Cs(0), with the new motor weight
    first = continued.curves.mtrnn_loss[0]
    targets = torch.as_tensor(np.stack([start.io_matrix(s) for s in tiny_trained.sequences]))
    at_start = start.mtrnn.sequence_losses(start.initial_slow_states(), targets,
                                           config.model.mtrnn.feedback_rate_train,
                                           motor_loss_weights(config.model, 2.0)).sum()
    assert first == pytest.approx(float(at_start.detach()), rel=1e-4)
    assert first < 0.1 * start.curves.mtrnn_loss[0]
    assert len(continued.curves.mtrnn_loss) == 40 and not continued.curves.cae_loss
    for a, b in zip(continued.cae.state_dict().values(), start.cae.state_dict().values()):
        assert torch.equal(a, b)
    assert not torch.equal(continued.mtrnn.weight, start.mtrnn.weight)
    assert train_model(tiny_trained.sequences, config, tmp_path / "continued", start_from=start).curves == continued.curves
    # the continued model says what it continued, in memory and in its folder
    assert continued.continued_from is not None and continued.continued_from.model is None
    reread = load_model(tmp_path / "continued")
    assert reread.continued_from == continued.continued_from and reread.source == str(tmp_path / "continued")
    assert load_model(tiny_trained.directory).continued_from is None

    other = make_sequences(start.config.model.cae, per_family=1, length=30)
    with pytest.raises(TrainingStateError, match="start model: field 'training_data.fingerprint'"):
        train_model(other, config, tmp_path / "other", start_from=start)
    saved_start = load_model(tiny_trained.directory)  # a model read from a folder is named by it
    with pytest.raises(TrainingStateError, match=f"{tiny_trained.directory / 'model.json'}: field 'training_data"):
        train_model(other, config, tmp_path / "other", start_from=saved_start)
    wider = dataclasses.replace(config, model=dataclasses.replace(config.model, mtrnn=dataclasses.replace(
        config.model.mtrnn, fast_size=13)))
    with pytest.raises(TrainingStateError, match="field 'config.model'"):
        train_model(tiny_trained.sequences, wider, tmp_path / "wider", start_from=start)
    # the feedback rates of Eq. 4 say how the network is run, not what it is: they may change
    rates = dataclasses.replace(config, model=dataclasses.replace(config.model, mtrnn=dataclasses.replace(
        config.model.mtrnn, feedback_rate_train=0.5, feedback_rate_generation=0.5)),
        train=dataclasses.replace(config.train, mtrnn_epochs=2))
    assert train_model(tiny_trained.sequences, rates, tmp_path / "rates",
                       start_from=start).config.model.mtrnn.feedback_rate_train == 0.5


def test_the_learning_rate_anneals_from_the_first_epoch_to_the_last() -> None:
    train = dataclasses.replace(preset("tiny").train, mtrnn_learning_rate=1e-2, mtrnn_epochs=101,
                                mtrnn_final_learning_rate=1e-4)
    rates = [annealed_learning_rate(train, epoch) for epoch in range(101)]
    assert rates[0] == pytest.approx(1e-2) and rates[-1] == pytest.approx(1e-4)
    assert rates[50] == pytest.approx(0.5 * (1e-2 + 1e-4))
    assert all(a > b for a, b in zip(rates, rates[1:]))
    constant = dataclasses.replace(train, mtrnn_final_learning_rate=None)
    assert {annealed_learning_rate(constant, epoch) for epoch in range(101)} == {1e-2}


def test_weighting_the_motor_error_makes_the_motor_prediction_closer(tmp_path, make_sequences) -> None:
    base = preset("tiny")
    sequences = make_sequences(base.model.cae, per_family=2, length=24)
    weights = motor_loss_weights(base.model, 10.0)
    motor = [i for block in base.model.io_layout if block.name in ("motor", "grip")
             for i in range(block.start, block.stop)]
    assert torch.equal(weights[motor], torch.full((len(motor),), 10.0))
    assert int((weights == 1.0).sum()) == base.model.io_size - len(motor)

    def motor_error(motor_weight: float) -> float:
        config = dataclasses.replace(base, train=dataclasses.replace(base.train, mtrnn_motor_weight=motor_weight))
        model = train_model(sequences, config, tmp_path / f"weight_{motor_weight}")
        targets = torch.as_tensor(np.stack([model.io_matrix(s) for s in sequences]))
        predictions = model.rollout(model.initial_slow_states(), targets, 1.0).predictions
        steps = min(predictions.shape[1], targets.shape[1] - 1)
        return float(((predictions[:, :steps] - targets[:, 1:steps + 1])[..., motor] ** 2).mean())

    assert motor_error(10.0) < motor_error(1.0)


def test_weighting_the_focus_steps_makes_the_prediction_there_closer(tmp_path, make_sequences) -> None:
    base = preset("tiny")
    focus = np.zeros(24, dtype=bool)
    focus[14:20] = True
    sequences = [dataclasses.replace(s, focus=focus) for s in make_sequences(base.model.cae, per_family=2, length=24)]
    with_weight = dataclasses.replace(base.train, mtrnn_focus_weight=10.0)
    weights = focus_step_weights(sequences, with_weight)
    assert weights.shape == (4, 24) and set(weights[:, 14:20].flatten().tolist()) == {10.0}
    assert set(weights[:, :14].flatten().tolist()) | set(weights[:, 20:].flatten().tolist()) == {1.0}
    assert focus_step_weights(sequences, base.train) is None  # 1: every step alike, as published

    def focus_error(focus_weight: float) -> float:
        config = dataclasses.replace(base, train=dataclasses.replace(base.train, mtrnn_focus_weight=focus_weight))
        model = train_model(sequences, config, tmp_path / f"focus_{focus_weight}")
        targets = torch.as_tensor(np.stack([model.io_matrix(s) for s in sequences]))
        predictions = model.rollout(model.initial_slow_states(), targets, 1.0).predictions  # [:, t]: datum t + 1
        return float(((predictions[:, 13:19] - targets[:, 14:20]) ** 2).mean())

    assert focus_error(10.0) < focus_error(1.0)
    unmarked = [sequences[0], dataclasses.replace(sequences[2], focus=None)]
    with pytest.raises(SequenceFormatError, match=rf"sequence {unmarked[1].name}\.focus: train\.mtrnn_focus_weight is 10"):
        train_model(unmarked, dataclasses.replace(base, train=with_weight), tmp_path / "unmarked")
    with pytest.raises(SequenceFormatError, match=r"\.focus: expected bool \(24,\)"):
        train_model([dataclasses.replace(sequences[0], focus=focus[:20])], base, tmp_path / "short")


def test_an_input_set_without_images_trains_no_cae(tmp_path, make_sequences) -> None:
    config = preset("tiny", Modalities(image=False, force=True, tactile=True))
    sequences = make_sequences(config.model.cae, per_family=2, length=20)
    model = train_model(sequences, dataclasses.replace(config, train=dataclasses.replace(
        config.train, mtrnn_epochs=20)), tmp_path)
    assert model.cae is None and model.config.model.io_size == 18
    loaded = load_model(tmp_path, modalities=config.model.modalities)
    assert loaded.cae is None
    np.testing.assert_array_equal(loaded.io_matrix(sequences[0]), model.io_matrix(sequences[0]))
    with pytest.raises(ValueError, match="without the image modality"):
        loaded.encode_images(sequences[0].image)


def test_a_model_with_a_smaller_scaled_bound_keeps_its_data_within_it(tmp_path, make_sequences) -> None:
    config = preset("tiny", Modalities(image=False, force=True, tactile=True))
    config = dataclasses.replace(config, model=dataclasses.replace(config.model, scaled_bound=0.6),
                                 train=dataclasses.replace(config.train, mtrnn_epochs=5))
    sequences = make_sequences(config.model.cae, per_family=2, length=20)
    model = train_model(sequences, config, tmp_path)
    scaled = np.concatenate([model.io_matrix(sequence) for sequence in sequences])
    assert np.isclose(np.abs(scaled).max(), 0.6, atol=1e-6)
    loaded = load_model(tmp_path)
    assert loaded.config.model.scaled_bound == 0.6
    np.testing.assert_array_equal(loaded.io_matrix(sequences[0]), model.io_matrix(sequences[0]))


def test_malformed_sequences_are_refused(tmp_path, make_sequences) -> None:
    config = preset("tiny")
    good = make_sequences(config.model.cae, per_family=1, length=12)
    short = make_sequences(config.model.cae, per_family=1, length=10)[:1]
    with pytest.raises(SequenceFormatError, match="same length"):
        train_model(good + short, config, tmp_path)
    bad_image = dataclasses.replace(good[0], image=good[0].image.astype(np.float32))
    with pytest.raises(SequenceFormatError, match=r"sequence 0 \(family0-0\)\.image"):
        train_model([bad_image], config, tmp_path)
    force = good[1].force.copy()
    force[3, 2] = np.nan
    with pytest.raises(SequenceFormatError, match=r"\.force: contains NaN"):
        train_model([good[0], dataclasses.replace(good[1], force=force)], config, tmp_path)
    with pytest.raises(SequenceFormatError, match="none given"):
        train_model([], config, tmp_path)


def test_the_mtrnn_runs_at_the_faster_thread_count_which_changes_nothing(tmp_path, make_sequences) -> None:
    """The MTRNN's thread count is chosen by timing, so it must not change the result: the gradient
    at the quick preset's sizes and a whole tiny MTRNN training come out bit for bit the same at 1
    and 2 threads."""
    before = torch.get_num_threads()
    config = preset("quick").model
    mtrnn = MTRNN(config.io_size, config.mtrnn, generator=torch.Generator().manual_seed(1))
    targets = torch.rand(48, 434, config.io_size, generator=torch.Generator().manual_seed(0)) * 1.8 - 0.9
    gradients = []
    for threads in (1, 2):
        torch.set_num_threads(threads)
        slow = torch.zeros(48, config.mtrnn.slow_size, requires_grad=True)
        mtrnn.weight.grad = None
        mtrnn.sequence_losses(slow, targets, 0.9).sum().backward()
        gradients.append((mtrnn.weight.grad.clone(), slow.grad.clone()))
    assert all(torch.equal(a, b) for a, b in zip(*gradients))

    # without images (the CAE's convolutions are another matter: they follow the process's count)
    tiny = preset("tiny", Modalities(image=False, force=True, tactile=True))
    sequences = make_sequences(tiny.model.cae, per_family=2, length=20)
    models, notes = [], []
    for threads in (1, 2):
        torch.set_num_threads(threads)
        events: list[ProgressEvent] = []
        models.append(train_model(sequences, tiny, tmp_path / f"threads{threads}", events.append))
        notes.append([e.note for e in events if e.note is not None])
    torch.set_num_threads(before)
    assert notes[0] == [] and len(notes[1]) == 1 and notes[1][0].startswith("mtrnn: ")  # it says what it chose
    assert torch.get_num_threads() == before
    assert torch.equal(models[0].mtrnn.weight, models[1].mtrnn.weight) and models[0].curves == models[1].curves


def test_rich_progress_accepts_events() -> None:
    with rich_progress() as callback:
        callback(ProgressEvent("cae", 1, 2, 0.5))
        callback(ProgressEvent("cae", 2, 2, 0.25))
        callback(ProgressEvent("encode", 1, 1))
        callback(ProgressEvent("threads", 0, 5, note="mtrnn: 1 CPU thread (70 ms per gradient, against 190 at 2)"))


def test_input_noise_falls_on_the_chosen_blocks_and_leaves_the_targets_clean() -> None:
    base = preset("tiny")
    config = dataclasses.replace(base.train, mtrnn_input_noise=0.2, mtrnn_input_noise_blocks=("image", "motor"))
    scale = input_noise_scale(base.model, config)
    layout = {block.name: block for block in base.model.io_layout}
    noisy = [i for name in ("image", "motor") for i in range(layout[name].start, layout[name].stop)]
    assert torch.equal(scale[noisy], torch.full((len(noisy),), 0.2))
    assert int((scale == 0).sum()) == base.model.io_size - len(noisy)

    targets = torch.rand(6, 400, base.model.io_size) * 1.8 - 0.9
    kept = targets.clone()
    inputs = noisy_inputs(targets, scale, seed=4)
    assert torch.equal(targets, kept)  # the targets themselves are never touched
    difference = inputs - targets
    assert float(difference[..., noisy].std()) == pytest.approx(0.2, rel=0.05)
    assert float(difference[..., scale == 0].abs().max()) == 0.0
    assert torch.equal(noisy_inputs(targets, scale, seed=4), inputs)  # one seed, one draw
    assert not torch.equal(noisy_inputs(targets, scale, seed=5), inputs)
    assert noisy_inputs(targets, torch.zeros_like(scale), seed=4) is None


def test_a_model_fed_perturbed_motor_values_learns_to_answer_them(tmp_path, make_sequences) -> None:
    """Recovery demonstrations: fed the perturbed commands and asked for the demonstrated ones,
    the network's next motor values come closer to the demonstration than a model trained on
    clean data only, when both are fed the same perturbed motor values."""
    base = preset("tiny")
    clean = make_sequences(base.model.cae, per_family=2, length=24)
    rng = np.random.default_rng(0)
    perturbed = [dataclasses.replace(s, motor_input=(s.joints + rng.normal(0.0, 0.15, s.joints.shape)).astype(np.float32))
                 for s in clean]
    plain = train_model(clean, base, tmp_path / "clean")
    recovering = train_model(perturbed, base, tmp_path / "recovery")
    assert plain.data_fingerprint != recovering.data_fingerprint
    motor = [i for block in base.model.io_layout if block.name == "motor" for i in range(block.start, block.stop)]

    def motor_error(model) -> float:
        fed = torch.as_tensor(np.stack([model.io_matrix(s.fed()) for s in perturbed]))
        wanted = torch.as_tensor(np.stack([model.io_matrix(s) for s in perturbed]))
        predictions = model.rollout(model.initial_slow_states(), fed, 1.0).predictions
        steps = min(predictions.shape[1], wanted.shape[1] - 1)
        return float(((predictions[:, :steps] - wanted[:, 1:steps + 1])[..., motor] ** 2).mean())

    assert motor_error(recovering) < motor_error(plain)


def test_a_cae_trained_under_bfloat16_learns_as_float32_does_and_saves_float32(tmp_path, make_sequences) -> None:
    from toolsense.model.config import ConfigError

    config = preset("tiny")
    config = dataclasses.replace(config, train=dataclasses.replace(config.train, mtrnn_epochs=2, cae_epochs=4))
    sequences = make_sequences(config.model.cae, per_family=2, length=20)
    finals = {}
    for precision in ("float32", "bfloat16"):
        chosen = dataclasses.replace(config, train=dataclasses.replace(config.train, cae_precision=precision))
        model = train_model(sequences, chosen, tmp_path / precision)
        curve = model.curves.cae_loss_per_value
        assert curve[-1] < curve[0]
        finals[precision] = curve[-1]
        assert all(p.dtype == torch.float32 for p in model.cae.parameters())
        loaded = load_model(tmp_path / precision)
        assert loaded.config.train.cae_precision == precision
        np.testing.assert_array_equal(loaded.encode_images(sequences[0].image), model.encode_images(sequences[0].image))
    assert finals["bfloat16"] == pytest.approx(finals["float32"], rel=0.25)
    with pytest.raises(ConfigError, match="train.cae_precision"):
        dataclasses.replace(config.train, cae_precision="float16")
