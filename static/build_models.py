#!/usr/bin/env python3
"""Generate the KUKA LWR 4+ (+ Weiss WTS-0614 pad) URDF and MJCF from one parameter table.

Run from anywhere:  python static/build_models.py

Writes (next to this file), and then runs static/build_irb120.py (the ABB IRB 120's files) and
static/build_tactip.py (the TacTip's pin layout):
static/build_finger.py (the surface-following paper's 4-joint finger):
  lwr4plus.urdf            controller model (Pinocchio) and 3D view (viser ViserUrdf)
  lwr4plus.xml             MuJoCo plant: arm + pad + motor actuators (included by scenes)
  scenes/*.xml             floor, table and the objects of each task (SCENES), include ../lwr4plus.xml

and prints a home configuration found by numerical IK (copy it into
console/model/robot.py::Q_HOME when the geometry changes; tests/test_models.py checks it).

Frame layout (both files):
  body/link ``lwr_link_i`` has its origin on joint i's axis, z along that axis; joint i+1 sits at
  Tz(d_i) Rx(alpha_i) in link i (standard DH of docs/method.md §1 rewritten as a chain of fixed
  transforms followed by a rotation about z, which is what URDF and MJCF express).
  ``flange`` = link 7 * Tz(0.078).  ``wts_pad`` coincides with the flange frame; the housing
  sits on z in [0, HOUSING_H], the cells protrude CELL_PROTRUDE above it, and the sensing
  frame {s} (URDF link / MJCF site ``sensor``) is at z = HOUSING_H + CELL_PROTRUDE with the
  flange orientation: z out of the pad along joint 7's axis, x along the 14-cell side.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # the repository root: the one table lives in the packages

from console.model import robot as R  # noqa: E402  (robot and sensor description)
from backends import sim_model as S  # noqa: E402  (plant-only parameters: cover, scenes)

PI = math.pi

# --------------------------------------------------------------------------------------
# The one parameter table: console/model/robot.py (robot, pad) and backends/sim_model.py (plant)
# --------------------------------------------------------------------------------------
DH_D, DH_ALPHA, FLANGE_D = R.DH_D, R.DH_ALPHA, R.FLANGE_D
DEG = PI / 180.0
Q_LIMIT, QD_LIMIT, TAU_LIMIT = R.Q_MAX.tolist(), R.QD_MAX.tolist(), R.TAU_MAX.tolist()
JOINT_DAMPING, JOINT_ARMATURE = R.JOINT_DAMPING, R.JOINT_ARMATURE
LINKS, BASE_MASS = R.LINKS, R.BASE_MASS

N_ROWS, N_COLS, CELL_PITCH = R.N_ROWS, R.N_COLS, R.CELL_PITCH_M
CELL_PROTRUDE, HOUSING, PAD_MASS, SENSOR_Z, PAD_YAW = (R.CELL_PROTRUDE, R.PAD_HOUSING, R.PAD_MASS,
                                                       R.SENSOR_Z, R.PAD_YAW)

# The rubber cover: box tiles over the active area (backends/sim_model.py says why tiles)
COVER = (N_COLS * CELL_PITCH, N_ROWS * CELL_PITCH, CELL_PROTRUDE)  # outer face at {s}z = 0
COVER_TILES, COVER_SOLREF, COVER_SOLIMP, COVER_FRICTION = (S.COVER_TILES, S.COVER_SOLREF,
                                                           S.COVER_SOLIMP, S.COVER_FRICTION)

ORANGE = (1.0, 0.40, 0.0, 1.0)
GREY = (0.55, 0.55, 0.55, 1.0)
DARK = (0.20, 0.20, 0.22, 1.0)

# Scene
TABLE_TOP_Z, TABLE_CENTER_XY, TABLE_HALF_XY = S.TABLE_TOP_Z, S.TABLE_CENTER_XY, S.TABLE_HALF_XY
ROD_RADIUS, ROD_LENGTH, ROD_CENTER = S.ROD_RADIUS_M, S.ROD_LENGTH_M, tuple(S.ROD_CENTER)

# Home pose target
HOME_POS, HOME_ROT = tuple(R.HOME_SENSOR_POS), R.HOME_SENSOR_ROT


def cylinder_inertia(m, axis, r, h):
    i_ax = 0.5 * m * r * r
    i_tr = m * (3 * r * r + h * h) / 12.0
    d = {"x": (i_ax, i_tr, i_tr), "y": (i_tr, i_ax, i_tr), "z": (i_tr, i_tr, i_ax)}[axis]
    return d


def box_inertia(m, sx, sy, sz):
    return (m * (sy * sy + sz * sz) / 12.0, m * (sx * sx + sz * sz) / 12.0,
            m * (sx * sx + sy * sy) / 12.0)


def f(x):
    """Format a float with 15 significant digits (same text in URDF and MJCF)."""
    s = "%.15g" % float(x)
    return "0" if s == "-0" else s


def fv(v):
    return " ".join(f(x) for x in v)


PAD_COM = (0.0, 0.0, SENSOR_Z / 2.0)
PAD_INERTIA = box_inertia(PAD_MASS, HOUSING[0], HOUSING[1], SENSOR_Z)


def visual_segments(i):
    """Visual cylinders of link i (1-based) in the link frame: list of (axis, center, r, length)."""
    d = DH_D[i - 1]
    nxt = {"z": (0, 0, 1), "y": (0, 1, 0)}
    segs = [("z", (0.0, 0.0, 0.0), 0.065 if i < 5 else 0.055, 0.13 if i < 7 else 0.03)]
    if i in (1, 3, 5):
        segs.append(("z", (0.0, 0.0, d / 2.0), 0.055, d - 0.12))
    elif i in (2, 4, 6):
        sgn = 1.0 if i in (2, 6) else -1.0
        segs.append(("y", (0.0, sgn * 0.07, 0.0), 0.06, 0.14 if i < 6 else 0.10))
    else:
        segs.append(("z", (0.0, 0.0, FLANGE_D - 0.01), 0.04, 0.02))
    del nxt
    return segs


# --------------------------------------------------------------------------------------
# URDF
# --------------------------------------------------------------------------------------
AXIS_RPY = {"z": (0.0, 0.0, 0.0), "y": (PI / 2, 0.0, 0.0), "x": (0.0, PI / 2, 0.0)}


def urdf_text():
    L = ['<?xml version="1.0"?>',
         '<!-- Generated by static/build_models.py: do not edit by hand. -->',
         '<robot name="lwr4plus">',
         f'  <material name="kuka_orange"><color rgba="{fv(ORANGE)}"/></material>',
         f'  <material name="pad_grey"><color rgba="{fv(GREY)}"/></material>',
         f'  <material name="dark"><color rgba="{fv(DARK)}"/></material>']

    def inertial(m, com, I):
        return [f'    <inertial><origin xyz="{fv(com)}" rpy="0 0 0"/><mass value="{f(m)}"/>',
                f'      <inertia ixx="{f(I[0])}" ixy="0" ixz="0" iyy="{f(I[1])}" iyz="0" izz="{f(I[2])}"/></inertial>']

    def cyl_visual(axis, c, r, h, mat):
        return [f'    <visual><origin xyz="{fv(c)}" rpy="{fv(AXIS_RPY[axis])}"/>',
                f'      <geometry><cylinder radius="{f(r)}" length="{f(h)}"/></geometry><material name="{mat}"/></visual>']

    # base
    L.append('  <link name="lwr_base">')
    L += inertial(BASE_MASS, (0, 0, 0.05), cylinder_inertia(BASE_MASS, "z", 0.07, 0.1))
    L += cyl_visual("z", (0, 0, 0.05), 0.07, 0.10, "dark")
    L.append('  </link>')
    parent = "lwr_base"
    origin = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for i in range(1, 8):
        m, com, ax, r, h = LINKS[i - 1]
        L.append(f'  <link name="lwr_link_{i}">')
        L += inertial(m, com, cylinder_inertia(m, ax, r, h))
        for (sax, c, sr, sh) in visual_segments(i):
            L += cyl_visual(sax, c, sr, sh, "kuka_orange")
        L.append('  </link>')
        L.append(f'  <joint name="lwr_joint_{i}" type="revolute">')
        L.append(f'    <parent link="{parent}"/><child link="lwr_link_{i}"/>')
        L.append(f'    <origin xyz="{fv(origin[0])}" rpy="{fv(origin[1])}"/><axis xyz="0 0 1"/>')
        L.append(f'    <limit lower="{f(-Q_LIMIT[i-1])}" upper="{f(Q_LIMIT[i-1])}" '
                 f'effort="{f(TAU_LIMIT[i-1])}" velocity="{f(QD_LIMIT[i-1])}"/>')
        L.append(f'    <dynamics damping="{f(JOINT_DAMPING)}"/>')
        L.append('  </joint>')
        parent = f"lwr_link_{i}"
        origin = ((0.0, 0.0, DH_D[i - 1]), (DH_ALPHA[i - 1], 0.0, 0.0))
    # flange (d7 = alpha7 = 0, so flange = link7 * Tz(FLANGE_D))
    L.append('  <link name="flange"/>')
    L.append('  <joint name="flange_joint" type="fixed"><parent link="lwr_link_7"/><child link="flange"/>')
    L.append(f'    <origin xyz="0 0 {f(FLANGE_D + DH_D[6])}" rpy="0 0 0"/></joint>')
    L += pad_urdf(PAD_YAW)
    L.append('</robot>')
    return "\n".join(L) + "\n"


def urdf_inertial(m, com, I):
    return [f'    <inertial><origin xyz="{fv(com)}" rpy="0 0 0"/><mass value="{f(m)}"/>',
            f'      <inertia ixx="{f(I[0])}" ixy="0" ixz="0" iyy="{f(I[1])}" iyz="0" izz="{f(I[2])}"/></inertial>']


def pad_urdf(yaw, parent="flange"):
    """The WTS pad and {s} on the link ``parent`` (the flange), turned by ``yaw`` about its z axis;
    materials ``dark`` and ``pad_grey``."""
    L = ['  <link name="wts_pad">']
    L += urdf_inertial(PAD_MASS, PAD_COM, PAD_INERTIA)
    L.append(f'    <visual><origin xyz="0 0 {f(HOUSING[2]/2)}" rpy="0 0 0"/>'
             f'<geometry><box size="{fv(HOUSING)}"/></geometry><material name="dark"/></visual>')
    L.append(f'    <visual><origin xyz="0 0 {f(HOUSING[2] + CELL_PROTRUDE/2)}" rpy="0 0 0"/>'
             f'<geometry><box size="{f(N_COLS*CELL_PITCH)} {f(N_ROWS*CELL_PITCH)} {f(CELL_PROTRUDE)}"/>'
             f'</geometry><material name="pad_grey"/></visual>')
    L.append('  </link>')
    L.append(f'  <joint name="wts_pad_joint" type="fixed"><parent link="{parent}"/><child link="wts_pad"/>')
    L.append(f'    <origin xyz="0 0 0" rpy="0 0 {f(yaw)}"/></joint>')
    L.append('  <link name="sensor"/>')
    L.append('  <joint name="sensor_joint" type="fixed"><parent link="wts_pad"/><child link="sensor"/>')
    L.append(f'    <origin xyz="0 0 {f(SENSOR_Z)}" rpy="0 0 0"/></joint>')
    return L


# --------------------------------------------------------------------------------------
# MJCF
# --------------------------------------------------------------------------------------
AXIS_QUAT = {"z": (1.0, 0.0, 0.0, 0.0),
             "y": (math.cos(PI / 4), math.sin(PI / 4), 0.0, 0.0),   # Rx(pi/2) maps z -> -y
             "x": (math.cos(PI / 4), 0.0, math.sin(PI / 4), 0.0)}


def mjcf_text():
    L = ['<!-- Generated by static/build_models.py: do not edit by hand. -->',
         '<!-- KUKA LWR 4+ with a Weiss WTS-0614 pad (plant). Include from a scene. -->',
         '<mujoco model="lwr4plus">',
         '  <compiler angle="radian" autolimits="true"/>',
         '  <default>',
         '    <default class="lwr_visual">',
         '      <geom contype="0" conaffinity="0" group="1" material="kuka_orange"/>',
         '    </default>',
         f'    <default class="lwr_joint"><joint damping="{f(JOINT_DAMPING)}" armature="{f(JOINT_ARMATURE)}" limited="true"/></default>',
         *cover_default(),
         '  </default>',
         '  <asset>',
         f'    <material name="kuka_orange" rgba="{fv(ORANGE)}"/>',
         f'    <material name="pad_grey" rgba="{fv(GREY)}"/>',
         f'    <material name="lwr_dark" rgba="{fv(DARK)}"/>',
         '  </asset>',
         '  <worldbody>']
    ind = "    "

    def inertial(m, com, I):
        return f'<inertial pos="{fv(com)}" mass="{f(m)}" diaginertia="{fv(I)}"/>'

    L.append(f'{ind}<body name="lwr_base" pos="0 0 0">')
    ind += "  "
    L.append(f'{ind}{inertial(BASE_MASS, (0, 0, 0.05), cylinder_inertia(BASE_MASS, "z", 0.07, 0.1))}')
    L.append(f'{ind}<geom class="lwr_visual" type="cylinder" size="0.07 0.05" pos="0 0 0.05" material="lwr_dark"/>')
    pos, quat = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
    for i in range(1, 8):
        m, com, ax, r, h = LINKS[i - 1]
        L.append(f'{ind}<body name="lwr_link_{i}" pos="{fv(pos)}" quat="{fv(quat)}">')
        ind += "  "
        L.append(f'{ind}{inertial(m, com, cylinder_inertia(m, ax, r, h))}')
        L.append(f'{ind}<joint name="lwr_joint_{i}" class="lwr_joint" type="hinge" axis="0 0 1" '
                 f'range="{f(-Q_LIMIT[i-1])} {f(Q_LIMIT[i-1])}"/>')
        for (sax, c, sr, sh) in visual_segments(i):
            L.append(f'{ind}<geom class="lwr_visual" type="cylinder" size="{f(sr)} {f(sh/2)}" '
                     f'pos="{fv(c)}" quat="{fv(AXIS_QUAT[sax])}"/>')
        a = DH_ALPHA[i - 1]
        pos, quat = (0.0, 0.0, DH_D[i - 1]), (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
    # flange and pad inside link 7
    L.append(f'{ind}<body name="flange" pos="0 0 {f(FLANGE_D + DH_D[6])}">')
    ind += "  "
    L += pad_mjcf(ind, PAD_YAW)
    ind += "  "
    for _ in range(10):
        if ind == "    ":
            break
        ind = ind[:-2]
        L.append(f'{ind}</body>')
    L.append('  </worldbody>')
    L.append('  <actuator>')
    for i in range(1, 8):
        t = TAU_LIMIT[i - 1]
        L.append(f'    <motor name="tau_{i}" joint="lwr_joint_{i}" gear="1" ctrlrange="{f(-t)} {f(t)}"/>')
    L.append('  </actuator>')
    L.append('</mujoco>')
    return "\n".join(L) + "\n"


def cover_default():
    """The ``cover`` default class of the pad's colliding tiles (inside ``<default>``)."""
    return ['    <default class="cover">',
            '      <geom type="box" material="pad_grey" group="2"',  # each tile's size: pad_mjcf (COVER_SEAMS_X)
            f'            contype="1" conaffinity="1" condim="3" priority="1" friction="{fv(COVER_FRICTION)}"',
            f'            solref="{fv(COVER_SOLREF)}" solimp="{fv(COVER_SOLIMP)}"/>',
            '    </default>']


