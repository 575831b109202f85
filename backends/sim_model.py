"""Plant-only parameters of the MuJoCo model: the rubber cover and the scenes (docs/method.md §11).

``static/build_models.py`` writes them into the MJCF; the simulated sensor and the tests read
them here. The robot itself (kinematics, limits, inertia) is described in ``console/model/robot.py``.

The rubber cover is the pad's only colliding geometry: ``COVER_TILES`` box tiles
``wts_cover_{a}_{b}`` over the active area (47.6 x 20.4 mm, 1 mm thick, outer face at
{s}z = 0), priority 1 so that their contact parameters win. Tiles rather than one box:
MuJoCo's box-capsule collision gives one box a single contact as soon as the rod is not
parallel to it, and the pad see-saws on it. The soft contact stiffens with depth (solimp),
so a fast press cannot punch through; friction 0.3 is the thin plastic film over the rubber.
Measured pressing the rod along the pad: 0.40 mm at 1.6 N, 0.55 mm at 5 N, 0.65 mm at 9.4 N;
across it 0.85 mm at 4.2 N.

The cover's compliance is lumped into MuJoCo's contact points: a line contact presses each tile
it lies on at the two ends of its segment on the tile (a flat face at the tile's corners), each
with the full per-contact law. Over a line along the pad that is a quadrature with the seams as
its nodes, weights 1, 2, 2, 2, 1. With even seams (4 tiles of 11.9 mm) it is the trapezoid rule,
whose second moment is 12.5 % more than the continuous rubber's (the simulated sensor's pressure
field): under a tilt the contacts' centre of pressure lay 8-11 % further out than the image's.
The inner seams at +-L / sqrt(24) = +-9.72 mm (``COVER_SEAMS_X``) make that second moment the
rubber's, L^2 / 12, with the same 8 contacts and so the same stiffness under an even press: the
image's CoP along the pad is now within 1-4 % of the contacts' under a held tilt of 1-4 mrad
(tests/test_sensor_no_truth.py, tests/test_sim_fidelity.py). More tiles would also shrink the
error (7 even tiles: 1-2 %) but add contacts and change the plant every task was validated on
(with 5, 7 or 8 tiles the step-coc-force block sticks on a CoP_x step, and with 7 or 8 tiles at
the quarter-pad law per contact scaled to the tile, rod-explore loses the rod or misreads its
stiffness). Across the pad (a line along {s}y held by one tile at its two ends, 20.4 mm apart)
the contacts' moment about {s}x is three times the rubber's. No seam placement fixes that with
tiles split along {s}y: weights 1, 2, 2, 2, 1 need 4 tiles across (seams at 0 and +-4.16 mm),
and a rod along the pad over a seam then touches two rows of tiles, doubling its contacts and
its stiffness; MuJoCo's box-capsule contacts on a rod that crosses a seam between rows at
0.2 rad (the edge-servo's rod) were also off by up to 1.5 mm. docs/sim-sensor.md has the figures.
"""
from __future__ import annotations

import os

import numpy as np

from console.model.rig import RobotDescription
from console.model.robot import MJCF_PATH, SCENE_DIR

