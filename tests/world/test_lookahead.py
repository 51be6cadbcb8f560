"""A planner may look ahead (where will the block lie when the tool gets there?) without changing
what happens next."""

from __future__ import annotations

import numpy as np
import pytest

from toolsense.world import Kitchen


def _stir_then(kitchen: Kitchen, look: bool) -> tuple[np.ndarray, np.ndarray | None]:
    kitchen.reset(4)
    kitchen.stir(5)
    seen = None
    if look:
        before, qpos = kitchen.ingredient_positions(), kitchen.data.qpos.copy()
        with kitchen.lookahead([kitchen.stir_action(t) for t in range(5, 10)]) as ahead:
            seen = ahead.ingredient_positions()
        assert not np.allclose(seen, before), "inside the block the world should have moved on"
        np.testing.assert_array_equal(kitchen.data.qpos, qpos)
    observations = [kitchen.step(kitchen.stir_action(t)).force for t in range(5, 10)]
    return np.concatenate([np.stack(observations).ravel(), kitchen.data.qpos]), seen


def test_lookahead_shows_the_future_and_leaves_the_present_untouched(catalogue, tiny):
    kitchen = Kitchen(catalogue["rice"], 300, tiny.replace(render=False))
    plain, _ = _stir_then(kitchen, look=False)
    looked, seen = _stir_then(kitchen, look=True)
    np.testing.assert_array_equal(looked, plain)
    assert kitchen.steps == 10
    # what the look-ahead showed is what then happened
    np.testing.assert_allclose(seen, kitchen.ingredient_positions(), atol=1e-9)
    kitchen.close()


def test_a_function_of_the_step_is_looked_ahead_as_its_actions_would_be(catalogue, tiny):
    """A controller that answers the kitchen as it is (a function of the step) is foreseen exactly
    as the list of the actions it gives; it needs to say how many steps it runs."""
    kitchen = Kitchen(catalogue["rice"], 300, tiny.replace(render=False))
    kitchen.reset(4)
    kitchen.stir(5)
    actions = [kitchen.stir_action(t) for t in range(5, 10)]
    asked: list[int] = []

    def controller(step: int) -> np.ndarray:
        asked.append(step)
        return actions[step]

    with kitchen.lookahead(actions) as ahead:
        listed = ahead.ingredient_positions()
    with kitchen.lookahead(controller, steps=len(actions)) as ahead:
        stepped = ahead.ingredient_positions()
    np.testing.assert_array_equal(stepped, listed)
    assert asked == list(range(len(actions))) and kitchen.steps == 5
    with pytest.raises(ValueError, match="number of steps"):
        with kitchen.lookahead(controller):
            pass
    kitchen.close()