def pad_mjcf(ind, yaw, dark="lwr_dark", gravcomp=None):
    """The WTS pad body (housing, {s} site, cover tiles) at indentation ``ind``, turned by ``yaw``
    about the flange z axis, left open (the caller closes it); materials ``dark`` and ``pad_grey``."""
    g = "" if gravcomp is None else f' gravcomp="{f(gravcomp)}"'
    L = [f'{ind}<body name="wts_pad" pos="0 0 0" quat="{f(math.cos(yaw/2))} 0 0 {f(math.sin(yaw/2))}"{g}>']
    ind += "  "
    L.append(f'{ind}<inertial pos="{fv(PAD_COM)}" mass="{f(PAD_MASS)}" diaginertia="{fv(PAD_INERTIA)}"/>')
    L.append(f'{ind}<geom name="wts_housing" type="box" size="{fv([x/2 for x in HOUSING])}" '
             f'pos="0 0 {f(HOUSING[2]/2)}" contype="0" conaffinity="0" group="1" material="{dark}"/>')
    L.append(f'{ind}<site name="sensor" pos="0 0 {f(SENSOR_Z)}" size="0.002" rgba="0 0.6 1 1"/>')
    ty = COVER[1] / COVER_TILES[1]
    seams = S.COVER_SEAMS_X
    for a in range(COVER_TILES[0]):
        x, hx = (seams[a] + seams[a + 1]) / 2, (seams[a + 1] - seams[a]) / 2
        for b in range(COVER_TILES[1]):
            y = (b + 0.5) * ty - COVER[1] / 2
            L.append(f'{ind}<geom name="wts_cover_{a}_{b}" class="cover" pos="{f(x)} {f(y)} {f(SENSOR_Z - COVER[2] / 2)}" '
                     f'size="{f(hx)} {f(ty / 2)} {f(COVER[2] / 2)}"/>')
    return L


