"""The live estimates' transport (no simulation): the control process sends only the frames
recorded since its last message, at most ESTIMATES_MAX_ROWS; the console's buffer restarts on a
new task load and keeps a bounded, evenly thinned run when full."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from console.runtime.control_process import ESTIMATES_MAX_ROWS, ControlProcess
from console.runtime.loop import History
from panels import estimates
from panels.estimates import EstimateData


class Conn:
    def __init__(self):
        self.msgs = []

    def send(self, m):
        self.msgs.append(m)


def _proc(h: History) -> ControlProcess:
    cp = ControlProcess.__new__(ControlProcess)
    cp.conn, cp.loop_id, cp.scene_version = Conn(), 1, 1
    cp.loop = SimpleNamespace(history=h)
    cp.preset = SimpleNamespace(name="rod-explore", task={"metrics": ["stiffness"]})
    cp._est_t, cp._est_facts, cp._est_error = -np.inf, None, ""
    return cp


def _add(h: History, k: int) -> None:
    for i in range(k):
        t = h.t[h.n - 1] + 0.01 if h.n else 0.0
        s = np.array([1.0, 0.0, 5.0, 0.0, 0.0, 0.0])
        h.add(t, s, s, np.ones(6, bool), 0, 0, True, np.array([0.5, 0.0, 0.2]), np.eye(3), s)


def test_only_new_frames_are_sent_and_buffer_resets():
    h = History(5000)
    cp = _proc(h)
    _add(h, 30)
    cp.send_estimates()
    cp.send_estimates()  # nothing new: no message
    _add(h, 1000)
    cp.send_estimates()
    assert [len(m["estimates"]["t"]) for m in cp.conn.msgs] == [30, ESTIMATES_MAX_ROWS]
    d = EstimateData()
    for m in cp.conn.msgs:
        d.add(m["estimates"], m["version"])
    assert d.n == 30 + ESTIMATES_MAX_ROWS and len(d.cloud()) == d.n
    assert np.all(np.diff(d.series()["t"]) > 0)
    cp.loop_id += 1  # a task load: the console starts over
    _add(h, 5)
    cp.send_estimates()
    d.add(cp.conn.msgs[-1]["estimates"], 1)
    assert d.n == 5
    assert "stiffness: 0 bins" in d.summary()[0]


def test_full_buffer_thins_evenly(monkeypatch):
    monkeypatch.setattr(estimates, "MAX_FRAMES", 100)
    d = EstimateData()
    msg = {"loop": 1, "task": "x", "cfg": {}, "facts": None}
    for k in range(5):
        t = np.arange(k * 40, (k + 1) * 40) * 0.01
        d.add(dict(msg, t=t, step=np.zeros(40, np.int8), contact=np.ones(40, bool), p=np.zeros((40, 3)),
                   f=np.ones(40), cop_g=np.zeros((40, 3))), 1)
    s = d.series()["t"]
    assert d.n <= 100 and s[0] == 0.0 and np.all(np.diff(s) > 0) and abs(s[-1] - 1.99) < 1e-9
