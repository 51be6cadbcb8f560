"""The optional compliances: a wrist on a preloaded spring that gives only when pushed, a turner
whose blade bends at the neck."""

from __future__ import annotations

import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.world import Kitchen, WorldConfigError, default_catalogue, world_preset
from toolsense.world.tools import turner_blade_axes


def _deflection_under(kitchen: Kitchen, push: float) -> float:
    """The slide's travel (m) after 1.5 s of ``push`` N on the gripper along the hand's axis, toward the wrist."""
    gripper = kitchen.model.body("gripper").id
    flange = kitchen.model.body("wrist_compliance").id
    axis = kitchen.data.xmat[flange].reshape(3, 3)[:, 2]
    hold = kitchen.command
    for _ in range(15):
        kitchen.data.xfrc_applied[gripper, :3] = push * axis
        kitchen.step(hold)
    kitchen.data.xfrc_applied[gripper] = 0.0
    return float(kitchen.data.qpos[kitchen.model.joint("wrist_slide").qposadr[0]])


def test_the_compliant_wrist_holds_below_its_preload_and_gives_above_it():
    world = world_preset("quick").replace(render=False, stir_steps=2, wrist_spring=300.0, wrist_preload=5.0,
                                          wrist_travel=0.02)
    kitchen = Kitchen(default_catalogue()["rice"], 300, world)
    kitchen.reset(0)
    assert _deflection_under(kitchen, 3.0) < 1e-3  # below the preload: a rigid wrist
    assert _deflection_under(kitchen, 8.0) == pytest.approx(3.0 / 300.0, abs=3e-3)  # (8 - 5) N over 300 N/m
    assert _deflection_under(kitchen, 0.0) < 1e-3  # and back against its stop
    rigid = Kitchen(default_catalogue()["rice"], 300, world.replace(wrist_spring=0.0))
    assert "wrist_slide" not in [rigid.model.joint(i).name for i in range(rigid.model.njnt)]
    rigid.reset(0)
    kitchen.reset(0)  # at rest against its stop the hand is where a rigid wrist holds it
    np.testing.assert_allclose(rigid.data.xpos[rigid.model.body("gripper").id],
                               kitchen.data.xpos[kitchen.model.body("gripper").id], atol=1e-3)


def test_a_compliant_wrist_needs_travel():
    with pytest.raises(WorldConfigError, match="wrist_travel"):
        world_preset("quick").replace(wrist_spring=300.0, wrist_travel=0.0)
    with pytest.raises(WorldConfigError, match="wrist_spring"):
        world_preset("quick").replace(wrist_spring=-1.0)


def test_the_flexible_turner_bends_at_its_neck():
    world = world_preset("quick").replace(render=False, stir_steps=2, turner_flex=1.0)
    kitchen = Kitchen(default_catalogue()["bacon"], 1, world)
    kitchen.reset(0)  # the turner hangs on the rack
    blade = kitchen.model.body("turner_blade").id
    bend = kitchen.model.joint("turner_neck_bend").qposadr[0]
    hold = kitchen.command
    for _ in range(3):
        kitchen.step(hold)
    resting = float(kitchen.data.qpos[bend])
    _, rotation = kitchen.tool_pose("turner")
    normal = rotation @ turner_blade_axes()[1]
    for _ in range(10):  # 2 N across the blade at its middle, about 2 cm from the neck: 0.04 N m
        kitchen.data.xfrc_applied[blade, :3] = 2.0 * normal
        kitchen.step(hold)
    kitchen.data.xfrc_applied[blade] = 0.0
    assert 0.02 < abs(float(kitchen.data.qpos[bend]) - resting) < 0.06  # about 0.04 N m over 1 N m/rad
    rigid = Kitchen(default_catalogue()["bacon"], 1, world.replace(turner_flex=0.0))
    assert "turner_neck_bend" not in [rigid.model.joint(i).name for i in range(rigid.model.njnt)]


def test_a_compliant_arm_gives_in_proportion_to_its_stiffness():
    """The servos' gains scale with ``arm_stiffness``: the same push on the hand moves a
    compliant arm's joints further, by about the inverse ratio of the gains."""
    world = world_preset("quick").replace(render=False, stir_steps=2)
    deflections = {}
    for stiffness in (1.0, 0.25):
        kitchen = Kitchen(default_catalogue()["rice"], 300, world.replace(arm_stiffness=stiffness))
        kitchen.reset(0)
        servo = kitchen.model.actuator("rarm_joint1_servo").id
        assert kitchen.model.actuator_gainprm[servo, 0] == pytest.approx(1500.0 * stiffness)
        gripper = kitchen.model.body("gripper").id
        hold = kitchen.command
        for _ in range(15):
            kitchen.data.xfrc_applied[gripper, :3] = (0.0, 0.0, -10.0)
            kitchen.step(hold)
        deflections[stiffness] = float(np.abs(kitchen.arm_angles - hold[:6]).max())
    assert deflections[0.25] == pytest.approx(4.0 * deflections[1.0], rel=0.3)
    with pytest.raises(WorldConfigError, match="arm_stiffness"):
        world.replace(arm_stiffness=0.0)
