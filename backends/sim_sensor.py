"""Simulated Weiss WTS-0614 tactile array (6 x 14 cells) on the MuJoCo plant.

Physics: the rubber cover is a row of 4 soft-contact box tiles ``wts_cover_*`` over the
pad's face (a line contact costs MuJoCo about 8 contacts instead of 2 per cell, which keeps
a 1 ms step cheap). Every frame ``cell_forces`` turns the cover's contacts into the true
cell forces (the image before the sensor's own effects):

  1. The contacts' load on the cover (``cover_wrench``): F = the force the objects press
     onto the cover along -{s}z (normal forces from the solver's ``efc_force``, decoded as
     ``mujoco.mj_contactForce`` does; friction is tangential and does not press the cells),
     the contact forces' centre of pressure c_f = sum f_k (x_k, y_k) / F over the contact
     points in {s}, and c_e, the same with each contact's elastic force e_k = p(depth_k)
     (the force law of step 3) instead of f_k. At rest c_e = c_f; while the pad moves the
     solver's forces also carry the constraint damping (reference acceleration -B v, which
     at the cover's small impedance is as large as the spring term at 1 mm/s), and c_f jumps
     by millimetres from one servo step to the next while c_e moves by tenths.
  2. The indentation field: on a grid of 2 x 2 samples per cell (the cover is exactly the
     active area, 47.6 x 20.4 mm), the depth of each sample point inside the touching geoms,
     from their signed distance functions (``sdf_union``: sphere, capsule, cylinder, box,
     ellipsoid, plane; union = min over geoms; ``sdf_lamina``: a plate of any polygon outline,
     for laminae built of several convex geoms, e.g. the volute: one field for the whole plate,
     so the seams between its pieces leave no trace).
  3. The cover's force law on that field (``cover_cells``): each sample presses with
     p(d) = imp(d)^2 d / (1 - imp(d)), the force MuJoCo's soft contact exerts at rest at a
     penetration d (f = K imp^2 d / ((1 - imp) A_ii): reference acceleration -K imp d,
     regulariser R = A_ii (1 - imp) / imp), imp(d) from the cover's solimp. With the cover's
     solimp this grows about as d^3.8 at the working depth (0.5-0.7 mm), so a tilted rod
     loads its deep end much more than a linear (Winkler) field would.
  4. The cover's point-spread function (same kernel): the elastic cover spreads each
     sample's load as a Gaussian of standard deviation ``psf_sigma_mm`` (the edge-CF paper
     reads the cover's diffusion of stress as a point-spread function), integrated over each
     cell; the part that falls beyond the active area is folded back (each sample's shares
     are renormalised), so the cells sum to the sample total.
  5. Scale and moments (``match_moments``): the cells are scaled to sum to F and tilted by
     exp(a . (x, y)), the least change (in relative entropy) that makes the image's CoP equal
     c_e. The cells then carry the force and the moments about {s}x and {s}y of the cover's
     elastic load (docs/method.md §3: CoP and ZMP are read from them); on average, and
     exactly at rest, those of the contact forces. ``match_moments=False`` leaves step 4's
     field (the force law alone puts the CoP of a tilted rod 6-9 % short).
  A touching geom of another type (mesh...) gives no field: its force goes to the sample
  under the contact forces' CoP and is spread from there.

Sensor effects (``apply_effects``, in this order, per cell, in newtons; docs/method.md §1
lists the device's: saturation near 2.9 N, less sensitive border cells, drift, hysteresis):
  1. hysteresis (``hysteresis`` = h): the reading is x (1 + h m), with a memory m in
     [-1, 1] that moves towards -1 while the load rises and towards +1 while it falls,
     m <- clip(m - (ln(x + x0) - ln(x_prev + x0)) / HYST_SPAN, -1, 1): rising loads read up
     to h low, falling loads up to h high; a reversal needs a relative load change of about
     2 HYST_SPAN to cross the loop, and a small reversal still moves the reading (slope
     1 + h m - h / HYST_SPAN >= 0.7 at the default: no dead band). Rate-independent.
     Default 0.05.
  2. sensitivity map: cells of the outer ring (rows 0 and 5, columns 0 and 13) have gain
     ``border_sensitivity``; all others 1.
  3. smooth saturation: identity up to knee = ``saturation_knee`` * S (S = saturation_n),
     then knee + (S - knee) * tanh((x - knee) / (S - knee)), which tends to S (C1 at the knee).
  4. drift: a per-cell random walk, an additive offset whose increment over dt is
     N(0, (drift_n_per_s**2) * dt); so ``drift_n_per_s`` is in N / sqrt(s).  Default 0.
  5. white noise N(0, noise_std_n**2) per cell and frame.
  6. quantisation: the device reports 12-bit counts, full scale ``adc_counts`` = 4095 at S
     (docs/method.md §8), so readings are multiples of S / 4095 = 0.71 mN (0 = off).
  7. threshold: readings below ``threshold_n`` read 0, like the WTS's own threshold
     (command 0x34); without it, clipped noise alone would sum to ~0.3 N over 84 cells.
  8. binary (``binary``, off by default): each cell reads ``binary_on_n`` if its reading is above
     ``binary_threshold_n``, else 0: the on/off sensor of the surface-following paper, whose
     image carries the contact's geometry and no force (task surface-follow).
  8. clip to [0, S]: the reading is never negative and never above full scale; NaN/inf
     (from a diverged simulation) read as 0 / S.

Timing: ``sample`` computes a new frame each time it is called (the caller schedules it at
``rate_hz``, ``period_s``) and returns the frame of ``latency_frames`` calls before (default
1: the WTS scans the matrix during one period and sends it during the next, so a frame
describes the contact one period before it arrives; zeros until the line has filled).
``t`` is the simulation time, used only for drift.

Random numbers come from one ``numpy.random.Generator`` seeded with ``SensorParams.seed``
(or the seed given to ``reset``): the same seed and the same calls give the same frames.

Row/column convention: array index [i, j], row i = 0..5 along {s}y, column j = 0..13 along
{s}x, cell centre (x, y) = ((j - 6.5) * 3.4 mm, (i - 2.5) * 3.4 mm) in {s}
(``console.model.robot.CELL_CENTERS_M``).

Compiled kernels: every per-frame step is one numba kernel (``@njit(cache=True)``, no
allocation, outputs into the caller's buffers), each with a numpy reference of the same
formula beside it (``*_ref``; tests/test_sim_sensor.py compares them). ``warm_up`` loads
them; the sensor's constructor calls it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numba import njit

from backends.sim_model import COVER_GEOMS
from console.model.robot import CELL_PITCH_M, CELL_X_M, CELL_Y_M, N_COLS, N_ROWS, PAD_BODY, SENSOR_FRAME

N_CELLS = N_ROWS * N_COLS
SUB = 2  # samples per cell along each axis
HYST_SPAN = 0.2  # relative load change (in ln) that moves the hysteresis memory across half its range
HYST_X0_N = 1e-3  # load offset inside the logarithm of the hysteresis memory (keeps ln finite at 0)
MAX_TILT_PER_M = 200.0  # bound of the moment-matching tilt (a factor e^(200/m * 23.8 mm) = 117 centre to end)


@dataclass
class SensorParams:
    rate_hz: float = 100.0
    saturation_n: float = 2.9          # a cell saturates smoothly near this value
    noise_std_n: float = 0.01          # white noise per cell, N
    drift_n_per_s: float = 0.0         # random-walk drift per cell, N / sqrt(s)
    border_sensitivity: float = 0.85   # gain of the outer ring of cells (1.0 = uniform)
    psf_sigma_mm: float = 1.4          # standard deviation of the cover's point-spread function (0 = none)
    seed: int | None = None
    saturation_knee: float = 0.8       # saturation starts bending at this fraction of saturation_n
    threshold_n: float = 0.02          # readings below this are reported as 0 (the WTS threshold, cmd 0x34)
    hysteresis: float = 0.05           # half-width of the loading/unloading loop, fraction of the reading
    adc_counts: int = 4095             # full-scale counts of the 12-bit reading (0 = no quantisation)
    latency_frames: int = 1            # frames between the contact state and the frame that reports it
    match_moments: bool = True         # tilt the image so that its CoP is the contacts' (elastic) CoP
    binary: bool = False               # on/off cells (the surface-following paper's binary sensor)
    binary_threshold_n: float = 0.05   # binary: a cell reads on above this (after the other effects)
    binary_on_n: float = 0.1           # binary: the value an "on" cell reports, N

    def validate(self) -> None:
        if not (self.rate_hz > 0 and self.saturation_n > 0):
            raise ValueError("rate_hz and saturation_n must be positive")
        for name in ("noise_std_n", "drift_n_per_s", "psf_sigma_mm", "threshold_n", "hysteresis",
                     "binary_threshold_n", "binary_on_n"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.hysteresis >= 0.5:
            raise ValueError(f"hysteresis must be below 0.5, got {self.hysteresis!r}")
        if int(self.adc_counts) != self.adc_counts or self.adc_counts < 0:
            raise ValueError(f"adc_counts must be a count >= 0, got {self.adc_counts!r}")
        if int(self.latency_frames) != self.latency_frames or not 0 <= self.latency_frames <= 100:
            raise ValueError(f"latency_frames must be an integer in [0, 100], got {self.latency_frames!r}")


# --------------------------------------------------------------------------------------------
# Kernels (numba) and their numpy references
# --------------------------------------------------------------------------------------------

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


@njit(cache=True)
def _impedance(d, law):
    """MuJoCo's constraint impedance imp(d) for solimp ``law`` = (dmin, dmax, width, mid, power)."""
    dmin, dmax, width, mid, power = law[0], law[1], law[2], law[3], law[4]
    if dmin == dmax or width <= 1e-15:
        return 0.5 * (dmin + dmax)
    x = d / width
    if x >= 1.0:
        return dmax
    if x <= 0.0:
        return dmin
    if power == 1.0:
        y = x
    elif x <= mid:
        y = x ** power / mid ** (power - 1.0)
    else:
        y = 1.0 - (1.0 - x) ** power / (1.0 - mid) ** (power - 1.0)
    return dmin + y * (dmax - dmin)


