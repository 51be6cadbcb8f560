"""The kitchen, built in code with MjSpec: table, pot, bowl, tool rack, tools, arm, camera, ingredient.

Frame: x points away from the robot, y to its left, z up; metres, kilograms, seconds.

Contact groups are bit masks (``contype``/``conaffinity``): fixtures touch items only, the robot
touches items only (so the arm never collides with itself and the wrist force/torque sensor reads
the load, not the arm), and items (tools, ingredient) touch everything. Tools are free bodies, not
children of the gripper, so they are held by friction alone and no parent-child filtering hides
the pad contacts. Ingredient geoms carry the highest contact ``priority`` so their own friction,
softness and contact model decide every contact they make (MuJoCo would otherwise take the max of
the two frictions and make milk grip the pot).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .config import WorldConfig
from .geometry import look_at_xyaxes, mat_to_quat, quat_axis_angle, quat_mul, quat_to_mat
from .ingredients import Ingredient
from .layout import NEXTAGE_ARM, NEXTAGE_CHEST_HEIGHT, NEXTAGE_LINK_MASSES, NEXTAGE_LINK_RADII, KitchenLayout
from .tools import (
    COLLAR_BELOW_GRIP, COLLAR_HALF, HANDLE_ABOVE_GRIP, HANDLE_RADIUS, HANDLE_SPREAD, LADLE_CUP_DEPTH,
    LADLE_CUP_QUAT, LADLE_CUP_RADIUS, LADLE_CUP_SEGMENTS, LADLE_FLARE, LADLE_WALL, SPATULA_BLADE_HALF,
    SPATULA_HANDLE_BELOW_GRIP, TOOL_GRIP_FRICTION, TOOL_HANDLE_BELOW_GRIP, TURNER_BLADE,
    TURNER_BLADE_HALF_THICKNESS, TURNER_BLADE_START, TURNER_SLATS, TURNER_SLOT_WIDTH, ladle_cup_frame,
    rest_pose, turner_blade_axes,
)

FIXTURE, ITEM, ROBOT = 1, 2, 4


# --- geometry helpers ------------------------------------------------------------------------

def _geom(body: mujoco.MjsBody, kind: mujoco.mjtGeom, size, pos=(0, 0, 0), quat=(1, 0, 0, 0),
          rgba=(0.7, 0.7, 0.7, 1), group: tuple[int, int] = (FIXTURE, ITEM), name: str = "",
          friction=(0.6, 0.005, 0.0001), mass: float | None = None, condim: int = 3,
          priority: int = 0) -> mujoco.MjsGeom:
    geom = body.add_geom()
    if name:
        geom.name = name
    geom.type = kind
    size = list(size) + [0.0] * (3 - len(size))
    geom.size = size
    geom.pos = list(pos)
    geom.quat = list(quat)
    geom.rgba = list(rgba)
    geom.contype, geom.conaffinity = group
    geom.friction = list(friction)
    geom.condim = condim
    geom.priority = priority
    if mass is not None:
        geom.mass = mass
    return geom


def _round_container(body: mujoco.MjsBody, prefix: str, radius: float, height: float, *,
                     thickness: float, segments: int, flare: float, rgba, group, mass_total: float | None,
                     friction=(0.6, 0.005, 0.0001), bottom_thickness: float | None = None,
                     frame_quat: np.ndarray | None = None, frame_pos=(0.0, 0.0, 0.0),
                     low_walls: dict[int, float] | None = None) -> None:
    """A round open container made of convex pieces: a disc bottom and a ring of wall boxes.

    Convex pieces because MuJoCo collides convex hulls: a single mesh pot would be a solid lump.
    ``flare`` tilts the walls outward (rad); ``low_walls`` maps wall indices (0 is the piece on
    the container's +x side) to a lower height, for a lip. The container's own frame has its opening along +z
    with the bottom's top face at z = 0; ``frame_quat``/``frame_pos`` place that frame in ``body``.
    """
    frame_quat = np.array([1.0, 0, 0, 0]) if frame_quat is None else np.asarray(frame_quat, float)
    frame_pos = np.asarray(frame_pos, float)
    rot = quat_to_mat(frame_quat)
    bottom_half = (bottom_thickness or thickness) / 2
    piece_mass = None if mass_total is None else mass_total / (segments + 1)
    _geom(body, mujoco.mjtGeom.mjGEOM_CYLINDER, (radius + thickness, bottom_half),
          pos=frame_pos + rot @ np.array([0, 0, -bottom_half]), quat=frame_quat,
          rgba=rgba, group=group, name=f"{prefix}_bottom", friction=friction, mass=piece_mass)
    half_width = (radius + thickness) * math.tan(math.pi / segments) * 1.04
    for k in range(segments):
        angle = 2 * math.pi * k / segments
        radial = np.array([math.cos(angle), math.sin(angle), 0.0])
        wall_height = (low_walls or {}).get(k, height)
        slant_height = wall_height / math.cos(flare)
        # wall centre: pushed out by half the thickness plus the flare's offset at mid-height
        centre = radial * (radius + thickness / 2 + 0.5 * wall_height * math.tan(flare)) + np.array([0, 0, wall_height / 2])
        q_yaw = quat_axis_angle((0, 0, 1), angle)
        q_flare = quat_axis_angle((0, 1, 0), flare)  # tilt outward about the tangential axis
        q_local = quat_mul(q_yaw, q_flare)
        _geom(body, mujoco.mjtGeom.mjGEOM_BOX, (thickness / 2, half_width + 0.5 * wall_height * math.tan(flare) * math.tan(math.pi / segments), slant_height / 2),
              pos=frame_pos + rot @ centre, quat=quat_mul(frame_quat, q_local), rgba=rgba, group=group,
              name=f"{prefix}_wall{k}", friction=friction, mass=piece_mass)


# --- fixtures --------------------------------------------------------------------------------

POT_RGBA = (0.55, 0.40, 0.26, 1.0)  # a brown pot: croissant and roasted bran are hard to see on it


def add_fixtures(spec: mujoco.MjSpec, layout: KitchenLayout) -> None:
    """Floor, table, pot, bowl, the rack's forks and the light: everything that never moves."""
    world = spec.worldbody
    _geom(world, mujoco.mjtGeom.mjGEOM_PLANE, (2, 2, 0.1), rgba=(0.35, 0.35, 0.38, 1), name="floor")
    tx, ty = layout.table_center
    hx, hy = layout.table_half
    _geom(world, mujoco.mjtGeom.mjGEOM_BOX, (hx, hy, 0.02), pos=(tx, ty, layout.table_height - 0.02),
          rgba=(0.85, 0.85, 0.82, 1), name="table")

    pot = world.add_body(name="pot", pos=[*layout.pot_center, layout.pot_bottom_z])
    _round_container(pot, "pot", layout.pot_radius, layout.pot_height, thickness=0.008, segments=20,
                     flare=0.0, rgba=POT_RGBA, group=(FIXTURE, ITEM), mass_total=None,
                     bottom_thickness=0.012, friction=(0.5, 0.005, 0.0001))
    bowl = world.add_body(name="bowl", pos=[*layout.bowl_center, layout.table_height + 0.004])
    _round_container(bowl, "bowl", layout.bowl_radius, layout.bowl_height, thickness=0.006, segments=16,
                     flare=0.25, rgba=(0.92, 0.92, 0.95, 1), group=(FIXTURE, ITEM), mass_total=None,
                     bottom_thickness=0.008)

    for tool in ("ladle", "turner"):
        _add_rack_place(world, layout, tool)

    spec.worldbody.add_light(pos=[0.3, 0.0, 2.2], dir=[0.1, 0.0, -1.0], diffuse=[0.75, 0.75, 0.75], castshadow=False)
# Tool frame, handles and working ends: see ``tools.py``.
ITEM_GROUP = (ITEM, FIXTURE | ITEM | ROBOT)


def _tool_body(spec: mujoco.MjSpec, name: str, pos, quat=(1, 0, 0, 0)) -> mujoco.MjsBody:
    body = spec.worldbody.add_body(name=name, pos=list(pos), quat=list(quat))
    joint = body.add_freejoint()
    joint.name = f"{name}_free"
    return body


def _handle(body: mujoco.MjsBody, name: str, below: float, rgba, mass: float, collar: bool = True) -> None:
    length = below + HANDLE_ABOVE_GRIP
    for index, side in enumerate((-1.0, 1.0)):
        _geom(body, mujoco.mjtGeom.mjGEOM_CAPSULE, (HANDLE_RADIUS, length / 2 - HANDLE_RADIUS),
              pos=(side * HANDLE_SPREAD, 0, (HANDLE_ABOVE_GRIP - below) / 2), rgba=rgba, group=ITEM_GROUP,
              name=f"{name}_handle{index}", friction=TOOL_GRIP_FRICTION, mass=mass / 2, condim=4)
    if collar:
        _geom(body, mujoco.mjtGeom.mjGEOM_BOX, COLLAR_HALF, pos=(0, 0, -COLLAR_BELOW_GRIP), rgba=rgba,
              group=ITEM_GROUP, name=f"{name}_collar", mass=0.005)


def _add_ladle(spec: mujoco.MjSpec, pos) -> None:
    body = _tool_body(spec, "ladle", pos)
    rgba = (0.75, 0.77, 0.8, 1)
    _handle(body, "ladle", TOOL_HANDLE_BELOW_GRIP, rgba, mass=0.03)
    bottom, _ = ladle_cup_frame()
    _round_container(body, "ladle_cup", LADLE_CUP_RADIUS, LADLE_CUP_DEPTH, thickness=LADLE_WALL,
                     segments=LADLE_CUP_SEGMENTS, flare=LADLE_FLARE, rgba=rgba, group=ITEM_GROUP, mass_total=0.06,
                     frame_quat=LADLE_CUP_QUAT, frame_pos=bottom,
                     friction=(0.5, 0.005, 0.0001))


def _add_turner(spec: mujoco.MjSpec, pos, flex: float = 0.0) -> None:
    """The slotted turner; ``flex`` > 0 (N m/rad): its blade bends at the neck, as spring steel
    does (``WorldConfig.turner_flex``)."""
    handle = _tool_body(spec, "turner", pos)
    rgba = (0.2, 0.2, 0.22, 1)
    _handle(handle, "turner", TOOL_HANDLE_BELOW_GRIP, rgba, mass=0.03)
    along, normal = turner_blade_axes()
    body, origin = handle, np.zeros(3)
    if flex > 0:
        origin = TURNER_BLADE_START
        body = handle.add_body(name="turner_blade", pos=list(origin))
        neck = body.add_joint(name="turner_neck_bend", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1.0, 0.0, 0.0])
        neck.stiffness = [flex, 0.0, 0.0]
        neck.damping = [0.02 * flex, 0.0, 0.0]
        neck.range = [-0.5, 0.5]
        neck.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        neck.armature = 1e-4
    length, width = TURNER_BLADE
    slat_width = (width - (TURNER_SLATS - 1) * TURNER_SLOT_WIDTH) / TURNER_SLATS
    across = np.array([1.0, 0.0, 0.0])
    slat_quat = mat_to_quat(np.column_stack([along, np.cross(normal, along), normal]))  # slat x along, z normal
    for k in range(TURNER_SLATS):
        x = -width / 2 + slat_width / 2 + k * (slat_width + TURNER_SLOT_WIDTH)
        centre = TURNER_BLADE_START + along * (length / 2) + across * x - origin
        _geom(body, mujoco.mjtGeom.mjGEOM_BOX, (length / 2, slat_width / 2, TURNER_BLADE_HALF_THICKNESS), pos=centre, quat=slat_quat,
              rgba=rgba, group=ITEM_GROUP, name=f"turner_slat{k}", mass=0.008, friction=(0.5, 0.005, 0.0001))
    # the crossbar joining the slats to the handle
    _geom(body, mujoco.mjtGeom.mjGEOM_BOX, (0.006, width / 2, 0.0015), pos=TURNER_BLADE_START + along * 0.006 - origin,
          quat=slat_quat, rgba=rgba, group=ITEM_GROUP, name="turner_neck", mass=0.01)


