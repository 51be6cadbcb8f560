"""The ``toolsense`` command line: a thin layer over the package's public functions."""

from __future__ import annotations

import json
import math
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Optional

import typer
from typer.core import TyperGroup

from .errors import ToolsenseError

if TYPE_CHECKING:
    from .control.scripted import SlideSettings
    from .experiments.reproduce import StepDisplay
    from .model import ProgressEvent


def _fail(message: str) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


class _OneLineErrors(TyperGroup):
    """Every command's project errors (``ToolsenseError``) and unwritable or missing files become
    one line and exit code 2; anything else is a bug and keeps its traceback."""

    def invoke(self, ctx):
        from .world.kitchen import WorldUnstableError

        try:
            return super().invoke(ctx)
        except WorldUnstableError as error:
            _fail(f"unstable simulation (trial invalid): {error}")
        except ToolsenseError as error:
            _fail(str(error))
        except BrokenPipeError:  # the reader stopped early (``toolsense ingredients | head``): stop quietly
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit
            raise SystemExit(141) from None  # 128 + SIGPIPE, as a program killed by the pipe ends
        except OSError as error:
            where = error.filename if error.filename is not None else "file"
            _fail(f"{where}: {error.strerror or error}")


app = typer.Typer(cls=_OneLineErrors, add_completion=False, no_args_is_help=True,
                  help="Active perception for tool use.")


def _show_version(value: bool) -> None:
    """``--version``: the installed package's version, read from its metadata so it cannot drift."""
    if value:
        from importlib.metadata import version

        typer.echo(f"toolsense {version('toolsense')}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_show_version, is_eager=True,
                                 help="print the version and exit"),
) -> None:
    """toolsense: stir, perceive, choose a tool, serve."""


@app.command()
def ingredients(ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)")) -> None:
    """List the ingredient catalogue (plus a user file) with the right tool for each."""
    from .world.ingredients import default_catalogue

    catalogue = default_catalogue(_ingredient_file(ingredients_file))
    rows = [("name", "kind", "trained", "tool", "amounts")]
    for ingredient in catalogue:
        amounts = ", ".join(f"{a:g}" for a in ingredient.amounts)
        rows.append((ingredient.name, ingredient.kind.value, "trained" if ingredient.trained else "untrained",
                     ingredient.best_tool, f"[{amounts}] {ingredient.kind.amount_unit}"))
    for line in _table(rows):
        typer.echo(line)