@njit(cache=True)
def cover_wrench(geom, efc_address, dim, frame, pos, dist, efc_force, pyramidal, is_cover, law, p_s, R_s,
                 touching, out):
    """The contacts' load on the cover: out = (F, sum f_k x_k, sum f_k y_k, sum e_k,
    sum e_k x_k, sum e_k y_k), (x_k, y_k) = contact point k in {s}.

    f_k: the normal force of contact k along -{s}z from the solver (the sum of its pyramid's
    edge forces, or the first row of an elliptic cone, as ``mujoco.mj_contactForce``; the
    normal points from geom1 to geom2: a cover that is geom1 is pressed by fn (n . zs), one
    that is geom2 by -fn (n . zs), zs = {s}z); F = sum f_k. e_k = p(-dist_k), the elastic
    force of the contact (the cover's force law, ``cover_cells``, at its penetration: the
    solver's force at rest, without the constraint's damping). Marks the geoms touching the
    cover in ``touching``."""
    total = mx = my = et = ex = ey = 0.0
    for k in range(geom.shape[0]):
        g1, g2 = geom[k, 0], geom[k, 1]
        on1, on2 = is_cover[g1], is_cover[g2]
        if not (on1 or on2):
            continue
        adr = efc_address[k]
        if adr < 0:
            continue
        fn = 0.0
        if pyramidal and dim[k] > 1:
            for e in range(2 * (dim[k] - 1)):
                fn += efc_force[adr + e]
        else:
            fn = efc_force[adr]
        f = fn * (frame[k, 0] * R_s[0, 2] + frame[k, 1] * R_s[1, 2] + frame[k, 2] * R_s[2, 2])
        if on1:
            touching[g2] = True
        else:
            f = -f
            touching[g1] = True
        rx, ry, rz = pos[k, 0] - p_s[0], pos[k, 1] - p_s[1], pos[k, 2] - p_s[2]
        x = R_s[0, 0] * rx + R_s[1, 0] * ry + R_s[2, 0] * rz
        y = R_s[0, 1] * rx + R_s[1, 1] * ry + R_s[2, 1] * rz
        total += f
        mx += f * x
        my += f * y
        d = -dist[k]
        if d > 0.0:
            imp = _impedance(d, law)
            e = imp * imp * d / (1.0 - imp)
            et += e
            ex += e * x
            ey += e * y
    out[0], out[1], out[2], out[3], out[4], out[5] = total, mx, my, et, ex, ey


