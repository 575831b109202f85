"""Shared-memory transport: record round trip, seqlock under a concurrent writer process,
command / refusal round trip, ring wrap."""
from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np
import pytest

from console import commands
from console.shm import STATE_DTYPE, Channels, FeatureRing, SlotRing, StateBlock, put_text, text


def test_record_round_trip():
    blk = StateBlock(create=True)
    try:
        assert blk.read() is None
        r = np.zeros((), STATE_DTYPE)
        r["t"] = 1.25
        r["q"] = np.arange(7)
        r["pressure"] = np.arange(84, dtype=np.float32).reshape(6, 14)
        r["P"][1, 1] = 1
        put_text(r, "message", "P row y: P[CoP_y,y] is already active")
        blk.write(r)
        other = StateBlock(blk.name)
        got = other.read()
        assert got["t"] == 1.25
        np.testing.assert_array_equal(got["q"], np.arange(7))
        np.testing.assert_array_equal(got["pressure"], r["pressure"])
        assert got["P"][1, 1] == 1
        assert text(got["message"]) == "P row y: P[CoP_y,y] is already active"
        assert blk.seq == 2
        other.close()
    finally:
        blk.close()


def _writer(name: str, n: int) -> None:
    """Writes records as fast as 20 kHz (the control process publishes at 250 Hz)."""
    blk = StateBlock(name)
    r = np.zeros((), STATE_DTYPE)
    clock = time.perf_counter
    for i in range(1, n + 1):
        t_next = clock() + 50e-6
        while clock() < t_next:
            pass
        # every field of one record carries the same number: a torn read would mix two
        r["seq"] = i
        r["t"] = i
        r["q"] = i
        r["pressure"] = i
        r["s_hat"] = i
        blk.write(r)
    blk.close()


def test_seqlock_concurrent_writer():
    blk = StateBlock(create=True)
    try:
        n = 60_000
        p = mp.get_context("spawn").Process(target=_writer, args=(blk.name, n))
        p.start()
        seen, last, timeouts = 0, 0, 0
        t_end = time.monotonic() + 60
        while p.is_alive() and time.monotonic() < t_end:
            try:
                rec = blk.read()
            except TimeoutError:  # the writer was descheduled mid-write: no torn data returned
                timeouts += 1
                continue
            if rec is None:
                continue
            i = int(rec["seq"])
            assert rec["t"] == i and (rec["q"] == i).all() and (rec["pressure"] == i).all() \
                and (rec["s_hat"] == i).all(), f"torn record at {i}"
            assert i >= last
            last = i
            seen += 1
        p.join(10)
        assert p.exitcode == 0
        assert seen > 10
        assert int(blk.read()["seq"]) == n
    finally:
        blk.close()


def test_slot_ring_wrap_and_full():
    ring = SlotRing(create=True, slots=4, slot_size=128)
    try:
        for round_ in range(5):  # wraps several times
            for i in range(4):
                assert ring.put({"id": round_ * 4 + i})
            assert not ring.put({"id": -1}), "a full ring must refuse, not overwrite"
            got = ring.drain()
            assert [m["id"] for m in got] == [round_ * 4 + i for i in range(4)]
        assert ring.get_nowait() is None
        with pytest.raises(ValueError):
            ring.put({"x": "y" * 200})
    finally:
        ring.close()


def test_feature_ring_wrap():
    fr = FeatureRing(create=True, capacity=100)
    try:
        for i in range(250):
            fr.append(float(i), np.full(6, i), np.full(6, -i))
        t, s, d = fr.latest(60)
        np.testing.assert_array_equal(t, np.arange(190, 250))
        np.testing.assert_array_equal(s[:, 0], np.arange(190, 250))
        np.testing.assert_array_equal(d[:, 5], -np.arange(190, 250))
        t, _, _ = fr.latest(1000)  # more than the ring holds: the newest capacity - 1
        assert t.size == 99 and t[-1] == 249
    finally:
        fr.close()


class _Loop:
    """Just enough of a ControlLoop for the command dispatch."""

    def __init__(self):
        from console.jacobian import Projection

        self.P = Projection.from_entries([("CoP_y", "y"), ("f", "z")])
        self.s_des = np.array([np.nan, 0.0, 5.0, np.nan, np.nan, 0.2])

    def set_setpoint(self, name, value):
        from console.presets import check_setpoint

        self.s_des[["CoP_x", "CoP_y", "f", "ZMP_x", "ZMP_y", "alpha_z"].index(name)] = check_setpoint(name, value)

    def set_projection(self, feature, axis, on):
        self.P.set(feature, axis, on)


def test_command_refusal_round_trip():
    """Console -> command ring -> dispatch -> reply ring -> console, accepted and refused."""
    ch = Channels()
    try:
        loop = _Loop()
        ch.commands.put({"id": 1, "op": "setpoint", "name": "f", "value": 8.0})
        ch.commands.put({"id": 2, "op": "projection", "feature": "ZMP_y", "axis": "y", "on": True})
        ch.commands.put({"id": 3, "op": "setpoint", "name": "f", "value": 99.0})
        peer = Channels(ch.names)  # the control process's view
        for cmd in peer.commands.drain():
            try:
                reply = {"id": cmd["id"], "ok": True, "msg": commands.apply(loop, cmd)}
            except ValueError as e:
                reply = {"id": cmd["id"], "ok": False, "msg": str(e)}
            assert peer.replies.put(reply)
        got = {r["id"]: r for r in ch.replies.drain()}
        assert got[1]["ok"] and loop.s_des[2] == 8.0
        assert not got[2]["ok"] and "P[CoP_y,y] is already active" in got[2]["msg"]
        assert not got[3]["ok"] and "outside" in got[3]["msg"]
        assert loop.P.entries() == [("CoP_y", "y"), ("f", "z")]
        peer.state.close(); peer.features.close(); peer.commands.close(); peer.replies.close()
    finally:
        ch.close()
