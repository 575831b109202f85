"""Simulated Weiss WTS-0614 tactile array (6 x 14 cells) on the MuJoCo plant.

Physics: the rubber cover is a row of 4 soft-contact box tiles ``wts_cover_*`` over the
pad's face (a line contact costs MuJoCo about 8 contacts instead of 2 per cell, which keeps
a 1 ms step cheap). The cover is read as a Winkler foundation: the local pressure is proportional
to the local indentation. Every frame:

  1. F = the force the objects press onto the cover along -{s}z: the contact forces
     (normal + friction, from ``mujoco.mj_contactForce``) of the cover's contacts.
  2. The indentation field: on a grid of 2 x 2 samples per cell (the cover is exactly the
     active area, 47.6 x 20.4 mm), the depth of each sample point inside the touching geoms,
     from their signed distance functions (sphere, capsule, cylinder, box, ellipsoid, plane;
     union = min over geoms).
  3. cell force = F * (sum of depth over the cell's samples) / (sum of depth over all
     samples): F is split like the indentation and the cells sum to F. A touching geom of
     another type (mesh...) gives no field: its force goes to the cell under the contact.

Sensor effects applied by ``sample`` (in this order), all per cell, in newtons:
  1. spread (``SensorParams.spread`` = s): the elastic cover passes a fraction s of each
     cell's load to its 4-neighbours in equal parts (border cells share only among the
     neighbours they have), so the sum is preserved.  Default 0.
  2. sensitivity map: cells of the outer ring (rows 0 and 5, columns 0 and 13) have gain
     ``border_sensitivity``; all others 1.
  3. smooth saturation: identity up to knee = ``saturation_knee`` * S (S = saturation_n),
     then knee + (S - knee) * tanh((x - knee) / (S - knee)), which tends to S (C1 at the knee).
  4. drift: a per-cell random walk, an additive offset whose increment over dt is
     N(0, (drift_n_per_s**2) * dt); so ``drift_n_per_s`` is in N / sqrt(s).  Default 0.
  5. white noise N(0, noise_std_n**2) per cell and frame.
  6. threshold: readings below ``threshold_n`` read 0, like the WTS's own threshold
     (command 0x34); without it, clipped noise alone would sum to ~0.3 N over 84 cells.
  7. clip to [0, S]: the reading is never negative and never above full scale; NaN/inf
     (from a diverged simulation) read as 0 / S.

Random numbers come from one ``numpy.random.Generator`` seeded with ``SensorParams.seed``
(or the seed given to ``reset``): the same seed and the same calls give the same frames.

Timing: ``sample`` computes a new frame each time it is called; the caller schedules it at
``rate_hz`` (``period_s``).  ``t`` is the simulation time, used only for drift.

Row/column convention: array index [i, j], row i = 0..5 along {s}y, column j = 0..13 along
{s}x, cell centre (x, y) = ((j - 6.5) * 3.4 mm, (i - 2.5) * 3.4 mm) in {s}
(``console.robot.CELL_CENTERS_M``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numba import njit

from backends.sim_model import COVER_GEOMS
from console.robot import CELL_PITCH_M, CELL_SATURATION_N, N_COLS, N_ROWS, PAD_BODY, SENSOR_FRAME

N_CELLS = N_ROWS * N_COLS



# -- compiled kernels of the sensor model ---------------------------------------------------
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



@dataclass
class SensorParams:
    rate_hz: float = 100.0
    saturation_n: float = CELL_SATURATION_N          # a cell saturates smoothly near this value
    noise_std_n: float = 0.01          # white noise per cell, N
    drift_n_per_s: float = 0.0         # random-walk drift per cell, N / sqrt(s)
    border_sensitivity: float = 0.85   # gain of the outer ring of cells (1.0 = uniform)
    spread: float = 0.0                # fraction of a cell's load passed to its 4-neighbours
    seed: int | None = None
    saturation_knee: float = 0.8       # saturation starts bending at this fraction of saturation_n
    threshold_n: float = 0.02          # readings below this are reported as 0 (the WTS threshold, cmd 0x34)


def _spread_matrix(s: float) -> np.ndarray:
    """(84, 84) sum-preserving spread matrix M: out_flat = M @ in_flat."""
    M = np.eye(N_CELLS) * (1.0 - s)
    for i in range(N_ROWS):
        for j in range(N_COLS):
            nb = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                  if 0 <= i + di < N_ROWS and 0 <= j + dj < N_COLS]
            src = i * N_COLS + j
            for (a, b) in nb:
                M[a * N_COLS + b, src] += s / len(nb)
    return M



def _sample_grid(sub: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the cover in {s} (z = 0), ``sub`` x ``sub`` per cell, and the flat
    cell index of each."""
    h = CELL_PITCH_M / sub
    kx, ky = np.arange(sub * N_COLS), np.arange(sub * N_ROWS)
    X, Y = np.meshgrid((kx + 0.5) * h - N_COLS * CELL_PITCH_M / 2, (ky + 0.5) * h - N_ROWS * CELL_PITCH_M / 2)
    KX, KY = np.meshgrid(kx, ky)
    cell = (KY // sub) * N_COLS + KX // sub
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    return np.ascontiguousarray(pts), cell.ravel().astype(np.int64)


# MuJoCo geom type -> signed-distance kernel (console.sdf_union); others have no field
_SDF_KIND = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): SDF_SPHERE,
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): SDF_CAPSULE,
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): SDF_CYLINDER,
    int(mujoco.mjtGeom.mjGEOM_BOX): SDF_BOX,
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): SDF_ELLIPSOID,
    int(mujoco.mjtGeom.mjGEOM_PLANE): SDF_PLANE,
}