# The seams between the tiles along {s}x, in {s} (m), from one end of the active area to the
# other. Not evenly spaced: each tile presses a line at its two ends, so a line along the pad
# is held at the seams with weights 1, 2, 2, 2, 1; with the inner seams at +-L / sqrt(24) that
# rule's second moment is the continuous rubber's, L^2 / 12 (docs/method.md §11, the cover), and
# the contacts' moment under a tilt is the rubber's. Even seams (11.9 mm) gave it 12.5 % more.
COVER_SEAMS_X = (-0.0238, -0.00972, 0.0, 0.00972, 0.0238)  # 9.72 mm = 47.6 mm / sqrt(24)
COVER_TILES = (len(COVER_SEAMS_X) - 1, 1)  # along {s}x (between the seams), {s}y
COVER_GEOMS = tuple(f"wts_cover_{a}_{b}" for a in range(COVER_TILES[0]) for b in range(COVER_TILES[1]))
COVER_SOLREF = (0.02, 1.0)  # time constant 20 ms, critically damped
COVER_SOLIMP = (0.02, 0.99, 0.004, 0.5, 2.0)  # soft at first touch, stiffening over 4 mm
COVER_FRICTION = (0.3, 0.005, 0.0001)
# the geoms a sensor's contact law lives on, by name: the WTS pad's cover tiles, the 4-joint finger's
# skin (static/build_finger.py: the cover's law on a curved tip); a scene's contact_stiffness_scale
# scales that law (backends/sim_scene.py)
COVER_NAME_PREFIXES = ("wts_cover_", "finger_skin", "biotac_skin_")

TIMESTEP = 0.001  # s, implicitfast integrator, pyramidal friction cones

# -- the ABB IRB 120's own servo in the plant (static/build_irb120.py; static/robots/abb-irb120.toml) --
# The arm takes joint position targets (MuJoCo position actuators): per joint a stiffness kp
# (N m/rad), a damping kv (N m s/rad, critical with the armature) and the rotor inertia reflected
# through the gear (kg m^2). ABB publishes none of them; these are an industrial servo's order of
# magnitude: a 5 N contact at 0.35 m deflects axes 1-3 by 0.1 mrad (0.03 mm at the pad), and every
# joint's servo frequency sqrt(kp / armature) stays near 50 Hz, well inside the 1 ms step.
# The servo compensates gravity and the declared tool load (the pad) itself: the arm's bodies are
# gravity-compensated in the plant (gravcomp), as ABB's dynamic model does on the real arm.
IRB120_SERVO_KP = (20000.0, 20000.0, 20000.0, 5000.0, 5000.0, 5000.0)
IRB120_ARMATURE = (0.2, 0.2, 0.2, 0.05, 0.05, 0.05)
IRB120_SERVO_KV = tuple(2.0 * (kp * a) ** 0.5 for kp, a in zip(IRB120_SERVO_KP, IRB120_ARMATURE))
IRB120_JOINT_DAMPING = 0.5  # N m s/rad, the gears' viscous friction

# -- scene rod_on_table ---------------------------------------------------------------------
TABLE_TOP_Z = 0.10
TABLE_CENTER_XY = (0.60, 0.0)
TABLE_HALF_XY = (0.30, 0.40)
ROD_RADIUS_M = 0.005
ROD_LENGTH_M = 0.30  # overall, caps included
ROD_CENTER = np.array([0.55, 0.0, TABLE_TOP_Z + ROD_RADIUS_M])

# -- scene rod_drift: the same rod on a slide along {g}x, driven (gaussian-drift) ----------------------
# The Gaussian-image paper's "indirect" case: the object moves under the finger. The rod slides
# across itself (along {g}x = {s}y at the pad's home) on a stiff position actuator the scene script
# drives (backends/sim_scripts.py); it does not touch the table (the slide carries its weight).
ROD_DRIFT_MASS_KG = 0.18  # a 300 mm steel rod of 5 mm radius
ROD_DRIFT_KP = 20000.0  # N/m: 3 N of friction moves it 0.15 mm
ROD_DRIFT_RANGE_M = 0.03


def scene_names() -> list[str]:
    """Scenes generated into ``static/scenes/`` (file stem = scene name)."""
    return sorted(f[:-4] for f in os.listdir(SCENE_DIR) if f.endswith(".xml"))


def scene_path(name: str) -> str:
    path = os.path.join(SCENE_DIR, f"{name}.xml")
    if not os.path.exists(path):
        raise ValueError(f"unknown scene {name!r}; valid: {', '.join(scene_names())}")
    return path