def cover_wrench_ref(model: mujoco.MjModel, data: mujoco.MjData, cover_ids, site_id: int, law) -> np.ndarray:
    """numpy reference of ``cover_wrench`` through ``mujoco.mj_contactForce``."""
    p_s, R_s = data.site_xpos[site_id], data.site_xmat[site_id].reshape(3, 3)
    out, f6 = np.zeros(6), np.zeros(6)
    for k in range(data.ncon):
        c = data.contact[k]
        on1, on2 = c.geom[0] in cover_ids, c.geom[1] in cover_ids
        if not (on1 or on2) or c.efc_address < 0:
            continue
        mujoco.mj_contactForce(model, data, k, f6)
        f = f6[0] * (c.frame[:3] @ R_s[:, 2]) * (1.0 if on1 else -1.0)
        xy = (R_s.T @ (c.pos - p_s))[:2]
        d = max(-c.dist, 0.0)
        imp = impedance_ref(d, law)
        e = imp ** 2 * d / (1.0 - imp)
        out += np.array([f, f * xy[0], f * xy[1], e, e * xy[0], e * xy[1]])
    return out


@njit(cache=True)
def cover_cells(sdf, nxs, law, Ty, ylo, yhi, Tx, xlo, xhi, tmp, out):
    """Cell loads (flat, 84) of the cover's pressure field, returns their sum.

    Sample s = ky * nxs + kx of the grid presses with p(d) = imp(d)^2 d / (1 - imp(d)) at the
    depth d = max(-sdf[s], 0) (MuJoCo's soft-contact force at rest at penetration d, imp from
    solimp ``law``); the loads reach the cells through the separable point-spread transfer
    out[i, j] = sum_ky sum_kx Ty[i, ky] p[ky, kx] Tx[j, kx] (columns of Ty and Tx sum to 1;
    column k of T is nonzero only in rows lo[k] .. hi[k] - 1). ``tmp``: (nys, ncols) buffer."""
    nys = tmp.shape[0]
    ncols = Tx.shape[0]
    nrows = Ty.shape[0]
    total = 0.0
    for i in range(nrows * ncols):
        out[i] = 0.0
    for ky in range(nys):
        row = 0.0
        for j in range(ncols):
            tmp[ky, j] = 0.0
        for kx in range(nxs):
            d = -sdf[ky * nxs + kx]
            if d <= 0.0:
                continue
            imp = _impedance(d, law)
            p = imp * imp * d / (1.0 - imp)
            row += p
            for j in range(xlo[kx], xhi[kx]):
                tmp[ky, j] += p * Tx[j, kx]
        if row == 0.0:
            continue
        total += row
        for i in range(ylo[ky], yhi[ky]):
            t = Ty[i, ky]
            for j in range(ncols):
                out[i * ncols + j] += t * tmp[ky, j]
    return total


