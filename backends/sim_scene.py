"""Scene options: a task's changes to its scene's MuJoCo model before a run (positions, yaw,
joint stiffness, contact friction and law). Applied by ``SimBackend`` to the plant's model and
by ``sim_truth`` to its probe's copy of it, so both see the same scene.
"""
from __future__ import annotations

import mujoco
import numpy as np


def apply_scene_options(model: mujoco.MjModel, options: dict) -> None:
    """Change a scene before a run: ``"<body>.x_mm"``, ``.y_mm``, ``.z_mm`` (added to the
    body's position in its parent) and ``"<body>.yaw_deg"`` (turned about the parent's z); a
    body with a free joint moves through its initial joint position instead.
    ``"<joint prefix>*.stiffness_scale"`` scales the stiffness of the joints whose names start
    with the prefix, and their armature alike (the same natural frequency, so the same step
    stays stable): e.g. ``rod_hinge_*.stiffness_scale = 30`` makes the cantilever nearly rigid.
    ``"<geom prefix>*.friction"`` sets the sliding friction of those geoms: e.g.
    ``wts_cover_*.friction = 1.5`` is the bare rubber cover (the default 0.3 is the plastic film
    the ZMP paper put over it in all but its rolling experiments); ``.solref`` / ``.solimp``
    (lists) set those geoms' contact law (the simulated sensor reads the cover's own)."""
    for key, value in options.items():
        body, _, what = key.partition(".")
        if body in ("sensor", "script"):  # the simulated sensor's / the scene script's: SimBackend reads them
            continue
        if body.endswith("*") and what in ("friction", "solref", "solimp"):
            gs = [g for g in range(model.ngeom) if model.geom(g).name.startswith(body[:-1])]
            if not gs:
                raise ValueError(f"scene option {key!r}: no geom named {body}")
            if what == "friction":
                if not float(value) > 0:
                    raise ValueError(f"scene option {key!r}: friction must be positive")
                model.geom_friction[gs, 0] = float(value)
            else:
                v = np.asarray(value, float).ravel()
                arr = model.geom_solref if what == "solref" else model.geom_solimp
                if v.size != arr.shape[1]:
                    raise ValueError(f"scene option {key!r}: {what} takes {arr.shape[1]} numbers")
                arr[gs] = v
            continue
        if body.endswith("*") and what == "stiffness_scale":
            js = [j for j in range(model.njnt) if model.joint(j).name.startswith(body[:-1])]
            if not js or not float(value) > 0:
                raise ValueError(f"scene option {key!r}: no joint named {body} or a scale that is not positive")
            for j in js:
                model.jnt_stiffness[j] *= float(value)
                model.dof_armature[model.jnt_dofadr[j]] *= float(value)
            continue
        try:
            b = model.body(body).id
        except KeyError:
            raise ValueError(f"scene option {key!r}: the scene has no body {body!r}") from None
        jnt = model.body_jntadr[b]
        free = jnt >= 0 and model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE
        pos = model.qpos0[model.jnt_qposadr[jnt]:][:3] if free else model.body_pos[b]
        quat = model.qpos0[model.jnt_qposadr[jnt] + 3:][:4] if free else model.body_quat[b]
        if what in ("x_mm", "y_mm", "z_mm"):
            pos["xyz".index(what[0])] += 1e-3 * float(value)
        elif what == "yaw_deg":
            h = 0.5 * np.radians(float(value))
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, np.array([np.cos(h), 0.0, 0.0, np.sin(h)]), np.array(quat))
            quat[:] = q
        else:
            raise ValueError(f"scene option {key!r}: valid are <body>.x_mm, .y_mm, .z_mm, .yaw_deg")
