"""Unit tests of the teaching console's parts without a browser (issue 13): step responses
detected from the feature stream (console.tasks.step_watch), the per-browser pace of the 3D scene
(panels.pacing), the P grid (panels.projection), the law panel (panels.law) and the plain-words
status (panels.status)."""
from __future__ import annotations

import numpy as np
import pytest

from console.model.jacobian import ALLOWED_ENTRIES, SHAT_NAMES, TWIST_NAMES, Projection
from console.runtime.shm import STATE_DTYPE
from console.tasks.step_watch import StepWatch


def _first_order(t, t_step, y0, y1, tau):
    return np.where(t < t_step, y0, y1 + (y0 - y1) * np.exp(-(t - t_step) / tau))


def test_step_watch_measures_a_force_step_fed_in_pieces():
    t = np.arange(0, 8, 0.01)
    s = np.zeros((t.size, 6))
    d = np.full((t.size, 6), np.nan)
    d[:, 2] = np.where(t < 2.0, 5.0, 7.0)
    s[:, 2] = _first_order(t, 2.0, 5.0, 7.0, 0.2)
    w = StepWatch({"f": 0.3})
    for k in range(0, t.size, 37):  # overlapping windows, as the console reads the ring
        lo = max(0, k - 300)
        w.feed(t[lo:k + 37], s[lo:k + 37], d[lo:k + 37])
    assert len(w.steps) == 1
    st = w.steps[0]
    assert st.feature == "f" and st.done and st.t_step == pytest.approx(2.0, abs=0.011)
    assert st.y0 == pytest.approx(5.0) and st.y1 == pytest.approx(7.0)
    assert st.rise_time_s == pytest.approx(0.2 * np.log(9), abs=0.02)  # 10 % -> 90 % of a first-order lag
    assert st.overshoot_pct == pytest.approx(0.0, abs=1e-9)
    assert st.settling_time_s == pytest.approx(0.2 * np.log(2.0 / 0.3), abs=0.02)  # into the 0.3 N band


def test_step_watch_ignores_ramps_and_unused_setpoints():
    t = np.arange(0, 6, 0.01)
    s = np.zeros((t.size, 6))
    d = np.full((t.size, 6), np.nan)
    d[:, 0] = 2.0 * np.sin(t)  # a wave: 0.02 mm per frame, far below half the 0.5 mm band
    d[300:, 1] = 1.0  # unused -> used: not a step
    w = StepWatch()
    w.feed(t, s, d)
    assert list(w.steps) == []


def test_step_watch_edge_angle_wraps():
    t = np.arange(0, 6, 0.01)
    s = np.zeros((t.size, 6))
    d = np.full((t.size, 6), np.nan)
    d[:, 5] = np.where(t < 1.0, 1.55, -1.50)  # across +-pi/2: a step of +0.09 rad, not -3.05
    s[:, 5] = np.where(t < 1.0, 1.55, 1.55 + 0.0916)
    w = StepWatch()
    w.feed(t, s, d)
    st = w.steps[0]
    assert st.feature == "alpha_z" and st.y1 - st.y0 == pytest.approx(np.pi - 3.05, abs=1e-3)


class _Conn:
    def __init__(self):
        self.sent = []
        self.handler = None

    def register_handler(self, cls, h):
        self.handler = h

    def queue_message(self, m):
        self.sent.append(m)


class _Client:
    def __init__(self):
        self._websock_connection = _Conn()


def _answer(p, k, now, monkeypatch):
    from panels import pacing

    msg = p.client._websock_connection.sent[k]
    monkeypatch.setattr(pacing.time, "monotonic", lambda: now)
    p._on_answer(0, type("R", (), {"request_uuid": msg.request_uuid})())


def test_pacer_keeps_the_target_for_a_client_that_never_answers():
    from panels.pacing import ScenePacer

    from panels.pacing import PROBE_TIMEOUT_S, SILENT_S

    p = ScenePacer(_Client(), target_hz=30.0)
    sent = 0
    for i in range(int(SILENT_S * 100)):  # until it counts as silent: one update in flight at a time
        now = 100.0 + i * 0.01
        if p.due(now):
            p.probe(now)
            sent += 1
    assert sent == pytest.approx(SILENT_S / PROBE_TIMEOUT_S, abs=1.5)
    sent = 0
    for i in range(400):  # then 4 s at 100 wake-ups a second: the target rate
        now = 100.0 + SILENT_S + i * 0.01
        if p.due(now):
            p.probe(now)
            sent += 1
    assert sent == pytest.approx(120, abs=4)
    assert p.rate_hz == 30.0


