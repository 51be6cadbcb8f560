"""Demonstrations in the states a policy visits (DAgger): the plan is the target, the mixture is sent."""

from __future__ import annotations

import numpy as np
import pytest

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.control.closed_loop import ClosedLoop, LoopSettings, MotionGenerator
from toolsense.control.demonstrator import Demonstrator
from toolsense.control.policy_states import PolicyStatesPlanner
from toolsense.data.recording import record_episode
from toolsense.experiments.collect import CollectSettings
from toolsense.perception import SearchSettings
from toolsense.world import Kitchen, default_catalogue


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    model, world = tiny_trained_model(tmp_path_factory.mktemp("tiny"))
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="fast", fast_max_iterations=30)))
    return loop, Kitchen(default_catalogue()["rice"], 300, world)


def _plan(kitchen: Kitchen, seed: int) -> np.ndarray:
    """The demonstrator's plan for this trial's world, drawn as the planner draws it."""
    kitchen.perception_part(seed)
    plan, _ = Demonstrator(np.random.default_rng(seed)).plan(kitchen)
    return plan


@pytest.mark.parametrize("share", [0.5, 1.0])
def test_the_plan_is_the_target_and_the_policy_shares_the_arm_command_sent(setup, share, monkeypatch):
    loop, kitchen = setup
    seed, stir = 4, kitchen.config.stir_steps
    observed = []
    original = MotionGenerator.observe
    monkeypatch.setattr(MotionGenerator, "observe", lambda self, o, c: (observed.append(c), original(self, o, c)))
    planner = PolicyStatesPlanner(loop, np.random.default_rng(seed), 0, share, "tiny")
    episode, _ = record_episode(kitchen, seed, planner)
    plan = _plan(kitchen, seed)
    target, sent = episode.command[stir:], episode.executed[stir:]
    assert np.allclose(target, plan, atol=1e-5)  # the recorded target is the demonstrator's plan
    assert np.allclose(sent[:, 6:], plan[:, 6:], atol=1e-5)
    assert not np.allclose(sent[:, :6], target[:, :6], atol=1e-4)  # the policy moved the arm off the plan
    assert len(observed) == kitchen.config.motion_steps  # the policy saw every motion step
    assert np.allclose(observed, sent, atol=1e-5)  # ... with the command that was sent
    assert episode.meta.demonstrator["policy_states"]["policy_share"] == share


def test_an_episode_recorded_again_with_the_same_seed_is_the_same(setup):
    loop, kitchen = setup
    episodes = [record_episode(kitchen, 2, PolicyStatesPlanner(loop, np.random.default_rng(2), 0, 0.5, "tiny"))[0]
                for _ in range(2)]
    assert np.array_equal(episodes[0].command, episodes[1].command)
    assert np.array_equal(episodes[0].executed, episodes[1].executed)


def test_a_planner_that_did_not_watch_the_stirring_refuses_to_plan(setup):
    loop, kitchen = setup
    kitchen.perception_part(1)
    with pytest.raises(ValueError, match="stirring steps"):
        PolicyStatesPlanner(loop, np.random.default_rng(1), 0, 0.5, "tiny")(kitchen)


def test_shares_outside_zero_to_one_and_a_policy_beside_a_perturbation_are_refused():
    for share in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="policy_share"):
            PolicyStatesPlanner(None, np.random.default_rng(0), 0, share, "m")
        with pytest.raises(ValueError, match="policy_share"):
            CollectSettings(policy="m", policy_share=share)
    with pytest.raises(ValueError, match="choose one"):
        CollectSettings(policy="m", joint_error=0.01)
