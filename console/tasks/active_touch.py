"""Bayesian active touch: histogram likelihoods, evidence to threshold, decisions (docs/method.md §6b).

The perception of the active-touch tasks, independent of any backend and of the tapping
motion (``console/tasks/tapping.py`` drives the arm and hands one observation per tap here):

- ``LikelihoodModel``: per class (radial offset r_l, edge angle theta_i) and per sensor
  dimension k (the 84 cells), a histogram of the cell values over ``N_BINS`` = 100 bins,
  learned from training taps (``console/runs/train.py``). log P(z | r_l, theta_i) is the mean over
  the tap's samples j and dimensions k of log P_k(s_k(j) | r_l, theta_i) (eq. 9).
  Saved as ``.npz`` (``save`` / ``load``); a missing or corrupt file is a ``ValueError``
  naming the file and the field at fault.
- ``Perception``: the posterior over (r, theta) from a flat prior, updated by Bayes' rule per
  tap (eq. 1, 2) with the evidence kappa log P(z | r, theta) (kappa = N_dims by default: eq. 9's
  mean over the 84 cells moved the posterior by under 1 % per tap, docs/method.md §10); a decision when the angle marginal of one class exceeds ``p_dec`` (eq. 3,
  MAP angle); the intermediate radial estimate (eq. 4); the belief shift after each radial
  move (eq. 7, beliefs entering the range uniform); reset to flat after a decision.
- ``policy``: dr = [g_r (r_fix - r_est)]_l, dtheta = [g_theta (theta_fix - theta_dec)]_i,
  rounded towards zero to whole class steps (eq. 5, 6), and the tangential move de.
"""
from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

N_BINS = 100
R_CLASSES_MM = np.arange(-9.0, 11.0)  # N_r = 20 radial offsets, -9 .. 10 mm (positive: onto the object)
THETA_CLASSES_DEG = np.arange(-40.0, 41.0, 10.0)  # N_theta = 9 edge angles, -40 .. 40 deg
MODEL_VERSION = 1
EPS_COUNT = 0.5  # pseudo-count per bin: an unseen bin is unlikely, never impossible