def test_pacer_lowers_a_slow_browser_and_raises_a_fast_one_again(monkeypatch):
    from panels.pacing import LAG_SLOW_S, MIN_HZ, ScenePacer

    p = ScenePacer(_Client(), target_hz=30.0)
    now = 100.0
    for i in range(800):  # 8 s; every probe answered 0.4 s late (the first answer comes within SILENT_S)
        now = 100.0 + i * 0.01
        sent = p.client._websock_connection.sent
        for k, m in enumerate(sent):
            t_sent = float(getattr(m, "_t", 0.0))
            if t_sent and now - t_sent >= 0.4 and not getattr(m, "_done", False):
                m._done = True
                _answer(p, k, now, monkeypatch)
        if p.due(now):
            p.probe(now)
            p.client._websock_connection.sent[-1]._t = now
    assert p.rate_hz <= 2.0 and p.rate_hz >= MIN_HZ and p.lowered
    assert p.lag_ms() == pytest.approx(400, abs=15) and 400 > LAG_SLOW_S * 1e3
    for i in range(1500):  # now answered within 10 ms: back to the target (within 15 s)
        now += 0.01
        sent = p.client._websock_connection.sent
        for k, m in enumerate(sent):
            if getattr(m, "_t", 0.0) and not getattr(m, "_done", False):
                m._done = True
                _answer(p, k, now, monkeypatch)
        if p.due(now):
            p.probe(now)
            p.client._websock_connection.sent[-1]._t = now
    assert p.rate_hz == pytest.approx(30.0) and not p.lowered


def test_p_grid_marks_allowed_forbidden_and_held_entries():
    from panels.projection import grid_html

    P = Projection.from_entries([("CoP_y", "y"), ("f", "z")]).matrix
    h = grid_html(P, "uuid-1")
    assert h.count("data-p=") == 36
    for f in SHAT_NAMES:
        for a in TWIST_NAMES:
            cell = h.split(f'data-p="{f},{a}"')[0].rsplit("<td", 1)[1]
            if (f, a) in (("CoP_y", "y"), ("f", "z")):
                assert 'class="on' in cell
            elif (f, a) not in ALLOWED_ENTRIES:
                assert 'class="no"' in cell
            elif a == "y":
                assert 'class="held"' in cell  # row y is held by CoP_y
            else:
                assert 'class="free"' in cell
    assert "row y holds P[CoP_y,y]" in h and "uuid-1" in h
    assert h.count("onclick") == len(ALLOWED_ENTRIES)  # forbidden entries cannot be clicked


def _rec() -> np.ndarray:
    r = np.zeros((), STATE_DTYPE)
    r["P"] = Projection.from_entries([("CoP_y", "y"), ("f", "z")]).matrix
    r["cop"], r["coc"], r["force"], r["alpha"], r["contact"] = (1.0, 2.0), (3.0, 5.0), 4.5, 0.1, 1
    r["s_hat"] = (1.0, 2.0, 4.5, 2.0, 3.0, 0.1)
    r["s_des"] = (np.nan, 0.0, 5.0, np.nan, np.nan, np.nan)
    r["e_s"] = (0.0, -2.0, 0.5, 0.0, 0.0, 0.0)
    r["u_s"] = (0.0, 0.0006, 0.0012, 0.0, 0.0, 0.0)
    r["a1"] = r["a2"] = 1
    r["rate_1k"], r["rate_100"], r["late_p99_ms"], r["ticks"] = 1000.0, 100.0, 0.01, 1234
    r["phase_count"] = 1
    return r


def test_law_panel_shows_the_chain():
    from panels.law import law_html

    h = law_html(_rec())
    assert "s_hat = J_inv(1,1) s" in h
    assert "+3.000" in h and "+5.000" in h  # the raw CoC in s, s_hat's ZMP columns
    assert ">CoP_y</td><td>-2.000" in h  # row y: e_s from CoP_y
    assert "+1.200 mm" in h and "+0.600 mm" in h  # u_s in mm


def test_status_in_plain_words():
    from panels.status import people_text

    t = people_text(_rec())
    assert "Safety:** OK" in t and "edge" not in t.split("Contact:**")[0]
    assert "1234 ticks run" in t and "on time" in t
    assert "published" not in t and "epoch" not in t and "nan" not in t
