"""The MuJoCo scene of the mock Baxter, generated from :class:`~smach_recovery.sim.config.SimConfig`.

One MJCF document holds the kitting world and Baxter's right hand:

* **table** (an infinite plane at ``world.table_z``), the **collection bin** (a region of the table,
  ``bin_min..bin_max``) and the **packaging box**: floor, four walls of ``wall_thickness``
  and four **flaps**, one per wall, that stand above the wall top only when an anomaly
  raises them (:meth:`MjEngine.set_flap`; folded they are parked below the table);
* the six **objects** as free bodies (boxes; bottles as a capsule with flat cylindrical ends), with their sizes, masses
  and frictions; an object not in the world (not yet placed by the co-worker, or taken away)
  rests on the table plane 3 m away (parked);
* the **arm** as Baxter's endpoint impedance controller behaves: a carriage on three
  position-actuated slides (the wrist position) and the hand on three position-actuated hinges
  about the **wrist pivot** (``arm.wrist_pivot_offset`` behind the tool origin).  Stiffness and
  damping per axis are those of a critically damped impedance of ``arm.effective_mass`` /
  ``arm.effective_inertia`` with time constants ``arm.compliance_time_constant`` /
  ``arm.rotational_compliance_time_constant``; actuator force limits ``arm.max_force`` /
  ``arm.max_torque`` stand for the joint torque limits.  The arm's own weight is compensated
  (``gravcomp`` on every robot body: Baxter's gravity model knows its gripper); the FT sensor
  still reads the gripper's weight (gravity compensation acts on the joints), as on the robot;
* the **gripper** (a child body of the hand at the FT sensor, ``gripper.sensor_offset`` behind
  the tool origin): palm and two slide fingers with rubber pads, each finger position-actuated
  with the squeeze limited to ``gripper.grip_force``; a touch site over each pad;
* **sensors**: tool-frame pose and twist, the FT sensor's force and torque (what the gripper's
  subtree exerts on the hand, in the sensor frame), finger positions, pad normal forces and the
  arm actuators' forces.  :data:`SENSOR_LAYOUT` names the columns of ``data.sensordata``.

With ``visual=True`` (the hand camera's copy of the scene, :mod:`.mj_camera`) the document also
has the **AprilTag 36h11 tags** on the objects (:func:`tag_layout`: thin textured boxes that take
part in no contact and weigh nothing), the **hand camera** and a light.  The physics model
(:class:`~.mj_engine.MjEngine`) is built without them, byte for byte the document it was before
the camera existed: the tags touch nothing, but MuJoCo's sleep thresholds scale with a body's
extent, which they enlarge, so in the physics model an object would fall asleep a step earlier
or later (test/unit/sim/test_camera.py: with sleeping off both models step bit for bit alike).
They change neither ``qpos`` nor the mocap layout, so the camera's model mirrors the physics
state by copying those.

Frames as in the rest of the simulator (docs/mock_baxter.md): base x forward, y left, z up;
tool origin between the pads, tool x along the pad width, y the closing axis (finger 0 on +y),
z the approach direction.
"""

import math
from typing import NamedTuple, Tuple

import numpy as np

from .config import TAG_FACES

__all__ = ["build_mjcf", "SENSOR_LAYOUT", "ARM_JOINTS", "FINGER_JOINTS", "PARK_X", "FLAP_SIDES",
           "FLAP_HEIGHT_MAX", "object_geom_name", "object_body_name", "ROBOT_GROUP", "WORLD_GROUP",
           "tag_layout", "TagPlacement", "tag_geom_name", "tag_texture_name", "TAG_THICKNESS", "TAG_TEXELS",
           "CAMERA_NAME"]

ARM_JOINTS = ("arm_x", "arm_y", "arm_z", "arm_rz", "arm_ry", "arm_rx")
FINGER_JOINTS = ("finger0", "finger1")
FLAP_SIDES = ("+x", "-x", "+y", "-y")
FLAP_HEIGHT_MAX = 0.30          # m: the tallest flap (its geom is this tall; raising moves it up): WC asks
                                # for 0.16-0.25 m where a held tall object crosses the wall high