def scene_text(name, comment, bodies, assets="", option_extra="", option_attrs="", table_geom_attrs="", custom=""):
    """A scene: the arm, floor, table and light, with ``bodies`` inside the worldbody."""
    tx, ty = TABLE_CENTER_XY
    hx, hy = TABLE_HALF_XY
    return f"""<!-- Generated by static/build_models.py: do not edit by hand. -->
<!-- {comment} -->
<mujoco model="{name}">
  <include file="../lwr4plus.xml"/>
  <option timestep="{f(S.TIMESTEP)}" integrator="implicitfast" cone="pyramidal"{option_attrs}>{option_extra}</option>
  <size nuser_geom="4"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.32 0.35" rgb2="0.25 0.27 0.3" width="256" height="256"/>
    <material name="floor_mat" texture="grid" texrepeat="8 8"/>
    <material name="table_mat" rgba="0.6 0.5 0.38 1"/>
    <material name="rod_mat" rgba="0.75 0.75 0.8 1"/>
    <material name="object_mat" rgba="0.35 0.55 0.85 1"/>{assets}
  </asset>
  <worldbody>
    <light name="key" pos="0.5 -0.5 2.0" dir="0 0.2 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor_mat"/>
    <body name="table" pos="{f(tx)} {f(ty)} {f(TABLE_TOP_Z/2)}">
      <geom name="table_top" type="box" size="{f(hx)} {f(hy)} {f(TABLE_TOP_Z/2)}" material="table_mat" friction="1 0.005 0.0001"{table_geom_attrs}/>
    </body>
{bodies}
  </worldbody>{custom}
</mujoco>
"""


