"""Signed distances of the geoms touching the pad's cover: the indentation field of the simulated
sensor (``backends/sim_sensor.py``, step 2).

``sdf_union`` (sphere, capsule, cylinder, box, ellipsoid, plane, elliptic cylinder; union = min
over geoms) and ``sdf_lamina`` (a plate of any polygon outline, for laminae built of several
convex geoms: one field for the whole plate, so the seams between its pieces leave no trace),
compiled (numba, no allocation), each with its numpy reference (``*_ref``). ``sdf_kind`` maps a
MuJoCo geom to its kernel; ``lamina_outlines`` reads the laminae's outlines from the model.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

SDF_SPHERE, SDF_CAPSULE, SDF_CYLINDER, SDF_BOX, SDF_ELLIPSOID, SDF_PLANE, SDF_ELLIPTIC_CYLINDER, SDF_LAMINA = range(8)


@njit(cache=True)
def sdf_union(kind, size, A, c, pts, sdf, first):
    """sdf = min(sdf, signed distance of ``pts`` to a primitive), points mapped into the geom
    frame by loc = pts A + c; negative inside. ``first``: overwrite instead of min."""
    for i in range(pts.shape[0]):
        lx = pts[i, 0] * A[0, 0] + pts[i, 1] * A[1, 0] + pts[i, 2] * A[2, 0] + c[0]
        ly = pts[i, 0] * A[0, 1] + pts[i, 1] * A[1, 1] + pts[i, 2] * A[2, 1] + c[1]
        lz = pts[i, 0] * A[0, 2] + pts[i, 1] * A[1, 2] + pts[i, 2] * A[2, 2] + c[2]
        if kind == SDF_SPHERE:
            d = math.sqrt(lx * lx + ly * ly + lz * lz) - size[0]
        elif kind == SDF_CAPSULE:
            z = lz - min(max(lz, -size[1]), size[1])
            d = math.sqrt(lx * lx + ly * ly + z * z) - size[0]
        elif kind == SDF_CYLINDER:
            dr = math.sqrt(lx * lx + ly * ly) - size[0]
            dz = abs(lz) - size[1]
            d = min(max(dr, dz), 0.0) + math.sqrt(max(dr, 0.0) ** 2 + max(dz, 0.0) ** 2)
        elif kind == SDF_BOX:
            qx, qy, qz = abs(lx) - size[0], abs(ly) - size[1], abs(lz) - size[2]
            d = math.sqrt(max(qx, 0.0) ** 2 + max(qy, 0.0) ** 2 + max(qz, 0.0) ** 2) + min(max(qx, max(qy, qz)), 0.0)
        elif kind == SDF_ELLIPSOID:  # first-order estimate, exact on the surface
            ax, ay, az = lx / size[0], ly / size[1], lz / size[2]
            k0 = math.sqrt(ax * ax + ay * ay + az * az)
            bx, by, bz = ax / size[0], ay / size[1], az / size[2]
            k1 = math.sqrt(bx * bx + by * by + bz * bz)
            d = k0 * (k0 - 1.0) / max(k1, 1e-12)
        elif kind == SDF_ELLIPTIC_CYLINDER:  # section (size[0], size[1]) in x, y; half-length size[2] along z
            ax, ay = lx / size[0], ly / size[1]
            k0 = math.sqrt(ax * ax + ay * ay)
            bx, by = ax / size[0], ay / size[1]
            k1 = math.sqrt(bx * bx + by * by)
            dr = k0 * (k0 - 1.0) / max(k1, 1e-12)
            dz = abs(lz) - size[2]
            d = min(max(dr, dz), 0.0) + math.sqrt(max(dr, 0.0) ** 2 + max(dz, 0.0) ** 2)
        else:  # plane
            d = lz
        if first or d < sdf[i]:
            sdf[i] = d


def sdf_ref(kind: int, size, A, c, pts) -> np.ndarray:
    """numpy reference of ``sdf_union`` (one geom): signed distance of each point."""
    loc = np.asarray(pts) @ np.asarray(A) + np.asarray(c)
    x, y, z = loc.T
    s = np.asarray(size, float)
    if kind == SDF_SPHERE:
        return np.linalg.norm(loc, axis=1) - s[0]
    if kind == SDF_CAPSULE:
        return np.sqrt(x ** 2 + y ** 2 + (z - np.clip(z, -s[1], s[1])) ** 2) - s[0]
    if kind == SDF_CYLINDER:
        w = np.stack([np.hypot(x, y) - s[0], np.abs(z) - s[1]], axis=1)
        return np.minimum(w.max(axis=1), 0.0) + np.linalg.norm(np.maximum(w, 0.0), axis=1)
    if kind == SDF_BOX:
        q = np.abs(loc) - s[:3]
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if kind == SDF_ELLIPSOID:
        k0 = np.linalg.norm(loc / s[:3], axis=1)
        k1 = np.linalg.norm(loc / s[:3] ** 2, axis=1)
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)
    if kind == SDF_ELLIPTIC_CYLINDER:
        k0 = np.linalg.norm(loc[:, :2] / s[:2], axis=1)
        k1 = np.linalg.norm(loc[:, :2] / s[:2] ** 2, axis=1)
        w = np.stack([k0 * (k0 - 1.0) / np.maximum(k1, 1e-12), np.abs(z) - s[2]], axis=1)
        return np.minimum(w.max(axis=1), 0.0) + np.linalg.norm(np.maximum(w, 0.0), axis=1)
    return z.copy()


@njit(cache=True)
def sdf_lamina(poly, half_t, A, c, pts, sdf, first):
    """sdf = min(sdf, signed distance of ``pts`` to a lamina): the polygon ``poly`` (n, 2; closed
    implicitly, either orientation, not self-intersecting) in the plane z = 0 of its frame,
    extruded to |z| <= half_t; points mapped into that frame by loc = pts A + c, negative inside.
    In the plane: the distance to the nearest edge, negative inside by the even-odd rule (a
    crossing test per edge); then the extrusion as for a cylinder. ``first``: overwrite."""
    n = poly.shape[0]
    for i in range(pts.shape[0]):
        lx = pts[i, 0] * A[0, 0] + pts[i, 1] * A[1, 0] + pts[i, 2] * A[2, 0] + c[0]
        ly = pts[i, 0] * A[0, 1] + pts[i, 1] * A[1, 1] + pts[i, 2] * A[2, 1] + c[1]
        lz = pts[i, 0] * A[0, 2] + pts[i, 1] * A[1, 2] + pts[i, 2] * A[2, 2] + c[2]
        d2 = 1e300
        inside = False
        j = n - 1
        for k in range(n):
            ax, ay = poly[k, 0], poly[k, 1]
            ex, ey = poly[j, 0] - ax, poly[j, 1] - ay
            wx, wy = lx - ax, ly - ay
            ee = ex * ex + ey * ey
            u = (wx * ex + wy * ey) / ee if ee > 0.0 else 0.0
            u = min(max(u, 0.0), 1.0)
            bx, by = wx - u * ex, wy - u * ey
            q = bx * bx + by * by
            if q < d2:
                d2 = q
            if (ly >= ay) != (ly >= poly[j, 1]):  # the edge spans the point's y: does it cross at x > lx?
                if (ex * wy - ey * wx > 0.0) == (ey > 0.0):
                    inside = not inside
            j = k
        dr = -math.sqrt(d2) if inside else math.sqrt(d2)
        dz = abs(lz) - half_t
        d = min(max(dr, dz), 0.0) + math.sqrt(max(dr, 0.0) ** 2 + max(dz, 0.0) ** 2)
        if first or d < sdf[i]:
            sdf[i] = d


def sdf_lamina_ref(poly, half_t: float, A, c, pts) -> np.ndarray:
    """numpy reference of ``sdf_lamina`` (one lamina), vectorized over points and edges."""
    loc = np.asarray(pts) @ np.asarray(A) + np.asarray(c)
    P = np.asarray(poly, float)
    a, b = P, np.roll(P, 1, axis=0)  # edge k runs from vertex k to vertex k - 1
    e = b - a
    w = loc[:, None, :2] - a[None]
    ee = (e * e).sum(1)
    u = np.clip((w * e[None]).sum(2) / np.where(ee > 0, ee, 1.0)[None], 0.0, 1.0)
    dist = np.sqrt(((w - u[..., None] * e[None]) ** 2).sum(2)).min(axis=1)
    y = loc[:, 1:2]
    spans = (y >= a[None, :, 1]) != (y >= b[None, :, 1])
    right = (e[None, :, 0] * w[..., 1] - e[None, :, 1] * w[..., 0] > 0.0) == (e[None, :, 1] > 0.0)
    inside = (spans & right).sum(1) % 2 == 1
    dr = np.where(inside, -dist, dist)
    wz = np.stack([dr, np.abs(loc[:, 2]) - half_t], axis=1)
    return np.minimum(wz.max(axis=1), 0.0) + np.linalg.norm(np.maximum(wz, 0.0), axis=1)


# MuJoCo geom type -> signed-distance kernel (sdf_union); others have no field
_SDF_KIND = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): SDF_SPHERE,
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): SDF_CAPSULE,
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): SDF_CYLINDER,
    int(mujoco.mjtGeom.mjGEOM_BOX): SDF_BOX,
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): SDF_ELLIPSOID,
    int(mujoco.mjtGeom.mjGEOM_PLANE): SDF_PLANE,
}

USER_ELLIPTIC_CYLINDER = 1.0  # geom user[0] of a mesh that is an elliptic cylinder (static/build_models.py)
USER_LAMINA = 2.0  # geom user[0] of a piece of a lamina: user[1] = its half thickness, the outline in the model
LAMINA_NUMERIC_PREFIX = "lamina_outline_"  # custom numeric "lamina_outline_<body>": x0 y0 x1 y1 ... in the body frame


def lamina_outlines(model: mujoco.MjModel) -> dict[int, tuple[int, np.ndarray, float]]:
    """The laminae of a model: geom -> (body, outline (n, 2) in the body frame, half thickness) for
    every geom marked user[0] = USER_LAMINA; its body's custom numeric holds the outline. A marked
    geom without one, or an outline that is not x, y pairs of at least 3 vertices, is refused."""
    out: dict[int, tuple[int, np.ndarray, float]] = {}
    if model.nuser_geom < 2:
        return out
    for g in range(model.ngeom):
        if model.geom_user[g][0] != USER_LAMINA:
            continue
        b = int(model.geom_bodyid[g])
        name = LAMINA_NUMERIC_PREFIX + model.body(b).name
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        if nid < 0:
            raise ValueError(f"geom {model.geom(g).name!r} is marked as a lamina (user[0] = 2) but the model has "
                             f"no custom numeric {name!r} with its outline")
        adr, size = int(model.numeric_adr[nid]), int(model.numeric_size[nid])
        if size % 2 or size < 6:
            raise ValueError(f"custom numeric {name!r}: the outline must be x y pairs of at least 3 vertices, "
                             f"got {size} numbers")
        half_t = float(model.geom_user[g][1])
        if not half_t > 0.0:
            raise ValueError(f"geom {model.geom(g).name!r}: user[1] (the lamina's half thickness) must be > 0")
        poly = np.ascontiguousarray(model.numeric_data[adr:adr + size].reshape(-1, 2), dtype=np.float64)
        out[g] = (b, poly, half_t)
    return out


def sdf_kind(model: mujoco.MjModel, g: int) -> int:
    """The signed-distance kernel of geom ``g``: its primitive's, or for a mesh marked as an
    elliptic cylinder (user[0] = 1) the elliptic cylinder of its extents in its own frame (MuJoCo
    puts a mesh in its principal frame: the axis along the longest extent, z); -1 for no field."""
    t = int(model.geom_type[g])
    if t == int(mujoco.mjtGeom.mjGEOM_MESH) and model.nuser_geom >= 1 \
            and model.geom_user[g][0] == USER_ELLIPTIC_CYLINDER:
        return SDF_ELLIPTIC_CYLINDER
    if model.nuser_geom >= 2 and model.geom_user[g][0] == USER_LAMINA:
        return SDF_LAMINA
    return _SDF_KIND.get(t, -1)
