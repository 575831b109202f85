"""The tap: the thread that carries state records from a source to the sinks, off the 1 kHz loop
(docs/recording.md, "How recording stays off the 1 kHz loop").

    control process --(shm: state record ring, timing ring)--> Tap thread (console process)
    headless loop   --(hook every 4 ticks: one record into a ring)--> Tap thread (recorder process)
    Tap: records -> Converter -> JSON messages -> sinks (McapSink: a file; the Foxglove bridge)

- ``RingSource`` reads the new records of a ``RecordRing`` (the console's shared one or a headless
  run's), counts the ones it lost, and gives the loop's timing statistics (``ring_timing``).
- ``Tap`` polls the source every ``POLL_S``, converts (``console.recording.convert.Converter``),
  adds queued events (operator commands, recording, ...) and hands every message to each sink
  (``console.recording.sinks``). A sink that fails is reported through ``on_error`` and dropped;
  the tap and the loop go on. With no sink, nothing is converted.
"""
from __future__ import annotations

import collections
import threading
import time
import traceback
from typing import Any, Callable

import numpy as np

from console.recording.convert import Converter
from console.recording.schema import Message
from console.runtime.shm import RecordRing

POLL_S = 0.05  # the tap's cycle


class RingSource:
    """New records from a ``RecordRing``; timing statistics from ``timing()`` if given."""

    def __init__(self, ring: RecordRing, timing: Callable[[], dict[str, float] | None] | None = None,
                 scene: Callable[[], list[dict]] | None = None, from_start: bool = False):
        self.ring = ring
        self.seen = 0 if from_start else ring.count
        self.lost = 0
        self._timing = timing
        self.scene = scene or (lambda: [])

    def poll(self, limit: int | None = None) -> np.ndarray:
        recs, self.seen, lost = self.ring.read_since(self.seen, limit)
        self.lost += lost
        return recs

    def skip(self) -> None:
        """Forget what is in the ring (nothing is recording)."""
        self.seen = self.ring.count

    def timing(self) -> dict[str, float] | None:
        return self._timing() if self._timing else None


def ring_timing(late: np.ndarray, compute: np.ndarray) -> dict[str, float]:
    """Statistics of per-tick lateness and compute time (s) for the /timing channel."""
    if late.size == 0:
        return {}
    return {"late_p50_ms": float(np.percentile(late, 50) * 1e3),
            "compute_mean_us": float(compute.mean() * 1e6),
            "compute_p99_us": float(np.percentile(compute, 99) * 1e6)}


class Tap:
    """The thread that reads a source and feeds the sinks (recording, Foxglove bridge).

    ``on_error(sink, message)`` is called (from the tap's thread) when a sink fails; the sink is
    dropped and everything else goes on."""

    def __init__(self, source: RingSource, on_error: Callable[[Any, str], None] | None = None,
                 poll_s: float = POLL_S, name: str = "record-tap"):
        self.source = source
        self.conv = Converter(source.scene)
        self.sinks: list[Any] = []
        self.on_error = on_error
        self.poll_s = poll_s
        self.events: collections.deque = collections.deque(maxlen=10000)
        self.lock = threading.Lock()
        self.stop_ev = threading.Event()
        self.cycles = 0
        self.records = 0
        self.busy_s = 0.0
        self._last_rec: np.ndarray | None = None
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> "Tap":
        self.thread.start()
        return self

    def add_sink(self, sink: Any) -> None:
        with self.lock:
            self.sinks.append(sink)
            self.conv.force_latched()

    def remove_sink(self, sink: Any) -> None:
        with self.lock:
            if sink in self.sinks:
                self.sinks.remove(sink)

    def event(self, kind: str, text_: str, **kw: Any) -> None:
        """Queue an event (any thread); it is written with the next cycle."""
        self.events.append(dict(kw, kind=kind, text=text_, epoch=kw.get("epoch") or time.time()))

    def _fail(self, sink: Any, e: Exception) -> None:
        self.remove_sink(sink)
        msg = str(e)
        if self.on_error:
            try:
                self.on_error(sink, msg)
            except Exception:
                pass

    def cycle(self, limit: int | None = None, flush: bool = False) -> int:
        """One pass: convert what the source has, write it to every sink. Returns records read."""
        t0 = time.perf_counter()
        with self.lock:
            idle = not self.sinks
        if idle:  # nobody listens: stay current, convert nothing
            self.source.skip()
            self.events.clear()
            self.cycles += 1
            return 0
        recs = self.source.poll(limit)
        msgs: list[Message] = []
        conv = self.conv
        with self.lock:
            sinks = list(self.sinks)
            for r in recs:
                for m in conv.record(r):
                    if m[2] is None:  # the timing message: add the source's statistics
                        m = (m[0], m[1], conv.timing(r, m[1], self.source.timing()))
                    msgs.append(m)
            while self.events:
                msgs.append(conv.event(self.events.popleft()))
        if len(recs):
            self._last_rec = recs[-1]
        for s in sinks:
            try:
                s.write(msgs)
                s.maybe_flush(force=flush)
            except Exception as e:  # RecordError, or a bridge that failed
                self._fail(s, e)
        self.records += len(recs)
        self.cycles += 1
        self.busy_s += time.perf_counter() - t0
        return len(recs)

    def _run(self) -> None:
        while not self.stop_ev.is_set():
            try:
                self.cycle()
            except Exception as e:  # a bug must not pass silently, nor stop the console
                traceback.print_exc()
                if self.on_error:
                    self.on_error(None, f"recorder error: {type(e).__name__}: {e}")
            self.stop_ev.wait(self.poll_s)

    def close(self) -> list[str]:
        """Stop the thread, write what is left, close the sinks; returns their errors."""
        self.stop_ev.set()
        if self.thread.is_alive():
            self.thread.join(5.0)
        errors = []
        try:
            self.cycle(flush=True)
        except Exception as e:
            errors.append(str(e))
        for s in list(self.sinks):
            try:
                s.close()
            except Exception as e:
                errors.append(str(e))
        self.sinks.clear()
        return errors
