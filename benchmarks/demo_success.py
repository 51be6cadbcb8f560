"""Success of the scripted demonstrator and its wrong variants over the ingredient catalogue.

Run by hand:  python benchmarks/demo_success.py [--seeds 3] [--variants correct,wrong_tool,...]
              [--ingredients rice,milk] [--amounts catalogue] [--preset quick] [--workers 2] [--joint-error 0.01] [--tracking '{"rejection": 1, "trend": 1}'] [--rehearsals 4] [--rehearsal-error 0.01]
              [--layout '{"pot_radius": 0.075}'] [--scoop '{"start": -0.03, "end": 0.03}']
              [--slide '{"yaw_range_deg": [-45, 45]}'] [--world '{"wrist_spring": 300}']

Every trial: reset with the seed, the fixed stirring, the gap, then the demonstrator's motion
part, watched by the four-stage judge (``toolsense.world.judge``: right tool first, lifted off the
rack and held to the end, more than 50 ml or at least 1 block on the tool when it leaves the pot
and in the bowl at the end, at most 30 ml / 0 blocks spilled). Prints each trial's figures and
the first stage that failed, then success per ingredient and variant, and the weak grip's on the
heaviest expected loads (``--heavy-g``, 90 g: one ladleful or the heaviest block), the loads it is
meant to lose. Every ingredient runs at
both amounts by default; the catalogue declares the amounts each is used at (the trained ones at
both, the untrained at 600 ml or 1 block, as in the paper's experiments), and the summary counts
those trials apart as well (``--amounts catalogue`` runs only them). ``--joint-error RAD`` adds
a smooth error of about that size (RMS) to each arm joint of the executed plan, two sinusoids of
3-9 s periods with seeded phases, the kind of slow drift a learned policy's commands show
(``benchmarks/rollout_precision.py`` measures a model's): how precise a policy must be.
``--tracking '{"rejection": 1, "trend": 1}'`` lets the demonstrator correct the deviation it measures in the
arm's angles (``toolsense.control.tracking``): how much of that error re-planning takes back.
``--random-ingredients N --seed S`` runs N ingredients nobody wrote down instead, drawn within
the catalogue's ranges per kind (thin slices and soft grippy blocks among them) at their declared
600 ml or 1 block: whether the demonstrator's rules follow from the physics.
``--rehearsals N`` lets the correct demonstrator rehearse up to N plans (each simulated ahead
under the judge, ``Demonstrator.plan``) and act on the first that serves: how often some plan of
its repertoire serves a world, against how often its first does; ``--rehearsal-error RAD`` rehearses
each plan twice more under drawn joint errors of that size (not the trial's), corrected as the
trial will be, and keeps the plan that served the most: a plan a perturbation does not undo. ``--slide '{"retries": 1}'`` lets
the turner slide again where its slide got under no block (``SlideSettings.retries``); the rows
say which trials did and the summary how many of them served. ``--grip-margin N`` grips every tool
N newtons harder than the rule does (the weak grip stays weak): whether a tool that moves in the
fingers is what drops it; every row says how far the held tool moved in the fingers (``slip``, mm).
``--layout``, ``--scoop``, ``--slide`` and ``--world`` override the kitchen's layout, the ladle's
scoop, the turner's slide and the world's settings over the preset (JSON, as in
``ladle_scoop.py``): what the kitchen's proportions, the robot and the demonstrator's habits do
to every ingredient at once.
Trials run in at most 2 processes (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("LP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import toolsense  # noqa: E402,F401
from toolsense.world import Kitchen, default_catalogue  # noqa: E402
from toolsense.world.ingredients import random_ingredients  # noqa: E402
from toolsense.world.truth import KitchenTruth  # noqa: E402
from toolsense.world.ingredients import Kind  # noqa: E402
from toolsense.control.demonstrator import expected_load_g  # noqa: E402
from toolsense.control.tracking import BLIND, TrackingSettings, smooth_joint_error  # noqa: E402
from toolsense.control.scripted import ScoopSettings, SlideSettings  # noqa: E402
from overrides import layout_from, scoop_settings, slide_settings, world_from  # noqa: E402


# Steps after the tool is first held before its place in the hand is taken as the reference: the
# fingers close over about that long.
SETTLE_STEPS = 5


class HandSlip:
    """How far the held tool moves in the fingers (slides or turns): its origin in the grip point's
    frame, from ``SETTLE_STEPS`` after it is first held to the last step it is held (mm, the largest)."""

    def __init__(self, kitchen: Kitchen) -> None:
        self.kitchen, self.truth = kitchen, KitchenTruth(kitchen)
        self.held_steps, self.reference, self.largest_mm = 0, None, 0.0

    def __call__(self, _observation) -> None:
        tool = self.truth.held_tool()
        if tool is None:
            return
        self.held_steps += 1
        grip = self.kitchen.data.site("grip_point")
        place = grip.xmat.reshape(3, 3).T @ (self.kitchen.tool_pose(tool)[0] - grip.xpos)
        if self.held_steps == SETTLE_STEPS:
            self.reference = place
        elif self.reference is not None:
            self.largest_mm = max(self.largest_mm, 1000.0 * float(np.linalg.norm(place - self.reference)))


def run_trial(kitchen: Kitchen, seed: int, variant: str, joint_error: float = 0.0,
              scoop: ScoopSettings = ScoopSettings(), slide: SlideSettings = SlideSettings(),
              tracking: TrackingSettings = BLIND, rehearsals: int = 1, rehearsal_error: float = 0.0,
              grip_margin: float = 0.0) -> dict:
    """One trial judged by the four-stage judge; returns the stage record's figures."""
    from toolsense.control.demonstrator import demonstration_trial

    offsets = smooth_joint_error(joint_error, kitchen.config.motion_steps, seed) if joint_error > 0 else None
    slip = HandSlip(kitchen)
    record, choices = demonstration_trial(kitchen, seed, variant, np.random.default_rng(seed + 1000), on_step=slip,
                                          scoop=scoop, slide=slide, offsets=offsets, tracking=tracking,
                                          rehearsals=rehearsals, rehearsal_error=rehearsal_error,
                                          grip_margin=grip_margin)
    return {"held": record.held_at_end, "picked": record.picked_amount, "bowl": record.bowl_amount,
            "spilled": record.spilled_amount, "success": record.success, "grip": choices.grip if choices else 0.0,
            "failure": record.failure, "rehearsals": choices.rehearsals if choices else 0,
            "retries": choices.slide_retries if choices else 0, "slip_mm": slip.largest_mm}