@dataclass
class LikelihoodModel:
    """Histogram likelihoods P_k(b | r_l, theta_i) (eq. 9) and how they were trained."""

    r_mm: np.ndarray  # (N_r,)
    theta_deg: np.ndarray  # (N_theta,)
    value_range: tuple[float, float]  # the sensor values the bins span (N)
    counts: np.ndarray  # (N_r, N_theta, N_dims, N_bins) training samples per bin
    n_samples: int  # time samples per tap
    meta: dict = field(default_factory=dict)
    eps: float = EPS_COUNT
    log_p: np.ndarray = field(init=False, repr=False)  # (N_dims, N_bins, N_r * N_theta)

    def __post_init__(self) -> None:
        self.r_mm = np.asarray(self.r_mm, float)
        self.theta_deg = np.asarray(self.theta_deg, float)
        c = np.asarray(self.counts, float)
        if c.ndim != 4 or c.shape[:2] != (self.r_mm.size, self.theta_deg.size):
            raise ValueError(f"counts has shape {c.shape}, expected (N_r={self.r_mm.size}, "
                             f"N_theta={self.theta_deg.size}, N_dims, N_bins)")
        lo, hi = (float(v) for v in self.value_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise ValueError(f"value_range {self.value_range!r} must be two finite numbers, low < high")
        self.value_range = (lo, hi)
        p = (c + self.eps) / (c.sum(axis=3, keepdims=True) + self.eps * c.shape[3])
        n_r, n_t, n_d, n_b = c.shape
        self.log_p = np.ascontiguousarray(np.log(p).transpose(2, 3, 0, 1).reshape(n_d, n_b, n_r * n_t))

    @property
    def n_dims(self) -> int:
        return int(self.counts.shape[2])

    @property
    def n_bins(self) -> int:
        return int(self.counts.shape[3])

    def bins(self, z: np.ndarray) -> np.ndarray:
        """Bin index of each value of ``z`` (values outside the range go to the end bins)."""
        lo, hi = self.value_range
        b = np.floor((np.asarray(z, float) - lo) * (self.n_bins / (hi - lo))).astype(np.int64)
        return np.clip(b, 0, self.n_bins - 1)

    def log_likelihood(self, z: np.ndarray) -> np.ndarray:
        """log P(z | r_l, theta_i) of one tap ``z`` (N_samples, N_dims): (N_r, N_theta), eq. 9."""
        z = np.asarray(z, float)
        if z.ndim != 2 or z.shape[1] != self.n_dims:
            raise ValueError(f"a tap has shape (samples, {self.n_dims}), got {z.shape}")
        b = self.bins(z)
        k = np.broadcast_to(np.arange(self.n_dims), b.shape)
        idx = (k * self.n_bins + b).ravel()
        uniq, cnt = np.unique(idx, return_counts=True)  # most cells sit in a few bins
        ll = cnt.astype(float) @ self.log_p.reshape(-1, self.log_p.shape[2])[uniq]
        return (ll / idx.size).reshape(self.r_mm.size, self.theta_deg.size)

    # -- file ------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        counts = np.asarray(self.counts)
        dtype = np.uint16 if counts.max(initial=0) < 65535 else np.uint32
        with open(path, "wb") as fh:
            np.savez_compressed(fh, version=np.int64(MODEL_VERSION), r_mm=self.r_mm, theta_deg=self.theta_deg,
                                value_range=np.asarray(self.value_range, float), counts=counts.astype(dtype),
                                n_samples=np.int64(self.n_samples), eps=np.float64(self.eps),
                                meta=np.asarray(json.dumps(self.meta)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "LikelihoodModel":
        """The model in ``path``; ``ValueError`` naming the file (and field) if it is missing or corrupt."""
        path = Path(path)
        hint = "train one with `tactile-console train --task TASK --out FILE.npz`"
        if not path.is_file():
            raise ValueError(f"active-touch model {path}: no such file ({hint})")
        try:
            with np.load(path, allow_pickle=False) as d:
                data = {k: d[k] for k in d.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(f"active-touch model {path}: not a model file ({type(e).__name__}: {e}; {hint})") from None
        need = ("version", "r_mm", "theta_deg", "value_range", "counts", "n_samples")
        for key in need:
            if key not in data:
                raise ValueError(f"active-touch model {path}: field {key!r} is missing ({hint})")
        if int(data["version"]) != MODEL_VERSION:
            raise ValueError(f"active-touch model {path}: field 'version' is {int(data['version'])}, "
                             f"expected {MODEL_VERSION}")
        counts = data["counts"]
        if counts.ndim != 4 or not np.all(np.isfinite(counts)) or (counts < 0).any():
            raise ValueError(f"active-touch model {path}: field 'counts' must be a 4-d array of counts >= 0")
        if int(data["n_samples"]) < 1:
            raise ValueError(f"active-touch model {path}: field 'n_samples' must be >= 1")
        try:
            meta = json.loads(str(data["meta"])) if "meta" in data else {}
            return cls(data["r_mm"], data["theta_deg"], tuple(data["value_range"].tolist()), counts,
                       int(data["n_samples"]), meta, float(data.get("eps", EPS_COUNT)))
        except (ValueError, TypeError) as e:
            raise ValueError(f"active-touch model {path}: {e}") from None


def train_model(taps: np.ndarray, r_idx: np.ndarray, theta_idx: np.ndarray, value_range: tuple[float, float],
                r_mm: np.ndarray = R_CLASSES_MM, theta_deg: np.ndarray = THETA_CLASSES_DEG,
                n_bins: int = N_BINS, meta: dict | None = None) -> LikelihoodModel:
    """Histograms of training taps ``taps`` (n_taps, N_samples, N_dims) labelled with their class
    indices: every sample of every tap of a class counts in that class's histogram of its dimension."""
    taps = np.asarray(taps, float)
    n_taps, n_s, n_d = taps.shape
    counts = np.zeros((len(r_mm), len(theta_deg), n_d, n_bins), np.int64)
    lo, hi = value_range
    b = np.clip(np.floor((taps - lo) * (n_bins / (hi - lo))).astype(np.int64), 0, n_bins - 1)
    k = np.broadcast_to(np.arange(n_d), b.shape)
    ri = np.broadcast_to(np.asarray(r_idx)[:, None, None], b.shape)
    ti = np.broadcast_to(np.asarray(theta_idx)[:, None, None], b.shape)
    np.add.at(counts, (ri.ravel(), ti.ravel(), k.ravel(), b.ravel()), 1)
    return LikelihoodModel(np.asarray(r_mm, float), np.asarray(theta_deg, float), (float(lo), float(hi)),
                           counts, n_s, dict(meta or {}))


# -- perception and policy --------------------------------------------------------------------------
@dataclass
class PolicyParams:
    """The control policy of eq. 5, 6 and the decision threshold (task parameters)."""

    g_r: float = 1.0
    g_theta: float = 0.5
    r_fix_mm: float = 0.0
    theta_fix_deg: float = 0.0
    de_mm: float = 3.0
    p_dec: float | None = None  # None: 2 / N_theta (the paper's)
    evidence_scale: float | None = None  # kappa: the tap's evidence is kappa * eq. 9; None: N_dims

    def validate(self) -> None:
        for name in ("g_r", "g_theta"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 2.0):
                raise ValueError(f"{name} must be within [0, 2], got {v!r}")
        if self.p_dec is not None and not 0.0 < self.p_dec < 1.0:
            raise ValueError(f"p_dec must be within (0, 1), got {self.p_dec!r}")
        if self.evidence_scale is not None and not (math.isfinite(self.evidence_scale) and self.evidence_scale > 0):
            raise ValueError(f"evidence_scale must be a positive number, got {self.evidence_scale!r}")


@dataclass
class TapDecision:
    """What one tap made of the evidence, and the action it leads to."""

    tap: int  # 1-based count of taps
    t_in_decision: int  # taps since the last reset (t of eq. 1)
    r_est_mm: float
    theta_dec_deg: float | None  # None: no decision yet
    p_theta_max: float
    dr_mm: float
    dtheta_deg: float
    de_mm: float


def round_to_class(x: float, step: float) -> float:
    """[x] of eq. 5, 6: x rounded towards zero to a whole number of class steps."""
    return float(math.trunc(x / step + 1e-9 * math.copysign(1.0, x)) * step) if step > 0 else x


class Perception:
    """The posterior over (r_l, theta_i) of one perceptual decision at a time (eq. 1-7)."""

    def __init__(self, model: LikelihoodModel, params: PolicyParams | None = None):
        self.model = model
        self.params = params or PolicyParams()
        self.params.validate()
        self.n_r, self.n_t = model.r_mm.size, model.theta_deg.size
        self.dr_step = float(np.min(np.diff(model.r_mm))) if self.n_r > 1 else 1.0
        self.dt_step = float(np.min(np.diff(model.theta_deg))) if self.n_t > 1 else 1.0
        self.p_dec = self.params.p_dec if self.params.p_dec is not None else 2.0 / self.n_t
        # eq. 9 is a mean over samples and dimensions; the cells' evidence adds (docs/method.md §10)
        es = self.params.evidence_scale
        self.evidence_scale = float(model.n_dims if es is None else es)
        self.posterior = np.full((self.n_r, self.n_t), 1.0 / (self.n_r * self.n_t))
        self.t = 0
        self.taps = 0

    def reset(self) -> None:
        """Flat prior P(r_l, theta_i | z_0) = 1 / (N_r N_theta), t = 0."""
        self.posterior.fill(1.0 / (self.n_r * self.n_t))
        self.t = 0

    def update(self, z: np.ndarray) -> None:
        """Bayes' rule for one tap (eq. 1, 2) with the evidence kappa log P(z | r, theta), in logs."""
        ll = self.evidence_scale * self.model.log_likelihood(z)
        lp = np.log(np.maximum(self.posterior, 1e-300)) + ll
        lp -= lp.max()
        p = np.exp(lp)
        self.posterior = p / p.sum()
        self.t += 1
        self.taps += 1

    def theta_marginal(self) -> np.ndarray:
        return self.posterior.sum(axis=0)

    def r_marginal(self) -> np.ndarray:
        return self.posterior.sum(axis=1)

    def r_est(self) -> float:
        """eq. 4: the radial class of the largest marginal."""
        return float(self.model.r_mm[int(np.argmax(self.r_marginal()))])

    def decision(self) -> float | None:
        """eq. 3: the MAP angle once any angle marginal exceeds p_dec, else None."""
        m = self.theta_marginal()
        return float(self.model.theta_deg[int(np.argmax(m))]) if m.max() > self.p_dec else None

    def shift(self, dr_mm: float) -> None:
        """eq. 7: after a radial move dr the sensor's offset from the edge is r + dr, so the
        belief in r becomes the old belief in r - dr; beliefs entering the range are uniform."""
        k = int(round(dr_mm / self.dr_step))
        if k == 0:
            return
        new = np.full_like(self.posterior, 1.0 / (self.n_r * self.n_t))
        if abs(k) < self.n_r:
            if k > 0:
                new[k:] = self.posterior[:-k]
            else:
                new[:k] = self.posterior[-k:]
        self.posterior = new / new.sum()

    def step(self, z: np.ndarray) -> TapDecision:
        """One tap: evidence, then the action: radial and tangential moves after every tap
        (the beliefs shifted by the radial move), a rotation and a reset after a decision."""
        pp = self.params
        self.update(z)
        t_dec = self.t
        r_est = self.r_est()
        p_max = float(self.theta_marginal().max())
        theta_dec = self.decision()
        dr = round_to_class(pp.g_r * (pp.r_fix_mm - r_est), self.dr_step)
        dtheta = 0.0
        if theta_dec is not None:
            dtheta = round_to_class(pp.g_theta * (pp.theta_fix_deg - theta_dec), self.dt_step)
            self.reset()
        else:
            self.shift(dr)
        return TapDecision(self.taps, t_dec, r_est, theta_dec, p_max, dr, dtheta, pp.de_mm)