def impedance_ref(d, law) -> np.ndarray:
    """numpy reference of MuJoCo's impedance imp(d) (engine_core_constraint.c, getimpedance)."""
    dmin, dmax, width, mid, power = law
    x = np.clip(np.asarray(d, float) / width, 0.0, 1.0)
    if power == 1.0:
        y = x
    else:
        y = np.where(x <= mid, x ** power / mid ** (power - 1.0), 1.0 - (1.0 - x) ** power / (1.0 - mid) ** (power - 1.0))
    return dmin + y * (dmax - dmin)


def cover_cells_ref(sdf, nxs, law, Ty, Tx) -> np.ndarray:
    """numpy reference of ``cover_cells``: Ty p Tx^T with p = imp^2 d / (1 - imp)."""
    d = np.maximum(-np.asarray(sdf), 0.0).reshape(-1, nxs)
    imp = impedance_ref(d, law)
    p = np.where(d > 0.0, imp ** 2 * d / (1.0 - imp), 0.0)
    return (Ty @ p @ Tx.T).reshape(-1)


@njit(cache=True)
def match_moments(w, x, y, target_x, target_y, scale, out):
    """out = scale * w exp(a . (p - t)) / sum(w exp(a . (p - t))), p = (x, y), with the tilt a
    that puts the centroid of ``out`` on the target t (Newton on the convex log-partition,
    a bounded by MAX_TILT_PER_M); out sums to ``scale``. Returns the remaining centroid
    error |mu - t| (m); 0 for an empty ``w``."""
    n = w.shape[0]
    ax = ay = 0.0
    err = 0.0
    lam = 1e-10  # m^2: keeps the step finite across a one-row line
    for it in range(12):
        Z = Zu = Zv = Zuu = Zvv = Zuv = 0.0
        for i in range(n):
            if w[i] <= 0.0:
                continue
            u, v = x[i] - target_x, y[i] - target_y
            e = w[i] * math.exp(ax * u + ay * v)
            Z += e
            Zu += e * u
            Zv += e * v
            Zuu += e * u * u
            Zvv += e * v * v
            Zuv += e * u * v
        if Z <= 0.0:
            for i in range(n):
                out[i] = 0.0
            return 0.0
        gu, gv = Zu / Z, Zv / Z
        err = math.sqrt(gu * gu + gv * gv)
        if err < 1e-6 or it == 11:
            break
        huu = Zuu / Z - gu * gu + lam
        hvv = Zvv / Z - gv * gv + lam
        huv = Zuv / Z - gu * gv
        det = huu * hvv - huv * huv
        ax -= (hvv * gu - huv * gv) / det
        ay -= (huu * gv - huv * gu) / det
        ax = min(max(ax, -MAX_TILT_PER_M), MAX_TILT_PER_M)
        ay = min(max(ay, -MAX_TILT_PER_M), MAX_TILT_PER_M)
    k = scale / Z
    for i in range(n):
        if w[i] > 0.0:
            out[i] = k * w[i] * math.exp(ax * (x[i] - target_x) + ay * (y[i] - target_y))
        else:
            out[i] = 0.0
    return err


def match_moments_ref(w, x, y, target, scale) -> np.ndarray:
    """numpy reference of ``match_moments``: the same tilt found by numpy's Newton steps."""
    w, p = np.asarray(w, float), np.stack([x, y], axis=1) - np.asarray(target)
    on = w > 0
    a = np.zeros(2)
    for _ in range(12):
        e = w[on] * np.exp(p[on] @ a)
        mu = e @ p[on] / e.sum()
        if np.linalg.norm(mu) < 1e-6:
            break
        cov = (p[on] - mu).T @ ((p[on] - mu) * e[:, None]) / e.sum() + 1e-10 * np.eye(2)
        a = np.clip(a - np.linalg.solve(cov, mu), -MAX_TILT_PER_M, MAX_TILT_PER_M)
    out = np.zeros_like(w)
    out[on] = w[on] * np.exp(p[on] @ a)
    return out * scale / out.sum()