def scene_rod_text():
    half_cyl = ROD_LENGTH / 2 - ROD_RADIUS
    cx, cy, cz = ROD_CENTER
    bodies = f"""    <body name="rod_body" pos="{f(cx)} {f(cy)} {f(cz)}">
      <geom name="rod" type="capsule" size="{f(ROD_RADIUS)}" fromto="0 {f(-half_cyl)} 0 0 {f(half_cyl)} 0" material="rod_mat"/>
    </body>"""
    return scene_text("rod_on_table", f"Fixed rigid rod (capsule r={ROD_RADIUS} m, overall length {ROD_LENGTH} m along world y) on a table.", bodies)


def scene_rod_drift_text():
    """Task gaussian-drift: the rod of rod_on_table on a slide along {g}x, driven by a position
    actuator (the scene script moves it); no contact with the table, the slide holds it up."""
    half_cyl = ROD_LENGTH / 2 - ROD_RADIUS
    cx, cy, cz = ROD_CENTER
    kp, m, r = S.ROD_DRIFT_KP, S.ROD_DRIFT_MASS_KG, S.ROD_DRIFT_RANGE_M
    kv = 2.0 * math.sqrt(kp * m)  # critically damped on its own mass
    bodies = f"""    <body name="rod_body" pos="{f(cx)} {f(cy)} {f(cz)}">
      <joint name="rod_drift_slide" type="slide" axis="1 0 0" range="{f(-r)} {f(r)}"/>
      <geom name="rod" type="capsule" size="{f(ROD_RADIUS)}" fromto="0 {f(-half_cyl)} 0 0 {f(half_cyl)} 0" mass="{f(m)}"
            material="rod_mat"/>
    </body>"""
    extra = f"""
  <contact>
    <exclude body1="table" body2="rod_body"/>
  </contact>
  <actuator>
    <position name="rod_drift_drive" joint="rod_drift_slide" kp="{f(kp)}" kv="{f(kv)}" ctrlrange="{f(-r)} {f(r)}"/>
  </actuator>"""
    return scene_text("rod_drift", f"The rod of rod_on_table on a slide along world x (position actuator kp {kp:g} N/m): "
                      "it drifts across itself under the pad.", bodies).replace(
        "  </worldbody>\n</mujoco>", "  </worldbody>" + extra + "\n</mujoco>")


def scene_short_bar_text():
    r, L = S.SHORT_BAR_RADIUS_M, S.SHORT_BAR_LENGTH_M
    cy = S.SHORT_BAR_END_Y - L / 2
    half_cyl = L / 2 - r
    bodies = f"""    <body name="bar" pos="{f(ROD_CENTER[0])} {f(cy)} {f(TABLE_TOP_Z + r)}">
      <geom name="bar" type="capsule" size="{f(r)}" fromto="0 {f(-half_cyl)} 0 0 {f(half_cyl)} 0" material="rod_mat"/>
    </body>"""
    return scene_text("short_bar", f"Fixed rigid bar (capsule r={r} m, {L} m along world y) shorter than the pad; "
                      f"its +y end at y = {S.SHORT_BAR_END_Y} m lies under the pad.", bodies)