def _add_spatula(spec: mujoco.MjSpec, pos) -> None:
    """The wooden stirring spatula: a flat blade in the x-z plane, so moving along y pushes grain."""
    body = _tool_body(spec, "spatula", pos)
    rgba = (0.78, 0.62, 0.4, 1)
    _handle(body, "spatula", SPATULA_HANDLE_BELOW_GRIP, rgba, mass=0.03, collar=False)
    _geom(body, mujoco.mjtGeom.mjGEOM_BOX, SPATULA_BLADE_HALF,
          pos=(0, 0, -SPATULA_HANDLE_BELOW_GRIP - SPATULA_BLADE_HALF[2]), rgba=rgba, group=ITEM_GROUP,
          name="spatula_blade", mass=0.03)


# --- the rack ----------------------------------------------------------------------------------
# Each tool hangs by its collar on a fork of two bars that runs along x, open toward the robot:
# the hand takes the handle from above, lifts the collar off the bars, slides the tool out of the
# fork's open end and lifts it clear. Hanging below its support, the tool rests upright (tilt 0).

FORK_BAR_HALF = (0.035, 0.005, 0.004)  # long enough to keep the upright clear of the cup and blade
FORK_GAP = HANDLE_RADIUS + 0.006  # from the handle's axis to each bar's inner face


