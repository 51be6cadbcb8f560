"""Malformed ingredient files end in one line of IngredientError naming the file and field."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from refusals import (FUZZ, garbage, json_values, loaded_or_refused, numbers, refused, snapshot,
                      toml_value, toml_without_nulls)

from toolsense.world.ingredients import Catalogue, IngredientError, load_catalogue, parse_catalogue

WHERE = "user/ingredients.toml"

GRAINS = {"name": "rice", "kind": "granular", "trained": True, "amounts": [300, 600],
          "bulk_density": 0.85, "friction": 0.7, "condim": 4, "color": [0.97, 0.97, 0.94],
          "particle_radius": 0.009, "description": "heavy smooth grains, white"}
BLOCK = {"name": "bread", "kind": "block", "trained": True, "amounts": [1, 2],
         "block_mass": 0.04, "block_size": [0.075, 0.05, 0.028], "friction": 0.8,
         "stiffness": 0.9, "color": [0.72, 0.38, 0.28], "shape": "box"}
REQUIRED = {"granular": ("name", "kind", "bulk_density", "friction", "color", "particle_radius"),
            "block": ("name", "kind", "block_mass", "friction", "color", "block_size")}
NUMBER_RANGES = {"bulk_density": (0.05, 3.0), "particle_radius": (0.002, 0.02),
                 "block_mass": (0.002, 1.0), "friction": (0.0, 3.0), "stiffness": (0.01, 1.0)}


def catalogue_text(*entries: dict[str, Any], top: dict[str, Any] | None = None) -> str:
    lines = [f"{toml_value(key)} = {toml_value(value)}" for key, value in (top or {}).items()]
    for entry in entries:
        lines.append("[[ingredient]]")
        lines += [f"{toml_value(key)} = {toml_value(value)}" for key, value in entry.items()]
    return "\n".join(lines) + "\n"


def test_the_unmutated_entries_load() -> None:
    catalogue = parse_catalogue(catalogue_text(GRAINS, BLOCK), WHERE)
    assert catalogue.names() == ["rice", "bread"]


@settings(FUZZ, max_examples=60)
@given(content=garbage)
def test_garbage_bytes_are_refused_naming_the_file(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mine.toml"
        path.write_bytes(content)
        before = snapshot(Path(folder))
        refused(IngredientError, lambda: load_catalogue(path), path)
        assert snapshot(Path(folder)) == before


def test_a_folder_or_a_missing_file_is_refused_naming_it(tmp_path: Path) -> None:
    refused(IngredientError, lambda: load_catalogue(tmp_path), tmp_path, "cannot read")
    refused(IngredientError, lambda: load_catalogue(tmp_path / "none.toml"), "none.toml")


entries = st.sampled_from([GRAINS, BLOCK])
value_for_field = json_values.map(toml_without_nulls)


@settings(FUZZ, max_examples=150)
@given(base=entries, field=st.sampled_from(sorted(set(GRAINS) | set(BLOCK) | {"shape"})),
       value=value_for_field)
def test_any_value_in_any_field_loads_or_names_the_field(base: dict, field: str, value: Any) -> None:
    entry = dict(base, **{field: value})
    catalogue = loaded_or_refused(IngredientError,
                                  lambda: parse_catalogue(catalogue_text(entry), WHERE),
                                  WHERE, f"'{field}'")
    if catalogue is not None:  # whatever was accepted is a usable, in-range ingredient
        _check_usable(catalogue)


@settings(FUZZ, max_examples=80)
@given(base=entries, field=st.sampled_from(sorted(NUMBER_RANGES)), data=st.data())
def test_numbers_out_of_range_or_not_finite_are_refused(base: dict, field: str, data) -> None:
    low, high = NUMBER_RANGES[field]
    value = data.draw(st.one_of(
        numbers.filter(lambda v: not isinstance(v, bool) and not low <= v <= high),
        st.sampled_from([float("nan"), float("inf"), "0.5", True, [0.5]])))
    kind_fields = REQUIRED[base["kind"]]
    if field not in kind_fields and field not in ("friction", "stiffness"):
        return  # a field of the other kind: refused as foreign, covered below
    entry = dict(base, **{field: value})
    refused(IngredientError, lambda: parse_catalogue(catalogue_text(entry), WHERE),
            WHERE, f"'{field}'", repr(base["name"]))


@settings(FUZZ, max_examples=30)
@given(base=entries, data=st.data())
def test_a_missing_required_field_is_named(base: dict, data) -> None:
    field = data.draw(st.sampled_from(REQUIRED[base["kind"]]))
    entry = {key: value for key, value in base.items() if key != field}
    refused(IngredientError, lambda: parse_catalogue(catalogue_text(entry), WHERE),
            WHERE, f"'{field}'")


@settings(FUZZ, max_examples=30)
@given(base=entries, key=st.text(min_size=1, max_size=10).filter(
    lambda k: k not in set(GRAINS) | set(BLOCK) | {"shape", "stiffness"}), value=value_for_field)
def test_an_unknown_field_is_named(base: dict, key: str, value: Any) -> None:
    entry = dict(base, **{key: value})
    refused(IngredientError, lambda: parse_catalogue(catalogue_text(entry), WHERE),
            WHERE, "unknown field")


@settings(FUZZ, max_examples=20)
@given(base=entries, other=entries)
def test_a_name_defined_twice_is_refused(base: dict, other: dict) -> None:
    again = dict(other, name=base["name"])
    refused(IngredientError, lambda: parse_catalogue(catalogue_text(base, again), WHERE),
            WHERE, repr(base["name"]), "defined twice")


@settings(FUZZ, max_examples=30)
@given(key=st.text(min_size=1, max_size=10).filter(lambda k: k != "ingredient"), value=value_for_field)
def test_an_unknown_top_level_key_is_refused(key: str, value: Any) -> None:
    refused(IngredientError, lambda: parse_catalogue(catalogue_text(GRAINS, top={key: value}), WHERE),
            WHERE, "top-level")


@settings(FUZZ, max_examples=30)
@given(value=value_for_field)
def test_ingredient_must_be_an_array_of_tables(value: Any) -> None:
    text = f"ingredient = {toml_value(value)}\n"
    refused(IngredientError, lambda: parse_catalogue(text, WHERE), WHERE)


def _check_usable(catalogue: Catalogue) -> None:
    import math

    for ingredient in catalogue:
        assert isinstance(ingredient.name, str) and ingredient.amounts
        assert all(isinstance(a, float) and math.isfinite(a) and a > 0 for a in ingredient.amounts)
        assert isinstance(ingredient.condim, int) and not isinstance(ingredient.condim, bool)
        for value in (ingredient.friction, ingredient.stiffness, *ingredient.color):
            assert isinstance(value, float) and math.isfinite(value)
        if ingredient.kind.is_particles:
            assert ingredient.count_for(ingredient.amounts[-1], 0.6) >= 1
