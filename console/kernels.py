"""Compiled kernels for the math that runs every tick (numba).

A 1 kHz tick in Python is a few dozen numpy calls on 6- and 7-vectors, each costing a
microsecond of call overhead for nanoseconds of arithmetic; these kernels do the same
arithmetic in one compiled call each. They hold no state and allocate nothing: every
output goes into a buffer the caller owns. The equations are the ones cited by the callers:

- ``impedance_torque``: eq. 1 (console/impedance.py)
- ``image_moments``: SPEC 3 (console/features.py)
- ``sdf_union`` / ``bin_depth``: the cover's indentation field (backends/sim_sensor.py)

``cache=True`` keeps the compiled code in ``__pycache__`` so that only the first process on
a machine pays the compilation (about a second per kernel).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def log3(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector of a rotation matrix (the inverse of Rodrigues' formula)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    c = min(max(0.5 * (tr - 1.0), -1.0), 1.0)
    th = math.acos(c)
    vx, vy, vz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if th < 1e-6:  # near identity: first order
        out[0], out[1], out[2] = 0.5 * vx, 0.5 * vy, 0.5 * vz
    elif th > math.pi - 1e-4:  # near pi: R ~ -I + 2 a a^T, axis from the largest diagonal
        i = 0
        if R[1, 1] > R[i, i]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        a = np.empty(3)
        a[i] = math.sqrt(max(0.5 * (R[i, i] + 1.0), 0.0))
        for j in range(3):
            if j != i:
                a[j] = 0.25 * (R[i, j] + R[j, i]) / a[i]
        if a[0] * vx + a[1] * vy + a[2] * vz < 0.0:  # the skew part gives the direction
            a[0], a[1], a[2] = -a[0], -a[1], -a[2]
        na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        out[0], out[1], out[2] = th * a[0] / na, th * a[1] / na, th * a[2] / na
    else:
        k = th / (2.0 * math.sin(th))
        out[0], out[1], out[2] = k * vx, k * vy, k * vz


@njit(cache=True)
def impedance_torque(p_des, R_des, p, R, A, xdot, K, D, null_ref, kn_n, dn_n, q, qd, g,
                     near_limits, q_lo, q_hi, k_limit, tau_max, err, wrench, tau):
    """tau = J^T (K (x_des - x) - D xdot) + g(q) + n s_null + tau_lim, saturated (eq. 1).

    ``A`` stacks J (rows 0-5) and the unit null vector n (row 6); the rotation error is
    log3(R_des R^T); s_null = null_ref - kn_n.q - dn_n.qd. Fills err, wrench and tau.
    """
    Re = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Re[i, j] = R_des[i, 0] * R[j, 0] + R_des[i, 1] * R[j, 1] + R_des[i, 2] * R[j, 2]
    rot = np.empty(3)
    log3(Re, rot)
    for i in range(3):
        err[i] = p_des[i] - p[i]
        err[3 + i] = rot[i]
    for i in range(6):
        wrench[i] = K[i] * err[i] - D[i] * xdot[i]
    n = q.shape[0]
    s_null = null_ref
    for j in range(n):
        s_null -= kn_n[j] * q[j] + dn_n[j] * qd[j]
    for j in range(n):
        t = g[j] + A[6, j] * s_null
        for i in range(6):
            t += A[i, j] * wrench[i]
        if near_limits:
            if q[j] < q_lo[j]:
                t += k_limit * (q_lo[j] - q[j])
            elif q[j] > q_hi[j]:
                t += k_limit * (q_hi[j] - q[j])
        tau[j] = min(max(t, -tau_max[j]), tau_max[j])


@njit(cache=True)
def image_moments(p, x, y, cell_var, thr_abs, thr_rel, out):
    """Moments of a pressure image (flat), SPEC 3. Returns a status code:
    0 ok, 1 NaN, 2 inf, 3 negative. ``out`` receives
    (f, CoP_x, CoP_y, CoC_x, CoC_y, alpha, lambda_max/lambda_min, n_contact, min, max)."""
    n = p.shape[0]
    f = sx = sy = sxx = syy = sxy = 0.0
    lo, hi = math.inf, -math.inf
    for i in range(n):
        v = p[i]
        if math.isnan(v):
            return 1
        if math.isinf(v):
            return 2
        if v < 0.0:
            return 3
        lo = min(lo, v)
        hi = max(hi, v)
        f += v
        sx += v * x[i]
        sy += v * y[i]
        sxx += v * x[i] * x[i]
        syy += v * y[i] * y[i]
        sxy += v * x[i] * y[i]
    out[0], out[8], out[9] = f, lo, hi
    if f <= 0.0:
        for k in range(1, 8):
            out[k] = 0.0
        return 0
    cx, cy = sx / f, sy / f
    mu20 = sxx / f - cx * cx + cell_var
    mu02 = syy / f - cy * cy + cell_var
    mu11 = sxy / f - cx * cy
    alpha = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    if alpha <= -0.5 * math.pi:
        alpha += math.pi
    half_tr = 0.5 * (mu20 + mu02)
    disc = math.sqrt(0.25 * (mu20 - mu02) ** 2 + mu11 * mu11)
    ratio = (half_tr + disc) / max(half_tr - disc, 1e-12)
    thr = max(thr_abs, thr_rel * hi)
    cnt = 0
    bx = by = 0.0
    for i in range(n):
        if p[i] > thr:
            cnt += 1
            bx += x[i]
            by += y[i]
    if cnt == 0:
        ccx, ccy = cx, cy
    else:
        ccx, ccy = bx / cnt, by / cnt
    out[1], out[2], out[3], out[4], out[5], out[6], out[7] = cx, cy, ccx, ccy, alpha, ratio, cnt
    return 0


SDF_SPHERE, SDF_CAPSULE, SDF_CYLINDER, SDF_BOX, SDF_ELLIPSOID, SDF_PLANE = range(6)


@njit(cache=True)
def sdf_union(kind, size, A, c, pts, sdf, first):
    """sdf = min(sdf, distance of ``pts`` to a primitive), points mapped into the geom frame
    by loc = pts A + c; negative inside. ``first``: overwrite instead of min."""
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
        else:  # plane
            d = lz
        if first or d < sdf[i]:
            sdf[i] = d


@njit(cache=True)
def bin_depth(sdf, cell, out):
    """out[c] = sum of max(-sdf, 0) over the samples of cell c; returns the total."""
    out[:] = 0.0
    total = 0.0
    for i in range(sdf.shape[0]):
        d = -sdf[i]
        if d > 0.0:
            out[cell[i]] += d
            total += d
    return total


@njit(cache=True)
def _det(M):
    """Determinant by Gaussian elimination with partial pivoting (destroys M)."""
    n = M.shape[0]
    det = 1.0
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[piv, c]):
                piv = r
        if M[piv, c] == 0.0:
            return 0.0
        if piv != c:
            for k in range(n):
                M[c, k], M[piv, k] = M[piv, k], M[c, k]
            det = -det
        det *= M[c, c]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for k in range(c, n):
                M[r, k] -= f * M[c, k]
    return det


@njit(cache=True)
def damping_and_null(J, Minv, K, zeta, null_prev, D, n):
    """D_i = 2 zeta sqrt(K_i m_i), m_i = 1 / (J M^-1 J^T)_ii (the apparent mass of {s} along
    axis i), and n = the normalised generalised cross product of J's rows,
    n_c = (-1)^c det(J without column c), which spans null(J) for a full-rank 6 x 7 J; its
    sign follows ``null_prev``. Returns False (n = 0) when J is singular."""
    rows, cols = J.shape
    for i in range(rows):
        a = 0.0
        for j in range(cols):
            s = 0.0
            for k in range(cols):
                s += Minv[j, k] * J[i, k]
            a += J[i, j] * s
        D[i] = 2.0 * zeta * math.sqrt(K[i] / max(a, 1e-9))
    minor = np.empty((rows, rows))
    for c in range(cols):
        m = 0
        for k in range(cols):
            if k != c:
                for i in range(rows):
                    minor[i, m] = J[i, k]
                m += 1
        n[c] = (1.0 if c % 2 == 0 else -1.0) * _det(minor)
    norm = math.sqrt(np.sum(n * n))
    if norm < 1e-12:
        n[:] = 0.0
        return False
    sgn = 1.0 if np.sum(n * null_prev) >= 0.0 else -1.0
    for c in range(cols):
        n[c] *= sgn / norm
    return True


@njit(cache=True)
def cover_force(geom, efc_address, dim, frame, efc_force, pyramidal, is_cover, zs, touching):
    """Force pressing the cover along -{s}z from the contact solver's forces (decoded as
    mujoco.mj_contactForce does: the normal force is the sum of the pyramid's edge forces,
    or the first row of an elliptic cone); marks the geoms touching the cover in
    ``touching``. The contact normal points from geom1 to geom2: a cover that is geom1 is
    pressed by fn (n . zs), one that is geom2 by -fn (n . zs). Friction is tangential to the
    cover's face and does not press it."""
    total = 0.0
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
        along = fn * (frame[k, 0] * zs[0] + frame[k, 1] * zs[1] + frame[k, 2] * zs[2])
        if on1:
            total += along
            touching[g2] = True
        else:
            total -= along
            touching[g1] = True
    return total