def scene_cantilever_text():
    r, L, n = S.CANTILEVER_RADIUS_M, S.CANTILEVER_SEGMENT_M, S.CANTILEVER_SEGMENTS
    k_h = S.CANTILEVER_EI / L
    z = TABLE_TOP_Z + S.CANTILEVER_HEIGHT_M  # the rod stands above the table: room to bend
    lines = [f'    <body name="clamp" pos="{f(S.CANTILEVER_X)} {f(S.CANTILEVER_CLAMP_Y)} {f(z)}">',
             f'      <geom name="clamp_block" type="box" size="0.015 0.012 0.015" pos="0 -0.012 0" rgba="0.3 0.3 0.32 1"'
             f' contype="0" conaffinity="0"/>']
    ind = "      "
    for i in range(n):
        pos = "0 0 0" if i == 0 else f"0 {f(L)} 0"
        lines.append(f'{ind}<body name="rod_seg_{i}" pos="{pos}" gravcomp="1">')
        ind += "  "
        lines.append(f'{ind}<joint name="rod_hinge_{i}" type="hinge" axis="1 0 0" stiffness="{f(k_h)}" '
                     f'damping="{f(S.CANTILEVER_DAMPING)}" armature="{f(S.CANTILEVER_ARMATURE)}"/>')
        # contype 2 / conaffinity 1: the segments touch the pad's cover (contype 1) but not each other
        lines.append(f'{ind}<geom name="rod_seg_{i}" type="capsule" size="{f(r)}" fromto="0 0 0 0 {f(L)} 0" '
                     f'mass="{f(S.CANTILEVER_SEGMENT_MASS)}" material="rod_mat" contype="2" conaffinity="1"/>')
    for _ in range(n):
        ind = ind[:-2]
        lines.append(f"{ind}</body>")
    lines.append("    </body>")
    return scene_text("cantilever_rod", f"A rod clamped at y = {S.CANTILEVER_CLAMP_Y} m: {n} capsule segments of "
                      f"{L} m with hinge stiffness EI/L = {k_h:g} N m/rad (EI = {S.CANTILEVER_EI} N m^2).",
                      "\n".join(lines))


def ellipse_mesh_vertices():
    a, b = S.ELLIPSE_AXES_M[0] / 2, S.ELLIPSE_AXES_M[1] / 2
    hl = S.ELLIPSE_LENGTH_M / 2
    th = np.linspace(0.0, 2 * PI, S.ELLIPSE_FACETS, endpoint=False)
    ring = np.stack([np.zeros_like(th), a * np.cos(th), b * np.sin(th)], axis=1)  # axis along x, major along y
    return np.vstack([ring + [-hl, 0, 0], ring + [hl, 0, 0]])


def scene_ellipse_text():
    a, b = S.ELLIPSE_AXES_M[0] / 2, S.ELLIPSE_AXES_M[1] / 2
    verts = " ".join(fv(v) for v in ellipse_mesh_vertices())
    assets = f'\n    <mesh name="ellipse_mesh" vertex="{verts}"/>'
    # The cylinder rests on a plane at the table's height (plane-mesh contacts keep its axis level)
    # rather than on the table box (box-mesh gives one contact); the box then collides with nothing.
    bodies = f"""    <geom name="table_surface" type="plane" pos="{f(TABLE_CENTER_XY[0])} {f(TABLE_CENTER_XY[1])} {f(TABLE_TOP_Z)}"
          size="{f(TABLE_HALF_XY[0])} {f(TABLE_HALF_XY[1])} 0.01" rgba="0 0 0 0" friction="1 0.005 0.0001"
          solref="{fv(S.ELLIPSE_SOLREF)}" solimp="{fv(S.ELLIPSE_SOLIMP)}"/>
    <body name="ellipse" pos="{f(ROD_CENTER[0])} {f(S.ELLIPSE_CENTER_Y)} {f(TABLE_TOP_Z + b)}">
      <freejoint name="ellipse_free"/>
      <geom name="ellipse" type="mesh" mesh="ellipse_mesh" mass="{f(S.ELLIPSE_MASS)}" material="object_mat"
            friction="1 0.005 0.0001" solref="{fv(S.ELLIPSE_SOLREF)}" solimp="{fv(S.ELLIPSE_SOLIMP)}"
            user="{S.SDF_USER_ELLIPTIC_CYLINDER} {f(a)} {f(b)} {f(S.ELLIPSE_LENGTH_M / 2)}"/>
    </body>"""
    return scene_text("ellipse_on_table", f"An elliptic cylinder (full axes {S.ELLIPSE_AXES_M[0]} and "
                      f"{S.ELLIPSE_AXES_M[1]} m, length {S.ELLIPSE_LENGTH_M} m along world x) free to roll on the table.",
                      bodies, assets, option_attrs=' noslip_iterations="2"',
                      table_geom_attrs=' contype="2" conaffinity="2"')


def scene_flat_block_text():
    hx, hy, hz = S.FLAT_BLOCK_HALF_M
    cx, cy, cz = S.FLAT_BLOCK_CENTER
    bodies = f"""    <body name="flat_block" pos="{f(cx)} {f(cy)} {f(cz)}">
      <geom name="flat_block" type="box" size="{f(hx)} {f(hy)} {f(hz)}" material="rod_mat"/>
    </body>"""
    return scene_text("flat_block", f"A fixed block with a flat top of {2e3 * hx:g} x {2e3 * hy:g} mm, smaller than the pad.",
                      bodies)


def scene_foam_text():
    hx, hy, hz = S.FOAM_HALF_M
    cx, cy, cz = S.FOAM_CENTER
    bodies = f"""    <body name="foam" pos="{f(cx)} {f(cy)} {f(cz)}">
      <geom name="foam" type="box" size="{f(hx)} {f(hy)} {f(hz)}" rgba="0.85 0.8 0.35 1" priority="2"
            solref="{fv(S.FOAM_SOLREF)}" solimp="{fv(S.FOAM_SOLIMP)}" friction="{fv(S.FOAM_FRICTION)}"/>
    </body>"""
    return scene_text("foam_block", f"A deformable foam block {2e3 * hx:g} x {2e3 * hy:g} x {2e3 * hz:g} mm: a soft "
                      "contact law (priority 2 over the cover) the pad sinks into.", bodies)


