"""Inverse tactile Jacobian and projection matrix (docs/method.md §4; edge-contact paper, eq. 4-6, ZMP paper).

    s_hat = J_inv(a1, a2) s,   s = [CoP_x, CoP_y, f, CoC_x, CoC_y, alpha_z]
                               s_hat = [CoP_x, CoP_y, f, ZMP_x, ZMP_y, alpha_z]

Both papers print a garbled J_inv; the project reads row 4 as ZMP_x = a1 CoC_x - CoP_x: the
moment feature CoC_x - CoP_x for an edge contact (a1 = 1) and -CoP_x, the CoP's moment arm
about the pad's centre with the ZMP's sign, for a point contact (a1 = 0); row 5 likewise with
a2 (docs/method.md §4, §10). So with a1 = 0 the entry P[ZMP_x, w_y] drives w_y from the CoP_x
error exactly like P[CoP_x, w_y] does with its own sign: the ZMP paper's switch (a1: 0 -> 1)
and the edge-contact paper's switch (move the w_y entry from the CoP_x to the ZMP_x column) give
the same motion. (A plain +CoP_x in that row, as a literal reading of the ZMP paper's text
gives, would turn the same rotation the wrong way: measured, the pad rolled off the bar.)

P is 6 x 6 binary, rows = twist components (x, y, z, w_x, w_y, w_z) in {s}, columns = s_hat.
Only the entries the papers use may be set, and at most one per row (edge-contact paper, after eq. 5):
two active entries in one row would add two tasks' errors on one axis.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping

import math

import numpy as np
from numba import njit

SHAT_NAMES = ("CoP_x", "CoP_y", "f", "ZMP_x", "ZMP_y", "alpha_z")
TWIST_NAMES = ("x", "y", "z", "w_x", "w_y", "w_z")
UNITS = {"CoP_x": "mm", "CoP_y": "mm", "f": "N", "ZMP_x": "mm", "ZMP_y": "mm", "alpha_z": "rad"}
ALPHA = SHAT_NAMES.index("alpha_z")


def wrap_angle_error(e):
    """An edge-angle difference taken modulo pi, into [-pi/2, pi/2) (docs/method.md §3, §5).

    An edge has no direction: alpha and alpha + pi are the same edge, so with alpha_des = 1.50
    rad and a measured -1.55 rad the error is 3.05 - pi = -0.09 rad, not 3.05. Floats or arrays."""
    return (np.asarray(e, dtype=float) + 0.5 * np.pi) % np.pi - 0.5 * np.pi


@njit(cache=True)
def wrap_angle(e):
    """``wrap_angle_error`` of one float, compiled (the servo's feature error, per frame)."""
    return (e + 0.5 * math.pi) % math.pi - 0.5 * math.pi


def feature_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a - b over s_hat vectors (..., 6), with the alpha_z column wrapped modulo pi."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[..., ALPHA] = wrap_angle_error(d[..., ALPHA])
    return d

# (feature, twist) entries of P that the papers use (docs/method.md §4). The edge-contact paper prints
# P[CoP_x, w_x]/P[CoP_y, w_x] in its damaged eq. 5; its text and the ZMP paper use the pairs below.
ALLOWED_ENTRIES: tuple[tuple[str, str], ...] = (
    ("CoP_x", "x"), ("ZMP_x", "x"),
    ("CoP_y", "y"), ("ZMP_y", "y"),
    ("f", "z"),
    ("CoP_y", "w_x"), ("ZMP_y", "w_x"),
    ("CoP_x", "w_y"), ("ZMP_x", "w_y"),
    ("alpha_z", "w_z"),
)


def feature_index(name: str) -> int:
    try:
        return SHAT_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown feature {name!r}; valid: {', '.join(SHAT_NAMES)}") from None


def twist_index(name: str) -> int:
    try:
        return TWIST_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown twist axis {name!r}; valid: {', '.join(TWIST_NAMES)}") from None


def j_inv(a1: int = 1, a2: int = 1) -> np.ndarray:
    """The 6 x 6 inverse tactile Jacobian for switches a1, a2 in {0, 1} (docs/method.md §4)."""
    for name, a in (("a1", a1), ("a2", a2)):
        if a not in (0, 1):
            raise ValueError(f"switch {name} must be 0 or 1, got {a!r}")
    J = np.eye(6)
    # row 3: a1 CoC_x - CoP_x (the ZMP feature; -CoP_x about a point contact)
    J[3, :] = 0.0
    J[3, 0] = -1.0
    J[3, 3] = float(a1)
    # row 4: a2 CoC_y - CoP_y
    J[4, :] = 0.0
    J[4, 1] = -1.0
    J[4, 4] = float(a2)
    return J


def transform_features(s: np.ndarray, a1: int = 1, a2: int = 1, out: np.ndarray | None = None) -> np.ndarray:
    """s_hat = J_inv(a1, a2) s without building the matrix (100 Hz path)."""
    out = np.empty(6) if out is None else out
    out[:] = s
    out[3] = s[3] - s[0] if a1 else -s[0]
    out[4] = s[4] - s[1] if a2 else -s[1]
    return out


@dataclass
class Projection:
    """The binary projection matrix P (rows twist, columns s_hat) with the one-per-row rule."""

    matrix: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    version: int = 0  # bumped on every change, so per-P derived data can be cached

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=float)
        if m.shape != (6, 6):
            raise ValueError(f"P must be 6 x 6, got shape {m.shape}")
        if not np.isin(m, (0.0, 1.0)).all():
            raise ValueError("P must be binary (0 or 1 entries)")
        self.matrix = np.zeros((6, 6))
        self._columns, self._columns_of = np.zeros(6, dtype=bool), -1
        for r, c in zip(*np.nonzero(m)):
            self.set(SHAT_NAMES[c], TWIST_NAMES[r], True)

    @classmethod
    def from_entries(cls, entries: Iterable[tuple[str, str]] | Mapping[str, str]) -> "Projection":
        """Build P from (feature, twist) pairs, e.g. ``[("CoP_y", "y"), ("f", "z")]``."""
        items = entries.items() if isinstance(entries, Mapping) else entries
        p = cls()
        for feat, axis in items:
            p.set(feat, axis, True)
        return p

    def conflict(self, feature: str, axis: str) -> str | None:
        """Name of the feature already active in ``axis``'s row (other than ``feature``), if any."""
        r = twist_index(axis)
        for c in np.nonzero(self.matrix[r])[0]:
            if SHAT_NAMES[c] != feature:
                return SHAT_NAMES[c]
        return None

    def set(self, feature: str, axis: str, on: bool = True) -> None:
        """Set or clear P[feature, axis]; raises ``ValueError`` for a disallowed or conflicting entry."""
        c, r = feature_index(feature), twist_index(axis)
        if not on:
            self.matrix[r, c] = 0.0
            self.version += 1
            return
        if (feature, axis) not in ALLOWED_ENTRIES:
            allowed = ", ".join(f"P[{f},{a}]" for f, a in ALLOWED_ENTRIES)
            raise ValueError(f"P[{feature},{axis}] is not an entry the method uses; allowed: {allowed}")
        other = self.conflict(feature, axis)
        if other is not None:
            raise ValueError(
                f"P row {axis}: P[{other},{axis}] is already active, so P[{feature},{axis}] would "
                f"drive axis {axis} from two features ({other} and {feature}); clear P[{other},{axis}] first"
            )
        self.matrix[r, c] = 1.0
        self.version += 1

    def entries(self) -> list[tuple[str, str]]:
        return [(SHAT_NAMES[c], TWIST_NAMES[r]) for r, c in zip(*np.nonzero(self.matrix))]

    def active_features(self) -> list[str]:
        return [SHAT_NAMES[c] for c in sorted({c for _, c in zip(*np.nonzero(self.matrix))})]

    def rows_of(self, feature: str) -> list[str]:
        """The twist rows ``feature`` drives."""
        c = SHAT_NAMES.index(feature)
        return [TWIST_NAMES[r] for r in np.nonzero(self.matrix[:, c])[0]]

    def used_columns(self) -> np.ndarray:
        """Boolean (6,) mask of the s_hat columns P reads; derived once per ``version`` (the
        loop records it every frame). The mask is P's own buffer: read it, do not keep it."""
        if self._columns_of != self.version:
            np.any(self.matrix, axis=0, out=self._columns)
            self._columns_of = self.version
        return self._columns

    def active_rows(self) -> np.ndarray:
        """Boolean (6,) mask of twist rows driven by a feature."""
        return self.matrix.any(axis=1)

    def copy(self) -> "Projection":
        p = Projection()
        p.matrix = self.matrix.copy()
        p.version = self.version + 1
        return p