@njit(cache=True)
def sensor_effects(x, h, memory, last_ln, sens, knee, sat, drift, noise, counts, threshold, out):
    """The WTS's own effects on true cell forces ``x`` (flat), per cell: hysteresis
    x (1 + h m) with the memory m updated from the change of ln(x + x0) (state in ``memory``,
    ``last_ln``), sensitivity map, smooth saturation above ``knee``
    (knee + (sat - knee) tanh((x - knee)/(sat - knee))), drift offset, noise sample,
    quantisation to ``counts`` steps of full scale ``sat`` (0: none), threshold (readings
    below it read 0), clip to [0, sat]; NaN reads 0 (and leaves the memory), inf reads sat."""
    span = max(sat - knee, 1e-12)
    lsb = sat / counts if counts > 0 else 0.0
    for i in range(x.shape[0]):
        v = x[i]
        if not v == v:  # NaN
            out[i] = 0.0
            continue
        if h > 0.0 and v < math.inf:
            ln = math.log(max(v, 0.0) + HYST_X0_N)
            m = min(max(memory[i] - (ln - last_ln[i]) / HYST_SPAN, -1.0), 1.0)
            memory[i] = m
            last_ln[i] = ln
            v *= 1.0 + h * m
        v *= sens[i]
        if v > knee:
            v = knee + span * math.tanh((v - knee) / span)
        v += drift[i] + noise[i]
        if lsb > 0.0:
            v = math.floor(v / lsb + 0.5) * lsb
        if not v >= threshold:
            v = 0.0
        out[i] = min(v, sat)


def sensor_effects_ref(x, h, memory, last_ln, sens, knee, sat, drift, noise, counts, threshold):
    """numpy reference of ``sensor_effects``: returns (out, memory, last_ln), inputs unchanged."""
    x = np.asarray(x, float)
    nan = np.isnan(x)
    v = np.where(nan, 0.0, x)
    memory, last_ln = np.array(memory, float), np.array(last_ln, float)
    if h > 0.0:
        fin = ~nan & np.isfinite(v)
        ln = np.log(np.maximum(v, 0.0) + HYST_X0_N)
        m = np.clip(memory - (ln - last_ln) / HYST_SPAN, -1.0, 1.0)
        memory = np.where(fin, m, memory)
        last_ln = np.where(fin, ln, last_ln)
        v = np.where(fin, v * (1.0 + h * memory), v)
    v = v * sens
    span = max(sat - knee, 1e-12)
    with np.errstate(invalid="ignore"):
        v = np.where(v > knee, knee + span * np.tanh((v - knee) / span), v) + drift + noise
        if counts > 0:
            v = np.floor(v / (sat / counts) + 0.5) * (sat / counts)
        v = np.where(v >= threshold, np.minimum(v, sat), 0.0)
    return np.where(nan, 0.0, v), memory, last_ln


# --------------------------------------------------------------------------------------------
# Geometry of the cover's samples and the point-spread transfer
# --------------------------------------------------------------------------------------------

def _sample_grid(sub: int = SUB) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the cover in {s} (z = 0), ``sub`` x ``sub`` per cell, row-major
    (index ky * sub * N_COLS + kx), and the flat cell index of each."""
    h = CELL_PITCH_M / sub
    kx, ky = np.arange(sub * N_COLS), np.arange(sub * N_ROWS)
    X, Y = np.meshgrid((kx + 0.5) * h - N_COLS * CELL_PITCH_M / 2, (ky + 0.5) * h - N_ROWS * CELL_PITCH_M / 2)
    KX, KY = np.meshgrid(kx, ky)
    cell = (KY // sub) * N_COLS + KX // sub
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    return np.ascontiguousarray(pts), cell.ravel().astype(np.int64)


def psf_transfer(n_cells: int, sigma_m: float, sub: int = SUB) -> np.ndarray:
    """(n_cells, sub * n_cells) share of each sample's load that a Gaussian point-spread of
    standard deviation ``sigma_m`` puts on each cell along one axis: the Gaussian integrated
    over the cell, shares under 1e-6 dropped, renormalised over the cells of the array (what
    would fall beyond the active area is folded back, so every column sums to 1).
    sigma 0: plain binning."""
    h = CELL_PITCH_M / sub
    centres = (np.arange(sub * n_cells) + 0.5) * h
    if sigma_m <= 0.0:
        T = np.zeros((n_cells, sub * n_cells))
        T[np.arange(sub * n_cells) // sub, np.arange(sub * n_cells)] = 1.0
        return T
    edges = np.arange(n_cells + 1) * CELL_PITCH_M
    erf = np.vectorize(math.erf)
    cdf = 0.5 * (1.0 + erf((edges[:, None] - centres[None, :]) / (sigma_m * math.sqrt(2.0))))
    T = np.diff(cdf, axis=0)
    T[T < 1e-6 * T.sum(axis=0, keepdims=True)] = 0.0
    return np.ascontiguousarray(T / T.sum(axis=0, keepdims=True))


def _band(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of a transfer matrix, the first and one past the last nonzero row."""
    nz = T != 0.0
    lo = nz.argmax(axis=0)
    hi = T.shape[0] - nz[::-1].argmax(axis=0)
    return lo.astype(np.int64), hi.astype(np.int64)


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


