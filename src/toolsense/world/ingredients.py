"""Ingredients as data: a TOML catalogue of intrinsic and extrinsic characteristics.

The paper's point is that *intrinsic* characteristics (weight, friction, hardness) and *extrinsic*
ones (colour, size, shape, position, pose) decide which tool to use and how. Here they are declared
per ingredient in a file, never in code, so a user can add their own with a file of the same format.

Particle ingredients (granular, liquid) are coarse-grained: each rigid sphere stands for a parcel of
ingredient of volume ``sphere volume / packing_fraction``, and carries that parcel's real mass
(``bulk_density`` x parcel volume). So the weight the arm feels is the true weight of the amount in
millilitres, while the particle count stays small enough for a CPU.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from enum import Enum
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ToolsenseError
from ..messages import finite_number, shown


class IngredientError(ToolsenseError, ValueError):
    """A malformed ingredient file or entry; the message names the file, ingredient and field."""


class Kind(str, Enum):
    GRANULAR = "granular"
    LIQUID = "liquid"
    BLOCK = "block"

    @property
    def is_particles(self) -> bool:
        return self is not Kind.BLOCK

    @property
    def best_tool(self) -> str:
        """Ladle for what pours (grains, liquids), turner for what must be slid under."""
        return "turner" if self is Kind.BLOCK else "ladle"

    @property
    def amount_unit(self) -> str:
        return "blocks" if self is Kind.BLOCK else "ml"


def amount_text(amount: float, unit: str) -> str:
    """``600 ml``, ``1 block``, ``2 blocks``: an amount as a title or a line says it."""
    if unit == "blocks" and amount == 1:
        return "1 block"
    return f"{amount:g} {unit}"


BLOCK_SHAPES = ("box", "cylinder", "ellipsoid", "capsule")


@dataclass(frozen=True)
class Ingredient:
    """One ingredient's characteristics.

    Intrinsic: ``bulk_density`` (g/ml as served, particles) or ``block_mass`` (kg, blocks),
    ``friction`` (sliding coefficient), ``stiffness`` in (0, 1] (1 = rigid; lower = softer contact),
    ``condim`` (MuJoCo contact model: 1 frictionless, 3 sliding, 4 torsional, 6 rolling).
    Extrinsic: ``color`` (RGB in [0, 1]), ``particle_radius`` (m) or ``block_size`` (full extents, m),
    ``shape``.
    """

    name: str
    kind: Kind
    color: tuple[float, float, float]
    friction: float
    stiffness: float = 1.0
    condim: int = 3
    bulk_density: float = 0.0
    particle_radius: float = 0.0
    block_mass: float = 0.0
    block_size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shape: str = "sphere"
    trained: bool = False
    amounts: tuple[float, ...] = ()
    description: str = ""

    @property
    def best_tool(self) -> str:
        return self.kind.best_tool

    def parcel_volume_ml(self, packing_fraction: float, radius_scale: float = 1.0) -> float:
        """Millilitres of ingredient one sphere stands for (sphere volume / packing fraction)."""
        radius = self.particle_radius * radius_scale
        return (4.0 / 3.0) * math.pi * radius**3 * 1e6 / packing_fraction

    def count_for(self, amount: float, packing_fraction: float, radius_scale: float = 1.0) -> int:
        """Number of bodies for an amount: ml for particle kinds, blocks for blocks."""
        if self.kind is Kind.BLOCK:
            return int(round(amount))
        return max(1, int(round(amount / self.parcel_volume_ml(packing_fraction, radius_scale))))

    def particle_mass(self, packing_fraction: float, radius_scale: float = 1.0) -> float:
        """kg per sphere: the real mass of the parcel of ingredient it stands for."""
        return self.bulk_density * self.parcel_volume_ml(packing_fraction, radius_scale) * 1e-3


@dataclass(frozen=True)
class Catalogue:
    """Ingredients by name, in file order."""

    ingredients: dict[str, Ingredient] = field(default_factory=dict)

    def __getitem__(self, name: str) -> Ingredient:
        try:
            return self.ingredients[name]
        except KeyError:
            known = ", ".join(self.ingredients)
            raise IngredientError(f"unknown ingredient {shown(name)}; known: {known}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.ingredients

    def __iter__(self):
        return iter(self.ingredients.values())

    def __len__(self) -> int:
        return len(self.ingredients)

    def names(self) -> list[str]:
        return list(self.ingredients)

    def trained(self) -> list[Ingredient]:
        return [ing for ing in self if ing.trained]

    def untrained(self) -> list[Ingredient]:
        return [ing for ing in self if not ing.trained]

    def merged(self, other: "Catalogue") -> "Catalogue":
        """This catalogue with ``other``'s ingredients added (same names replaced)."""
        return Catalogue({**self.ingredients, **other.ingredients})


