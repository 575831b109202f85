"""Plant-only parameters of the MuJoCo model: the rubber cover and the scenes (docs/method.md §11).

``static/build_models.py`` writes them into the MJCF; the simulated sensor and the tests read
them here. The robot itself (kinematics, limits, inertia) is described in ``console/robot.py``.

The rubber cover is the pad's only colliding geometry: ``COVER_TILES`` box tiles
``wts_cover_{a}_{b}`` over the active area (47.6 x 20.4 mm, 1 mm thick, outer face at
{s}z = 0), priority 1 so that their contact parameters win. Tiles rather than one box:
MuJoCo's box-capsule collision gives one box a single contact as soon as the rod is not
parallel to it, and the pad see-saws on it. The soft contact stiffens with depth (solimp),
so a fast press cannot punch through; friction 0.3 is the thin plastic film over the rubber.
Measured pressing the rod along the pad: 0.40 mm at 1.6 N, 0.55 mm at 5 N, 0.65 mm at 9.4 N;
across it 0.85 mm at 4.2 N.
"""
from __future__ import annotations

import os

import numpy as np

from console.robot import SCENE_DIR

COVER_TILES = (4, 1)  # along {s}x, {s}y
COVER_GEOMS = tuple(f"wts_cover_{a}_{b}" for a in range(COVER_TILES[0]) for b in range(COVER_TILES[1]))
COVER_SOLREF = (0.02, 1.0)  # time constant 20 ms, critically damped
COVER_SOLIMP = (0.02, 0.99, 0.004, 0.5, 2.0)  # soft at first touch, stiffening over 4 mm
COVER_FRICTION = (0.3, 0.005, 0.0001)

TIMESTEP = 0.001  # s, implicitfast integrator, pyramidal friction cones

# -- scene rod_on_table ---------------------------------------------------------------------
TABLE_TOP_Z = 0.10
TABLE_CENTER_XY = (0.60, 0.0)
TABLE_HALF_XY = (0.30, 0.40)
ROD_RADIUS_M = 0.005
ROD_LENGTH_M = 0.30  # overall, caps included
ROD_CENTER = np.array([0.55, 0.0, TABLE_TOP_Z + ROD_RADIUS_M])


def scene_names() -> list[str]:
    """Scenes generated into ``static/scenes/`` (file stem = scene name)."""
    return sorted(f[:-4] for f in os.listdir(SCENE_DIR) if f.endswith(".xml"))


def scene_path(name: str) -> str:
    path = os.path.join(SCENE_DIR, f"{name}.xml")
    if not os.path.exists(path):
        raise ValueError(f"unknown scene {name!r}; valid: {', '.join(scene_names())}")
    return path