def heavy_load_line(rows: list[dict], variant: str, heavy_g: float) -> str:
    """Success of ``variant`` on the trials whose expected load (one ladleful or the heaviest block)
    is ``heavy_g`` grams or more: what the weak grip is meant to fail on."""
    heavy = [r for r in rows if r["variant"] == variant and r["load_g"] >= heavy_g]
    names = sorted({r["ingredient"] for r in heavy})
    return (f"{variant} on the loads of {heavy_g:g} g and more ({', '.join(names) or 'none'}): "
            f"{sum(r['success'] for r in heavy)}/{len(heavy)} succeed")


def _job(args: tuple) -> list[dict]:
    (ingredient, amount, seeds, variants, preset, joint_error, layout_text, scoop_text, slide_text, world_text, tracking,
     rehearsals, rehearsal_error, grip_margin) = args
    name = ingredient.name
    kitchen = Kitchen(ingredient, amount, world_from(preset, world_text).replace(render=False),
                      layout_from(layout_text))
    scoop, slide = scoop_settings(scoop_text), slide_settings(slide_text)
    load = expected_load_g(kitchen)
    out = []
    for variant in variants:
        for seed in seeds:
            try:
                row = run_trial(kitchen, seed, variant, joint_error, scoop, slide, tracking, rehearsals, rehearsal_error,
                                grip_margin)
            except Exception as error:  # an unreachable plan or an unstable world counts as a failure
                row = {"held": None, "picked": 0.0, "bowl": 0.0, "spilled": 0.0, "success": False, "grip": 0.0,
                       "failure": f"{type(error).__name__}: {error}"[:120]}
            out.append({"ingredient": name, "kind": ingredient.kind.value, "amount": amount, "variant": variant, "seed": seed, "load_g": load, **row})
    kitchen.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--variants", default="correct,wrong_tool,weak_grip,wrong_tilt")
    parser.add_argument("--ingredients", default="", help="comma-separated names (default: the whole catalogue)")
    parser.add_argument("--amounts", default="", help="comma-separated amounts, or 'catalogue' for each ingredient's "
                        "own (default: 300,600 ml and 1,2 blocks)")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--joint-error", type=float, default=0.0, help="rad: a smooth error on every arm joint")
    parser.add_argument("--tracking", default="{}", help="TrackingSettings fields as JSON: how the demonstrator "
                        "corrects the arm's deviation from its plan ('{\"rejection\": 1, \"trend\": 1}': drift rejected; "
                        "default: blind)")
    parser.add_argument("--random-ingredients", type=int, default=0, help="N ingredients drawn within the "
                        "catalogue's ranges (toolsense.world.ingredients.random_ingredients), at 600 ml or 1 block, "
                        "instead of the catalogue's (besides --ingredients when given)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the --random-ingredients draw")
    parser.add_argument("--layout", default="{}", help="KitchenLayout fields as JSON (e.g. pot_radius)")
    parser.add_argument("--scoop", default="{}", help="ScoopSettings fields as JSON (dig_tilt, entry_tip in degrees)")
    parser.add_argument("--slide", default="{}", help="SlideSettings fields as JSON (yaw_range_deg)")
    parser.add_argument("--world", default="{}", help="WorldConfig fields as JSON over the preset (wrist_spring)")
    parser.add_argument("--rehearsals", type=int, default=1, help="plans the correct demonstrator may rehearse "
                        "(simulated ahead under the judge) before it acts; 1: it acts on its first plan")
    parser.add_argument("--rehearsal-error", type=float, default=0.0, help="rad: each plan is also rehearsed "
                        "twice under a drawn smooth joint error this size, corrected with --tracking")
    parser.add_argument("--grip-margin", type=float, default=0.0, help="N the demonstrator grips harder than its "
                        "rule (grip_for) in the correct, wrong_tool and wrong_tilt variants")
    parser.add_argument("--heavy-g", type=float, default=90.0,
                        help="g: the weak grip's success is also counted on the expected loads this heavy and more")
    args = parser.parse_args()
    layout_from(args.layout)  # refuse a bad setting before any simulation
    scoop_settings(args.scoop)
    slide_settings(args.slide)
    world_from(args.preset, args.world)
    tracking = TrackingSettings(**json.loads(args.tracking))
    catalogue = default_catalogue()
    given = [n for n in args.ingredients.split(",") if n]
    names = given or catalogue.names()
    drawn_names: set[str] = set()
    if args.random_ingredients:
        drawn = random_ingredients(catalogue, args.random_ingredients, args.seed)
        catalogue = catalogue.merged(drawn)
        names = given + drawn.names()
        drawn_names = set(drawn.names())
    variants = [v for v in args.variants.split(",") if v]
    jobs = []
    for name in names:
        ingredient = catalogue[name]
        default = (1.0, 2.0) if ingredient.kind is Kind.BLOCK else (300.0, 600.0)
        if args.amounts == "catalogue" or (name in drawn_names and not args.amounts):
            amounts = list(ingredient.amounts)
        else:
            amounts = [float(a) for a in args.amounts.split(",") if a] or default
        for amount in amounts:
            jobs.append((ingredient, amount, list(range(args.seeds)), variants, args.preset, args.joint_error,
                         args.layout, args.scoop, args.slide, args.world, tracking, args.rehearsals,
                         args.rehearsal_error, args.grip_margin))
    start = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=max(1, min(args.workers, 2))) as pool:
        for result in pool.map(_job, jobs):
            rows.extend(result)
            for r in result:
                extra = f"  {r['failure']}" if r["failure"] else ""
                print(f"{r['ingredient']:>13} {r['amount']:>5g} {r['variant']:>10} seed {r['seed']}: "
                      f"{'OK  ' if r['success'] else 'fail'} held {str(r['held']):>7} grip {r['grip']:5.1f} "
                      f"picked {r['picked']:6.1f} bowl {r['bowl']:6.1f} spilled {r['spilled']:5.1f} slip {r.get('slip_mm', 0):4.0f} mm"
                      f"{'' if args.rehearsals == 1 else ' plans ' + str(r.get('rehearsals', 0))}"
                      f"{' slid again ' + str(r['retries']) if r.get('retries') else ''}{extra}", flush=True)
    print(f"\nsuccess per ingredient and variant ({time.perf_counter() - start:.0f} s):")
    print(f"{'ingredient':>13} " + " ".join(f"{v:>11}" for v in variants))
    for name in names:
        cells = []
        for v in variants:
            sel = [r for r in rows if r["ingredient"] == name and r["variant"] == v]
            cells.append(f"{sum(r['success'] for r in sel):>4}/{len(sel):<2} {100 * np.mean([r['success'] for r in sel]):3.0f}%")
        print(f"{name:>13} " + " ".join(f"{c:>11}" for c in cells))
    for v in variants:
        sel = [r for r in rows if r["variant"] == v]
        declared = [r for r in sel if r["amount"] in catalogue[r["ingredient"]].amounts]
        print(f"{v}: {sum(r['success'] for r in sel)}/{len(sel)} succeed; at the amounts the catalogue declares "
              f"(those the experiments use): {sum(r['success'] for r in declared)}/{len(declared)}")
        kinds = sorted({r["kind"] for r in sel})
        print("  per kind: " + ", ".join(f"{k} {sum(r['success'] for r in sel if r['kind'] == k)}/"
                                          f"{sum(1 for r in sel if r['kind'] == k)}" for k in kinds))
        print("  how far the tool moved in the fingers, median / largest mm: " + ", ".join(
            f"{k} {np.median([r['slip_mm'] for r in sel if r['kind'] == k and 'slip_mm' in r] or [0]):.0f} / "
            f"{max([r['slip_mm'] for r in sel if r['kind'] == k and 'slip_mm' in r] or [0]):.0f}" for k in kinds))
        again = [r for r in sel if r.get("retries")]
        if again:
            print(f"  slid again in {len(again)} trials, {sum(r['success'] for r in again)} of them served")
    if "weak_grip" in variants:
        print(heavy_load_line(rows, "weak_grip", args.heavy_g))


if __name__ == "__main__":
    main()