class SimTactileSensor:
    """Simulated WTS-0614 reading the contacts of the ``wts_cover_*`` tiles of a MuJoCo model."""

    def __init__(self, model: mujoco.MjModel, params: SensorParams | None = None):
        self.model = model
        self.params = SensorParams() if params is None else replace(params)
        self._cover = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in COVER_GEOMS}
        if -1 in self._cover:
            raise ValueError(f"model lacks the cover geoms {COVER_GEOMS[0]}...{COVER_GEOMS[-1]}")
        self._is_cover = np.zeros(model.ngeom, dtype=bool)
        self._is_cover[list(self._cover)] = True
        self._touching = np.zeros(model.ngeom, dtype=bool)
        self._pyramidal = model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        self.last_force_n = 0.0
        self._pts_s, self._pt_cell = _sample_grid()
        self._sdf = np.zeros(len(self._pts_s))
        self._w = np.zeros(N_CELLS)
        self._sdf_kind = np.array([_SDF_KIND.get(int(t), -1) for t in model.geom_type])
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
        self._drift = np.zeros(N_CELLS)
        self._configure()
        self.reset()

    # ------------------------------------------------------------------ configuration
    def _configure(self) -> None:
        p = self.params
        sens = np.ones((N_ROWS, N_COLS))
        sens[0, :] = sens[-1, :] = sens[:, 0] = sens[:, -1] = p.border_sensitivity
        self._sens = sens.reshape(-1).copy()
        self._M = _spread_matrix(p.spread) if p.spread > 0.0 else None
        self._sat = float(p.saturation_n)
        self._knee = float(p.saturation_knee) * self._sat

    def set_params(self, params: SensorParams) -> None:
        """Change the sensor effects (keeps the random generator and the drift state)."""
        self.params = replace(params)
        self._configure()

    @property
    def sensitivity(self) -> np.ndarray:
        """(6, 14) per-cell gain map."""
        return self._sens.reshape(N_ROWS, N_COLS).copy()

    @property
    def period_s(self) -> float:
        return 1.0 / self.params.rate_hz

    def reset(self, seed=None) -> None:
        """Restart the random generator (seed, else params.seed) and zero the drift."""
        self._rng = np.random.default_rng(self.params.seed if seed is None else seed)
        self._drift.fill(0.0)
        self._t_last = None

    # ------------------------------------------------------------------ physics
    def cell_forces(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """True per-cell normal force (6,14) N from the cover's contacts, before sensor effects.

        Also sets ``last_force_n``, the total force pressing the cover (for ``truth``)."""
        out = np.zeros((N_ROWS, N_COLS)) if out is None else out
        self.last_force_n = 0.0
        if data.ncon == 0:
            out.fill(0.0)
            return out
        con = data.contact
        touching = self._touching
        touching[:] = False
        force = cover_force(con.geom, con.efc_address, con.dim, con.frame, data.efc_force,
                                    self._pyramidal, self._is_cover, self._zs(data), touching)
        self.last_force_n = max(force, 0.0)
        others = np.flatnonzero(touching).tolist()
        if not others:
            out.fill(0.0)
            return out
        self._distribute(data, self.last_force_n, others, con, out)
        return out

    def _distribute(self, data, force: float, geoms: list[int], con, out: np.ndarray) -> None:
        """Split ``force`` over the cells like the indentation of ``geoms`` into the cover."""
        flat = out.reshape(-1)
        flat.fill(0.0)
        if force <= 0.0:
            return
        sid = self._site_id
        p_s = data.site_xpos[sid]
        R_s = data.site_xmat[sid].reshape(3, 3)
        sdf, m = self._sdf, self.model
        first = True
        for g in geoms:
            kind = self._sdf_kind[g]
            if kind < 0:
                continue
            R_g = data.geom_xmat[g].reshape(3, 3)
            # sample points in the geom's frame: loc = R_g^T (p_s + R_s x - p_g) = x A + c
            sdf_union(kind, m.geom_size[g], R_s.T @ R_g, (p_s - data.geom_xpos[g]) @ R_g,
                              self._pts_s, sdf, first)
            first = False
        w = self._w
        total = 0.0 if first else bin_depth(sdf, self._pt_cell, w)
        if total > 0.0:
            np.multiply(w, force / total, out=flat)
        else:  # no field (unsupported geom type): the force goes under the cover's contacts
            on = self._is_cover[con.geom].any(axis=1)
            c = R_s.T @ (con.pos[on].mean(axis=0) - p_s)
            j = int(np.clip(np.floor(c[0] / CELL_PITCH_M + N_COLS / 2), 0, N_COLS - 1))
            i = int(np.clip(np.floor(c[1] / CELL_PITCH_M + N_ROWS / 2), 0, N_ROWS - 1))
            flat[i * N_COLS + j] = force

    def _zs(self, data):
        return data.site_xmat[self._site_id, 2::3]             # {s}z in world (third column)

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
        """Sensor model on a (6,14) array of true cell forces -> one frame (see module doc)."""
        p = self.params
        x = self._work
        src = np.asarray(true_forces, dtype=np.float64).reshape(-1)
        if self._M is not None:
            np.matmul(self._M, src, out=x)
        else:
            x[:] = src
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
        sensor_effects(x, self._sens, self._knee, self._sat, self._drift, self._rand,
                               p.threshold_n, x)
        if out is None:
            return x.reshape(N_ROWS, N_COLS).copy()
        out.reshape(-1)[:] = x
        return out

    def sample(self, data: mujoco.MjData, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """One sensor frame (6,14) float64 N with sensitivity map, saturation, noise, drift applied; never negative.

        Returns a new array unless ``out`` (a (6,14) float64 array) is given."""
        self.cell_forces(data, self._true)
        return self.apply_effects(self._true, t, out)


def warm_up() -> None:
    """Load the sensor's compiled kernels (the plant's side; the controller warms up its own)."""
    I3, z3 = np.eye(3), np.zeros(3)
    pts, sdf = np.zeros((4, 3)), np.zeros(4)
    for kind in range(6):
        sdf_union(kind, np.ones(3), I3, z3, pts, sdf, True)
    bin_depth(sdf, np.zeros(4, dtype=np.int64), np.zeros(84))
    touching = np.zeros(2, dtype=bool)
    cover_force(np.zeros((0, 2), dtype=np.int32), np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32),
                np.zeros((0, 9)), np.zeros(0), True, touching, z3, touching)
    sensor_effects(np.zeros(84), np.ones(84), 2.3, 2.9, np.zeros(84), np.zeros(84), 0.02, np.zeros(84))
