"""Per-browser pace of the 3D scene (docs/performance.md, "3D at the browser's pace").

Every browser gets its own scene updates (``client.scene``), ``target_hz`` of them a second
(40 by default, set in the View panel). Each update carries a probe: a localStorage read
request (``LocalStorageGetItemRequestMessage``) that the viser client answers only when it
applies the batch, which for a batch with scene messages is inside its next rendered 3D
frame. The answer's round trip is therefore how long this browser takes to show a scene
update. ``ScenePacer``:

- keeps at most ``MAX_IN_FLIGHT`` unanswered updates (a browser that answers is never sent
  more than it applies: nothing piles up in its queue);
- lowers the browser's own rate (halves it, down to ``MIN_HZ``) when the median round trip
  over the last half second exceeds ``LAG_SLOW_S``, and raises it again (x 1.5 + 1 Hz, up to
  the target) while it stays under ``LAG_OK_S``. A software-rendered browser (tens of ms of
  CPU per 3D frame) ends up near the floor, so its panels (the heatmap) are not held behind
  3D frames; a browser with a GPU answers within a frame or two and keeps the target;
- until its first answer a client gets one update in flight at a time (a page still loading
  is not flooded); a client that has not answered any probe ``SILENT_S`` after the first (not
  a viser page, e.g. a websocket client that only receives) is sent the target rate,
  unthrottled: there is nothing it could fall behind in. Should it answer later, it is paced
  by its answers from then on.

The pacer never touches another browser's rate.
"""
from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np
from viser import _messages

DEFAULT_HZ = 40.0  # "30 or more" at the browser: late wake-ups send back to back, and one websocket message carries both (measured: 28-29/s received at 32/s)
MIN_HZ = 0.25
MAX_HZ = 60.0
MAX_IN_FLIGHT = 2
LAG_SLOW_S = 0.10  # median round trip above this: the browser cannot keep up, lower its rate
LAG_OK_S = 0.045  # below this: it keeps up, raise its rate towards the target
ADAPT_EVERY_S = 0.5
PROBE_TIMEOUT_S = 2.0  # an unanswered probe older than this no longer holds updates back
SILENT_S = 20.0  # no answer at all this long after the first probe: a client that does not answer
PREFIX = "tactile-pace-"