def scene_xml(name: str, robot: RobotDescription) -> str:
    """The scene ``name`` with ``robot``'s model file in place of the LWR 4+'s: a scene is the
    world (floor, table, objects); the arm it includes is the rig's (static/robots/<name>.toml)."""
    text = open(scene_path(name)).read()
    include = f'<include file="../{os.path.basename(MJCF_PATH)}"/>'
    if include not in text:
        raise ValueError(f"scene {name!r} does not include the arm as {include}")
    return text.replace(include, f'<include file="{robot.mjcf}"/>')

# -- scene short_bar: a rigid bar shorter than the pad, its +y end under the pad's centre -------
SHORT_BAR_RADIUS_M = 0.005
SHORT_BAR_LENGTH_M = 0.030  # overall, caps included (the pad's active length is 47.6 mm)
SHORT_BAR_END_Y = 0.005  # world y of the bar's +y end (the vertex the baseline rolls over)

# -- scene cantilever_rod: a rod clamped at one end, bending stiffness 3 EI / x^3 ----------------
# A chain of capsule segments with hinges about world x (vertical bending); hinge stiffness
# k_h = EI / L makes the discrete chain a cantilever of bending stiffness EI. EI is chosen so
# that k = 3 EI / x^3 falls from about 15 N/mm at x = 82 mm from the clamp to 0.15 N/mm at
# 382 mm (the edge-contact paper's figures); the rod's own weight is compensated (gravcomp).
CANTILEVER_RADIUS_M = 0.005
CANTILEVER_SEGMENT_M = 0.020
CANTILEVER_SEGMENTS = 22
CANTILEVER_EI = 3.6  # N m^2
CANTILEVER_CLAMP_Y = -0.232  # world y of the clamp; the rod extends towards +y
CANTILEVER_X = 0.45  # world x of the rod (10 cm nearer the robot than the home pose)
CANTILEVER_EXPLORE_FROM_M = 0.082  # exploration starts this far from the clamp (under the pad centre)
CANTILEVER_ARMATURE = 2e-3  # kg m^2 per hinge: keeps the stiff short segments stable at 1 ms
CANTILEVER_DAMPING = 0.3  # N m s / rad per hinge
CANTILEVER_SEGMENT_MASS = 0.010  # kg
CANTILEVER_HEIGHT_M = 0.05  # the rod's axis above the table top

# -- scene ellipse_on_table: an elliptic cylinder free to roll on the table ----------------------
ELLIPSE_AXES_M = (0.060, 0.022)  # full axes (major, minor): the edge-contact paper's object
ELLIPSE_LENGTH_M = 0.100  # along world x (the pad's {s}y at home)
ELLIPSE_MASS = 0.10
ELLIPSE_FACETS = 256  # vertices around the elliptic section of the convex mesh
ELLIPSE_CENTER_Y = 0.0
SDF_USER_ELLIPTIC_CYLINDER = 1  # geom user[0] marking a mesh as an elliptic cylinder for the sensor
# A firm contact law for the cylinder, its table and (through the task's scene options) the
# pad's cover, so that the contact lines stay narrow on its flat sides (radius of curvature
# a^2 / b = 82 mm at the minor axis: under the cover's soft law the pad sank 2.8 mm into it and
# the contact patch grew 40 mm wide, which no friction can roll), and friction does not creep
# (solimp near 1).
ELLIPSE_SOLREF = (0.004, 1.0)
ELLIPSE_SOLIMP = (0.98, 0.999, 0.001, 0.5, 2.0)

# -- scene flat_block: a small fixed block with a flat top, smaller than the pad (step-coc-force) --
# The pad presses the block's flat top; moving the pad moves the contact's centre on the pad, so
# CoP_x, CoP_y and f can each be stepped (ZMP paper 3.1, the CoC and force step responses).
FLAT_BLOCK_HALF_M = (0.006, 0.006, 0.005)  # half sizes: a 12 x 12 mm top, 10 mm tall
FLAT_BLOCK_CENTER = (0.55, 0.0, TABLE_TOP_Z + 0.005)

