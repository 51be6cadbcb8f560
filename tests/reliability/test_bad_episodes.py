"""Damaged or hand-edited episode files end in one line of DatasetError naming file and field."""

from __future__ import annotations

import copy
import json
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays
from refusals import (FUZZ, garbage, json_text, json_values, loaded_or_refused, refused,
                      snapshot)

from toolsense.data.episodes import (DatasetError, Episode, EpisodeMeta, list_episodes,
                                     read_episode, write_episode)
from toolsense.experiments.datasets import load_sequences

STIR, MOTION = 2, 3
STEPS = STIR + MOTION
HEIGHT, WIDTH = 4, 6
DATASETS = ("obs/image", "obs/joints", "obs/grip", "obs/force", "obs/tactile", "action/command",
            "sim/qpos", "sim/state_reset", "sim/state_motion", "sim/command_motion")
META_FIELDS = [name for name in EpisodeMeta.__dataclass_fields__]


def tiny_episode(rng: np.random.Generator) -> Episode:
    """A valid episode of 5 steps with 4 x 6 images, built without a simulator."""
    meta = EpisodeMeta(ingredient="rice", kind="granular", amount=300.0, unit="ml", seed=3,
                       repetition=0, stir_steps=STIR, motion_steps=MOTION, preset="tiny",
                       success=True, ingredient_entry={"name": "rice"},
                       world_config={"timestep": 0.005}, demonstrator={"tool": "ladle"},
                       stages={"failure": ""})
    obs = {"image": rng.integers(0, 256, (STEPS, HEIGHT, WIDTH, 3), dtype=np.uint8),
           **{key: rng.normal(size=(STEPS, size)).astype(np.float32)
              for key, size in (("joints", 7), ("grip", 1), ("force", 6), ("tactile", 4))}}
    return Episode(meta, obs, rng.normal(size=(STEPS, 8)).astype(np.float32),
                   qpos=rng.normal(size=(STEPS, 9)).astype(np.float32),
                   state_reset=rng.normal(size=20), state_motion=rng.normal(size=20),
                   command_motion=rng.normal(size=8))


@pytest.fixture(scope="module")
def good_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = write_episode(tmp_path_factory.mktemp("episode") / "rice_300_rep0.h5",
                         tiny_episode(np.random.default_rng(0)))
    assert read_episode(path).steps == STEPS
    return path


