"""The slide frame: one slide seen the same from wherever the demonstrator made it, and back."""

from __future__ import annotations

import math

import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.control.motor_space import (REFERENCE_SLIDE_LENGTH, SlideFrame, frame_weight, from_slide_frame, joint_targets, motor_values,
                                           slide_frame_of, to_slide_frame)
from toolsense.control.scripted import pose_with_lowest_at
from toolsense.world.kinematics import ArmIK, Pose, held_tool_point, pose_from_vector, pose_vector
from toolsense.world.layout import KitchenLayout
from toolsense.world.tools import LEVEL_TILT

LAYOUT = KitchenLayout()
DIG = LEVEL_TILT["turner"] + math.radians(-8.0)


def _slide(start: np.ndarray, yaw: float, along: float) -> Pose:
    """The turner's blade ``along`` metres into a slide from ``start`` heading ``yaw``, low in the pot."""
    direction = np.array([-math.sin(yaw), math.cos(yaw)])
    x, y = start + along * direction
    return pose_with_lowest_at("turner", x, y, LAYOUT.pot_bottom_z, DIG, yaw)


def _close(a: Pose, b: Pose) -> None:
    np.testing.assert_allclose(a.position, b.position, atol=1e-9)
    np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-9)


def _frame(start: np.ndarray, yaw: float, length: float):
    direction = np.array([-math.sin(yaw), math.cos(yaw)])
    end = start + length * direction
    return slide_frame_of(LAYOUT, (start[0], start[1]), (end[0], end[1]), yaw)


def test_two_slides_lined_up_with_different_blocks_are_one_slide_in_their_frames():
    centre = np.asarray(LAYOUT.pot_center)
    slides = [(centre + np.array([0.02, -0.05]), math.radians(25.0), 0.05),
              (centre + np.array([-0.03, -0.04]), math.radians(-150.0), 0.09)]
    seen = []
    for start, yaw, length in slides:
        frame = _frame(start, yaw, length)
        seen.append([to_slide_frame(LAYOUT, _slide(start, yaw, share * length), frame, 1.0) for share in (0.0, 0.5, 1.0)])
    for first, second in zip(*seen):
        _close(first, second)
    # the reference slide: from the pot's centre along +y at yaw 0, REFERENCE_SLIDE_LENGTH long
    _close(seen[0][1], _slide(centre, 0.0, 0.5 * REFERENCE_SLIDE_LENGTH))


def test_the_frame_fades_out_away_from_the_pot_and_with_an_open_hand():
    centre = np.asarray(LAYOUT.pot_center)
    in_pot = _slide(centre, 0.0, 0.0)
    assert frame_weight(LAYOUT, in_pot, 0.0) == pytest.approx(1.0)
    assert frame_weight(LAYOUT, in_pot, 0.06) == pytest.approx(0.0)  # open: holds no tool
    rising = [pose_with_lowest_at("turner", centre[0], centre[1], LAYOUT.pot_bottom_z + height, DIG)
              for height in (0.09, 0.13, 0.17)]  # lifted out: the frame fades before the turn back
    weights = [frame_weight(LAYOUT, pose, 0.0) for pose in rising]
    assert weights[0] == pytest.approx(1.0) and 0.0 < weights[1] < 1.0 and weights[2] == pytest.approx(0.0)
    over_bowl = pose_with_lowest_at("turner", LAYOUT.bowl_center[0], LAYOUT.bowl_center[1] - 0.015, 0.9, DIG)
    assert frame_weight(LAYOUT, over_bowl, 0.0) == pytest.approx(0.0)
    frame = _frame(centre + np.array([0.03, -0.04]), 0.5, 0.06)
    _close(to_slide_frame(LAYOUT, over_bowl, frame, 0.0), over_bowl)
    assert SlideFrame().identity and not frame.identity