PARK_X = 3.0                    # m: the parking shelf starts here (objects not in the world)
ROBOT_GROUP, WORLD_GROUP = 2, 1  # contype bits: robot geoms never collide with each other

#: (name, width) of each sensor, in ``data.sensordata`` order
SENSOR_LAYOUT = (
    ("tool_pos", 3), ("tool_quat", 4), ("tool_linvel", 3), ("tool_angvel", 3),
    ("ft_force", 3), ("ft_torque", 3), ("finger_pos", 2), ("pad_touch", 2),
    ("arm_force", 6), ("finger_force", 2),
)


def object_body_name(name):
    return f"obj_{name}"


def object_geom_name(name):
    return f"obj_{name}_geom"


def _f(*xs):
    return " ".join(f"{float(x):.6g}" for x in xs)


def _box_inertia(mass, half):
    a, b, c = (2 * h for h in half)
    return (mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c), mass / 12 * (a * a + b * b))


def wrist_from_tool(pose, offset):
    """Wrist pivot position (3,) of tool pose ``pose`` (7,): ``offset`` m behind along tool z."""
    w, x, y, z = pose[3:7]
    zaxis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    return np.asarray(pose[:3], dtype=float) - offset * zaxis


# ----------------------------------------------------------------------------- AprilTags
CAMERA_NAME = "hand_camera"
#: the co-worker's hand in the camera's copy of the scene (a mocap body) and where it waits
COWORKER_HAND = "coworker_hand"
HAND_PARK = (3.0, 3.0, -1.0)
TAG_THICKNESS = 0.0005          # m: the printed card (its front face is the tag plane)
TAG_TEXELS = 16                 # texels per tag cell (a 10 x 10 tag -> 160 x 160 texture: crisp edges)
#: the printed square (black square + its one-cell white border) over the black square's edge
_PRINT_RATIO = 10 / 8
#: m: a face with room for less than this black-square edge carries no tag
MIN_TAG_EDGE = 0.01


class TagPlacement(NamedTuple):
    """One tag on an object: ``edge`` is the black square's edge (m); ``pos`` / ``quat`` the tag
    frame in the object frame -- origin at the centre of the printed face, z out of the face, x
    to the right and y up of the upright tag (the ``apriltag_ros`` convention)."""
    object: str
    face: str
    tag_id: int
    edge: float
    pos: Tuple[float, float, float]
    quat: Tuple[float, float, float, float]


def tag_geom_name(obj, face):
    return f"tag_{obj}_{face.replace('+', 'p').replace('-', 'm')}"


def tag_texture_name(tag_id):
    return f"tag36h11_{int(tag_id)}"


def _face_frames():
    """face -> (outward normal, tag x axis, tag y axis) in the object frame: the top tag's y is
    the object's +y, a side tag stands upright (its y along the object's +z)."""
    up = np.array([0.0, 0.0, 1.0])
    out = {"top": (up, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))}
    for face, n in (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)), ("-y", (0, -1, 0))):
        n = np.array(n, dtype=float)
        out[face] = (n, np.cross(up, n), up)
    return out