def _add_rack_place(world: mujoco.MjsBody, layout: KitchenLayout, tool: str) -> None:
    rgba = (0.3, 0.3, 0.32, 1)
    position, _ = rest_pose(layout, tool)
    top = position[2] - COLLAR_BELOW_GRIP - COLLAR_HALF[2] - 0.0005
    bar_x = position[0] + FORK_BAR_HALF[0] - 0.015  # open end 1.5 cm short of the handle, toward the robot
    for side in (-1.0, 1.0):
        bar_y = position[1] + side * (FORK_GAP + FORK_BAR_HALF[1])
        _geom(world, mujoco.mjtGeom.mjGEOM_BOX, FORK_BAR_HALF, pos=(bar_x, bar_y, top - FORK_BAR_HALF[2]),
              rgba=rgba, name=f"rack_{tool}_bar{int(side > 0)}")
    # the upright carrying the fork at its far end
    post_x = bar_x + FORK_BAR_HALF[0] + 0.004
    post_half = (top - layout.table_height) / 2
    _geom(world, mujoco.mjtGeom.mjGEOM_BOX, (0.004, FORK_GAP + 2 * FORK_BAR_HALF[1], post_half),
          pos=(post_x, position[1], layout.table_height + post_half), rgba=rgba, name=f"rack_{tool}_post")