@njit(cache=True)
def sensor_effects(x, sens, knee, sat, drift, noise, threshold, out):
    """The WTS's own effects on true cell forces ``x`` (flat): sensitivity map, smooth
    saturation above ``knee`` (knee + (sat - knee) tanh((x - knee)/(sat - knee))), drift
    offset, noise sample, threshold (readings below it read 0), clip to [0, sat]; NaN reads 0."""
    span = max(sat - knee, 1e-12)
    for i in range(x.shape[0]):
        v = x[i] * sens[i]
        if v > knee:
            v = knee + span * math.tanh((v - knee) / span)
        v += drift[i] + noise[i]
        if not v >= threshold:  # also NaN
            v = 0.0
        out[i] = min(v, sat)


@njit(cache=True)
def exp3(w, out):
    """Rotation matrix of a rotation vector (Rodrigues' formula)."""
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th < 1e-9:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / (th * th)
    x, y, z = w[0], w[1], w[2]
    out[0, 0] = 1.0 - b * (y * y + z * z)
    out[1, 1] = 1.0 - b * (x * x + z * z)
    out[2, 2] = 1.0 - b * (x * x + y * y)
    out[0, 1] = -a * z + b * x * y
    out[1, 0] = a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[2, 0] = -a * y + b * x * z
    out[1, 2] = -a * x + b * y * z
    out[2, 1] = a * x + b * y * z


