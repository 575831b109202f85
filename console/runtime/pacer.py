"""Paces a loop to the wall clock: sleep, then spin the last 0.2 ms (README: performance).

One pacer serves the headless runner (``ControlLoop.run(realtime=True)``) and the control
process of the console. ``wait()`` returns when the next period starts and says how late that
was; a loop that fell far behind (suspended, a task rebuilt) resynchronises instead of
racing to catch up.
"""
from __future__ import annotations

import time

SPIN_S = 0.0002  # the last part of a period is spun, not slept (sleep overshoots by ~0.1 ms)
RESYNC_S = 0.05  # further behind than this: start counting periods from now


class Pacer:
    def __init__(self, period_s: float):
        self.period = float(period_s)
        self._clock = time.perf_counter
        self.t_next = self._clock()

    def wait(self) -> float:
        """Block until the start of the next period; returns its lateness in seconds (>= 0)."""
        clock, t_next = self._clock, self.t_next
        ahead = t_next - clock()
        if ahead > SPIN_S:
            time.sleep(ahead - SPIN_S)
        while clock() < t_next:
            continue
        start = clock()
        return max(start - t_next, 0.0)

    def done(self) -> None:
        """The period's work is done: schedule the next one (resynchronise if far behind)."""
        self.t_next += self.period
        now = self._clock()
        if now > self.t_next + RESYNC_S:
            self.t_next = now