@app.command()
def models() -> None:
    """List the models that ship with toolsense (use one as ``--model builtin:NAME``)."""
    from .model.builtin import BUILTIN_MODELS, BUILTIN_PREFIX, builtin_model_dir

    rows = [("model", "world", "what it is", "model card")]
    for name, shipped in BUILTIN_MODELS.items():
        rows.append((BUILTIN_PREFIX + name, shipped.world, shipped.summary, str(builtin_model_dir(name) / "README.md")))
    for line in _table(rows):
        typer.echo(line)


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    """``rows`` as lines of left-aligned columns, each as wide as its longest cell, so a long
    ingredient name from a user's file cannot push the other columns out of line."""
    widths = [max(len(row[column]) for row in rows) for column in range(len(rows[0]))]
    return ["  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows]


def _output_folder(folder: Path) -> Path:
    """``folder``, created and known to be writable before any long work is done in its name."""
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        _fail(f"{folder}: cannot write there ({error.strerror or error})")
    return folder


def _ingredient_file(path: Optional[Path]) -> Optional[str]:
    """``--ingredients``, as the path the library takes, after one warning line per catalogue
    entry it replaces: a replaced trained ingredient silently turning untrained would surprise."""
    if path is None:
        return None
    from .messages import shown
    from .world.ingredients import replaced_names

    for name in replaced_names(path):
        typer.echo(f"warning: {path}: ingredient {shown(name)} replaces the catalogue's entry of that name", err=True)
    return str(path)


def _warn_unservable(ingredient, amount: float) -> None:
    """A one-line warning for an amount no tool can serve from this pot (the trial still runs)."""
    from .world.ingredients import serving_warning

    warning = serving_warning(ingredient, amount)
    if warning is not None:
        typer.echo(warning, err=True)


@app.command()
def stir(
    ingredient: str = typer.Option("rice", help="catalogue name"),
    amount: Optional[float] = typer.Option(None, help="ml (particles) or blocks; default: the largest listed"),
    seed: int = typer.Option(0, min=0, help="trial seed"),
    preset: str = typer.Option("quick", help="world preset: tiny | smoke | quick | paper"),
    out: Path = typer.Option(Path("runs/stir"), help="output folder"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)"),
) -> None:
    """Run one stirring part (active perception) and write its camera video and sensor plot."""
    from .data.media import plot_sensors, write_video
    from .data.stirring import record_stirring
    from .world import Kitchen, default_catalogue, world_preset
    from .world.ingredients import amount_text, check_amount

    catalogue = default_catalogue(_ingredient_file(ingredients_file))
    chosen = catalogue[ingredient]
    amount = chosen.amounts[-1] if amount is None else amount
    check_amount(chosen, amount)
    config = world_preset(preset)
    _output_folder(out)
    _warn_unservable(chosen, amount)
    kitchen = Kitchen(chosen, amount, config)
    try:
        record = record_stirring(kitchen, seed)
    finally:
        kitchen.close()
    stem = f"{chosen.name.replace(' ', '_')}_{amount:g}_seed{seed}"
    video = write_video(record.arrays["image"], out / f"{stem}.mp4", fps=config.control_hz)
    plot = plot_sensors(record.arrays, out / f"{stem}_sensors.png",
                        title=f"stirring {chosen.name}, {amount_text(amount, chosen.kind.amount_unit)}, seed {seed}",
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


dataset_app = typer.Typer(no_args_is_help=True, help="Inspect a folder of recorded episodes.")
app.add_typer(dataset_app, name="dataset")


BACKEND_OPTION = typer.Option("local", help="where the trials run: local (--workers processes) | ray (a Ray "
                              "cluster; pip install \"toolsense[ray]\"; the output folder on a file system every node sees)")
ADDRESS_OPTION = typer.Option(None, help="with --backend ray: the cluster's address (auto | ray://HOST:10001); "
                              "default: a Ray instance started on this machine")


def _backend(kind: str, address: Optional[str]):
    """The ``--backend``/``--address`` pair as a ``Backend``, or a one-line refusal."""
    from .experiments.pool import Backend

    return Backend(kind, address)


@app.command()
def collect(
    out: Path = typer.Option(..., help="dataset folder (created; a rerun resumes it)"),
    preset: str = typer.Option("quick", help="tiny | smoke | quick | paper"),
    workers: int = typer.Option(2, min=1, max=256, help="worker processes"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)"),
    seed: int = typer.Option(0, min=0, help="base seed of every trial"),
    max_attempts: Optional[int] = typer.Option(None, min=1, max=1000, help="trials per episode before giving up (default: the preset's)"),
    repetitions: Optional[int] = typer.Option(None, min=1, max=1000, help="episodes per ingredient and amount (default: the "
                                              "preset's; the paper's 4). Episode seeds do not depend on it, so "
                                              "more repetitions in a folder of fewer add episodes to it"),
    joint_error: float = typer.Option(0.0, min=0.0, max=0.1, help="rad: recovery demonstrations (DART): every "
                                      "command sent is perturbed by a smooth joint error this size, and the "
                                      "demonstrator corrects what it sees of it (its command is the one recorded)"),
    recovery_gain: float = typer.Option(0.5, min=0.0, max=1.0, help="with --joint-error: the fraction of the arm's "
                                        "deviation from its plan the demonstrator corrects each step"),
    policy: Optional[str] = typer.Option(None, help="model folder (or builtin:NAME) of a policy that co-drives each "
                                         "motion (DAgger): the demonstrator's plan is the recorded target, the "
                                         "policy-plan mixture is sent"),
    policy_share: float = typer.Option(0.5, min=0.01, max=1.0, help="with --policy: the share of the policy's "
                                       "command in what is sent (1: the policy alone drives)"),
    slide: Optional[str] = typer.Option(None, help="the turner's slide under a block as JSON, e.g. "
                                        "'{\"yaw_range_deg\": [-30, 30]}' (control/scripted.py: SlideSettings)"),
    rehearsals: int = typer.Option(1, min=1, max=64, help="plans the demonstrator may rehearse (simulated ahead "
                                   "under the judge) before it acts on the first that serves; 1: its first plan"),
    grip_margin: float = typer.Option(0.0, min=0.0, max=40.0, help="N the demonstrator grips every tool harder "
                                      "than its rule (the weak grip stays weak); 0: the rule's grip"),
    backend: str = BACKEND_OPTION,
    address: Optional[str] = ADDRESS_OPTION,
) -> None:
    """Record the training demonstrations (paper: 6 ingredients x 2 amounts x 4 repetitions)."""
    import dataclasses
    import time

    from rich.progress import Progress

    from .experiments.collect import COLLECT_PRESETS, collect as run_collect, plan_specs

    if preset not in COLLECT_PRESETS:
        _fail(f"unknown preset {preset!r}; known: {', '.join(COLLECT_PRESETS)}")
    settings = dataclasses.replace(COLLECT_PRESETS[preset], base_seed=seed)
    if max_attempts is not None:
        settings = dataclasses.replace(settings, max_attempts=max_attempts)
    if repetitions is not None:
        settings = dataclasses.replace(settings, repetitions=repetitions)
    settings = dataclasses.replace(settings, rehearsals=rehearsals, grip_margin=grip_margin)
    if joint_error > 0:
        from .control.tracking import TrackingSettings

        settings = dataclasses.replace(settings, joint_error=joint_error,
                                       tracking=TrackingSettings(proportional=recovery_gain))
    if slide is not None:
        settings = dataclasses.replace(settings, slide=_slide_settings(slide, "--slide"))
    if policy is not None:
        from .model import load_model

        try:  # CollectSettings refuses a policy beside a perturbation
            settings = dataclasses.replace(settings, policy=policy, policy_share=policy_share)
        except ValueError as error:
            _fail(f"--policy: {error}")
        load_model(policy)  # refuse a bad model folder here, not in every worker
    file = _ingredient_file(ingredients_file)
    pool = _backend(backend, address)
    total = len(plan_specs(settings, file))
    _output_folder(out)
    start = time.perf_counter()
    with Progress() as progress:
        task = progress.add_task("collecting", total=total)
        report = run_collect(out, settings, workers=workers, ingredients_file=file,
                             progress=lambda name: progress.advance(task), backend=pool)
        progress.update(task, completed=total)
    typer.echo(f"{report.kept} recorded, {report.skipped} already complete, {report.retries} retried trials "
               f"({report.invalid} of them with unstable physics), {len(report.failed)} given up, "
               f"in {time.perf_counter() - start:.0f} s")
    if report.failed:
        typer.echo("given up: " + ", ".join(report.failed))
        raise typer.Exit(code=1)


@app.command()
def train(
    data: Path = typer.Option(..., help="dataset folder (from `toolsense collect`)"),
    out: Path = typer.Option(..., help="model folder (created; a rerun resumes training)"),
    preset: str = typer.Option("quick", help="model preset: tiny | quick | paper"),
    modalities: str = typer.Option("image,force,tactile", help="inputs besides motor and grip"),
    encoder: str = typer.Option("cae", help="image encoder: cae (Table I's 15 global features) | keypoints "
                                            "(spatial-softmax points and a few global features)"),
    mtrnn_epochs: Optional[int] = typer.Option(None, min=1, help="MTRNN epochs (default: the preset's)"),
    motor_source: Optional[str] = typer.Option(None, help="motor values: command (the joint targets sent) | observed "
                                               "(the measured angles); default: the preset's (command)"),
    motor_space: Optional[str] = typer.Option(None, help="arm motor values: joints (the joint angles) | grip_pose "
                                              "(the grip point's pose, joints by IK) | slide_frame (that pose seen from the "
                                              "turner's slide, lined up with the block in the loop) | "
                                              "task_frame (the slide frame, and the ladle's scoop seen from the height "
                                              "the recognised bed calls for); default: the preset's (joints)"),
    mtrnn_learning_rate: Optional[float] = typer.Option(None, help="MTRNN learning rate (default: the preset's)"),
    mtrnn_final_learning_rate: Optional[float] = typer.Option(
        None, help="anneal the MTRNN learning rate along a half cosine to this (default: the preset's, constant)"),
    mtrnn_motor_weight: Optional[float] = typer.Option(
        None, help="weight of the motor and grip errors in Eq. 5 (default: the preset's, 1)"),
    mtrnn_focus_weight: Optional[float] = typer.Option(
        None, help="weight of Eq. 5's errors while the demonstration's tool works in the pot (default: the "
                   "preset's, 1)"),
    mtrnn_input_noise: Optional[float] = typer.Option(
        None, help="std of Gaussian noise on the MTRNN's training inputs, targets clean (normalised units; "
                   "default: the preset's)"),
    mtrnn_input_noise_blocks: Optional[str] = typer.Option(
        None, help="IO blocks that get the input noise, e.g. image,motor,grip (default: the preset's)"),
    train_feedback_rate: Optional[float] = typer.Option(
        None, min=0.0, max=1.0, help="share of the network's own prediction in its input while training "
                                     "(Eq. 4; default: the preset's, the paper's 0.9)"),
    start_from: Optional[Path] = typer.Option(
        None, help="a finished model on the same data to continue: its CAE is kept, its MTRNN and Cs(0) go on "
                   "training for --mtrnn-epochs more epochs"),
    scaled_bound: Optional[float] = typer.Option(
        None, help="the data's range of every non-image value maps to [-B, B] in the IO layer (default: the "
                   "preset's, the paper's 0.9)"),
    seed: int = typer.Option(0, min=0, help="training seed: initial weights, batches, input noise (another seed "
                                            "trains another model of the same recipe)"),
    cae_precision: Optional[str] = typer.Option(
        None, help="float32 | bfloat16 (channels-last memory under bf16 autocast, weights float32; faster on "
                   "CPUs with bf16 units); default: the preset's, float32"),
) -> None:
    """Train the CAE and the MTRNN (per-sequence Cs(0)) on recorded episodes; resumable."""
    from .experiments.datasets import load_sequences
    from .model import load_model, rich_progress
    from .model.config import Modalities, parse_names
    from .model.presets import preset as model_preset, with_image_encoder

    import dataclasses

    config = with_image_encoder(model_preset(preset, Modalities.parse(modalities)), encoder)
    overrides = {"mtrnn_epochs": mtrnn_epochs, "mtrnn_learning_rate": mtrnn_learning_rate,
                 "mtrnn_final_learning_rate": mtrnn_final_learning_rate, "mtrnn_motor_weight": mtrnn_motor_weight,
                 "mtrnn_focus_weight": mtrnn_focus_weight, "mtrnn_input_noise": mtrnn_input_noise,
                 "mtrnn_input_noise_blocks": None if mtrnn_input_noise_blocks is None
                 else parse_names(mtrnn_input_noise_blocks), "seed": seed, "cae_precision": cae_precision}
    config = dataclasses.replace(config, train=dataclasses.replace(
        config.train, **{name: value for name, value in overrides.items() if value is not None}))
    motor = {"motor_source": motor_source, "motor_space": motor_space, "scaled_bound": scaled_bound}
    config = dataclasses.replace(config, model=dataclasses.replace(
        config.model, **{name: value for name, value in motor.items() if value is not None}))
    if train_feedback_rate is not None:
        config = dataclasses.replace(config, model=dataclasses.replace(config.model, mtrnn=dataclasses.replace(
            config.model.mtrnn, feedback_rate_train=train_feedback_rate)))
    start = load_model(start_from, modalities=config.model.modalities) if start_from is not None else None
    _output_folder(out)
    cae = config.model.cae
    sequences = load_sequences(data, cae.image_height, cae.image_width, config.model.motor_source,
                               config.model.motor_space)
    with rich_progress() as progress:
        from .model import train_model

        model = train_model(sequences, config, out, progress=progress, start_from=start)
    curves = model.curves
    final = curves.mtrnn_loss[-1] if curves.mtrnn_loss else float("nan")
    per_value = curves.mtrnn_loss_per_value[-1] if curves.mtrnn_loss_per_value else float("nan")
    typer.echo(f"trained on {len(sequences)} sequences ({modalities}); final MTRNN loss {per_value:.4g} per value "
               f"({final:.4g} summed, Eq. 5); model in {out}")


FEEDBACK_RATE_OPTION = typer.Option(None, min=0.0, max=1.0, help="share of the network's own prediction in "
                                    "its input while generating (default: the model's)")
SENSOR_BALANCE_OPTION = typer.Option("sum", help="Eq. 8's weighting of the modalities: sum (the paper's: by "
                                     "dimensions) | per_modality (each modality the same)")


def _check_sensor_balance(sensor_balance: str) -> None:
    from .perception import SENSOR_BALANCES

    if sensor_balance not in SENSOR_BALANCES:
        _fail(f"--sensor-balance: unknown {sensor_balance!r}; known: {', '.join(SENSOR_BALANCES)}")


@app.command()
def run(
    model: Path = typer.Option(..., help="model folder (from `toolsense train`), or builtin:quick (`toolsense models`)"),
    ingredient: str = typer.Option(..., help="catalogue name (or one from --ingredients)"),
    amount: Optional[float] = typer.Option(None, help="ml or blocks; default: the largest listed"),
    seed: int = typer.Option(0, min=0, help="trial seed"),
    preset: str = typer.Option("quick", help="world preset"),
    search: str = typer.Option("fast", help="latent search: fast | paper | nearest (the best-explaining learned code, unrefined)"),
    out: Path = typer.Option(Path("runs/trials"), help="folder for the trial JSON (and video)"),
    video: Optional[Path] = typer.Option(None, help="also write a video of the trial (mp4 or gif)"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)"),
    feedback_rate: Optional[float] = FEEDBACK_RATE_OPTION,
    sensor_balance: str = SENSOR_BALANCE_OPTION,
) -> None:
    """One closed-loop trial: stir, search Cs(0), generate the motion online, judge the stages."""
    import json

    from .atomic import atomic_path
    from .control.closed_loop import ClosedLoop, LoopSettings, write_trial_video
    from .experiments.evaluate import TrialSpec
    from .model import load_model
    from .perception import SearchSettings
    from .world import Kitchen, default_catalogue, world_preset
    from .world.ingredients import check_amount
    from .world.tools import LEVEL_TILT

    _check_sensor_balance(sensor_balance)
    trained = load_model(model)
    chosen = default_catalogue(_ingredient_file(ingredients_file))[ingredient]
    amount = chosen.amounts[-1] if amount is None else amount
    check_amount(chosen, amount)
    config = world_preset(preset)
    _output_folder(out)
    if video is not None:
        _output_folder(video.parent)
    _warn_unservable(chosen, amount)
    kitchen = Kitchen(chosen, amount, config)
    loop = ClosedLoop(trained, LoopSettings(search=SearchSettings(mode=search, sensor_balance=sensor_balance),
                                            generation_feedback_rate=feedback_rate))
    record = loop.run(kitchen, seed, keep_arrays=video is not None)
    stem = TrialSpec(chosen.name, kitchen.amount, seed).stem
    with atomic_path(out / f"{stem}.json") as tmp:
        tmp.write_text(json.dumps(record.to_dict(), indent=2))
    if video is not None:
        write_trial_video(record, video, kitchen.config.stir_steps, kitchen.config.control_hz)
    stages = record.stages
    level = ", ".join(f"{tool} {math.degrees(LEVEL_TILT[tool]):.0f}" for tool in ("ladle", "turner"))
    tilt = "no tool in the pot" if record.work_tilt_deg is None else f"{record.work_tilt_deg:.0f} deg (0 upright; level: {level})"
    typer.echo(f"tool: {record.first_tool or 'none'} (right: {stages['right_tool']}), mean grip {record.mean_grip:.1f} N, "
               f"tilt in the pot (median): {tilt}")
    typer.echo("stages: " + ", ".join(f"{name} {'ok' if stages[name] else 'FAILED'}"
                                      for name in ("tool_selection", "tool_grasping", "picking_up", "pouring")))
    if stages["failure"]:
        typer.echo(f"why: {stages['failure']}")
    typer.echo(f"Cs(0) = [{', '.join(f'{v:.3f}' for v in record.slow_state)}] ({record.search_mode} search, "
               f"loss {record.search_loss:.4g}, {record.search_iterations} iterations, {record.search_seconds:.2f} s); "
               f"closest training sequence: {record.nearest_training['name']}")
    typer.echo(f"trial record: {out / (stem + '.json')}")


@contextmanager
def _trial_progress(total: int) -> Iterator[Callable[[str], None]]:
    """A progress bar over ``total`` study trials; the callback prints a trial's line and advances it."""
    from rich.progress import Progress

    with Progress() as progress:
        task = progress.add_task("trials", total=total)
        yield lambda line: (progress.console.print(line), progress.advance(task))


def _slide_settings(text: str | None, option: str) -> SlideSettings:
    """The turner's slide settings given as JSON in ``option`` (None: the defaults), or a one-line refusal."""
    from .control.scripted import SlideSettings

    return SlideSettings() if text is None else _json_settings(text, option, SlideSettings.from_fields)


def _json_settings(text: str, option: str, build: Callable[[dict], Any]) -> Any:
    """Settings built from the JSON given in ``option``, or a one-line refusal naming it."""
    try:
        return build(json.loads(text))
    except (ValueError, TypeError) as error:
        _fail(f"{option}: {error}")


def _conditions(text: str) -> tuple[str, ...]:
    """The study conditions named in ``--conditions``, or a one-line refusal."""
    from .experiments.evaluate import CONDITIONS

    chosen = tuple(c.strip() for c in text.split(",") if c.strip())
    unknown = [c for c in chosen if c not in CONDITIONS]
    if unknown or not chosen:
        _fail(f"--conditions: unknown {unknown or text!r}; known: {', '.join(CONDITIONS)}")
    return chosen


@app.command()
def evaluate(
    model: Path = typer.Option(..., help="model folder (from `toolsense train`)"),
    out: Path = typer.Option(..., help="study folder (created; a rerun resumes it)"),
    trials: str = typer.Option("trained", help="trained | untrained | comma-separated ingredient names"),
    seeds: int = typer.Option(2, min=1, max=1000, help="seeds per ingredient and amount"),
    conditions: str = typer.Option("fast,random", help="per condition: fast | paper (latent search) | fast_from_zero | "
                                   "fast_from_random (the fast search not started at the learned codes) | nearest (the "
                                   "learned code that explains the stirring best, unrefined) | random (a "
                                   "training Cs(0) drawn at random: the chance baseline) | mean (the mean latent) | "
                                   "demonstrator (the scripted ceiling)"),
    preset: str = typer.Option("quick", help="world preset"),
    workers: int = typer.Option(2, min=1, max=256, help="worker processes"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)"),
    feedback_rate: Optional[float] = FEEDBACK_RATE_OPTION,
    sensor_balance: str = SENSOR_BALANCE_OPTION,
    backend: str = BACKEND_OPTION,
    address: Optional[str] = ADDRESS_OPTION,
    regression: Optional[str] = typer.Option(None, help="search Cs(0) again every few motion steps over all sensed so "
                                             "far, as JSON of perception/error_regression.py's RegressionSettings, "
                                             "e.g. '{\"every\": 10}' ('{}': its defaults); default: once, as the paper"),
    figures: bool = typer.Option(False, "--figures", help="also OUT/<condition>/<stem>.png per valid trial run now "
                                 "(demonstrator included): camera frames at the stage changes, sensor traces, search "
                                 "loss, verdict; trials already recorded get none; records are unchanged"),
    line_up: str = typer.Option("camera", help="a slide_frame or task_frame model's slide lined up with the blocks "
                                "the head camera sees, its scoop raised for the bed perception recognised (camera), "
                                "or both from the truth (simulator: a privileged ceiling)"),
    line_up_slide: Optional[str] = typer.Option(None, help="the slides the line-up chooses among, as JSON of "
                                                "control/scripted.py's SlideSettings, e.g. '{\"yaw_range_deg\": [-90, 90]}'; "
                                                "default: the demonstrator's"),
    wall_margin: Optional[float] = typer.Option(None, min=0.0, max=0.05, help="m: a pose-space model's held turner "
                                                "blade kept this far inside the pot's wall (the demonstrator's slides: "
                                                "0.01); default: as generated"),
    ladle_wall_reach: Optional[float] = typer.Option(None, min=0.0, max=0.05, help="m: a pose-space model's held "
                                                     "ladle cup let reach at most this far past the pot's wall (the "
                                                     "demonstrator's scoops: 0.012-0.019); default: as generated"),
    force_limit: Optional[float] = typer.Option(None, min=1.0, help="N: where the wrist feels more, the arm eases off "
                                                "(the next joint targets drawn toward the measured joints); the "
                                                "demonstrations reach 8-60 N; default: as generated"),
    frame_weight: str = typer.Option("command", help="what weighs a slide_frame model's frame as a generated row "
                                     "becomes a command: the command in force (command, as its training data) or "
                                     "the generated row itself (generated)"),
    ensemble: Optional[str] = typer.Option(None, help="more model folders, comma-separated, that drive beside MODEL "
                                           "as one policy: each searches its own Cs(0), the majority by the tool "
                                           "its own motion would close on drives, their commands averaged; "
                                           "default: MODEL alone"),
) -> None:
    """Closed-loop trials of a model over many ingredients and seeds; per-stage success with Wilson intervals."""
    from .experiments.evaluate import EvaluateSettings, default_trials, evaluate as run_evaluate
    from .model import load_model
    from .world import world_preset

    _check_sensor_balance(sensor_balance)
    from .control.closed_loop import FRAME_WEIGHTS, LINE_UP_SOURCES

    if line_up not in LINE_UP_SOURCES:
        _fail(f"--line-up: expected one of {', '.join(LINE_UP_SOURCES)}, got {line_up!r}")
    if frame_weight not in FRAME_WEIGHTS:
        _fail(f"--frame-weight: expected one of {', '.join(FRAME_WEIGHTS)}, got {frame_weight!r}")
    regression_settings = None
    if regression is not None:
        from .perception.error_regression import RegressionSettings

        regression_settings = _json_settings(regression, "--regression", RegressionSettings.from_fields)
    slide_settings = _slide_settings(line_up_slide, "--line-up-slide")
    chosen = _conditions(conditions)
    pool = _backend(backend, address)
    file = _ingredient_file(ingredients_file)
    world_preset(preset)
    members = tuple(item.strip() for item in (ensemble or "").split(",") if item.strip())
    for folder in (model, *members):
        load_model(folder)  # refuse a bad model folder here, not in every worker
    if ensemble is not None and not members:
        _fail("--ensemble: expected model folders separated by commas")
    specs = default_trials(trials, seeds, file)
    settings = EvaluateSettings(world_preset=preset, generation_feedback_rate=feedback_rate,
                                sensor_balance=sensor_balance, regression=regression_settings, line_up=line_up,
                                line_up_slide=slide_settings, wall_margin=wall_margin,
                                ladle_wall_reach=ladle_wall_reach, force_limit=force_limit, ensemble=members,
                                frame_weight=frame_weight)
    _output_folder(out)
    with _trial_progress(len(specs) * len(chosen)) as progress:
        summary = run_evaluate(model, out, specs, chosen, workers=workers, settings=settings,
                               ingredients_file=file, progress=progress, backend=pool, figures=figures)
    for condition, result in summary["conditions"].items():
        stages = result["stages"]
        cells = ", ".join(f"{stage} {stages[stage]['successes']}/{result['valid']}" for stage in stages)
        typer.echo(f"{condition}: {cells} ({result['invalid']} invalid)")
    typer.echo(f"records and summary in {out}")


@app.command()
def reproduce(
    out: Path = typer.Option(..., help="run folder (created; a rerun finishes what is missing)"),
    preset: str = typer.Option("quick", help="smoke | quick | paper"),
    workers: int = typer.Option(2, min=1, max=256, help="worker processes"),
    with_ablation: bool = typer.Option(False, "--with-ablation", help="also the modality ablation (four more models)"),
) -> None:
    """The whole study: collect, train, the closed-loop studies, the latent PCA and the report."""
    from .experiments.reproduce import REPRODUCE_PRESETS, reproduce as run_reproduce

    if preset not in REPRODUCE_PRESETS:
        _fail(f"unknown preset {preset!r}; known: {', '.join(REPRODUCE_PRESETS)}")
    _output_folder(out)
    with _step_progress() as (line, display):
        report = run_reproduce(out, preset, workers=workers, with_ablation=with_ablation, progress=line,
                               display=display)
    typer.echo(f"report: {report}")


@contextmanager
def _step_progress() -> Iterator[tuple[Callable[[str], None], StepDisplay]]:
    """A rich bar per step of a long run (the training's per stage, with its loss), and a callback
    that prints a finished step's line above them; without a terminal the lines come as they are
    and the bars once, as they ended."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .experiments.reproduce import StepDisplay

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[loss]}"), TimeElapsedColumn()) as bars:
        stages: dict[str, int] = {}

        @contextmanager
        def step(name: str, total: Optional[int]) -> Iterator[Callable[[str], None]]:
            task = bars.add_task(name, total=total, loss="")
            yield lambda item: bars.advance(task)
            bars.update(task, total=total or 1, completed=total or 1)  # what was done before counts too

        def training(event: ProgressEvent) -> None:
            if event.note is not None:
                line(f"  {event.note}")
                return
            if event.stage not in stages:
                stages[event.stage] = bars.add_task(f"  {event.stage}", total=event.total, loss="")
            bars.update(stages[event.stage], completed=event.completed,
                        loss="" if event.loss is None else f"loss {event.loss:.3g}")

        def line(text: str) -> None:
            bars.console.print(text, markup=False, highlight=False, soft_wrap=True)

        yield line, StepDisplay(step=step, training=training)


experiment_app = typer.Typer(no_args_is_help=True, help="The paper's experiments.")
app.add_typer(experiment_app, name="experiment")


@experiment_app.command("generalization")
def experiment_generalization(
    model: Path = typer.Option(..., help="model folder (from `toolsense train`)"),
    out: Path = typer.Option(..., help="study folder: records, summary, latent PCA, report.md (a rerun resumes)"),
    preset: str = typer.Option("quick", help="quick (2 seeds) | paper (5 seeds, the paper's) | smoke; also the world"),
    seeds: Optional[int] = typer.Option(None, min=1, max=1000, help="seeds per ingredient (default: the preset's)"),
    conditions: str = typer.Option("fast,random,mean,demonstrator",  # generalization.GENERALIZATION_CONDITIONS
                                   help="fast | paper (latent search) | random (a training Cs(0) drawn at random) | "
                                        "mean (the mean latent) | demonstrator (the ceiling)"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients",
                                                    help="your own ingredients (TOML) instead of the untrained ones"),
    random_ingredients: int = typer.Option(0, min=0, max=1000, help="also N ingredients drawn within the "
                                           "catalogue's ranges, same conditions, in OUT/random_ingredients"),
    seed: int = typer.Option(0, min=0, help="seed of the --random-ingredients draw"),
    workers: int = typer.Option(2, min=1, max=256, help="worker processes"),
) -> None:
    """Experiment 1: the untrained ingredients at 600 ml or 1 block, with the baselines; writes OUT/report.md."""
    from .experiments.generalization import generalization, generalization_trials
    from .experiments.reproduce import REPRODUCE_PRESETS
    from .model import load_model

    if preset not in REPRODUCE_PRESETS:
        _fail(f"--preset: unknown {preset!r}; known: {', '.join(REPRODUCE_PRESETS)}")
    chosen = _conditions(conditions)
    count = REPRODUCE_PRESETS[preset].seeds if seeds is None else seeds
    file = _ingredient_file(ingredients_file)
    load_model(model)
    specs = generalization_trials(count, file)
    _output_folder(out)
    with _trial_progress((len(specs) + random_ingredients * count) * len(chosen)) as progress:
        report = generalization(model, out, seeds=count, world_preset=REPRODUCE_PRESETS[preset].world,
                                conditions=chosen, ingredients_file=file, random_count=random_ingredients,
                                random_seed=seed, workers=workers, progress=progress)
    typer.echo(f"report: {report}")


@experiment_app.command("latent")
def experiment_latent(
    model: Path = typer.Option(..., help="model folder (from `toolsense train`)"),
    out: Path = typer.Option(..., help="folder for latent.json and latent_pca.png"),
    study: Optional[Path] = typer.Option(None, help="a `toolsense evaluate` folder: plot the Cs(0) its trials found"),
    condition: str = typer.Option("fast", help="which of the study's conditions to plot"),
    ingredients_file: Optional[Path] = typer.Option(None, "--ingredients", help="extra ingredient file (TOML)"),
) -> None:
    """PCA of the learned Cs(0): contribution rates, the component that separates the tool, found Cs(0)."""
    from .experiments.latent import write_latent_experiment
    from .model import load_model

    trained = load_model(model)
    _output_folder(out)
    analysis = write_latent_experiment(trained, out, study, condition, _ingredient_file(ingredients_file))
    rates = ", ".join(f"PC{i + 1} {100 * v:.1f} %" for i, v in enumerate(analysis.contribution))
    seps = ", ".join(f"PC{i + 1} {v:.2f}" for i, v in enumerate(analysis.separability))
    typer.echo(f"contribution: {rates}")
    typer.echo(f"tool separability (best single threshold): {seps}; the tool lies on PC{analysis.tool_component + 1}")
    typer.echo(f"{len(analysis.found)} found Cs(0) plotted; figure and numbers in {out}")


@experiment_app.command("ablation")
def experiment_ablation(
    data: Path = typer.Option(..., help="dataset folder (from `toolsense collect`)"),
    out: Path = typer.Option(..., help="folder for one model and one study per input set (a rerun resumes)"),
    preset: str = typer.Option("quick", help="model preset every input set trains with"),
    recipe: Optional[Path] = typer.Option(None, help="instead of --preset: a finished model on DATA whose "
                                          "configuration every input set trains with (its modalities replaced); "
                                          "it stands for its own input set"),
    world: str = typer.Option("quick", help="world preset of the trials (the one the data was recorded in)"),
    trials: str = typer.Option("trained", help="trained | untrained | comma-separated ingredient names"),
    seeds: int = typer.Option(2, min=1, max=1000, help="seeds per ingredient and amount"),
    sets: Optional[str] = typer.Option(None, help="input sets, separated by ';' (default: the paper's five, "
                                       "image,force,tactile;image,force;image,tactile;image;force,tactile)"),
    workers: int = typer.Option(2, min=1, max=256, help="worker processes"),
    study: Optional[Path] = typer.Option(None, help="with --recipe: that model's finished study of the same trials "
                                         "(from `toolsense evaluate`), used for its set instead of running its "
                                         "trials again"),
    wall_margin: Optional[float] = typer.Option(None, min=0.0, max=0.05, help="m: as `toolsense evaluate "
                                                "--wall-margin`, for every set's trials; default: as generated"),
) -> None:
    """Experiment 2: one model per input set, each run on the trained ingredients; writes OUT/report.md."""
    from .experiments.ablation import INPUT_SETS, ablation as run_ablation, recipe_of
    from .experiments.evaluate import EvaluateSettings, default_trials
    from .experiments.report import write_report
    from .model.config import Modalities
    from .model.presets import preset as model_preset
    from .world import world_preset

    chosen = INPUT_SETS if sets is None else tuple(item.strip() for item in sets.split(";") if item.strip())
    for item in chosen:
        Modalities.parse(item)
    world_preset(world)
    specs = default_trials(trials, seeds)
    trained: dict[str, Path] = {}
    given_studies: dict[str, Path] = {}
    if recipe is None:
        if study is not None:
            _fail("--study: it is the --recipe model's study; give --recipe as well")
        config = model_preset(preset)
        described = f"model preset `{preset}`"
    else:
        config, own_set = recipe_of(recipe)
        trained[own_set] = recipe
        described = f"the recipe of `{recipe}` (its input set is that model)"
        if study is not None:
            if not (study / "summary.json").is_file():
                _fail(f"{study}: no summary.json (not a study folder from `toolsense evaluate`)")
            given_studies[own_set] = study
            described += f", its study `{study}`"
    if wall_margin is not None:
        described += f", wall margin {wall_margin:g} m"
    _output_folder(out)
    settings = EvaluateSettings(world_preset=world, wall_margin=wall_margin)
    studies = run_ablation(data, out, specs, recipe=config, input_sets=chosen, workers=workers,
                           settings=settings, trained=trained, studies=given_studies, progress=typer.echo)
    report = write_report(out, {}, None, [f"Modality ablation: {described}, world `{world}`, "
                                          f"trials `{trials}`, {seeds} seed(s)."], ablation=studies)
    typer.echo(f"report: {report}")


@dataset_app.command("info")
def dataset_info(folder: Path) -> None:
    """Summarise a dataset: episodes per ingredient and amount, steps, attempts, the arm's top speed."""
    import numpy as np

    from .data.episodes import DatasetError, list_episodes, read_episode

    paths = list_episodes(folder)
    if not paths:
        _fail(f"{folder}: no episodes")
    rows: dict[tuple[str, float], list] = {}
    bad = []
    size = 0
    fastest = 0.0  # rad/s: the quickest change of an arm joint target between two steps
    for path in paths:
        size += path.stat().st_size
        try:
            episode = read_episode(path, images=False)
        except DatasetError as error:
            bad.append(str(error))
            continue
        rows.setdefault((episode.meta.ingredient, episode.meta.amount), []).append(episode.meta)
        control_hz = float(episode.meta.world_config.get("control_hz", 10.0))
        if episode.steps > 1:
            fastest = max(fastest, float(np.abs(np.diff(episode.command[:, :6], axis=0)).max()) * control_hz)
    typer.echo(f"{folder}: {len(paths)} episode files, {size / 1e6:.1f} MB")
    for (ingredient, amount), metas in sorted(rows.items()):
        attempts = sum(m.attempts for m in metas)
        typer.echo(f"  {ingredient:14s} {amount:6g} {metas[0].unit:6s} x{len(metas)}  steps {metas[0].steps} "
                   f"({metas[0].stir_steps}+{metas[0].motion_steps})  trials {attempts}  "
                   f"success {sum(m.success for m in metas)}/{len(metas)}")
    typer.echo(f"  fastest arm joint target: {fastest:.2f} rad/s")
    for message in bad:
        typer.secho(f"  invalid: {message}", fg=typer.colors.RED)
    if bad:
        raise typer.Exit(code=1)


@dataset_app.command("video")
def dataset_video(folder: Path, episode: str, out: Optional[Path] = typer.Option(None, help="mp4 or gif path")) -> None:
    """Write one episode's camera view beside its sensor traces as a video."""
    from .data.episodes import read_episode
    from .data.media import write_episode_video
    from .world.ingredients import amount_text

    path = folder / (episode if episode.endswith(".h5") else f"{episode}.h5")
    recorded = read_episode(path)
    target = out or path.with_suffix(".mp4")
    _output_folder(target.parent)
    traces = {key: recorded.obs[key] for key in ("joints", "force", "tactile", "grip")}
    meta = recorded.meta
    write_episode_video(recorded.obs["image"], traces, target, phase_boundary=meta.stir_steps,
                        title=f"{meta.ingredient} {amount_text(meta.amount, meta.unit)}, seed {meta.seed}")
    typer.echo(str(target))


@dataset_app.command("export")
def dataset_export(folder: Path, out: Path,
                   export_format: str = typer.Option("lerobot", "--format",
                                                     help="lerobot: LeRobot's dataset format v3.0")) -> None:
    """Write every episode of a dataset in another library's format (OUT is replaced whole)."""
    from .data.lerobot import export_lerobot

    if export_format != "lerobot":
        _fail(f"unknown format {export_format!r}; known: lerobot")
    _output_folder(out.parent)
    result = export_lerobot(folder, out)
    typer.echo(f"{out}: {result.episodes} episodes, {result.frames} frames at {result.fps} fps "
               f"(LeRobot dataset v3.0)")


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