_ALLOWED_KEYS = {
    "name", "kind", "trained", "description", "amounts",
    "bulk_density", "block_mass", "friction", "stiffness", "condim",
    "color", "particle_radius", "block_size", "shape",
}


def _parse_ingredient(entry: Mapping[str, Any], where: str, index: int) -> Ingredient:
    name = entry.get("name") if isinstance(entry, Mapping) else None
    label = shown(name) if isinstance(name, str) else f"#{index}"

    def fail(fieldname: str, problem: str) -> IngredientError:
        return IngredientError(f"{where}: ingredient {label}: field {shown(fieldname)}: {problem}")

    if not isinstance(entry, Mapping):
        raise IngredientError(f"{where}: ingredient #{index}: expected a table, got {type(entry).__name__}")
    unknown = set(entry) - _ALLOWED_KEYS
    if unknown:
        raise fail(sorted(unknown)[0], "unknown field")

    def number(fieldname: str, low: float, high: float, default: float | None = None) -> float:
        if fieldname not in entry:
            if default is None:
                raise fail(fieldname, "missing")
            return default
        value = entry[fieldname]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail(fieldname, f"expected a number, got {shown(value)}")
        number = finite_number(value)
        if number is None or not (low <= number <= high):
            raise fail(fieldname, f"{shown(value)} outside [{low}, {high}]")
        return number

    def vector(fieldname: str, low: float, high: float) -> tuple[float, float, float]:
        value = entry.get(fieldname)
        if value is None:
            raise fail(fieldname, "missing")
        if not isinstance(value, list) or len(value) != 3:
            raise fail(fieldname, f"expected a list of 3 numbers, got {shown(value)}")
        out = []
        for item in value:
            number = finite_number(item)
            if number is None:
                raise fail(fieldname, f"expected finite numbers, got {shown(item)}")
            if not (low <= number <= high):
                raise fail(fieldname, f"{shown(item)} outside [{low}, {high}]")
            out.append(number)
        return (out[0], out[1], out[2])

    name = entry.get("name")
    if not isinstance(name, str) or not name.strip() or not name.replace(" ", "_").replace("-", "_").isidentifier():
        raise fail("name", f"expected a plain name (letters, digits, spaces, - or _), got {shown(name)}")
    try:
        kind = Kind(entry.get("kind"))
    except ValueError:
        raise fail("kind", f"expected one of {[k.value for k in Kind]}, got {shown(entry.get('kind'))}") from None
    trained = entry.get("trained", False)
    if not isinstance(trained, bool):
        raise fail("trained", f"expected true or false, got {shown(trained)}")
    description = entry.get("description", "")
    if not isinstance(description, str):
        raise fail("description", "expected a string")

    condim = entry.get("condim", 1 if kind is Kind.LIQUID else 3)
    if not isinstance(condim, int) or isinstance(condim, bool) or condim not in (1, 3, 4, 6):
        raise fail("condim", f"expected 1, 3, 4 or 6, got {shown(condim)}")
    friction = number("friction", 0.0, 3.0, 0.0 if kind is Kind.LIQUID else None)
    stiffness = number("stiffness", 0.01, 1.0, 1.0)
    color = vector("color", 0.0, 1.0)

    amounts_raw = entry.get("amounts", [600.0] if kind.is_particles else [1.0])
    if not isinstance(amounts_raw, list) or not amounts_raw:
        raise fail("amounts", f"expected a non-empty list, got {shown(amounts_raw)}")
    amounts: list[float] = []
    for raw in amounts_raw:
        amount = finite_number(raw)
        if amount is None or amount <= 0:
            raise fail("amounts", f"expected positive numbers, got {shown(raw)}")
        problem = amount_problem(kind, amount)
        if problem:
            raise fail("amounts", problem)
        amounts.append(amount)

    if kind.is_particles:
        for forbidden in ("block_mass", "block_size"):
            if forbidden in entry:
                raise fail(forbidden, f"only blocks have {forbidden}")
        shape = entry.get("shape", "sphere")
        if shape != "sphere":
            raise fail("shape", f"particles are spheres, got {shown(shape)}")
        return Ingredient(
            name=name, kind=kind, color=color, friction=friction, stiffness=stiffness, condim=condim,
            bulk_density=number("bulk_density", 0.05, 3.0),
            particle_radius=number("particle_radius", 0.002, 0.02),
            shape="sphere", trained=trained, amounts=tuple(amounts), description=description,
        )
    for forbidden in ("bulk_density", "particle_radius"):
        if forbidden in entry:
            raise fail(forbidden, f"blocks have block_mass and block_size, not {forbidden}")
    shape = entry.get("shape", "box")
    if shape not in BLOCK_SHAPES:
        raise fail("shape", f"expected one of {list(BLOCK_SHAPES)}, got {shown(shape)}")
    return Ingredient(
        name=name, kind=kind, color=color, friction=friction, stiffness=stiffness, condim=condim,
        block_mass=number("block_mass", 0.002, 1.0),
        block_size=vector("block_size", 0.01, 0.14),
        shape=shape, trained=trained, amounts=tuple(amounts), description=description,
    )