def _sdf_kind(model: mujoco.MjModel, g: int) -> int:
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


_CELL_X = np.ascontiguousarray(np.broadcast_to(CELL_X_M[None, :], (N_ROWS, N_COLS)).reshape(-1))
_CELL_Y = np.ascontiguousarray(np.broadcast_to(CELL_Y_M[:, None], (N_ROWS, N_COLS)).reshape(-1))


def warm_up() -> None:
    """Call every kernel once on dummy data (with the array layouts of MuJoCo's contact
    views as well as contiguous ones), so that loading or compiling them happens here rather
    than in the first frames of a run."""
    z3, I3 = np.zeros(3), np.eye(3)
    pts, sdf = np.zeros((4, 3)), np.zeros(4)
    for kind in range(7):
        sdf_union(kind, np.ones(3), I3, z3, pts, sdf, True)
    sdf_lamina(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), 0.5, I3, z3, pts, sdf, False)
    touching = np.zeros(2, dtype=np.bool_)
    out6 = np.zeros(6)
    law = np.array([0.02, 0.99, 0.004, 0.5, 2.0])
    for k in (1, 2):  # MuJoCo's contact fields are strided views of a struct array (k = 2)
        cover_wrench(np.zeros((2, 2 * k), np.int32)[:, ::k], np.full(2 * k, -1, np.int32)[::k],
                     np.zeros(2 * k, np.int32)[::k], np.zeros((2, 9 * k))[:, ::k], np.zeros((2, 3 * k))[:, ::k],
                     np.zeros(2 * k)[::k], np.zeros(1), True, touching, law, z3, I3, touching, out6)
    T, lo, hi = np.ones((1, 2)), np.zeros(2, np.int64), np.ones(2, np.int64)
    cover_cells(np.zeros(4), 2, law, T, lo, hi, T, lo, hi, np.zeros((2, 1)), np.zeros(1))
    w = np.ones(N_CELLS)
    match_moments(w, _CELL_X, _CELL_Y, 0.0, 0.0, 1.0, np.zeros(N_CELLS))
    sensor_effects(w, 0.05, np.zeros(N_CELLS), np.zeros(N_CELLS), w, 2.3, 2.9, np.zeros(N_CELLS),
                   np.zeros(N_CELLS), 4095, 0.02, np.zeros(N_CELLS))


# --------------------------------------------------------------------------------------------
# The sensor
# --------------------------------------------------------------------------------------------