def _matrix_quat(R):
    """(w, x, y, z) of rotation matrix ``R`` (3, 3) (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in (q if q[0] >= 0 else -q))


def tag_layout(cfg):
    """The tags on the objects of ``cfg`` (:class:`TagPlacement` list, object then face order).

    Sizing rule: on each face the tag's black square has edge ``world.tag_size`` if the printed
    square (the black square and its one-cell white border: 10/8 of the edge) plus
    ``camera.tag_margin`` on each side fits the face's narrower extent; otherwise it shrinks to
    ``(extent - 2 margin) * 8 / 10``; below :data:`MIN_TAG_EDGE` the face has no tag.  A face's
    extents: a box face its rectangle; a bottle's top the square inscribed in its flat top disk
    (radius 0.9 r); a bottle side a flat card tangent to the body at mid-height, at most r wide
    (its edges then stand 0.12 r off the curved surface) and as tall as the straight part."""
    cam = cfg.camera
    frames = _face_frames()
    size, margin = float(cfg.world.tag_size), float(cam.tag_margin)
    out = []
    for spec in cfg.objects:
        sx, sy, sz = (float(x) for x in spec.size)
        if spec.shape == "bottle":
            r = sx / 2
            a = 0.9 * r * math.sqrt(2.0)
            extents = {"top": (a, a), "+x": (r, sz - 2 * r), "-x": (r, sz - 2 * r),
                       "+y": (r, sz - 2 * r), "-y": (r, sz - 2 * r)}
            offset = {"top": sz / 2, "+x": r, "-x": r, "+y": r, "-y": r}
        else:
            extents = {"top": (sx, sy), "+x": (sy, sz), "-x": (sy, sz), "+y": (sx, sz), "-y": (sx, sz)}
            offset = {"top": sz / 2, "+x": sx / 2, "-x": sx / 2, "+y": sy / 2, "-y": sy / 2}
        for face, tid in zip(TAG_FACES, cam.face_ids(spec)):
            if tid < 0:
                continue
            edge = min(size, (min(extents[face]) - 2 * margin) / _PRINT_RATIO)
            if edge < MIN_TAG_EDGE:
                continue
            n, x, y = frames[face]
            pos = n * (offset[face] + TAG_THICKNESS)
            quat = _matrix_quat(np.column_stack([x, y, n]))
            out.append(TagPlacement(spec.name, face, int(tid), float(edge), tuple(float(v) for v in pos), quat))
    out.extend(box_markers(cfg))
    return out


#: m between a box wall's outside and the printed square of a box marker
BOX_MARKER_GAP = 0.05
#: the object name of the packaging box's markers in a :class:`TagPlacement`
BOX_MARKER_OBJECT = "packaging_box"


def box_markers(cfg):
    """The packaging box's markers (:class:`TagPlacement`, object :data:`BOX_MARKER_OBJECT`,
    faces ``mark0..3``): ``world.tag_size`` tags on a mat under the box, face up, in the box frame
    (inner floor centre): two beyond its +y wall (at x = -/+ a quarter of the inner length), two
    beyond its +x wall (at y = -/+ a quarter of the inner width) -- the sides away from the robot,
    which its arm crosses least -- :data:`BOX_MARKER_GAP` off the wall, so that from the camera
    above the walls do not hide them."""
    box = cfg.world.box
    size = float(cfg.world.tag_size)
    ix, iy = (float(v) for v in box.inner_size)
    off = float(box.wall_thickness) + BOX_MARKER_GAP + size * _PRINT_RATIO / 2
    z = -float(box.floor_thickness) + TAG_THICKNESS
    spots = ((-ix / 4, iy / 2 + off), (ix / 4, iy / 2 + off), (ix / 2 + off, -iy / 4), (ix / 2 + off, iy / 4))
    out = []
    for k, (tid, (px, py)) in enumerate(zip(cfg.camera.box_tag_ids, spots)):
        if tid >= 0:
            out.append(TagPlacement(BOX_MARKER_OBJECT, f"mark{k}", int(tid), size, (px, py, z), (1.0, 0.0, 0.0, 0.0)))
    return out


def _tag_assets(layout):
    lines = []
    p = 10 * TAG_TEXELS
    for t in layout:
        name = tag_texture_name(t.tag_id)
        # filled with the real bitmap once compiled (mj_camera.fill_tag_textures: model.tex_data)
        lines.append(f'    <texture name="{name}" type="2d" builtin="flat" width="{p}" height="{p}" rgb1="1 1 1"/>')
        lines.append(f'    <material name="{name}" texture="{name}" specular="0" shininess="0" reflectance="0"/>')
    return lines


def _tag_geoms(name, layout):
    """The tag cards of object ``name``: no contacts (contype = conaffinity = 0), no mass."""
    lines = []
    for t in layout:
        if t.object != name:
            continue
        half = t.edge * _PRINT_RATIO / 2
        w, x, y, z = t.quat
        n = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])   # the tag's z
        centre = np.array(t.pos) - n * TAG_THICKNESS / 2      # the card's centre, behind the printed face
        lines.append(f'      <geom name="{tag_geom_name(t.object, t.face)}" type="box"'
                     f' size="{_f(half, half, TAG_THICKNESS / 2)}" pos="{_f(*centre)}" quat="{_f(*t.quat)}"'
                     f' material="{tag_texture_name(t.tag_id)}" contype="0" conaffinity="0" mass="0"/>')
    return lines


def _camera_lines(cfg, canvas):
    """The hand camera (its MuJoCo frame: x right, y up, looking along -z) and a ceiling light."""
    cam = cfg.camera
    p = np.asarray(cam.pose[:3], dtype=float)
    q = np.asarray(cam.pose[3:7], dtype=float)
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    fovy = math.degrees(canvas[2])
    tz = float(cfg.world.table_z)
    return [f'    <camera name="{CAMERA_NAME}" pos="{_f(*p)}" xyaxes="{_f(*R[:, 0], *(-R[:, 1]))}" fovy="{fovy:.9g}"/>',
            f'    <light name="ceiling" directional="true" pos="{_f(0.7, 0.2, tz + 2.5)}" dir="{_f(-0.25, -0.1, -1)}"'
            f' diffuse="0.55 0.55 0.55" ambient="0.25 0.25 0.25" specular="0.1 0.1 0.1" castshadow="false"/>']


def build_mjcf(cfg, visual=False, canvas=None):
    """The MJCF document (str) of config ``cfg``.  ``visual``: with the tags, the hand camera and
    its light (the camera's copy of the scene); ``canvas`` (width, height, vertical fov rad) of
    the camera's render target (default: ``camera.width``, ``height``, ``vertical_fov``)."""
    if visual:
        c = cfg.camera
        canvas = canvas or (c.width, c.height, c.vertical_fov)
        layout = tag_layout(cfg)
    a, g, w, box = cfg.arm, cfg.gripper, cfg.world, cfg.world.box
    dt = float(cfg.physics_dt)
    L = float(a.wrist_pivot_offset)
    home = np.asarray(a.home_pose, dtype=float)
    wrist_home = wrist_from_tool(home, L)
    tz = float(w.table_z)
    robot = f'contype="{ROBOT_GROUP}" conaffinity="{WORLD_GROUP}"'
    static = f'contype="{WORLD_GROUP}" conaffinity="{WORLD_GROUP | ROBOT_GROUP}"'
    # impedance: k = m / tc^2, d = 2 m / tc (critically damped), per axis
    m, inertia = float(a.effective_mass), float(a.effective_inertia)
    tc, tr = float(a.compliance_time_constant), float(a.rotational_compliance_time_constant)
    kp_lin, kv_lin = m / tc ** 2, 2 * m / tc
    kp_rot, kv_rot = inertia / tr ** 2, 2 * inertia / tr
    tool_mass = float(g.tool_mass)
    finger_mass = 0.05
    gripper_mass = max(tool_mass - 2 * finger_mass, 0.05)
    carriage_mass = max(m - tool_mass - 0.2, 0.2)
    s_off = float(g.sensor_offset)
    zt = lambda z: z + s_off                         # tool z -> gripper-body z (origin at the FT sensor)
    pad_hw, pad_hl, th = g.pad_width / 2, g.pad_length / 2, g.finger_thickness
    tip = float(g.tip_extension)
    finger_hl = pad_hl + tip / 2
    palm_z = -pad_hl - g.palm_offset                  # palm plane (tool z)
    half_w = g.max_width / 2
    tcom = np.asarray(g.tool_com, dtype=float)
    out = []
    add = out.append
    add('<mujoco model="mock_baxter_kitting">')
    add(f'  <compiler angle="radian" autolimits="true"/>')
    add(f'  <option timestep="{dt:.6g}" integrator="implicitfast" cone="elliptic" impratio="4" noslip_iterations="2"'
        f' sleep_tolerance="1e-4"><flag sleep="enable" multiccd="enable"/></option>')
    add('  <size memory="8M"/>')
    if visual:
        add(f'  <visual><global offwidth="{int(canvas[0])}" offheight="{int(canvas[1])}"/><quality offsamples="4"/>'
            '<headlight ambient="0.15 0.15 0.15" diffuse="0.25 0.25 0.25" specular="0 0 0"/></visual>')
        add('  <asset>')
        out.extend(_tag_assets(layout))
        add('  </asset>')
    add('  <default>')
    add('    <geom solref="0.004 1" solimp="0.95 0.99 0.001" condim="4"/>')
    add('  </default>')
    add('  <worldbody>')
    # table: an infinite plane at the table top (contacts with planes are analytic: fast)
    add(f'    <geom name="table" type="plane" pos="{_f(0.7, -0.2, tz)}" size="{_f(0.6, 0.8, 0.01)}"'
        f' friction="0.5 0.005 0.0001" {static}/>')
    # packaging box: floor, walls, flaps (box frame: inner floor centre, yawed)
    bx, by = box.position
    yaw = float(box.yaw)
    q_box = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))
    ix, iy = box.inner_size
    wt, wh, ft = float(box.wall_thickness), float(box.wall_height), float(box.floor_thickness)
    add(f'    <body name="packaging_box" pos="{_f(bx, by, tz + ft)}" quat="{_f(*q_box)}">')
    add(f'      <geom name="box_floor" type="box" pos="{_f(0, 0, -ft / 2)}" size="{_f(ix / 2 + wt, iy / 2 + wt, ft / 2)}"'
        f' friction="0.5 0.005 0.0001" {static}/>')
    walls = {"+x": ((ix + wt) / 2, 0.0, wt / 2, iy / 2 + wt), "-x": (-(ix + wt) / 2, 0.0, wt / 2, iy / 2 + wt),
             "+y": (0.0, (iy + wt) / 2, ix / 2 + wt, wt / 2), "-y": (0.0, -(iy + wt) / 2, ix / 2 + wt, wt / 2)}
    for side, (cx, cy, hx, hy) in walls.items():
        tag = side.replace("+", "p").replace("-", "m")
        add(f'      <geom name="box_wall_{tag}" type="box" pos="{_f(cx, cy, wh / 2)}" size="{_f(hx, hy, wh / 2)}"'
            f' friction="0.5 0.005 0.0001" {static}/>')
    if visual:
        out.extend(_tag_geoms(BOX_MARKER_OBJECT, layout))
    add('    </body>')
    # the flaps: mocap bodies (a static body's geometry cannot move once compiled), folded away
    # below the table until an anomaly raises one (MjEngine.set_flap)
    c, s_ = math.cos(yaw), math.sin(yaw)
    for side, (cx, cy, hx, hy) in walls.items():
        tag = side.replace("+", "p").replace("-", "m")
        wx, wy = bx + c * cx - s_ * cy, by + s_ * cx + c * cy
        add(f'    <body name="box_flap_{tag}" mocap="true" pos="{_f(wx, wy, tz - 1.0)}" quat="{_f(*q_box)}">')
        add(f'      <geom name="box_flap_{tag}" type="box" size="{_f(hx, hy, FLAP_HEIGHT_MAX / 2)}"'
            f' friction="0.5 0.005 0.0001" rgba="0.8 0.6 0.3 1" {static}/>')
        add('    </body>')
    # objects (free bodies, start on the parking shelf)
    for i, spec in enumerate(cfg.objects):
        sx, sy, sz = spec.size
        pos = (PARK_X + 0.25 * i, 0.0, tz + sz / 2 + 0.001)
        mu = float(spec.friction)
        add(f'    <body name="{object_body_name(spec.name)}" pos="{_f(*pos)}">')
        add('      <freejoint/>')
        if spec.shape == "bottle":
            # a capsule for the body (capsule-box and capsule-plane contacts are analytic: the
            # pads grasp it there) with two flat cylindrical ends over its domes: a flat base to
            # stand on and a flat top a finger lands on (it meets the disk before the dome)
            r = sx / 2
            ixx = spec.mass * (3 * r * r + sz * sz) / 12
            end = min(0.01, sz / 4)                  # thin: clear of the pads, whose contacts stay analytic
            add(f'      <inertial pos="0 0 0" mass="{spec.mass:.6g}" diaginertia="{_f(ixx, ixx, spec.mass * r * r / 2)}"/>')
            add(f'      <geom name="{object_geom_name(spec.name)}" type="capsule" size="{_f(r, max(sz / 2 - r, 1e-3))}"'
                f' friction="{_f(mu, 0.01, 0.0001)}" priority="1" mass="0" {static}/>')
            # (a shade narrower than the body: a bottle sliding down between the pads passes them)
            for part, zc in (("base", -sz / 2 + end / 2), ("top", sz / 2 - end / 2)):
                add(f'      <geom name="{object_geom_name(spec.name)}_{part}" type="cylinder" size="{_f(0.9 * r, end / 2)}"'
                    f' pos="0 0 {zc:.6g}" friction="{_f(mu, 0.01, 0.0001)}" priority="1" mass="0" {static}/>')
        else:
            half = (sx / 2, sy / 2, sz / 2)
            add(f'      <inertial pos="0 0 0" mass="{spec.mass:.6g}" diaginertia="{_f(*_box_inertia(spec.mass, half))}"/>')
            add(f'      <geom name="{object_geom_name(spec.name)}" type="box" size="{_f(*half)}"'
                f' friction="{_f(mu, 0.01, 0.0001)}" priority="1" {static}/>')
        if visual:
            out.extend(_tag_geoms(spec.name, layout))
        add('    </body>')
    # the arm: carriage (wrist position) -> hand (wrist rotation, tool axes) -> gripper (FT sensor)
    add(f'    <body name="carriage" pos="{_f(*wrist_home)}" gravcomp="1">')
    add(f'      <inertial pos="0 0 0" mass="{carriage_mass:.6g}" diaginertia="0.01 0.01 0.01"/>')
    for j, axis in zip(ARM_JOINTS[:3], ("1 0 0", "0 1 0", "0 0 1")):
        add(f'      <joint name="{j}" type="slide" axis="{axis}" damping="0"/>')
    add(f'      <body name="hand" quat="{_f(*home[3:7])}" gravcomp="1">')
    # rotational inertia about the wrist pivot: the hand's own, so that the wrist's total
    # (with the gripper's mass at its lever) is about effective_inertia
    # the wrist's inertia is ``effective_inertia`` about every axis: the hand's own plus the
    # gripper's (its mass at the lever of the tool's centre of mass; ~0.001 about its own axis)
    lever = L + tcom[2]                                # wrist -> tool centre of mass (tool z)
    i_xy = max(inertia - tool_mass * lever ** 2 - 0.002, 0.01)
    i_z = max(inertia - 0.001, 0.01)
    add(f'      <inertial pos="0 0 0" mass="0.2" diaginertia="{_f(i_xy, i_xy, i_z)}"/>')
    for j, axis in zip(ARM_JOINTS[3:], ("0 0 1", "0 1 0", "1 0 0")):
        add(f'        <joint name="{j}" type="hinge" axis="{axis}" damping="0"/>')
    # gripper body origin = FT sensor (tool z = -sensor_offset) = wrist + (L - sensor_offset) along z
    add(f'        <body name="gripper" pos="{_f(0, 0, L - s_off)}" gravcomp="1">')
    add(f'          <inertial pos="{_f(tcom[0], tcom[1], zt(tcom[2]))}" mass="{gripper_mass:.6g}"'
        f' diaginertia="0.002 0.002 0.001"/>')
    add(f'          <site name="ft_sensor" pos="0 0 0"/>')
    add(f'          <site name="tool" pos="{_f(0, 0, s_off)}"/>')
    ph = g.palm_half_size
    add(f'          <geom name="palm" type="box" pos="{_f(0, 0, zt(palm_z) - 0.02)}" size="{_f(ph[0], ph[1], 0.02)}"'
        f' friction="0.5 0.005 0.0001" {robot}/>')
    add(f'          <geom name="wrist_link" type="cylinder" pos="{_f(0, 0, zt(palm_z) - 0.06)}" size="0.04 0.02"'
        f' {robot}/>')
    for k, sign in enumerate((1.0, -1.0)):
        add(f'          <body name="finger{k}" pos="{_f(0, 0, s_off)}" gravcomp="1">')
        add(f'            <joint name="finger{k}" type="slide" axis="{_f(0, sign, 0)}" range="{_f(0, half_w)}"'
            f' damping="5" armature="0.01"/>')
        add(f'            <inertial pos="{_f(0, sign * th / 2, 0)}" mass="{finger_mass:.6g}" diaginertia="1e-5 1e-5 1e-5"/>')
        # the pad (rubber, soft contact) and the finger behind it
        add(f'            <geom name="pad{k}" type="box" pos="{_f(0, sign * th / 2, tip / 2)}"'
            f' size="{_f(pad_hw, th / 2, finger_hl)}" friction="0.05 0.005 0.0001" solref="0.006 1"'
            f' solimp="0.9 0.99 0.002" {robot}/>')
        # the finger behind the pad: the rubber pad stands 2 mm proud of it, so a grasp touches
        # the pads only
        add(f'            <geom name="finger{k}_link" type="box" pos="{_f(0, sign * (th / 2 + 0.002), (palm_z - pad_hl) / 2)}"'
            f' size="{_f(pad_hw, th / 2, (-pad_hl - palm_z) / 2)}" {robot}/>')
        add(f'            <site name="pad{k}_touch" type="box" pos="{_f(0, sign * th / 2, tip / 2)}"'
            f' size="{_f(pad_hw + 0.002, th / 2 + 0.003, finger_hl + 0.002)}"/>')
        add('          </body>')
    add('        </body>')
    add('      </body>')
    add('    </body>')
    if visual:
        # the co-worker's hand: a mocap body of the camera's copy only (after every physics body,
        # so the flaps keep their mocap ids), parked out of view until the co-worker reaches in
        add(f'    <body name="{COWORKER_HAND}" mocap="true" pos="{_f(*HAND_PARK)}">')
        add('      <geom name="coworker_palm" type="box" size="0.045 0.05 0.014" contype="0" conaffinity="0"'
            ' rgba="0.87 0.68 0.56 1"/>')
        add('      <geom name="coworker_forearm" type="capsule" fromto="0.02 0 0.02 0.16 0 0.30" size="0.032"'
            ' contype="0" conaffinity="0" rgba="0.35 0.42 0.55 1"/>')
        add('    </body>')
        out.extend(_camera_lines(cfg, canvas))
    add('  </worldbody>')
    # actuators: the impedance controller and the fingers
    add('  <actuator>')
    for j in ARM_JOINTS[:3]:
        add(f'    <position name="{j}" joint="{j}" kp="{kp_lin:.6g}" kv="{kv_lin:.6g}"'
            f' forcerange="{_f(-a.max_force, a.max_force)}" ctrlrange="-3 3"/>')
    for j in ARM_JOINTS[3:]:
        add(f'    <position name="{j}" joint="{j}" kp="{kp_rot:.6g}" kv="{kv_rot:.6g}"'
            f' forcerange="{_f(-a.max_torque, a.max_torque)}" ctrlrange="-7 7"/>')
    for k in range(2):
        add(f'    <position name="finger{k}" joint="finger{k}" kp="3000" kv="40"'
            f' forcerange="{_f(-g.grip_force, g.grip_force)}" ctrlrange="{_f(-0.01, half_w)}"/>')
    add('  </actuator>')
    add('  <sensor>')
    add('    <framepos name="tool_pos" objtype="site" objname="tool"/>')
    add('    <framequat name="tool_quat" objtype="site" objname="tool"/>')
    add('    <framelinvel name="tool_linvel" objtype="site" objname="tool"/>')
    add('    <frameangvel name="tool_angvel" objtype="site" objname="tool"/>')
    add('    <force name="ft_force" site="ft_sensor"/>')
    add('    <torque name="ft_torque" site="ft_sensor"/>')
    for k in range(2):
        add(f'    <jointpos name="finger{k}_pos" joint="finger{k}"/>')
    for k in range(2):
        add(f'    <touch name="pad{k}_touch" site="pad{k}_touch"/>')
    for j in ARM_JOINTS:
        add(f'    <actuatorfrc name="{j}_frc" actuator="{j}"/>')
    for k in range(2):
        add(f'    <actuatorfrc name="finger{k}_frc" actuator="finger{k}"/>')
    add('  </sensor>')
    add('</mujoco>')
    return "\n".join(out) + "\n"
