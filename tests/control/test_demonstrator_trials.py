"""Whole trials, small scale: the demonstrator serves, and each deliberately wrong variant fails.

Full-scale figures (every catalogue ingredient, both amounts, several seeds) come from
``benchmarks/demo_success.py``; here one seed per case, a short stirring (30 steps) and no
rendering keep the test to seconds per trial. Each wrong variant must fail, and at the stage its
mistake should show at, while the correct variant of the same trial succeeds: so a failure is the
property's doing, not a broken world.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.control.demonstrator import Demonstrator, demonstration_trial, demonstrator_planner
from toolsense.data.recording import record_episode
from toolsense.control.scripted import SlideSettings
from toolsense.control.tracking import BLIND, ROBUST, PlanFollower, smooth_joint_error
from toolsense.world import ENV_ID, Kitchen, default_catalogue, world_preset
from toolsense.world.judge import StageRecord, TrialMonitor
from toolsense.world.truth import KitchenTruth

SEED = 0


@pytest.fixture(scope="module")
def catalogue():
    return default_catalogue()


@pytest.fixture(scope="module")
def world():
    return world_preset("quick").replace(render=False, stir_steps=30)


def _trial(kitchen: Kitchen, variant: str) -> StageRecord:
    return demonstration_trial(kitchen, SEED, variant)[0]


def _failed_stage(record: StageRecord) -> str:
    return record.failure.split(":")[0]


@pytest.mark.parametrize("name, amount, wrong", [
    ("bacon", 1, {"wrong_tool": "tool_selection", "wrong_tilt": ("picking_up", "pouring")}),
    ("sesame", 300, {"wrong_tool": "tool_selection", "wrong_tilt": "picking_up"}),
    ("milk", 600, {"wrong_tool": "tool_selection"}),  # one world of each kind: granular, block, liquid
    # a weak grip matters for heavy loads: the heaviest block
    ("tofu", 1, {"weak_grip": ("tool_grasping", "picking_up", "pouring")}),
])
def test_the_correct_demonstration_serves_and_each_wrong_one_fails(catalogue, world, name, amount, wrong):
    kitchen = Kitchen(catalogue[name], amount, world)
    correct = _trial(kitchen, "correct")
    assert correct.success, f"{name}: the correct demonstration failed: {correct.failure}"
    for variant, stages in wrong.items():
        record = _trial(kitchen, variant)
        assert not record.success, f"{name}: {variant} succeeded"
        stages = (stages,) if isinstance(stages, str) else stages
        assert _failed_stage(record) in stages, f"{name}: {variant} failed at an unexpected stage: {record.failure}"
    kitchen.close()


def test_a_perturbed_plan_fails_blind_and_serves_when_the_demonstrator_corrects_it(catalogue, world):
    kitchen = Kitchen(catalogue["bacon"], 1, world)
    offsets = np.zeros((world.motion_steps, 8))
    offsets[:, :6] = 0.05  # rad on every arm joint: the blade misses the block by centimetres
    plain = demonstration_trial(kitchen, SEED)[0]
    assert demonstration_trial(kitchen, SEED, offsets=np.zeros_like(offsets))[0] == plain
    blind = demonstration_trial(kitchen, SEED, offsets=offsets)[0]
    corrected = demonstration_trial(kitchen, SEED, offsets=offsets, tracking=ROBUST)[0]
    assert plain.success and not blind.success and corrected.success, (blind.failure, corrected.failure)
    kitchen.close()


def test_a_rehearsal_foresees_the_trial_exactly_and_leaves_the_kitchen_as_it_was(catalogue, world):
    kitchen = Kitchen(catalogue["bread"], 1, world)
    kitchen.perception_part(1)
    actions, _ = Demonstrator(np.random.default_rng(1)).plan(kitchen)
    before = kitchen.full_state()
    foreseen = Demonstrator.rehearse(kitchen, actions)
    assert np.array_equal(kitchen.full_state(), before)
    monitor = TrialMonitor(KitchenTruth(kitchen))
    for action in actions:
        kitchen.step(action)
        monitor.observe()
    assert monitor.verdict() == foreseen and not foreseen.success  # this world's first plan fails
    kitchen.close()


def test_a_rehearsing_demonstrator_acts_on_the_first_plan_that_serves(catalogue, world):
    kitchen = Kitchen(catalogue["bread"], 1, world)
    first, unrehearsed = demonstration_trial(kitchen, 1)
    record, choices = demonstration_trial(kitchen, 1, rehearsals=3)
    assert not first.success and record.success, (first.failure, record.failure)
    assert unrehearsed.rehearsals == 0 and choices.rehearsals == 2 and choices.rehearsal_served
    assert (choices.approach_x, choices.approach_y) != (unrehearsed.approach_x, unrehearsed.approach_y)
    # the wrong variants never rehearse: they must fail as their choice makes them
    assert Demonstrator(np.random.default_rng(1), "wrong_tool", rehearsals=3).plan(kitchen)[1].rehearsals == 0
    with pytest.raises(ValueError, match="rehearsals"):
        Demonstrator(np.random.default_rng(1), rehearsals=0)
    kitchen.close()


def test_a_rehearsal_under_a_joint_error_foresees_the_corrected_execution_exactly(catalogue, world):
    kitchen = Kitchen(catalogue["bacon"], 1, world)
    kitchen.perception_part(SEED)
    actions, _ = Demonstrator(np.random.default_rng(SEED)).plan(kitchen)
    offsets = smooth_joint_error(0.025, len(actions), 7)
    before = kitchen.full_state()
    foreseen = Demonstrator.rehearse(kitchen, actions, offsets, ROBUST)
    assert np.array_equal(kitchen.full_state(), before)
    monitor = TrialMonitor(KitchenTruth(kitchen))
    follower = PlanFollower(kitchen, actions, ROBUST, offsets)
    for step in range(len(follower)):
        kitchen.step(follower(step)[1])
        monitor.observe()
    assert monitor.verdict() == foreseen
    kitchen.close()


def test_rehearsed_under_joint_error_the_plan_that_serves_every_rehearsal_is_shown(catalogue, world, monkeypatch):
    """Each plan is rehearsed clean and under ``rehearsal_draws`` drawn errors; the first that
    serves them all is shown, else the one that served the most (the verdicts here are scripted,
    so that the rule, not this world's physics, is what is checked)."""
    kitchen = Kitchen(catalogue["bacon"], 1, world)
    kitchen.perception_part(SEED)
    plain = Demonstrator(np.random.default_rng(SEED)).plan(kitchen)[1]
    verdict = Demonstrator.rehearse(kitchen, Demonstrator(np.random.default_rng(SEED)).plan(kitchen)[0])
    for verdicts, shown, served in (([True, False, True, True, True, True], 1, 3),  # the second plan serves all three
                                    ([False, True, False, True, True, False, False, False, False], 1, 2)):
        rehearsed: list[tuple[np.ndarray, bool]] = []

        def rehearse(kitchen_, actions, offsets=None, tracking=BLIND):
            rehearsed.append((actions, offsets is not None and tracking == ROBUST))
            return dataclasses.replace(verdict, pouring=verdicts[len(rehearsed) - 1])

        monkeypatch.setattr(Demonstrator, "rehearse", staticmethod(rehearse))
        demonstrator = Demonstrator(np.random.default_rng(SEED), rehearsals=3, rehearsal_error=0.01, tracking=ROBUST)
        actions, choices = demonstrator.plan(kitchen)
        monkeypatch.undo()
        assert [robust for _, robust in rehearsed[:3]] == [False, True, True]
        assert np.array_equal(actions, rehearsed[3 * shown][0]) and choices.rehearsals_served == served
        assert (choices.approach_x, choices.yaw_deg) != (plain.approach_x, plain.yaw_deg)  # not the first plan
    with pytest.raises(ValueError, match="rehearsal_error"):
        Demonstrator(np.random.default_rng(SEED), rehearsal_error=-0.01)
    kitchen.close()


def test_a_slide_that_got_under_no_block_is_tried_again(catalogue, world):
    """Corn at 1 block, seed 1: the first slide leaves the block in the pot; with a retry the
    demonstrator sees that as the lift begins, slides again where the block lies now and serves."""
    kitchen = Kitchen(catalogue["corn"], 1, world)
    plain, choices = demonstration_trial(kitchen, 1)
    assert not plain.success and plain.failure.startswith("picking_up") and choices.slide_check_step is None
    records = [demonstration_trial(kitchen, 1, slide=SlideSettings(retries=1)) for _ in range(2)]
    (record, retried), (again, _) = records
    assert record.success and retried.slide_retries == 1, record.failure
    assert retried.slide_check_step is not None and record.pot_exits >= 1
    assert again == record  # deterministic, the retry included
    # recorded as an episode, the same trial says in its meta how many slides were tried again
    episode, recorded = record_episode(kitchen, 1, demonstrator_planner(np.random.default_rng(1),
                                                                        slide=SlideSettings(retries=1)))
    assert recorded == record and episode.meta.demonstrator["slide_retries"] == 1
    kitchen.close()


def test_a_policy_stepped_through_the_environment_is_judged_as_a_trial_is():
    config = world_preset("quick").replace(stir_steps=30)
    env = gym.make(ENV_ID, config=config)
    env.reset(seed=SEED, options={"ingredient": "bacon", "amount": 1})
    unwrapped = env.unwrapped
    for t in range(config.stir_steps):
        env.step(unwrapped.stir_action(t))
    actions, _ = Demonstrator(np.random.default_rng(7)).plan(unwrapped.kitchen)
    for action in actions:
        _, _, _, truncated, info = env.step(action)
    assert truncated
    record, _ = demonstration_trial(unwrapped.kitchen, info["world_seed"], rng=np.random.default_rng(7))
    assert record.success and info["stages"] == record.to_dict()
    env.close()