def scene_metal_bar_text():
    r, L = S.METAL_BAR_RADIUS_M, S.METAL_BAR_LENGTH_M
    cx, cy, cz = S.METAL_BAR_CENTER
    half_cyl = L / 2 - r
    bodies = f"""    <body name="metal_bar" pos="{f(cx)} {f(cy)} {f(cz)}" euler="0 0 {f(math.radians(S.METAL_BAR_YAW_DEG))}">
      <geom name="metal_bar" type="capsule" size="{f(r)}" fromto="0 {f(-half_cyl)} 0 0 {f(half_cyl)} 0" material="rod_mat"/>
    </body>"""
    return scene_text("metal_bar", f"A fixed round metal bar (capsule r={r} m, {L} m) along world y turned by "
                      f"{S.METAL_BAR_YAW_DEG:g} deg about z.", bodies)
# -- active touch: laminae and ridges (backends/sim_model.py) ------------------------------------
def _lamina_z():
    return TABLE_TOP_Z + S.LAMINA_THICKNESS_M / 2


def scene_edge_plate_text():
    hx, hy = S.EDGE_PLATE_HALF_M
    x = S.EDGE_PLATE_EDGE_X + hx
    bodies = f"""    <body name="plate" pos="{f(x)} 0 {f(_lamina_z())}">
      <geom name="plate" type="box" size="{f(hx)} {f(hy)} {f(S.LAMINA_THICKNESS_M / 2)}" material="object_mat"/>
    </body>"""
    return scene_text("edge_plate", f"A {S.LAMINA_THICKNESS_M * 1e3:g} mm plate with a straight edge along world y at "
                      f"x = {S.EDGE_PLATE_EDGE_X} m: the active-touch training edge.", bodies)


def scene_disk_text():
    cx, cy = S.DISK_CENTER_XY
    bodies = f"""    <body name="disk" pos="{f(cx)} {f(cy)} {f(_lamina_z())}">
      <geom name="disk" type="cylinder" size="{f(S.DISK_RADIUS_M)} {f(S.LAMINA_THICKNESS_M / 2)}" material="object_mat"/>
    </body>"""
    return scene_text("disk_on_table", f"A disk of diameter {2e3 * S.DISK_RADIUS_M:g} mm, {S.LAMINA_THICKNESS_M * 1e3:g} mm "
                      "thick, on the table (active touch).", bodies, option_extra='<flag multiccd="enable"/>')


def scene_volute_text():
    """The volute lamina from convex pieces (MuJoCo collides convex geoms): a quarter-disk prism per
    quarter turn (a convex mesh: the arc's centre and its points) and the square between the four
    centres (a box); the sensor sees the whole plate's outline (custom numeric, SDF kind lamina)."""
    cx, cy = S.VOLUTE_CENTER_XY
    h = S.LAMINA_THICKNESS_M / 2
    cs = S.volute_centres()
    assets, geoms = [], []
    user = f'user="{S.SDF_USER_LAMINA} {f(h)} 0 0"'
    for k in range(len(S.VOLUTE_RADII_M)):
        ring = np.vstack([cs[k:k + 1], S.volute_arc(k)])
        verts = np.vstack([np.column_stack([ring, np.full(len(ring), z)]) for z in (-h, h)])
        assets.append(f'\n    <mesh name="volute_mesh_{k}" vertex="{" ".join(fv(v) for v in verts)}"/>')
        geoms.append(f'      <geom name="volute_{k}" type="mesh" mesh="volute_mesh_{k}" material="object_mat" {user}/>')
    lo, hi = cs.min(axis=0), cs.max(axis=0)  # the square of the centres
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    geoms.append(f'      <geom name="volute_core" type="box" pos="{f(mid[0])} {f(mid[1])} 0" '
                 f'size="{f(half[0])} {f(half[1])} {f(h)}" material="object_mat" {user}/>')
    outline = " ".join(fv(v) for v in S.volute_outline())
    bodies = f'    <body name="volute" pos="{f(cx)} {f(cy)} {f(_lamina_z())}">\n' + "\n".join(geoms) + "\n    </body>"
    custom = f'\n  <custom>\n    <numeric name="lamina_outline_volute" data="{outline}"/>\n  </custom>'

    radii = ", ".join(f"{1e3 * r:g}" for r in S.VOLUTE_RADII_M)
    return scene_text("volute_on_table", f"A volute lamina {S.LAMINA_THICKNESS_M * 1e3:g} mm thick: quarter turns of "
                      f"radius {radii} mm, tangent-continuous, closed by a straight step (active touch).",
                      bodies, "".join(assets), option_extra='<flag multiccd="enable"/>', custom=custom)


def _ridge_text(name, comment):
    """Capsules of radius RIDGE_WIDTH / 2 lying on the table along the ridge's centre line."""
    r, z = S.RIDGE_WIDTH_M / 2, TABLE_TOP_Z + S.RIDGE_WIDTH_M / 2
    geoms = [f'      <geom name="ridge_{i}" type="capsule" size="{f(r)}" fromto="{f(a[0])} {f(a[1])} {f(z)} {f(b[0])} {f(b[1])} {f(z)}" material="object_mat"/>'
             for i, (a, b) in enumerate(S.ridge_segments(S.ridge_curve(name)))]
    bodies = '    <body name="ridge" pos="0 0 0">\n' + "\n".join(geoms) + "\n    </body>"
    return scene_text(name, comment, bodies)


def scene_ridge_straight_text():
    return _ridge_text("ridge_straight", f"A straight ridge {S.RIDGE_WIDTH_M * 1e3:g} mm wide along world y at x = "
                       f"{S.RIDGE_STRAIGHT_X} m: the active-touch training ridge.")


