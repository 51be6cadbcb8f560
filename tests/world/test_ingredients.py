"""The ingredient catalogue: shipped contents, user files, one-line errors naming file/ingredient/field."""

from __future__ import annotations

import dataclasses

import pytest

from toolsense.world.ingredients import (Catalogue, IngredientError, Kind, catalogue_toml, default_catalogue,
                                         load_catalogue, parse_catalogue, random_ingredients)

GOOD = '''
[[ingredient]]
name = "lentil soup"
kind = "liquid"
bulk_density = 1.05
color = [0.6, 0.4, 0.1]
particle_radius = 0.008
amounts = [600]
'''


def test_shipped_catalogue_has_the_paper_training_set_and_nine_untrained(catalogue):
    trained = {ing.name for ing in catalogue.trained()}
    assert trained == {"sesame", "rice", "dog food", "bacon", "corn", "bread"}
    untrained = catalogue.untrained()
    assert len(untrained) == 9
    kinds = sorted(ing.kind.value for ing in untrained)
    assert kinds == ["block"] * 3 + ["granular"] * 3 + ["liquid"] * 3
    for ing in catalogue.trained():
        expected = [300.0, 600.0] if ing.kind.is_particles else [1.0, 2.0]
        assert list(ing.amounts) == expected
    assert all(ing.best_tool == ("turner" if ing.kind is Kind.BLOCK else "ladle") for ing in catalogue)


def test_amounts_set_counts_and_weight_follows_bulk_density(catalogue):
    rice, bran = catalogue["rice"], catalogue["roasted bran"]
    assert rice.count_for(600, 0.6) == pytest.approx(2 * rice.count_for(300, 0.6), abs=1)
    rice_mass = rice.count_for(600, 0.6) * rice.particle_mass(0.6)
    assert rice_mass == pytest.approx(0.600 * 0.85, rel=0.03)  # 600 ml at 0.85 g/ml
    assert bran.count_for(600, 0.6) * bran.particle_mass(0.6) == pytest.approx(0.600 * 0.30, rel=0.05)
    assert catalogue["bread"].count_for(2, 0.6) == 2


def test_user_file_adds_ingredients(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD)
    merged = default_catalogue(path)
    assert "lentil soup" in merged and "rice" in merged
    assert merged["lentil soup"].kind is Kind.LIQUID and merged["lentil soup"].condim == 1


@pytest.mark.parametrize("text, field", [
    (GOOD.replace('kind = "liquid"', 'kind = "gas"'), "kind"),
    (GOOD.replace("bulk_density = 1.05", "bulk_density = -1"), "bulk_density"),
    (GOOD.replace("bulk_density = 1.05\n", ""), "bulk_density"),
    (GOOD.replace("color = [0.6, 0.4, 0.1]", "color = [0.6, 0.4]"), "color"),
    (GOOD.replace("color = [0.6, 0.4, 0.1]", "color = [0.6, 0.4, 7]"), "color"),
    (GOOD.replace("particle_radius = 0.008", 'particle_radius = "big"'), "particle_radius"),
    (GOOD.replace("amounts = [600]", "amounts = []"), "amounts"),
    (GOOD + "wobble = 3\n", "wobble"),
    (GOOD.replace("particle_radius = 0.008", "particle_radius = 0.008\nblock_size = [0.1, 0.1, 0.1]"), "block_size"),
])
def test_malformed_entry_names_file_ingredient_and_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(IngredientError) as info:
        load_catalogue(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message and "lentil soup" in message and repr(field) in message


def test_unreadable_or_invalid_toml_is_one_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[[ingredient]\nname = ")
    with pytest.raises(IngredientError, match="not valid TOML") as info:
        load_catalogue(path)
    assert str(path) in str(info.value)
    with pytest.raises(IngredientError, match="cannot read"):
        load_catalogue(tmp_path / "missing.toml")


def test_duplicate_names_and_unknown_lookups():
    with pytest.raises(IngredientError, match="defined twice"):
        parse_catalogue(GOOD + GOOD, "dup.toml")
    with pytest.raises(IngredientError, match="unknown ingredient 'caviar'"):
        parse_catalogue(GOOD, "x.toml")["caviar"]


def test_random_ingredients_stay_within_the_catalogues_ranges_and_repeat_with_their_seed():
    catalogue = default_catalogue()
    drawn = random_ingredients(catalogue, 60, seed=5)
    assert len(drawn) == 60 and drawn.names() == random_ingredients(catalogue, 60, seed=5).names()
    assert list(drawn) == list(random_ingredients(catalogue, 60, seed=5))
    assert list(drawn) != list(random_ingredients(catalogue, 60, seed=6))
    assert {ingredient.kind for ingredient in drawn} == set(Kind)
    for ingredient in drawn:
        known = [entry for entry in catalogue if entry.kind is ingredient.kind]

        def within(value) -> bool:
            values = [value(entry) for entry in known]
            return min(values) - 1e-4 <= value(ingredient) <= max(values) + 1e-4

        assert within(lambda e: e.friction) and within(lambda e: e.stiffness)
        assert not ingredient.trained and ingredient.best_tool == ingredient.kind.best_tool
        if ingredient.kind is Kind.BLOCK:
            assert all(within(lambda e, axis=axis: e.block_size[axis]) for axis in range(3))
            assert within(lambda e: e.block_mass) and ingredient.amounts == (1.0,)
            assert ingredient.shape in {entry.shape for entry in known}
        else:
            assert within(lambda e: e.bulk_density) and within(lambda e: e.particle_radius)
            assert ingredient.amounts == (600.0,)
    thinnest = min(i.block_size[2] for i in drawn if i.kind is Kind.BLOCK)
    assert thinnest < 0.015  # thin slices come up


def test_a_catalogue_written_as_an_ingredient_file_reads_back_the_same():
    shipped = default_catalogue()
    drawn = random_ingredients(shipped, 12, 5)
    odd = Catalogue({"odd": dataclasses.replace(shipped["rice"], name="odd", description='a "quoted"\\ line\nand\ttab')})
    for catalogue in (shipped, drawn, odd):
        assert list(parse_catalogue(catalogue_toml(catalogue), "written")) == list(catalogue)
