"""The ``toolsense`` command line: a thin layer over the package's public functions."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Active perception for tool use.")


def _fail(message: str) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@app.callback()
def _root() -> None:
    """toolsense: stir, perceive, choose a tool, serve."""


@app.command()
def ingredients(ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)")) -> None:
    """List the ingredient catalogue (plus a user file) with the right tool for each."""
    from .world.ingredients import IngredientError, default_catalogue

    try:
        catalogue = default_catalogue(ingredients_file)
    except IngredientError as error:
        _fail(str(error))
    for ingredient in catalogue:
        amounts = ", ".join(f"{a:g}" for a in ingredient.amounts)
        trained = "trained" if ingredient.trained else "untrained"
        typer.echo(f"{ingredient.name:14s} {ingredient.kind.value:8s} {trained:9s} {ingredient.best_tool:6s} "
                   f"amounts [{amounts}] {ingredient.kind.amount_unit}")


@app.command()
def stir(
    ingredient: str = typer.Option("rice", help="catalogue name"),
    amount: Optional[float] = typer.Option(None, help="ml (particles) or blocks; default: the largest listed"),
    seed: int = typer.Option(0),
    preset: str = typer.Option("quick", help="world preset: tiny | quick | paper"),
    out: Path = typer.Option(Path("runs/stir"), help="output folder"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)"),
) -> None:
    """Run one stirring part (active perception) and write its camera video and sensor plot."""
    from .data.media import plot_sensors, write_video
    from .data.stirring import record_stirring
    from .world import IngredientError, Kitchen, WorldConfigError, WorldUnstableError, default_catalogue, world_preset

    try:
        catalogue = default_catalogue(ingredients_file)
        chosen = catalogue[ingredient]
        config = world_preset(preset)
    except (IngredientError, WorldConfigError) as error:
        _fail(str(error))
    amount = chosen.amounts[-1] if amount is None else amount
    kitchen = Kitchen(chosen, amount, config)
    try:
        record = record_stirring(kitchen, seed)
    except WorldUnstableError as error:
        _fail(f"unstable simulation: {error}")
    finally:
        kitchen.close()
    stem = f"{chosen.name.replace(' ', '_')}_{amount:g}_seed{seed}"
    video = write_video(record.arrays["image"], out / f"{stem}.mp4", fps=config.control_hz)
    plot = plot_sensors(record.arrays, out / f"{stem}_sensors.png",
                        title=f"stirring {chosen.name}, {amount:g} {chosen.kind.amount_unit}, seed {seed}",
                        control_hz=config.control_hz)
    summary = {
        "ingredient": chosen.name, "amount": amount, "seed": seed, "preset": preset,
        "bodies_in_pot_before": record.in_pot_before, "bodies_in_pot_after": record.in_pot_after,
        "mean_abs_force_N": float(abs(record.arrays["force"][:, :3] - record.arrays["force"][:3, :3].mean(0)).sum(1).mean()),
        "mean_touch_N": float(record.arrays["tactile"].sum(1).mean()),
        "video": str(video), "sensor_plot": str(plot),
    }
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2))
    typer.echo(json.dumps(summary, indent=2))


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