@pytest.mark.parametrize("weight", [0.0, 0.3, 1.0])
def test_a_framed_pose_goes_back_to_the_world_pose_it_came_from(weight):
    frame = _frame(np.asarray(LAYOUT.pot_center) + np.array([0.025, -0.045]), math.radians(160.0), 0.05)
    world = pose_with_lowest_at("turner", LAYOUT.pot_center[0], LAYOUT.pot_center[1] + 0.1,
                                LAYOUT.pot_bottom_z + 0.05, DIG, 0.2)
    _close(from_slide_frame(LAYOUT, to_slide_frame(LAYOUT, world, frame, weight), frame, weight), world)


def test_a_demonstrated_slide_goes_through_the_frame_and_back_unchanged():
    """Each row weighed by the command before it, in both directions: a whole motion that enters
    the pot, turns 160 deg to line up and slides comes back exactly as it was sent."""
    ik = ArmIK(LAYOUT)
    centre = np.asarray(LAYOUT.pot_center)
    start, yaw = centre + np.array([0.01, 0.045]), math.radians(160.0)
    frame = _frame(start, yaw, 0.08)
    path = [pose_with_lowest_at("turner", centre[0] - 0.15 * (1 - s), centre[1] - 0.1 * (1 - s) + 0.045 * s,
                                LAYOUT.pot_bottom_z + 0.1, DIG, s * yaw) for s in np.linspace(0.0, 1.0, 12)]
    path += [_slide(start, yaw, along) for along in np.linspace(0.0, 0.08, 6)]
    q = ik.default_seeds()[0]
    motor = []
    for pose in path:
        q = ik.solve(pose, q)
        motor.append(np.concatenate([q, [0.0]]))
    motor = np.array(motor)
    framed = motor_values(ik, motor, "slide_frame", frame)
    previous = motor[0]
    for row, sent in zip(framed[1:], motor[1:]):
        back = joint_targets(ik, row, "slide_frame", previous, frame)
        np.testing.assert_allclose(ik.forward(back[:6]).position, ik.forward(sent[:6]).position, atol=2e-3)
        previous = sent
    # in the pot the slide is the reference one, whatever the block's place and direction
    np.testing.assert_allclose(held_tool_point(pose_from_vector(framed[-1, :6]), "turner")[:2],
                               centre + np.array([0.0, REFERENCE_SLIDE_LENGTH]), atol=1e-3)  # the solver's tolerance


def test_the_slide_frame_motor_space_reads_joints_and_gives_them_back():
    ik = ArmIK(LAYOUT)
    frame = _frame(np.asarray(LAYOUT.pot_center) + np.array([0.02, -0.05]), math.radians(20.0), 0.07)
    start = np.asarray(LAYOUT.pot_center) + np.array([0.02, -0.05])
    q = ik.solve(_slide(start, math.radians(20.0), 0.02), ik.default_seeds()[0])
    motor = np.concatenate([q, [0.0]])[None]
    framed = motor_values(ik, motor, "slide_frame", frame)
    np.testing.assert_allclose(framed[0, :6], pose_vector(to_slide_frame(LAYOUT, ik.forward(q), frame, 1.0)), atol=1e-9)
    back = joint_targets(ik, framed[0], "slide_frame", motor[0], frame)
    np.testing.assert_allclose(ik.forward(back[:6]).position, ik.forward(q).position, atol=1e-3)
    # in no frame the space is the grip pose
    np.testing.assert_allclose(motor_values(ik, motor, "slide_frame"), motor_values(ik, motor, "grip_pose"))


def test_a_generated_row_can_weigh_its_own_frame_instead_of_the_command_in_force():
    """The command in force far from the pot (the arm's top speed cut it short, say) gives the
    frame no weight; weighed by the generated row, a slide in the pot gets all of it."""
    ik = ArmIK(LAYOUT)
    start, yaw = np.asarray(LAYOUT.pot_center) + np.array([0.02, 0.04]), math.radians(160.0)
    frame = _frame(start, yaw, 0.07)
    reference = _slide(np.asarray(LAYOUT.pot_center), 0.0, 0.02)  # the slide as the frame sees it
    row = np.concatenate([pose_vector(reference), [0.0]])
    far = ik.solve(pose_with_lowest_at("turner", LAYOUT.bowl_center[0], LAYOUT.bowl_center[1], 0.95, DIG),
                   ik.default_seeds()[0])
    previous = np.concatenate([far, [0.0]])
    assert frame_weight(LAYOUT, ik.forward(far), 0.0) == pytest.approx(0.0)
    by_command = joint_targets(ik, row, "slide_frame", previous, frame)
    by_row = joint_targets(ik, row, "slide_frame", previous, frame, weigh_generated=True)
    np.testing.assert_allclose(ik.forward(by_command[:6]).position, reference.position, atol=2e-3)
    np.testing.assert_allclose(ik.forward(by_row[:6]).position,
                               from_slide_frame(LAYOUT, reference, frame, 1.0).position, atol=2e-3)