class ScenePacer:
    """When to send this browser its next scene update, and how fast it keeps up."""

    def __init__(self, client, target_hz: float = DEFAULT_HZ, auto: bool = True):
        self.client = client
        self.target_hz = float(target_hz)
        self.rate_hz = float(target_hz)
        self.auto = auto
        self._lock = threading.Lock()
        self._next = 0.0
        self._last = 0.0
        self._first: float | None = None  # when the first probe was sent
        self._n = 0
        self._in_flight: dict[int, float] = {}  # probe number -> send time
        self.lags: deque[float] = deque(maxlen=64)  # recent round trips, s
        self._recent: list[float] = []
        self._adapted: float | None = None
        self.answered = 0
        self.sent = 0
        self._sent_times: deque[float] = deque(maxlen=256)
        try:
            self._msg = _messages
            client._websock_connection.register_handler(_messages.LocalStorageGetItemResponseMessage, self._on_answer)
        except Exception:  # a viser without the request: pace by the target alone
            self._msg = None

    # -- settings ----------------------------------------------------------------------------
    def set_target(self, hz: float) -> None:
        hz = float(min(max(hz, MIN_HZ), MAX_HZ))
        with self._lock:
            self.target_hz = hz
            self.rate_hz = hz if not self.auto else min(max(self.rate_hz, MIN_HZ), hz)
            if not self.auto:
                self.rate_hz = hz
            self._next = min(self._next, self._last + 1.0 / self.rate_hz)

    def set_auto(self, auto: bool) -> None:
        with self._lock:
            self.auto = bool(auto)
            if not auto:
                self.rate_hz = self.target_hz
                self._next = min(self._next, self._last + 1.0 / self.rate_hz)

    # -- the publisher's side ----------------------------------------------------------------
    def due(self, now: float) -> bool:
        """True when this browser's next scene update is due (and it is not behind)."""
        with self._lock:
            self._adapt(now)
            if now < self._next:
                return False
            if self._msg is not None:
                live = [t for t in self._in_flight.values() if now - t < PROBE_TIMEOUT_S]
                if self.answered:
                    if len(live) >= MAX_IN_FLIGHT:
                        return False
                elif self._first is None or now - self._first < SILENT_S:
                    if live:  # not answered yet: one at a time (a page that is still loading)
                        return False
            period = 1.0 / self.rate_hz
            self._last = now
            self._next = max(self._next + period, now - 3 * period)  # late wake-ups catch up (3 periods at most)
            return True

    def probe(self, now: float) -> None:
        """Queue the probe of this update (call inside the update's atomic batch)."""
        self.sent += 1
        self._sent_times.append(now)
        if self._msg is None:
            return
        with self._lock:
            self._n += 1
            n = self._n
            if self._first is None:
                self._first = now
            self._in_flight[n] = now
            if len(self._in_flight) > 32:  # answers lost (reconnect): forget the oldest
                for k in sorted(self._in_flight)[:-32]:
                    del self._in_flight[k]
        self.client._websock_connection.queue_message(
            self._msg.LocalStorageGetItemRequestMessage(key="tactile-pace", request_uuid=f"{PREFIX}{n}"))

    def _on_answer(self, client_id, message) -> None:  # viser's event loop thread
        uid = getattr(message, "request_uuid", "")
        if not uid.startswith(PREFIX):
            return
        now = time.monotonic()
        try:
            n = int(uid[len(PREFIX):])
        except ValueError:
            return
        with self._lock:
            t = self._in_flight.pop(n, None)
            for k in [k for k in self._in_flight if k < n]:  # answers come in order: older ones were lost
                del self._in_flight[k]
            if t is None:
                return
            lag = now - t
            self.answered += 1
            self.lags.append(lag)
            self._recent.append(lag)

    def _adapt(self, now: float) -> None:
        if self._adapted is None:
            self._adapted = now
        if now - self._adapted < ADAPT_EVERY_S:
            return
        self._adapted = now
        recent, self._recent = self._recent, []
        oldest = min(self._in_flight.values(), default=None)
        if oldest is not None and now - oldest > LAG_SLOW_S:
            recent.append(now - oldest)  # a probe still unanswered counts at its age
        if not self.auto or not recent or not self.answered:
            return
        med = float(np.median(recent))
        if med > LAG_SLOW_S:
            self.rate_hz = max(MIN_HZ, self.rate_hz * 0.5)
        elif med < LAG_OK_S:
            self.rate_hz = min(self.target_hz, self.rate_hz * 1.5 + 1.0)
            self._next = min(self._next, self._last + 1.0 / self.rate_hz)  # the faster pace starts now

    # -- what the View panel shows ------------------------------------------------------------
    def sent_rate(self, now: float, window_s: float = 2.0) -> float:
        ts = [t for t in self._sent_times if now - t <= window_s]
        return len(ts) / window_s

    def lag_ms(self) -> float | None:
        lags = list(self.lags)[-10:]
        return float(np.median(lags)) * 1e3 if lags else None

    @property
    def lowered(self) -> bool:
        """This browser's rate was lowered, or it has not answered yet (a page still loading)."""
        if self._msg is not None and not self.answered and (self._first is None or time.monotonic() - self._first < SILENT_S):
            return True
        return self.auto and self.rate_hz < self.target_hz - 1e-6

    def describe(self, now: float) -> str:
        lag = self.lag_ms()
        rt = f", round trip {lag:.0f} ms" if lag is not None else ", no answers yet"
        low = " (lowered: this browser is behind)" if self.lowered and self.answered else ""
        return f"3D: {self.sent_rate(now):.1f} updates/s of {self.target_hz:g}/s{low}{rt}"