# What the pot holds: four blocks side by side on its bottom, 1.5 l of particles below its rim.
MAX_BLOCKS = 4
MAX_PARTICLE_ML = 1500.0


def amount_problem(kind: Kind, amount: float) -> str | None:
    """Why ``amount`` of an ingredient of ``kind`` cannot go into the pot, or None if it can."""
    if isinstance(amount, bool) or not isinstance(amount, (int, float)) or not math.isfinite(amount) or amount <= 0:
        return f"expected a positive amount, got {shown(amount)}"
    if kind is Kind.BLOCK and (amount != int(amount) or amount > MAX_BLOCKS):
        return f"blocks come in whole numbers from 1 to {MAX_BLOCKS}, got {shown(amount)}"
    if kind.is_particles and amount > MAX_PARTICLE_ML:
        return f"{shown(amount)} ml does not fit the pot (at most {MAX_PARTICLE_ML:g})"
    return None


def check_amount(ingredient: Ingredient, amount: float) -> None:
    """Refuse, in one line, an amount the pot cannot hold."""
    problem = amount_problem(ingredient.kind, amount)
    if problem:
        raise IngredientError(f"ingredient {shown(ingredient.name)}: amount: {problem}")


# Liquids are served at 600 ml, as in the paper. A liquid levels, so a cup fills only below the
# surface: over this pot's bottom 300 ml stands 13.2 mm deep and a ladle's cup holds at most 24.2 ml
# below that, 600 ml 65.8 ml (``benchmarks/film_capacity.py``, from the kitchen's geometry).
LIQUID_SERVED_ML = 600.0


def serving_warning(ingredient: Ingredient, amount: float) -> str | None:
    """One line to tell a user an amount no ladle can serve from this pot, else None."""
    if ingredient.kind is Kind.LIQUID and amount < LIQUID_SERVED_ML:
        return (f"warning: {amount:g} ml of a liquid ({ingredient.name}) stands too shallow in this pot for a "
                f"ladle to bring up more than 50 ml (at 300 ml at most 24 ml: benchmarks/film_capacity.py); "
                f"liquids are served at {LIQUID_SERVED_ML:g} ml")
    return None


def random_ingredients(catalogue: Catalogue, count: int, seed: int) -> Catalogue:
    """``count`` ingredients nobody wrote down, drawn within ``catalogue``'s own ranges.

    The kind is drawn uniformly among the kinds the catalogue has; every property uniformly
    between that kind's smallest and largest value in the catalogue (each block extent on its
    own, so thin slices and thick chunks both come up; friction and stiffness apart, so soft
    grippy blocks do too); the shape and contact model among those the kind uses there; the
    colour anywhere. Each is used, as the paper's untrained ingredients are, at 600 ml or 1 block.
    A demonstrator tuned to the catalogue's entries shows here whether its rules follow from the
    physics. Deterministic given ``seed``.
    """
    if count < 0:
        raise ValueError(f"count: expected 0 or more, got {count}")
    rng = np.random.default_rng(seed)
    by_kind: dict[Kind, list[Ingredient]] = {}
    for ingredient in catalogue:
        by_kind.setdefault(ingredient.kind, []).append(ingredient)
    kinds = [kind for kind in Kind if kind in by_kind]
    if not kinds:
        raise IngredientError("random ingredients: the catalogue is empty")

    def between(entries: list[Ingredient], value) -> float:
        values = [float(value(entry)) for entry in entries]
        return round(float(rng.uniform(min(values), max(values))), 4)

    drawn: dict[str, Ingredient] = {}
    for index in range(count):
        kind = kinds[int(rng.integers(len(kinds)))]
        entries = by_kind[kind]
        common = dict(kind=kind, color=tuple(round(float(c), 3) for c in rng.uniform(0.0, 1.0, 3)),
                      friction=between(entries, lambda e: e.friction),
                      stiffness=between(entries, lambda e: e.stiffness),
                      condim=int(rng.choice(sorted({e.condim for e in entries}))), trained=False)
        name = f"random {kind.value} {seed}-{index}"
        if kind.is_particles:
            ingredient = Ingredient(name=name, bulk_density=between(entries, lambda e: e.bulk_density),
                                    particle_radius=between(entries, lambda e: e.particle_radius),
                                    amounts=(600.0,), description="drawn within the catalogue's ranges",
                                    **common)
        else:
            size = tuple(between(entries, lambda e, axis=axis: e.block_size[axis]) for axis in range(3))
            ingredient = Ingredient(name=name, block_mass=between(entries, lambda e: e.block_mass),
                                    block_size=size, shape=str(rng.choice(sorted({e.shape for e in entries}))),
                                    amounts=(1.0,), description="drawn within the catalogue's ranges", **common)
        drawn[name] = ingredient
    return Catalogue(drawn)