@contextmanager
def copy_of(good: Path, name: str = "rice_300_rep0.h5") -> Iterator[Path]:
    """A private copy of the good episode in a fresh folder, for one generated case."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        shutil.copyfile(good, path)
        yield path


def read_or_refuse(path: Path, *names: object) -> Episode | None:
    """Read ``path`` both ways; both must load, or refuse naming the file; nothing may change."""
    before = snapshot(path.parent)
    episodes = [loaded_or_refused(DatasetError, lambda: read_episode(path, images=images),
                                  path, *names) for images in (True, False)]
    assert snapshot(path.parent) == before
    if episodes[0] is not None:
        _check_usable(episodes[0])
    return episodes[0]


@settings(FUZZ, max_examples=50)
@given(content=garbage)
def test_bytes_that_are_not_hdf5_are_refused(good_file: Path, content: bytes) -> None:
    with copy_of(good_file) as path:
        path.write_bytes(content)
        refused(DatasetError, lambda: read_episode(path), path)


@settings(FUZZ, max_examples=40)
@given(fraction=st.floats(0.0, 0.999))
def test_a_truncated_file_is_refused(good_file: Path, fraction: float) -> None:
    with copy_of(good_file) as path:
        data = path.read_bytes()
        path.write_bytes(data[:int(len(data) * fraction)])
        refused(DatasetError, lambda: read_episode(path), path)


@settings(FUZZ, max_examples=60)
@given(data=st.data())
def test_flipped_bytes_load_or_are_refused(good_file: Path, data) -> None:
    with copy_of(good_file) as path:
        content = bytearray(path.read_bytes())
        for _ in range(data.draw(st.integers(1, 8))):
            content[data.draw(st.integers(0, len(content) - 1))] ^= data.draw(st.integers(1, 255))
        path.write_bytes(bytes(content))
        read_or_refuse(path)


dtypes = st.sampled_from(["f4", "f8", "f2", "i4", "u1", "i8", "?", "c8", "S3",
                          [("a", "f4"), ("b", "i2")]])


@st.composite
def replacement_arrays(draw) -> np.ndarray:
    shape = draw(st.one_of(st.sampled_from([(STEPS, 7), (STEPS, 8), (STEPS, 1), (STEPS - 1, 8),
                                            (STEPS, HEIGHT, WIDTH, 3), (STEPS, 0, 0, 3), (20,),
                                            (8,), (), (0,)]),
                           array_shapes(min_dims=0, max_dims=4, max_side=6)))
    dtype = np.dtype(draw(dtypes))
    if dtype.kind in "fc":
        return draw(arrays(dtype, shape, elements=st.floats(allow_nan=True, allow_infinity=True,
                                                            width=32 if dtype.itemsize <= 4 else 64)
                           if dtype.kind == "f" and dtype.itemsize >= 4 else None))
    return draw(arrays(dtype, shape))


@settings(FUZZ, max_examples=150)
@given(name=st.sampled_from(DATASETS), value=replacement_arrays())
def test_a_dataset_of_another_shape_dtype_or_value_is_named(good_file: Path, name: str,
                                                            value: np.ndarray) -> None:
    with copy_of(good_file) as path:
        with h5py.File(path, "a") as f:
            del f[name]
            f.create_dataset(name, data=value)
        read_or_refuse(path)


@settings(FUZZ, max_examples=40)
@given(name=st.sampled_from(DATASETS + ("obs", "action", "sim")),
       how=st.sampled_from(["delete", "group", "scalar", "link"]))
def test_a_missing_or_misplaced_dataset_is_named(good_file: Path, name: str, how: str) -> None:
    with copy_of(good_file) as path:
        with h5py.File(path, "a") as f:
            del f[name]
            if how == "group":
                f.create_group(name)
            elif how == "scalar":
                f[name] = 1.0
            elif how == "link":
                f[name] = h5py.ExternalLink("/etc/hostname", "/x")
        episode = read_or_refuse(path)
        if not name.startswith("sim"):
            assert episode is None


@settings(FUZZ, max_examples=40)
@given(value=st.one_of(json_values.filter(lambda v: v is not None),
                       st.sampled_from([np.array([1, 2]), b"1", np.float64("nan"), 2**62, -1])))
def test_a_bad_format_version_is_named(good_file: Path, value: Any) -> None:
    with copy_of(good_file) as path:
        with h5py.File(path, "a") as f:
            try:
                f.attrs["format_version"] = value
            except (TypeError, ValueError):
                return  # h5py cannot store it, so no file can hold it
        if isinstance(value, int) and not isinstance(value, bool) and value == 1:
            return
        read_or_refuse(path, "'format_version'")


def _meta(good: Path) -> dict[str, Any]:
    with h5py.File(good, "r") as f:
        return json.loads(f.attrs["meta"])


@settings(FUZZ, max_examples=150)
@given(field=st.sampled_from(META_FIELDS), value=json_values,
       how=st.sampled_from(["replace", "drop"]))
def test_any_change_to_the_metadata_loads_or_names_the_field(good_file: Path, field: str,
                                                              value: Any, how: str) -> None:
    meta = _meta(good_file)
    if how == "drop":
        del meta[field]
    else:
        meta[field] = value
    with copy_of(good_file) as path:
        with h5py.File(path, "a") as f:
            f.attrs["meta"] = json_text(meta)
        # another valid length is refused by the first dataset that no longer fits it
        read_or_refuse(path, "field '" if field.endswith("_steps") and how == "replace" else "'meta")


@settings(FUZZ, max_examples=40)
@given(raw=st.one_of(garbage.map(lambda b: b.decode("utf-8", "replace")), json_values.map(json_text),
                     st.sampled_from([np.array([1.0, 2.0]), np.int64(3), b"\xff\xfe"])))
def test_metadata_that_is_not_a_json_object_is_refused(good_file: Path, raw: Any) -> None:
    with copy_of(good_file) as path:
        with h5py.File(path, "a") as f:
            try:
                f.attrs["meta"] = raw
            except (TypeError, ValueError):
                return
        read_or_refuse(path, "'meta")


@settings(FUZZ, max_examples=20)
@given(key=st.text(min_size=1, max_size=8).filter(lambda k: k not in META_FIELDS),
       value=json_values)
def test_an_unknown_metadata_field_is_named(good_file: Path, key: str, value: Any) -> None:
    meta = dict(_meta(good_file), **{key: value})
    with copy_of(good_file) as path:
        with h5py.File(path, "a") as f:
            f.attrs["meta"] = json_text(meta)
        refused(DatasetError, lambda: read_episode(path), path, "unknown")


def test_an_invalid_episode_never_replaces_a_good_one(good_file: Path, tmp_path: Path) -> None:
    target = tmp_path / "rice_300_rep0.h5"
    shutil.copyfile(good_file, target)
    before = snapshot(tmp_path)
    broken = tiny_episode(np.random.default_rng(1))
    broken.obs = dict(broken.obs, force=np.full((STEPS, 6), np.nan, np.float32))
    refused(DatasetError, lambda: write_episode(target, broken), target, "'obs/force'")
    broken = copy.copy(broken)
    broken.obs = dict(broken.obs, force=np.zeros((STEPS, 6), np.float32))
    broken.command = np.zeros((STEPS + 1, 8), np.float32)
    refused(DatasetError, lambda: write_episode(target, broken), target, "'action/command'")
    assert snapshot(tmp_path) == before


def test_a_dataset_folder_that_is_not_one_is_refused(tmp_path: Path) -> None:
    refused(DatasetError, lambda: list_episodes(tmp_path / "none"), "none")
    (tmp_path / "file.h5").write_bytes(b"")
    refused(DatasetError, lambda: list_episodes(tmp_path / "file.h5"), "file.h5")
    refused(DatasetError, lambda: load_sequences(tmp_path / "none", HEIGHT, WIDTH), "none")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / ".rice_300_rep0.part.h5").write_bytes(b"half")  # an unfinished write: not listed
    refused(DatasetError, lambda: load_sequences(empty, HEIGHT, WIDTH), "empty", "no episodes")


@settings(FUZZ, max_examples=30)
@given(damage=st.sampled_from(["garbage", "length", "image size", "nan", "folder"]),
       size=st.sampled_from([(HEIGHT, WIDTH), (2, 3), (3, 3), (8, 12), (1, 1)]))
def test_a_dataset_with_one_bad_episode_is_refused_naming_it(good_file: Path, damage: str,
                                                             size: tuple[int, int]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        shutil.copyfile(good_file, root / "a.h5")
        bad = root / "b.h5"
        if damage == "folder":
            bad.mkdir()
        elif damage == "garbage":
            bad.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
        else:
            episode = tiny_episode(np.random.default_rng(2))
            if damage == "length":
                episode.meta.motion_steps += 1
                episode.obs = {k: np.concatenate([v, v[:1]]) for k, v in episode.obs.items()}
                episode.command = np.concatenate([episode.command, episode.command[:1]])
                episode.qpos = np.concatenate([episode.qpos, episode.qpos[:1]])
            elif damage == "image size":
                episode.obs["image"] = np.zeros((STEPS, 5, 7, 3), np.uint8)
            write_episode(bad, episode)
            if damage == "nan":
                with h5py.File(bad, "a") as f:
                    f["obs/grip"][1, 0] = np.nan
        before = snapshot(root)
        sequences = loaded_or_refused(DatasetError, lambda: load_sequences(root, *size), root)
        assert snapshot(root) == before
        assert sequences is None, "a dataset with a damaged episode loaded"
        if damage in ("garbage", "folder", "nan"):
            refused(DatasetError, lambda: load_sequences(root, HEIGHT, WIDTH), bad)


@settings(FUZZ, max_examples=15)
@given(size=st.sampled_from([(HEIGHT, WIDTH), (2, 3), (1, 1), (3, 3), (0, 1), (8, 12)]))
def test_a_good_dataset_loads_at_its_size_or_names_the_image_field(good_file: Path,
                                                                   size: tuple[int, int]) -> None:
    with copy_of(good_file) as path:
        sequences = loaded_or_refused(DatasetError, lambda: load_sequences(path.parent, *size),
                                      path, "'obs/image'")
        if sequences is not None:
            assert sequences[0].image.shape == (STEPS, *size, 3)
            sequences[0].validate(_cae(size))


def _cae(size: tuple[int, int]):
    from types import SimpleNamespace

    return SimpleNamespace(image_height=size[0], image_width=size[1])


def _check_usable(episode: Episode) -> None:
    """What the loaders promise about an accepted episode."""
    meta = episode.meta
    assert isinstance(meta.ingredient, str) and meta.ingredient and isinstance(meta.unit, str)
    assert isinstance(meta.amount, (int, float)) and not isinstance(meta.amount, bool)
    assert np.isfinite(meta.amount) and meta.amount > 0
    assert episode.command.shape == (meta.steps, 8) and np.isfinite(episode.command).all()
    for key, size in (("joints", 7), ("grip", 1), ("force", 6), ("tactile", 4)):
        values = episode.obs[key]
        assert values.shape == (meta.steps, size) and values.dtype == np.float32
        assert np.isfinite(values).all()
    image = episode.obs["image"]
    assert image.dtype == np.uint8 and image.ndim == 4 and image.shape[0] == meta.steps
    assert min(image.shape[1:]) >= 1 and image.shape[3] == 3
    for value in (episode.qpos, episode.state_reset, episode.state_motion, episode.command_motion):
        assert value is None or (isinstance(value, np.ndarray) and value.dtype.kind == "f"
                                 and np.isfinite(value).all())
    assert episode.command_motion is None or episode.command_motion.shape == (8,)