def scene_ridge_circle_text():
    return _ridge_text("ridge_circle", f"A circular ridge {S.RIDGE_WIDTH_M * 1e3:g} mm wide, radius "
                       f"{S.RIDGE_CIRCLE_RADIUS_M * 1e3:g} mm (active touch).")


def scene_ridge_spiral_text():
    return _ridge_text("ridge_spiral", f"A spiral ridge {S.RIDGE_WIDTH_M * 1e3:g} mm wide, turns "
                       f"{S.RIDGE_SPIRAL_PITCH_M * 1e3:g} mm apart, radius {S.RIDGE_SPIRAL_START_R_M * 1e3:g} mm at the "
                       f"task's start, from {S.RIDGE_SPIRAL_BEFORE_DEG:g} deg before it to {S.RIDGE_SPIRAL_AFTER_DEG:g} deg "
                       "past it (active touch).")


def scene_tray_text():
    """Task tray-balance: a tray on a two-hinge bearing at its -y side (pitch spring preloaded
    upwards, roll free), a mass sliding across it along {g}x (a position actuator the plant's
    script drives, backends/sim_scripts.py), the pad pressing on its free side."""
    bx, by, bz = S.TRAY_BEARING
    hx, hy, hz = S.TRAY_HALF
    m, k = S.TRAY_MASS_MOVING, S.TRAY_PITCH_STIFFNESS
    c = S.TRAY_MASS_SIZE
    bodies = f"""    <body name="tray_bearing" pos="{f(bx)} {f(by)} {f(bz)}">
      <geom name="bearing_block" type="box" size="0.012 0.012 0.012" pos="0 -0.012 -0.004" rgba="0.3 0.3 0.32 1"
            contype="0" conaffinity="0"/>
      <body name="tray">
        <joint name="tray_pitch" type="hinge" axis="1 0 0" stiffness="{f(k)}" springref="{f(S.tray_pitch_springref())}"
               damping="0.5" range="-0.3 0.3"/>
        <joint name="tray_roll" type="hinge" axis="0 1 0" damping="0.05" range="-0.35 0.35"/>
        <geom name="tray" type="box" size="{f(hx)} {f(hy)} {f(hz)}" pos="0 {f(hy)} 0" mass="{f(S.TRAY_MASS)}"
              material="object_mat" friction="0.3 0.005 0.0001"/>
        <body name="tray_mass" pos="0 {f(S.TRAY_MASS_Y - by)} {f(hz + c)}">
          <joint name="tray_mass_slide" type="slide" axis="1 0 0" range="{f(-hx + c)} {f(hx - c)}" damping="2"/>
          <geom name="tray_mass" type="box" size="{f(c)} {f(c)} {f(c)}" mass="{f(m)}" rgba="0.85 0.3 0.25 1"
                contype="0" conaffinity="0"/>
        </body>
      </body>
    </body>"""
    extra = f"""
  <actuator>
    <position name="tray_mass_drive" joint="tray_mass_slide" kp="200" kv="20" ctrlrange="{f(-hx + c)} {f(hx - c)}"/>
  </actuator>"""
    return scene_text("tray_hinged", f"A tray ({2*hx} x {2*hy} m) on a bearing at y = {by}: pitch spring "
                      f"{k} N m/rad preloaded to be level under {S.TRAY_PRESS_N} N at the pad, roll free; "
                      f"a {m} kg mass slides across it along x.", bodies).replace(
        "  </worldbody>\n</mujoco>", "  </worldbody>" + extra + "\n</mujoco>")


def terrain_cylinder_vertices():
    r, hl = S.TERRAIN_CYL_RADIUS, S.TERRAIN_CYL_LENGTH / 2
    th = np.linspace(0.0, 2 * PI, S.TERRAIN_FACETS, endpoint=False)
    ring = np.stack([np.zeros_like(th), r * np.cos(th), r * np.sin(th)], axis=1)
    return np.vstack([ring + [-hl, 0, 0], ring + [hl, 0, 0]])


def scene_terrain_text():
    """Task roll-terrain: a circular cylinder (axis along {g}x) on the table, bumps under its ends."""
    r = S.TERRAIN_CYL_RADIUS
    verts = " ".join(fv(v) for v in terrain_cylinder_vertices())
    assets = f'\n    <mesh name="terrain_cyl_mesh" vertex="{verts}"/>'
    cx, cy = ROD_CENTER[0], S.TERRAIN_CYL_CENTER_Y
    rr = S.TERRAIN_RAIL_RADIUS
    ys = np.arange(-S.TERRAIN_RAIL_HALF_LENGTH, S.TERRAIN_RAIL_HALF_LENGTH + 1e-9, S.TERRAIN_RAIL_STEP)
    rails = []
    for side in (+1, -1):
        z = TABLE_TOP_Z + rr + S.terrain_height(side, ys)
        x = cx + side * S.TERRAIN_RAIL_X
        for i in range(len(ys) - 1):
            rails.append(f'    <geom name="rail_{"p" if side > 0 else "m"}_{i}" type="capsule" size="{f(rr)}" '
                         f'fromto="{f(x)} {f(cy + ys[i])} {f(z[i])} {f(x)} {f(cy + ys[i + 1])} {f(z[i + 1])}" '
                         f'rgba="0.45 0.4 0.3 1" friction="1.5 0.005 0.0001" solref="{fv(S.ELLIPSE_SOLREF)}" '
                         f'solimp="{fv(S.ELLIPSE_SOLIMP)}"/>')
    z0 = TABLE_TOP_Z + 2 * rr + r  # at rest on the rails' flat start
    bodies = "\n".join(rails) + f"""
    <body name="terrain_cyl" pos="{f(cx)} {f(cy)} {f(z0)}">
      <freejoint name="terrain_cyl_free"/>
      <geom name="terrain_cyl" type="mesh" mesh="terrain_cyl_mesh" mass="{f(S.TERRAIN_CYL_MASS)}" material="object_mat"
            friction="1.5 0.005 0.0001" solref="{fv(S.ELLIPSE_SOLREF)}" solimp="{fv(S.ELLIPSE_SOLIMP)}"
            user="{S.SDF_USER_ELLIPTIC_CYLINDER} {f(r)} {f(r)} {f(S.TERRAIN_CYL_LENGTH / 2)}"/>
    </body>"""
    return scene_text("terrain_roll", f"A cylinder (r = {r} m, length {S.TERRAIN_CYL_LENGTH} m along x) free to roll "
                      f"along y on two rugged rails under its ends (x = +-{S.TERRAIN_RAIL_X} m).", bodies, assets)