def catalogue_toml(catalogue: Catalogue) -> str:
    """The catalogue as an ingredient file (``[[ingredient]]`` tables) that ``parse_catalogue``
    reads back to the same ingredients: for writing drawn ingredients down where a study uses them."""

    def value(item: Any) -> str:
        if isinstance(item, bool):
            return "true" if item else "false"
        if isinstance(item, (int, float)):
            return repr(item)
        if isinstance(item, (tuple, list)):
            return "[" + ", ".join(value(x) for x in item) + "]"
        return json.dumps(str(item))  # a JSON string is a TOML basic string, escapes included

    tables = []
    for ingredient in catalogue:
        fields: dict[str, Any] = {"name": ingredient.name, "kind": ingredient.kind.value,
                                  "trained": ingredient.trained, "amounts": list(ingredient.amounts)}
        if ingredient.kind.is_particles:
            fields.update(bulk_density=ingredient.bulk_density, particle_radius=ingredient.particle_radius)
        else:
            fields.update(block_mass=ingredient.block_mass, block_size=list(ingredient.block_size),
                          shape=ingredient.shape)
        fields.update(friction=ingredient.friction, stiffness=ingredient.stiffness, condim=ingredient.condim,
                      color=list(ingredient.color), description=ingredient.description)
        tables.append("[[ingredient]]\n" + "".join(f"{key} = {value(item)}\n" for key, item in fields.items()))
    return "\n".join(tables)


def parse_catalogue(text: str, where: str) -> Catalogue:
    """Parse catalogue TOML text; ``where`` names the source in error messages."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise IngredientError(f"{where}: not valid TOML: {error}") from None
    entries = document.get("ingredient")
    extra = set(document) - {"ingredient"}
    if extra:
        raise IngredientError(f"{where}: unknown top-level key {shown(sorted(extra)[0])} (expected [[ingredient]] tables)")
    if not isinstance(entries, list) or not entries:
        raise IngredientError(f"{where}: no [[ingredient]] tables found")
    ingredients: dict[str, Ingredient] = {}
    for index, entry in enumerate(entries):
        ingredient = _parse_ingredient(entry, where, index)
        if ingredient.name in ingredients:
            raise IngredientError(f"{where}: ingredient {shown(ingredient.name)}: field 'name': defined twice")
        ingredients[ingredient.name] = ingredient
    return Catalogue(ingredients)


def load_catalogue(path: str | Path) -> Catalogue:
    """Load a user's ingredient file (same format as the shipped catalogue)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise IngredientError(f"{path}: cannot read ingredient file: {error}") from None
    return parse_catalogue(text, str(path))


def default_catalogue(extra: str | Path | None = None) -> Catalogue:
    """The shipped catalogue (paper's 6 training + 9 untrained ingredients), plus a user file."""
    text = resources.files("toolsense.world").joinpath("catalogue/ingredients.toml").read_text(encoding="utf-8")
    catalogue = parse_catalogue(text, "toolsense/world/catalogue/ingredients.toml")
    return catalogue.merged(load_catalogue(extra)) if extra is not None else catalogue


def replaced_names(extra: str | Path) -> list[str]:
    """The shipped catalogue's names that the user file ``extra`` redefines. Its entry wins in
    ``default_catalogue(extra)``, trained or not as the file says, so a caller can tell the user."""
    shipped = default_catalogue()
    return [name for name in load_catalogue(extra).names() if name in shipped]