# -- scene foam_block: a deformable foam block (zmp-square-wave) --------------------------------------
# Shock-absorbing foam (ZMP paper Fig. 4): larger than the pad, its compliance a soft contact law
# (priority 2, so that its solref/solimp win over the cover's): the pad sinks millimetres into it,
# so tilting the pad about {s}y shifts the pressure along the pad while the whole pad stays in
# contact: DZMP_x = CoC_x - CoP_x moves with the moment about {s}y.
FOAM_HALF_M = (0.030, 0.045, 0.010)  # 60 (x) x 90 (y, along the pad) x 20 mm
FOAM_CENTER = (0.55, 0.0, TABLE_TOP_Z + 0.010)
FOAM_SOLREF = (0.02, 1.0)
FOAM_SOLIMP = (0.01, 0.99, 0.05, 0.5, 2.0)  # soft over the first 50 mm: the pad sinks millimetres (K from dmax, imp from the width)
FOAM_FRICTION = (0.8, 0.005, 0.0001)

# -- scene metal_bar: a long fixed round bar, yawed (bar-explore) ----------------------------------------
# A metal bar (capsule) along world y turned by METAL_BAR_YAW_DEG about z: the pad meets it tilted
# and turned, aligns (about {s}y on CoC/CoP_x, then on ZMP_x; about {s}z on alpha_z) and slides along.
METAL_BAR_RADIUS_M = 0.005
METAL_BAR_LENGTH_M = 0.260  # overall, caps included
METAL_BAR_YAW_DEG = 5.0
METAL_BAR_CENTER = (0.55, 0.05, TABLE_TOP_Z + 0.005)


def metal_bar_top_line() -> tuple[np.ndarray, np.ndarray]:
    """The bar's top edge in {g}: the segment along its top between the caps' centres (m)."""
    h = METAL_BAR_LENGTH_M / 2 - METAL_BAR_RADIUS_M
    yaw = np.radians(METAL_BAR_YAW_DEG)
    axis = np.array([-np.sin(yaw), np.cos(yaw), 0.0])  # the bar's axis (world y turned about z)
    top = np.asarray(METAL_BAR_CENTER, float) + [0.0, 0.0, METAL_BAR_RADIUS_M]
    return top - h * axis, top + h * axis
# -- active touch (docs/method.md §6, last row): laminae and raised ridges on the table ---------
# Laminae are 5 mm plates lying on the table; the pad taps their top face across their edge.
# Ridges are 5 mm wide, 5 mm high rounded ridges (a chain of capsules along the curve) on the table. The scenes
# use MuJoCo's multi-point convex collision (multiccd) so that a flat tap on a cylinder gets a
# contact patch, not one point.
LAMINA_THICKNESS_M = 0.005
DISK_RADIUS_M = 0.055  # the paper's 110 mm disk
DISK_CENTER_XY = (0.55, 0.0)
EDGE_PLATE_EDGE_X = 0.50  # training plate: its straight edge runs along world y at this x
EDGE_PLATE_HALF_M = (0.06, 0.09)  # half extents (x, y); the plate lies at x > the edge
VOLUTE_RADII_M = (0.020, 0.030, 0.040, 0.050)  # quarter turns of growing radius (docs/method.md §10)
VOLUTE_CENTER_XY = (0.535, 0.015)  # the centre of the first (20 mm) quarter turn: the lamina's box centred on (0.55, 0)
VOLUTE_ARC_STEP_DEG = 2.0  # outline and meshes sample the arcs every 2 deg (chord sag under 0.01 mm)
SDF_USER_LAMINA = 2  # geom user[0] marking a geom as part of a lamina whose outline is the body's custom numeric


