"""A planner may look ahead (where will the block lie when the tool gets there?) without changing
what happens next."""

from __future__ import annotations

import numpy as np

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