@njit(cache=True)
def _mm(A, B, out):  # out = A B (3 x 3)
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _mmt(A, B, out):  # out = A B^T
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[j, 0] + A[i, 1] * B[j, 1] + A[i, 2] * B[j, 2]


@njit(cache=True)
def _mtm(A, B, out):  # out = A^T B
    for i in range(3):
        for j in range(3):
            out[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]


@njit(cache=True)
def _clip3(v, limit):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n > limit:
        s = limit / n
        v[0] *= s
        v[1] *= s
        v[2] *= s
        return True
    return False


@njit(cache=True)
def _limit_pose(p_des, R_des, p0, R0, max_m, max_rad):
    """Pull the pose (p_des, R_des) to within max_m and max_rad of (p0, R0), in place."""
    dp = p_des - p0
    if _clip3(dp, max_m):
        for i in range(3):
            p_des[i] = p0[i] + dp[i]
    M = np.empty((3, 3))
    w = np.empty(3)
    _mmt(R_des, R0, M)
    log3(M, w)
    if _clip3(w, max_rad):
        E = np.empty((3, 3))
        exp3(w, E)
        _mm(E, R0, R_des)


@njit(cache=True)
def servo_step(d, Pm, Sg, active, kp, ki, dt, to_si, p, R, ref_p, ref_R, integral, bumpless,
               max_step_m, max_step_rad, max_off_m, max_off_rad, max_off_mm, e_s, u_s):
    """One tick of the servo law (SPEC 5), updating the setpoint (ref_p, ref_R) in place.

    d = s_des - s_hat on the columns P reads (0 elsewhere); e_s = P d (eq. 6); the signed
    error G o e_s drives a PI per active twist row (eq. 8, in {s}, mm/rad -> m/rad); inactive
    rows hold the latched setpoint; x_des = x + Ad_{g<-s} u (eq. 7, Ad at the {s} origin);
    then the per-tick step limit (from the previous setpoint) and the offset limit (from the
    measured pose). ``bumpless`` loads the integral with the offset already commanded.
    """
    signed = np.empty(6)
    for i in range(6):
        a = 0.0
        b = 0.0
        for j in range(6):
            a += Pm[i, j] * d[j]
            b += Sg[i, j] * d[j]
        e_s[i] = a
        signed[i] = b
    M = np.empty((3, 3))
    hold = np.empty(6)
    w = np.empty(3)
    _mtm(R, ref_R, M)  # R^T R_ref
    log3(M, w)
    for i in range(3):
        hold[i] = R[0, i] * (ref_p[0] - p[0]) + R[1, i] * (ref_p[1] - p[1]) + R[2, i] * (ref_p[2] - p[2])
        hold[3 + i] = w[i]
    for i in range(6):
        if not active[i]:
            u_s[i] = hold[i]
            continue
        if bumpless:
            offset = hold[i] / to_si[i]  # mm or rad
            integral[i] = (offset - kp[i] * signed[i]) / ki[i] if ki[i] > 0.0 else 0.0
        integral[i] += signed[i] * dt
        lim = (max_off_mm if i < 3 else max_off_rad) / max(ki[i], 1e-9)
        integral[i] = min(max(integral[i], -lim), lim)
        u_s[i] = (kp[i] * signed[i] + ki[i] * integral[i]) * to_si[i]
    # x_des = x + Ad u
    p_des = np.empty(3)
    for i in range(3):
        p_des[i] = p[i] + R[i, 0] * u_s[0] + R[i, 1] * u_s[1] + R[i, 2] * u_s[2]
    E = np.empty((3, 3))
    R_des = np.empty((3, 3))
    exp3(u_s[3:], E)
    _mm(R, E, R_des)
    _limit_pose(p_des, R_des, ref_p, ref_R, max_step_m, max_step_rad)  # step from the previous setpoint
    _limit_pose(p_des, R_des, p, R, max_off_m, max_off_rad)  # offset from the measured pose
    for i in range(3):
        ref_p[i] = p_des[i]
        for j in range(3):
            ref_R[i, j] = R_des[i, j]


