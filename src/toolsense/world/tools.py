"""The tools' shapes and the questions asked about them: where a tool works, how it is turned,
where it hangs. The MjSpec builder (``scene.py``) makes the bodies from these numbers; motions,
sensing and the judge ask these functions, never the builder.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import quat_axis_angle, quat_to_mat
from .layout import KitchenLayout


# --- tools -------------------------------------------------------------------------------------
# Tool frame: origin at the grasp point on the handle, handle along +z toward its grip end.
# All three tools are held alike: the handle upright between the fingers, which close along the
# tool frame's y (the tool frame is the grip-point frame while held). Every working end lies off
# the handle along +y, so the load's weight and the drag of scooping or sliding act about the
# frame's x axis, which the pads resist with their normals over their whole height. A grasp that
# left the load's moment to pad friction alone (handles lying across the fingers) let the tools
# pitch out of the hand under any real load. Handles are flat strips with round edges, made of
# two capsules side by side across the pads: a single round handle spun about its own axis in the
# fingers under a load's small off-axis moment, and a box squeezed between flat pads gets corner
# contacts whose tilted normals squirt it out.

HANDLE_RADIUS = 0.005  # half the handle's thickness between the pads
HANDLE_SPREAD = 0.004  # the two capsules' axes lie this far either side of the handle's centre
HANDLE_ABOVE_GRIP = 0.025  # stops short of the palm: the hand holds the tool from above
TOOL_HANDLE_BELOW_GRIP = 0.15  # ladle and turner
TOOL_GRIP_FRICTION = (1.0, 0.01, 0.0001)
# The collar the tool hangs by on its rack fork, just below the fingers.
COLLAR_BELOW_GRIP = 0.032
COLLAR_HALF = (0.010, 0.018, 0.003)

# The ladle: a deep cup whose opening is tipped LADLE_LEVEL_TILT toward +y from the handle, as on
# a real ladle (handle near the plane of the rim), with thin steel walls: scooping relies on the
# thin lip getting under grains the size of ours. Tilting the tool by LADLE_LEVEL_TILT levels it.
LADLE_CUP_RADIUS = 0.035
LADLE_CUP_DEPTH = 0.045
LADLE_WALL = 0.0015
LADLE_FLARE = 0.2  # walls lean out: the lowest wall becomes a ramp when the cup faces forward
LADLE_CUP_SEGMENTS = 12
LADLE_LEVEL_TILT = math.radians(70.0)

# The slotted turner: a flat blade off the handle's lower end toward +y, flat at TURNER_LEVEL_TILT.
TURNER_LEVEL_TILT = math.radians(10.0)
TURNER_BLADE = (0.045, 0.06)  # length along the blade, width across (m): room to get behind a block
TURNER_SLATS = 3
TURNER_SLOT_WIDTH = 0.022  # wider than any grain parcel: grains and liquid fall through
TURNER_BLADE_HALF_THICKNESS = 0.0006  # 1.2 mm steel: a thin edge gets under a block
TURNER_BLADE_START = np.array([0.0, 0.0, -TOOL_HANDLE_BELOW_GRIP])

SPATULA_BLADE_HALF = (0.028, 0.0025, 0.035)
SPATULA_HANDLE_BELOW_GRIP = 0.16

LEVEL_TILT = {"ladle": LADLE_LEVEL_TILT, "turner": TURNER_LEVEL_TILT, "spatula": 0.0}


def tool_rotation(tilt: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """World rotation of a held tool (and of the gripper holding it).

    ``tilt`` turns the tool about the world x axis (positive swings its working end toward +y and
    its handle's top toward -y); ``yaw`` then turns the whole tool about the vertical. Tilt 0 is
    the handle upright with the hand straight down, as while stirring.
    """
    return quat_to_mat(quat_axis_angle((0, 0, 1), yaw)) @ quat_to_mat(quat_axis_angle((1, 0, 0), tilt))


def tilt_of(rotation: np.ndarray) -> float:
    """The ``tilt`` (rad) of a tool whose world rotation is ``rotation``: ``tool_rotation``'s
    inverse for the tilt, whatever the yaw (the handle is the tool's z axis, the tilt turns it
    about the tool's x axis, which the yaw alone points)."""
    handle, across = rotation[:, 2], rotation[:, 0]
    forward = np.cross([0.0, 0.0, 1.0], across)  # the tool's +y, level, at its yaw
    return float(math.atan2(-handle @ forward, handle[2]))

# The cup's own frame (opening along its z) in the tool frame: the cup's geometry and its outline
# are both built from it.
LADLE_CUP_QUAT = quat_axis_angle((1, 0, 0), -LADLE_LEVEL_TILT)


def ladle_cup_frame() -> tuple[np.ndarray, np.ndarray]:
    """(bottom centre, opening axis) of the ladle cup in the tool frame; the rim meets the handle's end."""
    alpha = LADLE_LEVEL_TILT
    opening = np.array([0.0, math.sin(alpha), math.cos(alpha)])
    across = np.array([0.0, math.cos(alpha), -math.sin(alpha)])  # in the rim's plane, away from the handle
    handle_end = np.array([0.0, 0.0, -TOOL_HANDLE_BELOW_GRIP])
    bottom = handle_end + across * (LADLE_CUP_RADIUS + 0.004) - opening * LADLE_CUP_DEPTH
    return bottom, opening



def turner_blade_axes() -> tuple[np.ndarray, np.ndarray]:
    """(along-blade direction, blade normal) in the tool frame: flat at ``TURNER_LEVEL_TILT``."""
    tau = TURNER_LEVEL_TILT
    return np.array([0.0, math.cos(tau), -math.sin(tau)]), np.array([0.0, math.sin(tau), math.cos(tau)])


def turner_blade_centre() -> np.ndarray:
    along, _ = turner_blade_axes()
    return TURNER_BLADE_START + along * TURNER_BLADE[0] / 2


def working_point(tool: str) -> np.ndarray:
    """The point of the tool that does the work (cup centre, blade centre), in the tool frame."""
    if tool == "ladle":
        bottom, opening = ladle_cup_frame()
        return bottom + opening * (LADLE_CUP_DEPTH / 2)
    if tool == "turner":
        return turner_blade_centre()
    return np.array([0.0, 0.0, -SPATULA_HANDLE_BELOW_GRIP - SPATULA_BLADE_HALF[2]])


def working_end_outline(tool: str) -> np.ndarray:
    """Points (N, 3) on the outside of the tool's working end, in the tool frame.

    Enough to find its lowest point in any attitude (the cup's rim and bottom edge, the blade's
    corners), so motions can put that point just above, or pressed onto, the pot's bottom.
    """
    if tool == "ladle":
        bottom, opening = ladle_cup_frame()
        rot = quat_to_mat(LADLE_CUP_QUAT)
        rim_radius = LADLE_CUP_RADIUS + LADLE_WALL + LADLE_CUP_DEPTH * math.tan(LADLE_FLARE)
        out = []
        for angle in np.linspace(0.0, 2 * math.pi, 36, endpoint=False):
            radial = rot @ np.array([math.cos(angle), math.sin(angle), 0.0])
            out.append(bottom + radial * (LADLE_CUP_RADIUS + LADLE_WALL) - opening * LADLE_WALL)
            out.append(bottom + radial * rim_radius + opening * LADLE_CUP_DEPTH)
        return np.array(out)
    if tool == "turner":
        along, normal = turner_blade_axes()
        length, width = TURNER_BLADE
        return np.array([TURNER_BLADE_START + along * s + np.array([x, 0.0, 0.0]) + normal * h
                         for s in (0.0, length) for x in (-width / 2, width / 2)
                         for h in (-TURNER_BLADE_HALF_THICKNESS, TURNER_BLADE_HALF_THICKNESS)])
    sx, sy, sz = SPATULA_BLADE_HALF
    centre = working_point("spatula")
    return np.array([centre + np.array([x, y, z]) for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])


def lowest_below_working_point(tool: str, tilt: float, yaw: float = 0.0) -> float:
    """Height (<= 0) of the tool's lowest point relative to its working point in that attitude."""
    rotation = tool_rotation(tilt, yaw)
    return float(np.min((rotation @ (working_end_outline(tool) - working_point(tool)).T)[2]))


# A tool hangs upright (tilt 0) on its rack fork, its lowest point this far above the table.
RACK_CLEARANCE = 0.03  # a hanging tool's lowest point above the table


def rest_pose(layout: KitchenLayout, tool: str) -> tuple[np.ndarray, np.ndarray]:
    """(position, rotation) of a tool's frame hanging at its rack place."""
    x, y = layout.rest_xy(tool)
    lowest = float(np.min(working_end_outline(tool)[:, 2]))
    return np.array([x, y, layout.table_height + RACK_CLEARANCE - lowest]), np.eye(3)