def scene_curved_text():
    """Task surface-follow: a fixed capsule of radius CURVED_RADIUS along {g}x, its top under the pad."""
    R, hl = S.CURVED_RADIUS, S.CURVED_HALF_LENGTH
    zc = S.CURVED_TOP_Z - R
    bodies = f"""    <body name="curved" pos="{f(S.CURVED_AXIS_X)} 0 {f(zc)}">
      <geom name="curved" type="capsule" size="{f(R)}" fromto="{f(-hl)} 0 0 {f(hl)} 0 0" material="rod_mat"/>
    </body>"""
    return scene_text("curved_surface", f"A fixed cylinder (capsule r = {R} m along x, axis at z = {zc:.3f} m): "
                      f"its circular top, {S.CURVED_TOP_Z} m high, to follow.", bodies)


SCENES = {
    "rod_on_table": scene_rod_text,
    "rod_drift": scene_rod_drift_text,
    "short_bar": scene_short_bar_text,
    "cantilever_rod": scene_cantilever_text,
    "ellipse_on_table": scene_ellipse_text,
    "flat_block": scene_flat_block_text,
    "foam_block": scene_foam_text,
    "metal_bar": scene_metal_bar_text,
    "edge_plate": scene_edge_plate_text,
    "disk_on_table": scene_disk_text,
    "volute_on_table": scene_volute_text,
    "ridge_straight": scene_ridge_straight_text,
    "ridge_circle": scene_ridge_circle_text,
    "ridge_spiral": scene_ridge_spiral_text,
    "tray_hinged": scene_tray_text,
    "terrain_roll": scene_terrain_text,
    "curved_surface": scene_curved_text,
}


# --------------------------------------------------------------------------------------
# Home configuration by IK (Pinocchio on the generated URDF)
# --------------------------------------------------------------------------------------
def solve_home(urdf_path):
    """Newton IK for the home pose in the planar family q1 = q3 = 0 (6 x 6 exact solve).

    Seeds are elbow-up; returns the solution with the largest joint-limit margin, or None."""
    import pinocchio as pin
    model = pin.buildModelFromUrdf(urdf_path)
    data = model.createData()
    fid = model.getFrameId("sensor")
    target = pin.SE3(HOME_ROT, np.array(HOME_POS))
    lim = np.array(Q_LIMIT)
    idx = [0, 1, 3, 4, 5, 6]          # joint 3 held at 0
    best, best_margin = None, -1.0
    for q0 in ([0.0, -0.6, 0.0, 1.4, 0.0, -1.1, 0.0], [0.0, -0.9, 0.0, 1.6, 0.0, -0.6, 0.3]):
        q = np.array(q0)
        for _ in range(100):
            pin.framesForwardKinematics(model, data, q)
            err = pin.log6(data.oMf[fid].actInv(target)).vector  # LOCAL
            if np.linalg.norm(err) < 1e-14:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, idx]
            q[idx] += np.linalg.solve(J, err)
        q = (q + PI) % (2 * PI) - PI
        pin.framesForwardKinematics(model, data, q)
        err = np.linalg.norm(pin.log6(data.oMf[fid].actInv(target)).vector)
        margin = np.min(lim - np.abs(q)) / DEG
        elbow_up = data.oMi[4].translation[2] > data.oMi[6].translation[2]
        if err < 1e-10 and margin >= 20.0 and elbow_up and margin > best_margin:
            best, best_margin = q.copy(), margin
    return best


def main():
    os.makedirs(os.path.join(HERE, "scenes"), exist_ok=True)
    urdf_path = os.path.join(HERE, "lwr4plus.urdf")
    with open(urdf_path, "w") as fh:
        fh.write(urdf_text())
    with open(os.path.join(HERE, "lwr4plus.xml"), "w") as fh:
        fh.write(mjcf_text())
    for name, text in SCENES.items():
        with open(os.path.join(HERE, "scenes", f"{name}.xml"), "w") as fh:
            fh.write(text())
    print("wrote", urdf_path, "lwr4plus.xml", ", ".join(f"scenes/{n}.xml" for n in SCENES))
    try:
        q = solve_home(urdf_path)
    except ImportError:
        print("pinocchio not available: skipped IK", file=sys.stderr)
        return
    if q is None:
        print("IK: no home configuration satisfying the constraints", file=sys.stderr)
        sys.exit(1)
    print("Q_HOME = np.array([" + ", ".join(f"{x:.12f}" for x in q) + "])")
    print("Q_HOME (deg) =", np.round(np.degrees(q), 3))
    import build_irb120  # lazy: the other arm's generator imports this module's helpers
    import build_tactip  # lazy: the TacTip's pin layout, with the other generated files

    build_irb120.main()
    build_tactip.main()
    import build_finger  # lazy: the finger's generator imports this module's helpers

    build_finger.main()


if __name__ == "__main__":
    main()