# --- robot -------------------------------------------------------------------------------------

GRIPPER_OFFSET = 0.03  # flange plate below the last joint
FINGER_HALF = (0.012, 0.006, 0.016)  # 3.2 cm pads: short enough that a heavy load can twist the tool
FINGER_MAX_TRAVEL = 0.045
PALM_CLEARANCE = 0.012  # pads start this far below the palm: a handle in the fingers never touches it
PAD_FRICTION = (0.9, 0.01, 0.0001)
FINGER_GAIN = 6000.0
FINGER_DAMPING = 150.0  # a squeeze of 25 N closes at ~0.17 m/s, as a geared gripper would
# Rubber pads: about 0.7 mm of give at 40 N. Measured stable across grip strengths 3-40 N with
# impratio 3; a stiffer contact (timeconst at 2 x timestep) makes the handle chatter and squirt out.
PAD_SOLREF = (0.01, 1.0)
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)


def add_robot(spec: mujoco.MjSpec, layout: KitchenLayout, wrist: tuple[float, float, float] | None = None,
              stiffness: float = 1.0) -> None:
    """The Nextage Open's torso, head camera, right arm with its servos, gripper and sensors;
    ``wrist`` (spring N/m, preload N, travel m) adds a compliant slide above the gripper;
    ``stiffness`` scales the servos' position gains."""
    robot_geom = (ROBOT, ITEM)
    waist = spec.worldbody.add_body(name="waist", pos=[0, 0, layout.waist_height])
    _geom(waist, mujoco.mjtGeom.mjGEOM_BOX, (0.12, 0.16, 0.2), pos=(-0.06, 0, 0.1),
          rgba=(0.92, 0.92, 0.9, 1), group=(0, 0), name="torso")
    chest = waist.add_body(name="chest", pos=[0, 0, NEXTAGE_CHEST_HEIGHT])
    _geom(chest, mujoco.mjtGeom.mjGEOM_BOX, (0.06, 0.07, 0.06), pos=(0, 0, 0.36), rgba=(0.92, 0.92, 0.9, 1),
          group=(0, 0), name="head")
    eye = layout.head_position - np.array([0.0, 0.0, layout.waist_height + NEXTAGE_CHEST_HEIGHT])
    target = np.array([layout.camera_target[0], layout.camera_target[1], layout.table_height + layout.camera_target[2]])
    camera = chest.add_camera(name="head_camera", pos=list(eye))
    camera.fovy = layout.camera_fovy
    xyaxes = look_at_xyaxes(layout.head_position, target)
    # MjSpec cameras take orientation through `alt`; xyaxes is the readable form of a look-at.
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = list(xyaxes)

    parent = chest
    for index, (name, offset, axis, limits, armature, kp, kv) in enumerate(NEXTAGE_ARM):
        link = parent.add_body(name=f"rarm_link{index}", pos=list(offset))
        link.gravcomp = 1.0
        joint = link.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(axis))
        joint.range = list(limits)
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.armature = armature
        joint.damping = [0.5, 0.0, 0.0]
        link.mass = NEXTAGE_LINK_MASSES[index]
        link.explicitinertial = True
        link.inertia = [0.004, 0.004, 0.004]
        link.ipos = [0, 0, 0]
        actuator = spec.add_actuator(name=f"{name}_servo", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        # scaled stiffness keeps its damping ratio: kv grows with the square root of kp
        actuator.set_to_position(kp=kp * stiffness, kv=kv * math.sqrt(stiffness))
        actuator.ctrlrange = list(limits)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if index + 1 < len(NEXTAGE_ARM):
            child_offset = np.array(NEXTAGE_ARM[index + 1][1])
            if np.linalg.norm(child_offset) > 1e-6:
                _geom(link, mujoco.mjtGeom.mjGEOM_CAPSULE, (NEXTAGE_LINK_RADII[index + 1] * 0.8, 0, 0),
                      rgba=(0.92, 0.92, 0.9, 1), group=robot_geom, name=f"rarm_link{index}_shell")
                link.geoms[-1].fromto = [0, 0, 0, *child_offset.tolist()]
        parent = link

    if wrist is not None:  # (spring N/m, preload N, travel m): see ``WorldConfig.wrist_spring``
        spring, preload, travel = wrist
        flange = parent.add_body(name="wrist_compliance", pos=[0, 0, -GRIPPER_OFFSET])
        flange.gravcomp = 1.0
        slide = flange.add_joint(name="wrist_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
        slide.range = [0.0, travel]
        slide.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        slide.stiffness = [spring, 0.0, 0.0]
        slide.springref = -preload / spring
        slide.damping = [2.0 * math.sqrt(spring * 0.8), 0.0, 0.0]  # about critical for the hand and a tool
        slide.armature = 0.05
        flange.mass = 0.05
        flange.explicitinertial = True
        flange.inertia = [1e-4, 1e-4, 1e-4]
        parent, offset = flange, 0.0
    else:
        offset = -GRIPPER_OFFSET
    gripper = parent.add_body(name="gripper", pos=[0, 0, offset])
    # The controller carries the robot's own weight (gravity compensation, as on the real arm);
    # the wrist sensor still reads the gripper's weight, an offset that normalisation removes.
    gripper.gravcomp = 1.0
    gripper.add_site(name="wrist_ft", pos=[0, 0, 0], size=[0.01, 0.01, 0.01])
    _geom(gripper, mujoco.mjtGeom.mjGEOM_BOX, (0.022, 0.055, 0.014), pos=(0, 0, -0.014),
          rgba=(0.25, 0.25, 0.28, 1), group=robot_geom, name="palm", mass=0.35)
    finger_z = -0.028 - FINGER_HALF[2] - PALM_CLEARANCE
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = gripper.add_body(name=f"finger_{side}", pos=[0, sign * FINGER_HALF[1], finger_z])
        finger.gravcomp = 1.0
        joint = finger.add_joint(name=f"finger_{side}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, sign, 0])
        joint.range = [0.0, FINGER_MAX_TRAVEL]
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.armature = 0.2  # geared finger drive; also keeps the stiff servo stable at a 5 ms step
        joint.damping = [2.0, 0.0, 0.0]
        pad = _geom(finger, mujoco.mjtGeom.mjGEOM_BOX, FINGER_HALF, rgba=(0.15, 0.15, 0.17, 1), group=robot_geom,
                    name=f"pad_{side}", friction=PAD_FRICTION, mass=0.06, condim=4, priority=1)
        pad.solref = list(PAD_SOLREF)
        pad.solimp = list(PAD_SOLIMP)
        # two touch points per pad (upper and lower half of its inner face)
        for level, z in (("upper", FINGER_HALF[2] / 2), ("lower", -FINGER_HALF[2] / 2)):
            finger.add_site(name=f"touch_{side}_{level}", pos=[0, -sign * FINGER_HALF[1], z],
                            size=[FINGER_HALF[0] + 0.001, 0.003, FINGER_HALF[2] / 2], type=mujoco.mjtGeom.mjGEOM_BOX)
        actuator = spec.add_actuator(name=f"finger_{side}_servo", target=f"finger_{side}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=FINGER_GAIN, kv=FINGER_DAMPING)
        actuator.ctrlrange = [0.0, FINGER_MAX_TRAVEL]
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        # The grip strength command sets this limit at run time: the most the finger can push.
        actuator.forcerange = [-40.0, 40.0]
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    gripper.add_site(name="grip_point", pos=[0, 0, finger_z], size=[0.004, 0.004, 0.004])
    # A parallel gripper's fingers are geared together: without this coupling the pair of
    # force-capped fingers could drift sideways together with the handle between them.
    coupling = spec.add_equality(name="finger_coupling", type=mujoco.mjtEq.mjEQ_JOINT)
    coupling.name1, coupling.name2 = "finger_left", "finger_right"
    coupling.objtype = mujoco.mjtObj.mjOBJ_JOINT
    coupling.data = [0.0, 1.0] + [0.0] * 10  # q_left = 0 + 1 * q_right

    spec.add_sensor(name="wrist_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="wrist_ft")
    spec.add_sensor(name="wrist_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="wrist_ft")
    for side in ("left", "right"):
        for level in ("upper", "lower"):
            spec.add_sensor(name=f"touch_{side}_{level}", type=mujoco.mjtSensor.mjSENS_TOUCH,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"touch_{side}_{level}")


# --- ingredient --------------------------------------------------------------------------------

def _contact_softness(stiffness: float, timestep: float) -> tuple[list[float], list[float]]:
    """solref/solimp for a stiffness in (0, 1]: softer bodies sink in further and push back slower.

    The stiffest contact MuJoCo resolves has a time constant of two timesteps; stiffness 1 maps
    there and softer materials scale up from it, so the catalogue's order survives any timestep.
    """
    timeconst = min(0.08, 2.0 * timestep / stiffness)
    width = 0.001 + 0.012 * (1.0 - stiffness)
    return [timeconst, 1.0], [0.9, 0.95, width, 0.5, 2.0]


def _add_ingredient(spec: mujoco.MjSpec, ingredient: Ingredient, count: int, config: WorldConfig) -> None:
    rgba = (*ingredient.color, 1.0)
    friction = (ingredient.friction, 0.005 if ingredient.friction > 0 else 0.0, 0.0001 if ingredient.friction > 0 else 0.0)
    solref, solimp = _contact_softness(ingredient.stiffness, config.timestep)
    group = (ITEM, FIXTURE | ITEM | ROBOT)
    for index in range(count):
        body = spec.worldbody.add_body(name=f"ingredient_{index}", pos=[0, 0, 2.0 + 0.1 * index])
        joint = body.add_freejoint()
        joint.name = f"ingredient_{index}_free"
        if ingredient.kind.is_particles:
            radius = ingredient.particle_radius * config.particle_radius_scale
            geom = _geom(body, mujoco.mjtGeom.mjGEOM_SPHERE, (radius,), rgba=rgba, group=group,
                         name=f"ingredient_{index}_geom", friction=friction, condim=ingredient.condim,
                         priority=2, mass=ingredient.particle_mass(config.packing_fraction, config.particle_radius_scale))
        else:
            sx, sy, sz = (s / 2 for s in ingredient.block_size)
            lying = quat_axis_angle((0, 1, 0), math.pi / 2)  # round shapes lie along x
            if ingredient.shape == "box":
                kind, size, quat = mujoco.mjtGeom.mjGEOM_BOX, (sx, sy, sz), (1, 0, 0, 0)
            elif ingredient.shape == "ellipsoid":
                kind, size, quat = mujoco.mjtGeom.mjGEOM_ELLIPSOID, (sx, sy, sz), (1, 0, 0, 0)
            elif ingredient.shape == "cylinder":
                kind, size, quat = mujoco.mjtGeom.mjGEOM_CYLINDER, ((sy + sz) / 2, sx), lying
            else:
                radius = (sy + sz) / 2
                kind, size, quat = mujoco.mjtGeom.mjGEOM_CAPSULE, (radius, max(sx - radius, 0.001)), lying
            geom = _geom(body, kind, size, quat=quat, rgba=rgba, group=group, name=f"ingredient_{index}_geom",
                         friction=friction, condim=ingredient.condim, priority=2, mass=ingredient.block_mass)
        geom.solref = solref
        geom.solimp = solimp


def ingredient_extent(ingredient: Ingredient, config: WorldConfig) -> float:
    """Radius of the smallest sphere around one ingredient body."""
    if ingredient.kind.is_particles:
        return ingredient.particle_radius * config.particle_radius_scale
    return float(np.linalg.norm(ingredient.block_size) / 2)


# --- the whole scene ---------------------------------------------------------------------------

def build_spec(ingredient: Ingredient, count: int, config: WorldConfig, layout: KitchenLayout) -> mujoco.MjSpec:
    """The kitchen with ``count`` bodies of ``ingredient``; positions are set per seed at reset."""
    spec = mujoco.MjSpec()
    spec.modelname = "toolsense_kitchen"
    option = spec.option
    option.timestep = config.timestep
    option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    option.solver = getattr(mujoco.mjtSolver, f"mjSOL_{config.solver.upper()}")
    option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    option.iterations = config.solver_iterations
    option.tolerance = config.solver_tolerance
    option.impratio = config.impratio
    option.noslip_iterations = config.noslip_iterations
    spec.compiler.degree = False
    # CPU rendering: no shadows, no multisampling, coarse spheres, an offscreen buffer of image size.
    quality = spec.visual.quality
    quality.shadowsize = 0
    quality.offsamples = 0
    quality.numslices = 8
    quality.numstacks = 4
    spec.visual.global_.offwidth = config.image_width
    spec.visual.global_.offheight = config.image_height
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]

    add_fixtures(spec, layout)
    wrist = (config.wrist_spring, config.wrist_preload, config.wrist_travel) if config.wrist_spring > 0 else None
    add_robot(spec, layout, wrist, config.arm_stiffness)
    _add_ladle(spec, rest_pose(layout, "ladle")[0])
    _add_turner(spec, rest_pose(layout, "turner")[0], config.turner_flex)
    _add_spatula(spec, layout.spatula_parking)
    _add_ingredient(spec, ingredient, count, config)
    return spec
