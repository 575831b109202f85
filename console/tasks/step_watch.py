"""Step-response metrics of every setpoint step, live (docs/method.md §5, "judging a tuning").

``StepWatch`` reads the per-frame feature samples (t, s_hat, s_des; the feature ring) as they
come and, whenever a setpoint jumps (|Delta s_des| over half the feature's settle band between
two frames; a wave's ramp moves it far less per frame), measures that feature's response with
``console.law.estimators.step_response``: rise time (10 % to 90 % of the step), overshoot (% of the
step), settling time (into the settle band, ``TaskPreset.bands``, until the end of the window)
and steady-state error (setpoint minus the mean of the window's last 10 %). The step runs from
the measured value before the jump (mean of the last ``PRE_S``) to the new setpoint; the
window ends ``EVAL_S`` after the step, or at the next step of the same feature. A step stays
"measuring" until its window ended; the newest ``KEEP`` steps are kept.

alpha_z is taken on the setpoint's side of +-pi/2 (an edge has no direction, §3).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from console.law.estimators import step_response
from console.model.jacobian import ALPHA, SHAT_NAMES, wrap_angle_error

EVAL_S = 4.0
PRE_S = 0.3
KEEP = 8
DEFAULT_BANDS = {"CoP_x": 0.5, "CoP_y": 0.5, "f": 0.3, "ZMP_x": 0.5, "ZMP_y": 0.5, "alpha_z": 0.02}


@dataclass
class Step:
    feature: str
    t_step: float  # s (backend time)
    y0: float  # measured before the step
    y1: float  # the new setpoint
    band: float
    t_end: float | None = None  # end of the window once known
    rise_time_s: float | None = None
    overshoot_pct: float | None = None
    settling_time_s: float | None = None
    steady_state_error: float | None = None
    done: bool = False


class StepWatch:
    """Detects setpoint steps in the feature stream and measures the responses."""

    def __init__(self, bands: dict[str, float] | None = None, eval_s: float = EVAL_S, keep: int = KEEP):
        self.eval_s = eval_s
        self.bands = dict(DEFAULT_BANDS, **(bands or {}))
        self.steps: deque[Step] = deque(maxlen=keep)
        self.version = 0  # bumped whenever a step is added or measured
        self._t_last = -np.inf
        self._d_last: np.ndarray | None = None
        self._bt = np.zeros(0)  # own buffer of the samples seen (the last eval_s + 2 s), t and y
        self._by = np.zeros((0, 6))

    def reset(self, bands: dict[str, float] | None = None) -> None:
        if bands is not None:
            self.bands = dict(DEFAULT_BANDS, **bands)
        self.steps.clear()
        self._t_last, self._d_last = -np.inf, None
        self._bt, self._by = np.zeros(0), np.zeros((0, 6))
        self.version += 1

    def feed(self, t: np.ndarray, s: np.ndarray, d: np.ndarray) -> None:
        """The newest samples of the feature ring (oldest first, overlapping earlier calls is fine:
        samples at or before the last one seen are not detected again)."""
        if t.size == 0:
            return
        if t[-1] < self._t_last:  # the loop restarted (task loaded): times start over
            self._t_last, self._d_last = -np.inf, None
            self._bt, self._by = np.zeros(0), np.zeros((0, 6))
        y = s.copy()
        ref = np.where(np.isfinite(d[:, ALPHA]), d[:, ALPHA], s[:, ALPHA])
        y[:, ALPHA] = ref + wrap_angle_error(s[:, ALPHA] - ref)
        new = t > self._t_last
        if new.any():
            i0 = int(np.argmax(new))
            prev = self._d_last if i0 == 0 else d[i0 - 1]
            dd = d[i0:]
            before = np.vstack([prev[None] if prev is not None else dd[:1], dd[:-1]])
            jump = dd - before
            jump[:, ALPHA] = wrap_angle_error(jump[:, ALPHA])
            thr = np.array([0.5 * self.bands[n] for n in SHAT_NAMES])
            hit = np.isfinite(jump) & (np.abs(jump) > thr)
            keep = self._bt >= t[-1] - (self.eval_s + PRE_S + 2.0)
            self._bt = np.concatenate([self._bt[keep], t[i0:]])
            self._by = np.concatenate([self._by[keep], y[i0:]])
            for k, j in zip(*np.nonzero(hit)):
                self._start(j, i0 + int(k), t, y, d)
            self._t_last, self._d_last = float(t[-1]), d[-1].copy()
        self._measure(self._bt, self._by)

    def _start(self, j: int, k: int, t, y, d) -> None:
        name = SHAT_NAMES[j]
        t0 = float(t[k])
        for st in self.steps:  # the previous step of this feature ends here
            if st.feature == name and not st.done and st.t_end is None:
                st.t_end = t0
        bt, by = self._bt, self._by
        pre = (bt >= t0 - PRE_S) & (bt < t0)
        y0 = float(np.mean(by[pre, j])) if pre.any() else float(y[max(k - 1, 0), j])
        y1 = float(d[k, j])
        if j == ALPHA:
            y1 = y0 + float(wrap_angle_error(y1 - y0))
        if not np.isfinite(y0) or y1 == y0:
            return
        self.steps.append(Step(name, t0, y0, y1, float(self.bands[name])))
        self.version += 1

    def _measure(self, t, y) -> None:
        for st in self.steps:
            if st.done:
                continue
            end = st.t_end if st.t_end is not None else st.t_step + self.eval_s
            if t[-1] < end and st.t_end is None:
                continue  # still measuring
            sel = (t >= st.t_step) & (t <= end)
            j = SHAT_NAMES.index(st.feature)
            if sel.sum() >= 3:
                m = step_response(t[sel], y[sel, j], st.t_step, st.y0, st.y1, band=st.band)
                st.rise_time_s, st.overshoot_pct = m["rise_time_s"], m["overshoot_pct"]
                st.settling_time_s, st.steady_state_error = m["settling_time_s"], m["steady_state_error"]
            st.done = True
            self.version += 1

    def last(self, feature: str) -> Step | None:
        for st in reversed(self.steps):
            if st.feature == feature:
                return st
        return None