def test_a_blade_driven_into_the_wall_is_held_inside_it_and_one_clear_of_it_is_left_alone():
    from toolsense.control.motor_space import inside_the_wall
    from toolsense.world.tools import TURNER_BLADE, turner_blade_axes

    centre = np.asarray(LAYOUT.pot_center)
    along, _ = turner_blade_axes()

    def farthest_end(pose: Pose) -> float:
        blade = held_tool_point(pose, "turner")
        half = pose.rotation @ along * (TURNER_BLADE[0] / 2)
        return max(float(np.linalg.norm(end[:2] - centre)) for end in (blade + half, blade - half))

    too_far = _slide(centre, math.radians(30.0), 0.07)  # its tip beyond the wall
    assert farthest_end(too_far) > LAYOUT.pot_radius - 0.01
    held = inside_the_wall(LAYOUT, too_far, 0.01)
    assert farthest_end(held) == pytest.approx(LAYOUT.pot_radius - 0.01, abs=1e-9)
    np.testing.assert_array_equal(held.rotation, too_far.rotation)
    clear = _slide(centre, 0.0, 0.0)
    _close(inside_the_wall(LAYOUT, clear, 0.01), clear)
    lifted = pose_with_lowest_at("turner", centre[0], centre[1] + 0.08, LAYOUT.pot_bottom_z + 0.12, DIG)
    _close(inside_the_wall(LAYOUT, lifted, 0.01), lifted)  # above the rim: no wall to meet
    at_rack = pose_with_lowest_at("turner", LAYOUT.turner_rest[0], LAYOUT.turner_rest[1], LAYOUT.pot_bottom_z, DIG)
    _close(inside_the_wall(LAYOUT, at_rack, 0.01), at_rack)  # not in the pot: left alone


def test_the_wall_margin_moves_only_a_hand_that_holds_a_tool_in_the_pot():
    ik = ArmIK(LAYOUT)
    centre = np.asarray(LAYOUT.pot_center)
    frame = _frame(centre + np.array([0.0, -0.04]), 0.0, 0.07)
    q = ik.solve(_slide(centre + np.array([0.0, -0.04]), 0.0, 0.02), ik.default_seeds()[0])
    # 8 cm from the centre in the world (the frame's slide starts 4 cm before it): the tip in the wall
    for space, too_far in (("slide_frame", _slide(centre, 0.0, 0.12)), ("grip_pose", _slide(centre, 0.0, 0.08))):
        for held, moved in (("turner", True), (None, False)):  # closed on the turner / holding nothing
            values = np.append(pose_vector(too_far), 0.0)
            guarded = joint_targets(ik, values, space, np.append(q, 0.0), frame, wall_margin=0.01, held_tool=held)
            free = joint_targets(ik, values, space, np.append(q, 0.0), frame)
            assert (np.abs(guarded - free).max() > 1e-4) == moved