def volute_centres() -> np.ndarray:
    """The arcs' centres (4, 2) in the volute's body frame (origin = the first centre). Quarter
    turn k spans the angles [90 k, 90 (k + 1)] deg about centre k with radius VOLUTE_RADII_M[k];
    consecutive arcs share their normal at the junction (tangent-continuous), so each centre moves
    by the radius step along it: c_k+1 = c_k - (r_k+1 - r_k) u(90 (k + 1) deg)."""
    c = [np.zeros(2)]
    for k in range(1, len(VOLUTE_RADII_M)):
        a = np.radians(90.0 * k)
        c.append(c[-1] - (VOLUTE_RADII_M[k] - VOLUTE_RADII_M[k - 1]) * np.array([np.cos(a), np.sin(a)]))
    return np.array(c)


def volute_arc(k: int) -> np.ndarray:
    """Points (n, 2) of quarter turn k in the body frame, counter-clockwise, every VOLUTE_ARC_STEP_DEG."""
    n = int(round(90.0 / VOLUTE_ARC_STEP_DEG))
    a = np.radians(90.0 * k + np.linspace(0.0, 90.0, n + 1))
    return volute_centres()[k] + VOLUTE_RADII_M[k] * np.stack([np.cos(a), np.sin(a)], 1)


def volute_outline() -> np.ndarray:
    """The volute lamina's outline (n, 2) in its body frame, counter-clockwise, not closed (the last
    point joins the first): the four quarter turns, then the straight step from the end of the
    50 mm turn back to the start of the 20 mm one (a radial face of length r_3 + (c_3 - c_0) . x - r_0)."""
    return np.vstack([volute_arc(0)] + [volute_arc(k)[1:] for k in range(1, len(VOLUTE_RADII_M))])
RIDGE_WIDTH_M = 0.005
RIDGE_HEIGHT_M = 0.005  # a ridge is a chain of capsules of radius 2.5 mm lying on the table
RIDGE_CIRCLE_RADIUS_M = 0.050
RIDGE_CENTER_XY = (0.55, 0.0)
# The spiral ridge (the paper's Fig. 10): turns RIDGE_SPIRAL_PITCH_M apart (the scene option
# ``spiral.turn_spacing_mm`` rebuilds it with another spacing, backends/sim_scene.py), growing
# counter-clockwise about RIDGE_CENTER_XY. It is laid out from the task's start: radius
# RIDGE_SPIRAL_START_R_M at polar angle RIDGE_SPIRAL_START_DEG whatever the spacing (so one start pose
# serves every spacing), beginning RIDGE_SPIRAL_BEFORE_DEG before it and running RIDGE_SPIRAL_AFTER_DEG
# past it (the paper's 810 deg and a margin). The start radius keeps the pad's 47.6 mm length, which
# lies along the ridge (docs/method.md §10, decision 21), on one turn: at 60 mm the turn curves 4.9 mm
# off the pad's centre line at its ends and the next turn out stays off the pad.
RIDGE_SPIRAL_PITCH_M = 0.015  # the paper's: turns 15 mm apart
RIDGE_SPIRAL_START_R_M = 0.060
RIDGE_SPIRAL_START_DEG = 210.0
RIDGE_SPIRAL_BEFORE_DEG = 30.0
RIDGE_SPIRAL_AFTER_DEG = 900.0
RIDGE_SEGMENT_M = 0.008  # capsule segments along the ridge (chord sag under 0.2 mm)
RIDGE_STRAIGHT_X = 0.50  # training ridge: straight along world y at this x
RIDGE_SAMPLE_M = 0.0005  # the centre lines are sampled every 0.5 mm


