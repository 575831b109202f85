"""The loop's record of every tactile frame (``History``): preallocated columns the loop fills
without allocating, read by estimators, metrics, the console's estimates and the recorder.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit


@njit(cache=True)
def write_row(i, t, s_hat, s_des, active, phase, step, contact, p, R, s, f_imp,
              T, S_HAT, S_DES, ACTIVE, PHASE, STEP, CONTACT, P, RR, COP_G, S, F_IMP):
    """Row ``i`` of the history's columns (upper case) from one frame's values, in one compiled
    call; the CoP in {g} is p + R (CoP_x, CoP_y, 0) mm with contact, NaN without."""
    T[i] = t
    for k in range(6):
        S_HAT[i, k] = s_hat[k]
        S_DES[i, k] = s_des[k]
        ACTIVE[i, k] = active[k]
        S[i, k] = s[k]
    PHASE[i] = phase
    STEP[i] = step
    CONTACT[i] = contact
    for k in range(3):
        P[i, k] = p[k]
        for j in range(3):
            RR[i, k, j] = R[k, j]
        COP_G[i, k] = p[k] + 1e-3 * (R[k, 0] * s[0] + R[k, 1] * s[1]) if contact else np.nan
    F_IMP[i] = f_imp


def warm_up() -> None:
    """Load the compiled row writer before a paced loop starts (the loop's types)."""
    h, z6 = History(1), np.zeros(6)
    h.add(0.0, z6, z6, np.zeros(6, dtype=bool), 0, 0, True, np.zeros(3), np.eye(3), z6, 0.0)


@dataclass
class History:
    """Per tactile frame: time, s_hat, setpoint, active columns, phase; preallocated."""

    capacity: int
    t: np.ndarray = field(init=False)
    s_hat: np.ndarray = field(init=False)
    s_des: np.ndarray = field(init=False)
    active: np.ndarray = field(init=False)
    phase: np.ndarray = field(init=False)  # index into PHASES
    step: np.ndarray = field(init=False)  # index of the preset's phase
    contact: np.ndarray = field(init=False)
    p: np.ndarray = field(init=False)  # measured {s} origin in {g}, m
    R: np.ndarray = field(init=False)  # measured {s} axes in {g} (columns x, y, z)
    cop_g: np.ndarray = field(init=False)  # the CoP as a point in {g}, m (NaN without contact)
    s: np.ndarray = field(init=False)  # the raw features s = (CoP_x, CoP_y, f, CoC_x, CoC_y, alpha_z)
    f_imp: np.ndarray = field(init=False)  # the impedance's spring force pressing along {s}z, N
    n: int = 0

    def __post_init__(self) -> None:
        c = self.capacity
        self.t = np.zeros(c)
        self.s_hat = np.zeros((c, 6))
        self.s_des = np.full((c, 6), np.nan)
        self.active = np.zeros((c, 6), dtype=bool)
        self.phase = np.zeros(c, dtype=np.int8)
        self.step = np.zeros(c, dtype=np.int8)
        self.contact = np.zeros(c, dtype=bool)
        self.p = np.zeros((c, 3))
        self.R = np.zeros((c, 3, 3))
        self.cop_g = np.full((c, 3), np.nan)
        self.s = np.zeros((c, 6))
        self.f_imp = np.zeros(c)

    def _arrays(self) -> tuple[np.ndarray, ...]:
        """The columns, in ``write_row``'s order."""
        return (self.t, self.s_hat, self.s_des, self.active, self.phase, self.step, self.contact,
                self.p, self.R, self.cop_g, self.s, self.f_imp)

    def add(self, t: float, s_hat: np.ndarray, s_des: np.ndarray, active: np.ndarray,
            phase: int, step: int, contact: bool, p: np.ndarray, R: np.ndarray, s: np.ndarray,
            f_imp: float = 0.0) -> None:
        if self.n >= self.capacity:  # keep the newest: shift by half (rare, bounded memory)
            h = self.capacity // 2
            for a in self._arrays():
                a[:h] = a[self.n - h:self.n]
            self.n = h
        write_row(self.n, t, s_hat, s_des, active, phase, step, contact, p, R, s, f_imp, *self._arrays())
        self.n += 1

    def series(self) -> dict[str, np.ndarray]:
        """The recorded series (copies of the filled part), for estimators and metrics."""
        n = self.n
        return {"t": self.t[:n].copy(), "s_hat": self.s_hat[:n].copy(), "s_des": self.s_des[:n].copy(),
                "active": self.active[:n].copy(), "phase": self.phase[:n].copy(), "step": self.step[:n].copy(),
                "contact": self.contact[:n].copy(), "p": self.p[:n].copy(), "R": self.R[:n].copy(),
                "cop_g": self.cop_g[:n].copy(), "s": self.s[:n].copy(), "f_imp": self.f_imp[:n].copy()}