def cover_geoms(model: mujoco.MjModel) -> tuple[list[int], np.ndarray]:
    """The ids of the pad's cover tiles (``COVER_GEOMS``) and a per-geom mask of them; a model
    without them is refused."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in COVER_GEOMS]
    if -1 in ids:
        raise ValueError(f"model lacks the cover geoms {COVER_GEOMS[0]}...{COVER_GEOMS[-1]}")
    mask = np.zeros(model.ngeom, dtype=bool)
    mask[ids] = True
    return ids, mask


class SimTactileSensor:
    """Simulated WTS-0614 reading the contacts of the ``wts_cover_*`` tiles of a MuJoCo model."""

    def __init__(self, model: mujoco.MjModel, params: SensorParams | None = None):
        warm_up()
        self.model = model
        self.params = SensorParams() if params is None else replace(params)
        self.params.validate()
        ids, self._is_cover = cover_geoms(model)
        self._cover = set(ids)
        self._touching = np.zeros(model.ngeom, dtype=bool)
        self._pyramidal = model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        # the cover's own force law: its solimp (priority 1, so its contacts use it)
        self._cover_law = np.ascontiguousarray(model.geom_solimp[ids[0]], dtype=np.float64)
        self._law = self._cover_law
        # A geom of higher priority than the cover wins the contact's parameters (a foam block's
        # soft law, static/build_models.py): while it touches the cover, its law is the force law.
        self._wins = np.asarray(model.geom_priority) > int(model.geom_priority[ids[0]])
        self._laws = np.ascontiguousarray(model.geom_solimp, dtype=np.float64)
        self.last_force_n = 0.0
        self.last_cop_m = np.zeros(2)  # CoP of the contact forces on the cover (solver), {s}
        self._target = np.zeros(2)  # CoP of their elastic forces: the image's CoP
        self._pts_s, self._pt_cell = _sample_grid()
        self._nxs = SUB * N_COLS
        self._sdf = np.zeros(len(self._pts_s))
        self._wrench = np.zeros(6)
        self._cells = np.zeros(N_CELLS)
        self._tmp = np.zeros((SUB * N_ROWS, N_COLS))
        self._sdf_kind = np.array([_sdf_kind(model, g) for g in range(model.ngeom)])
        self._laminae = lamina_outlines(model)
        pad_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PAD_BODY)
        if pad_id < 0:
            raise ValueError(f"model has no body {PAD_BODY}")
        self._geom_is_pad = np.asarray(model.geom_bodyid) == pad_id
        self._site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, SENSOR_FRAME)
        if self._site_id < 0:
            raise ValueError(f"model has no site {SENSOR_FRAME}")
        # buffers
        self._f6 = np.zeros(6)
        self._true = np.zeros((N_ROWS, N_COLS))
        self._work = np.zeros(N_CELLS)
        self._rand = np.zeros(N_CELLS)
        self._on = np.zeros(N_CELLS, dtype=bool)
        self._drift = np.zeros(N_CELLS)
        self._memory = np.zeros(N_CELLS)
        self._last_ln = np.zeros(N_CELLS)
        self._configure()
        self.reset()

    @property
    def elastic_cop_m(self) -> np.ndarray:
        """CoP in {s} (m) of the elastic forces of the cover's contacts at the last frame."""
        return self._target.copy()

    # ------------------------------------------------------------------ configuration
    def _configure(self) -> None:
        p = self.params
        sens = np.ones((N_ROWS, N_COLS))
        sens[0, :] = sens[-1, :] = sens[:, 0] = sens[:, -1] = p.border_sensitivity
        self._sens = sens.reshape(-1).copy()
        self._Tx = psf_transfer(N_COLS, p.psf_sigma_mm * 1e-3)
        self._Ty = psf_transfer(N_ROWS, p.psf_sigma_mm * 1e-3)
        self._psf = (self._Ty, *_band(self._Ty), self._Tx, *_band(self._Tx))
        self._sat = float(p.saturation_n)
        self._knee = float(p.saturation_knee) * self._sat
        n = int(p.latency_frames)
        if getattr(self, "_delay", None) is None or self._delay.shape[0] != n:
            self._delay = np.zeros((n, N_ROWS, N_COLS))
            self._delay_head = 0

    def set_params(self, params: SensorParams) -> None:
        """Change the sensor effects (keeps the random generator, the drift and hysteresis
        state, and the frames in the delay line unless its length changes)."""
        params = replace(params)
        params.validate()
        self.params = params
        self._configure()

    @property
    def sensitivity(self) -> np.ndarray:
        """(6, 14) per-cell gain map."""
        return self._sens.reshape(N_ROWS, N_COLS).copy()

    @property
    def period_s(self) -> float:
        return 1.0 / self.params.rate_hz

    def reset(self, seed=None) -> None:
        """Restart the random generator (seed, else params.seed), zero the drift, the
        hysteresis memory and the delay line."""
        self._rng = np.random.default_rng(self.params.seed if seed is None else seed)
        self._drift.fill(0.0)
        self._memory.fill(0.0)
        self._last_ln.fill(math.log(HYST_X0_N))
        self._delay.fill(0.0)
        self._delay_head = 0
        self._t_last = None

    # ------------------------------------------------------------------ physics
    def cell_forces(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """True per-cell normal force (6,14) N from the cover's contacts, before sensor effects.

        Also sets ``last_force_n`` (the total force pressing the cover), ``last_cop_m`` (the
        contact forces' centre of pressure in {s}, m) and ``elastic_cop_m`` (that of their
        elastic part, which the image has), for ``truth`` and tests."""
        out = np.zeros((N_ROWS, N_COLS)) if out is None else out
        self.last_force_n = 0.0
        self.last_cop_m[:] = 0.0
        self._target[:] = 0.0
        if data.ncon == 0:
            out.fill(0.0)
            return out
        con = data.contact
        touching = self._touching
        touching[:] = False
        sid = self._site_id
        R_s = data.site_xmat[sid].reshape(3, 3)
        w = self._wrench
        self._law = self._contact_law(con.geom)
        cover_wrench(con.geom, con.efc_address, con.dim, con.frame, con.pos, con.dist, data.efc_force,
                     self._pyramidal, self._is_cover, self._law, data.site_xpos[sid], R_s, touching, w)
        force = w[0]
        if not force > 0.0:
            out.fill(0.0)
            return out
        self.last_force_n = force
        self.last_cop_m[0], self.last_cop_m[1] = w[1] / force, w[2] / force
        if w[3] > 0.0:  # the image's moments: the contacts' elastic forces
            self._target[0], self._target[1] = w[4] / w[3], w[5] / w[3]
        else:
            self._target[:] = self.last_cop_m
        others = np.flatnonzero(touching).tolist()
        self._distribute(data, force, others, out)
        return out

    def _contact_law(self, geom: np.ndarray) -> np.ndarray:
        """The solimp of the cover's contacts: the cover's own, or that of a touching geom of
        higher priority (MuJoCo takes the contact parameters from the higher-priority geom)."""
        if not self._wins.any():
            return self._cover_law
        pair = geom[self._is_cover[geom].any(axis=1)]
        win = pair[self._wins[pair]]
        return self._laws[int(win[0])] if win.size else self._cover_law

    def _distribute(self, data, force: float, geoms: list[int], out: np.ndarray) -> None:
        """Split ``force`` over the cells like the cover's pressure under ``geoms``, spread by
        the point-spread function, with the contact forces' first moments."""
        sid = self._site_id
        p_s = data.site_xpos[sid]
        R_s = data.site_xmat[sid].reshape(3, 3)
        sdf, m = self._sdf, self.model
        first = True
        done_laminae: list[int] = []
        for g in geoms:
            kind = self._sdf_kind[g]
            if kind < 0:
                continue
            if kind == SDF_LAMINA:  # one field per lamina, whichever of its pieces touch
                b, poly, half_t = self._laminae[g]
                if b in done_laminae:
                    continue
                done_laminae.append(b)
                R_b = data.xmat[b].reshape(3, 3)
                sdf_lamina(poly, half_t, R_s.T @ R_b, (p_s - data.xpos[b]) @ R_b, self._pts_s, sdf, first)
                first = False
                continue
            R_g = data.geom_xmat[g].reshape(3, 3)
            # sample points in the geom's frame: loc = R_g^T (p_s + R_s x - p_g) = x A + c
            sdf_union(kind, m.geom_size[g], R_s.T @ R_g, (p_s - data.geom_xpos[g]) @ R_g,
                      self._pts_s, sdf, first)
            first = False
        cells = self._cells
        total = 0.0
        if not first:
            total = cover_cells(sdf, self._nxs, self._law, *self._psf, self._tmp, cells)
        if not total > 0.0:  # no field (unsupported geom type): a point load under the CoP
            cop = self._target
            h = CELL_PITCH_M / SUB
            kx = int(np.clip(np.floor(cop[0] / h + self._nxs / 2), 0, self._nxs - 1))
            ky = int(np.clip(np.floor(cop[1] / h + SUB * N_ROWS / 2), 0, SUB * N_ROWS - 1))
            sdf.fill(1.0)
            sdf[ky * self._nxs + kx] = -1e-3
            total = cover_cells(sdf, self._nxs, self._law, *self._psf, self._tmp, cells)
        flat = out.reshape(-1)
        if self.params.match_moments:
            match_moments(cells, _CELL_X, _CELL_Y, self._target[0], self._target[1], force, flat)
        else:
            np.multiply(cells, force / total, out=flat)

    def contact_normal_force(self, data: mujoco.MjData) -> float:
        """Total normal force over all contacts involving the pad (for calibration tests)."""
        ncon = data.ncon
        if ncon == 0:
            return 0.0
        geom = data.contact.geom
        pad = self._geom_is_pad[geom]
        total = 0.0
        for k in np.flatnonzero(pad[:, 0] | pad[:, 1]):
            mujoco.mj_contactForce(self.model, data, int(k), self._f6)
            total += self._f6[0]
        return float(total)

    # ------------------------------------------------------------------ sensor effects
    def apply_effects(self, true_forces: np.ndarray, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """Sensor model on a (6,14) array of true cell forces -> one frame, no latency (see
        module doc). Advances the drift and the hysteresis memory."""
        p = self.params
        x = self._work
        x[:] = np.asarray(true_forces, dtype=np.float64).reshape(-1)
        if p.drift_n_per_s > 0.0:  # random walk, N/sqrt(s)
            dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
            if dt > 0.0:
                self._rng.standard_normal(out=self._rand)
                self._rand *= p.drift_n_per_s * math.sqrt(dt)
                self._drift += self._rand
        self._t_last = t
        if p.noise_std_n > 0.0:
            self._rng.standard_normal(out=self._rand)
            self._rand *= p.noise_std_n
        else:
            self._rand.fill(0.0)
        sensor_effects(x, p.hysteresis, self._memory, self._last_ln, self._sens, self._knee, self._sat,
                       self._drift, self._rand, int(p.adc_counts), p.threshold_n, x)
        if p.binary:  # 8. binary: every cell reads only on / off (the surface-following paper's sensor)
            np.greater(x, p.binary_threshold_n, out=self._on)
            np.multiply(self._on, p.binary_on_n, out=x)
        if out is None:
            return x.reshape(N_ROWS, N_COLS).copy()
        out.reshape(-1)[:] = x
        return out

    def sample(self, data: mujoco.MjData, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """One sensor frame (6,14) float64 N: the frame of ``latency_frames`` calls before
        (zeros until there was one), with all sensor effects applied; never negative.

        Returns a new array unless ``out`` (a (6,14) float64 array) is given."""
        self.cell_forces(data, self._true)
        n = self._delay.shape[0]
        if n == 0:
            return self.apply_effects(self._true, t, out)
        out = np.empty((N_ROWS, N_COLS)) if out is None else out
        slot = self._delay[self._delay_head]
        out[:] = slot  # the oldest frame in the line ...
        self.apply_effects(self._true, t, slot)  # ... makes room for the newest
        self._delay_head = (self._delay_head + 1) % n
        return out