def spiral_curve(pitch_m: float = RIDGE_SPIRAL_PITCH_M) -> tuple[np.ndarray, np.ndarray]:
    """The spiral ridge's centre line (n, 2) in {g}, sampled every 0.5 mm, and the angle (n,) along it
    in degrees from the task's start (negative before it): r = r_start + pitch (psi - psi_start) / 360."""
    if not (np.isfinite(pitch_m) and pitch_m > 0):
        raise ValueError(f"spiral turn spacing must be a positive number of metres, got {pitch_m!r}")
    cx, cy = RIDGE_CENTER_XY
    span = np.radians(RIDGE_SPIRAL_BEFORE_DEG + RIDGE_SPIRAL_AFTER_DEG)
    r_max = RIDGE_SPIRAL_START_R_M + pitch_m * RIDGE_SPIRAL_AFTER_DEG / 360.0
    n = int(span * r_max / RIDGE_SAMPLE_M) + 1
    along = np.linspace(-RIDGE_SPIRAL_BEFORE_DEG, RIDGE_SPIRAL_AFTER_DEG, n)
    r = RIDGE_SPIRAL_START_R_M + pitch_m * along / 360.0
    if r.min() <= 0:
        raise ValueError(f"spiral turn spacing {1e3 * pitch_m:g} mm: the ridge would pass its centre")
    psi = np.radians(RIDGE_SPIRAL_START_DEG + along)
    return np.stack([cx + r * np.cos(psi), cy + r * np.sin(psi)], 1), along


def ridge_segments(line: np.ndarray) -> np.ndarray:
    """The capsules (m, 2, 2) that lay a ridge along ``line`` (sampled every 0.5 mm): chords of
    RIDGE_SEGMENT_M, the last one ending at the line's end."""
    step = max(1, int(round(RIDGE_SEGMENT_M / RIDGE_SAMPLE_M)))
    pts = line[::step]
    if (len(line) - 1) % step:
        pts = np.vstack([pts, line[-1:]])
    return np.stack([pts[:-1], pts[1:]], 1)


def ridge_curve(name: str, spiral_pitch_m: float = RIDGE_SPIRAL_PITCH_M) -> np.ndarray:
    """The centre line (n, 2) in {g} of the ridge scene ``name`` (ridge_straight, ridge_circle,
    ridge_spiral with its turns ``spiral_pitch_m`` apart), sampled every 0.5 mm: the scene builder
    puts capsules on it, the truth reads it."""
    cx, cy = RIDGE_CENTER_XY
    if name == "ridge_straight":
        y = np.arange(-0.09, 0.0901, RIDGE_SAMPLE_M)
        return np.stack([np.full_like(y, RIDGE_STRAIGHT_X), y], 1)
    if name == "ridge_circle":
        a = np.linspace(0.0, 2 * np.pi, int(2 * np.pi * RIDGE_CIRCLE_RADIUS_M / RIDGE_SAMPLE_M) + 1)
        return np.stack([cx + RIDGE_CIRCLE_RADIUS_M * np.cos(a), cy + RIDGE_CIRCLE_RADIUS_M * np.sin(a)], 1)
    if name == "ridge_spiral":
        return spiral_curve(spiral_pitch_m)[0]
    raise ValueError(f"no ridge scene {name!r}")
# -- scene tray_hinged: a tray on a bearing at one side, pressed up against the pad at the other ---
# (ZMP paper section 3.2.3, docs/method.md §6.) The bearing is two hinges at the tray's -y side:
# pitch about {g}x, a torsion spring preloaded upwards (the pad faces down at the home posture, so
# the tray's free side is pressed up against it, like a lid held shut), and roll about {g}y, free.
# A mass slides across the tray along {g}x (a slide joint driven by a position actuator,
# backends/sim_scripts.py). Its weight rolls the tray about the bearing's {g}y axis unless the pad's
# grasp point moves with it: F (x_cop - x_b) = m g (x_m - x_b).
TRAY_BEARING = (0.55, -0.15, 0.120)  # the bearing's hinge point in {g} (the tray's mid-plane)
TRAY_HALF = (0.06, 0.09, 0.002)  # half sizes of the tray plate (x, y, z), m
TRAY_MASS = 0.10  # kg, the plate
TRAY_MASS_MOVING = 0.20  # kg, the sliding mass
TRAY_PITCH_STIFFNESS = 40.0  # N m/rad, the bearing's torsion spring
TRAY_PRESS_N = 5.0  # the pad force at which the tray is level (sets the spring's preload)
TRAY_PAD_Y = 0.0  # {g}y of the pad's centre over the tray (the home pose)
TRAY_MASS_Y = -0.06  # {g}y of the mass's track (between the bearing and the pad)
TRAY_MASS_SIZE = 0.012  # half size of the mass's cube, m