def warm_up() -> None:
    """Call every kernel once on dummy data, so that loading (or compiling) them happens
    before a paced loop starts rather than as a late tick in the middle of a run."""
    z3, z6, z7, I3 = np.zeros(3), np.zeros(6), np.zeros(7), np.eye(3)
    A = np.zeros((7, 7))
    impedance_torque(z3, I3, z3, I3, A, z6, z6, z6, 0.0, z7, z7, z7, z7, z7, False, z7, z7, 0.0,
                     np.ones(7), np.zeros(6), np.zeros(6), np.zeros(7))
    damping_and_null(np.eye(6, 7), np.eye(7), np.ones(6), 0.7, np.ones(7), np.zeros(6), np.zeros(7))
    image_moments(np.ones(84), np.zeros(84), np.zeros(84), 1.0, 0.05, 0.05, np.zeros(10))
    pts = np.zeros((4, 3))
    sdf = np.zeros(4)
    for kind in range(6):
        sdf_union(kind, np.ones(3), I3, z3, pts, sdf, True)
    bin_depth(sdf, np.zeros(4, dtype=np.int64), np.zeros(84))
    touching = np.zeros(2, dtype=bool)
    cover_force(np.zeros((0, 2), dtype=np.int32), np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32),
                np.zeros((0, 9)), np.zeros(0), True, touching, z3, touching)
    sensor_effects(np.zeros(84), np.ones(84), 2.3, 2.9, np.zeros(84), np.zeros(84), 0.02, np.zeros(84))
    servo_step(z6, np.zeros((6, 6)), np.zeros((6, 6)), np.zeros(6, dtype=bool), z6, z6, 0.01, np.ones(6),
               z3, I3, np.zeros(3), np.eye(3), np.zeros(6), False, 1e-3, 1e-2, 1e-2, 0.1, 10.0,
               np.zeros(6), np.zeros(6))