def test_a_task_frame_sees_the_deep_and_the_shallow_scoop_as_one_and_gives_each_back():
    from toolsense.control.motor_space import scoop_rise
    from toolsense.control.scripted import ScoopSettings

    scoop = ScoopSettings()
    assert scoop_rise(300.0, 0.8) == 0.0  # a shallow bed: the reference scoop
    assert scoop_rise(600.0, 0.8) == pytest.approx(scoop.press - scoop.deep_press)
    assert scoop_rise(600.0, 0.3) == pytest.approx(scoop.press - scoop.light_press)
    ik = ArmIK(LAYOUT)
    centre = np.asarray(LAYOUT.pot_center)
    tilt = LEVEL_TILT["ladle"] + scoop.dig_tilt
    shallow = pose_with_lowest_at("ladle", centre[0], centre[1], LAYOUT.pot_bottom_z - 0.004, tilt)
    deep = pose_with_lowest_at("ladle", centre[0], centre[1], LAYOUT.pot_bottom_z + 0.01, tilt)
    frame = SlideFrame(rise=0.014)
    previous = np.append(ik.solve(deep, ik.default_seeds()[0]), 0.0)
    motor = np.append(ik.solve(deep, previous[:6]), 0.0)[None]
    seen = motor_values(ik, motor, "task_frame", frame, previous)
    np.testing.assert_allclose(seen[0, :3], shallow.position, atol=2e-4)  # the deep scoop, seen as the shallow one
    back = joint_targets(ik, seen[0], "task_frame", previous, frame)
    np.testing.assert_allclose(ik.forward(back[:6]).position, ik.forward(motor[0, :6]).position, atol=2e-4)
    # a slide-frame space has no rise: the same frame leaves its scoop where it is
    np.testing.assert_allclose(motor_values(ik, motor, "slide_frame", frame, previous)[0, :3], deep.position, atol=2e-4)
    high = pose_with_lowest_at("ladle", centre[0], centre[1] + 0.175 + 0.08, LAYOUT.pot_bottom_z + 0.2, tilt)
    assert frame_weight(LAYOUT, high, 0.0, "ladle") == 0.0  # over the bowl: no rise


def test_a_ladle_pressed_too_far_into_the_wall_is_held_at_the_reach_and_one_clear_is_left_alone():
    from toolsense.control.motor_space import inside_the_wall, past_the_wall, wall_points

    centre = np.asarray(LAYOUT.pot_center)
    tilt = LEVEL_TILT["ladle"] - math.radians(42.0)

    def farthest(pose: Pose) -> float:
        return max(float(np.linalg.norm(point[:2] - centre)) for point in wall_points(LAYOUT, pose, "ladle"))

    into = pose_with_lowest_at("ladle", centre[0], centre[1] + 0.07, LAYOUT.pot_bottom_z + 0.01, tilt)
    assert farthest(into) > LAYOUT.pot_radius + 0.02
    held = inside_the_wall(LAYOUT, into, -0.02, "ladle")
    assert farthest(held) == pytest.approx(LAYOUT.pot_radius + 0.02, abs=2e-3)
    np.testing.assert_array_equal(held.rotation, into.rotation)
    clear = pose_with_lowest_at("ladle", centre[0], centre[1], LAYOUT.pot_bottom_z + 0.01, tilt)
    _close(inside_the_wall(LAYOUT, clear, -0.02, "ladle"), clear)
    assert past_the_wall(LAYOUT, held, "ladle") == pytest.approx(farthest(held) - LAYOUT.pot_radius)
    assert past_the_wall(LAYOUT, clear, "ladle") < 0.0
    at_rack = pose_with_lowest_at("ladle", LAYOUT.ladle_rest[0], LAYOUT.ladle_rest[1], LAYOUT.pot_bottom_z, tilt)
    assert past_the_wall(LAYOUT, at_rack, "ladle") is None


def test_the_tool_in_hand_is_the_one_at_whose_rack_place_the_hand_closed():
    from toolsense.control.motor_space import tool_in_hand

    assert tool_in_hand(LAYOUT, np.array([*LAYOUT.ladle_rest, 0.9])) == "ladle"
    assert tool_in_hand(LAYOUT, np.array([LAYOUT.turner_rest[0] + 0.02, LAYOUT.turner_rest[1], 0.9])) == "turner"
    assert tool_in_hand(LAYOUT, np.array([*LAYOUT.pot_center, 0.9])) is None


def test_the_loop_refuses_an_unknown_frame_weight_or_line_up_in_one_line():
    from toolsense.control.closed_loop import LoopError, LoopSettings

    with pytest.raises(LoopError, match="field 'frame_weight'"):
        LoopSettings(frame_weight="measured")
    with pytest.raises(LoopError, match="field 'line_up'"):
        LoopSettings(line_up="guess")