def tray_pitch_springref() -> float:
    """The spring's rest angle (rad, free side up) that makes the tray level under the design
    load: k phi0 = F L_pad + m_tray g L_tray + m g L_mass (moments about the pitch axis)."""
    g = 9.81
    bx, by, bz = TRAY_BEARING
    moment = (TRAY_PRESS_N * (TRAY_PAD_Y - by) + TRAY_MASS * g * TRAY_HALF[1]
              + TRAY_MASS_MOVING * g * (TRAY_MASS_Y - by))
    return moment / TRAY_PITCH_STIFFNESS


# -- scene terrain_roll: a cylinder rolled by the pad over rugged terrain --------------------------
# (ZMP paper section 3.2.2, Fig. 5 f.) A circular cylinder (the elliptic-cylinder mesh with equal
# axes, axis along {g}x = {s}y at home) rolls along {g}y on two rails under its ends: chains of
# capsules whose heights follow a rugged profile, different under each end, so that rolling over
# them tilts the cylinder's axis about the rolling direction {g}y: the pad keeps its line contact
# only by turning about {s}x with the cylinder. Rails rather than bumps on the table: a convex
# mesh touches a capsule at one point, so a bump under one end with the table under the other
# left the cylinder a see-saw that the pad's own tilt levered; two rails carry both ends always.
TERRAIN_CYL_RADIUS = 0.011
TERRAIN_CYL_LENGTH = 0.100
TERRAIN_CYL_MASS = 0.10
TERRAIN_FACETS = 48  # vertices around the section of the convex mesh (its cost grows with them)
TERRAIN_CYL_CENTER_Y = 0.0
TERRAIN_RAIL_X = 0.040  # the rails run along {g}y at x = +-this from the cylinder's centre
TERRAIN_RAIL_RADIUS = 0.0025
TERRAIN_RAIL_STEP = 0.004  # length of one capsule of a rail along y
TERRAIN_RAIL_HALF_LENGTH = 0.044
# cosine bumps (centre y, half width, height) on each rail, metres
TERRAIN_BUMPS = {+1: ((0.013, 0.007, 0.0030), (-0.022, 0.006, 0.0015)),
                 -1: ((-0.012, 0.007, 0.0030), (0.021, 0.006, 0.0015))}


def terrain_height(side: int, y: np.ndarray | float) -> np.ndarray:
    """The height (m) of rail ``side`` (+1: +x end, -1: -x end) above its base at ``y`` (from the
    cylinder's start)."""
    y = np.asarray(y, float)
    h = np.zeros_like(y)
    for c, w, a in TERRAIN_BUMPS[side]:
        inside = np.abs(y - c) < w
        h = h + np.where(inside, a * 0.5 * (1.0 + np.cos(np.pi * (y - c) / w)), 0.0)
    return h


# -- scene curved_surface: a fixed cylinder to follow with hybrid force/position control -----------
# (Surface-following paper.) A large capsule lying along {g}x with its top under the home pose:
# the pad traces its circular section z(y) = z_c + sqrt(R^2 - y^2) along {g}y.
CURVED_RADIUS = 0.100
CURVED_HALF_LENGTH = 0.040  # half length of the capsule's cylinder part along {g}x
CURVED_TOP_Z = 0.125  # the surface's top (z_c + R)
CURVED_AXIS_X = 0.55
