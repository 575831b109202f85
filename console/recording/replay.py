"""Replay a recording into the console (docs/recording.md).

``tactile-console serve --replay run.mcap`` starts the browser console without a control
process and without physics: a ``Replay`` thread in the console process writes the recorded
state, at the replay time, into the same shared-memory blocks the panels read (the state
record, through ``StateBlock.write``, and the feature ring), so the 3D view, the heatmap, the
plots and the status show the recording as they showed the live run. Play, pause, scrub (seek)
and speed are the Replay panel's; the task panel's Start / Pause / Single step act on the
replay; every other command is refused ("replaying a recording").

Recompute: ``recompute(recording, FeatureParams(...))`` runs the feature extractor
(``console.model.features``, docs/method.md §3) with other thresholds over the recorded frames and
derives s_hat as the loop does (``console.runtime.loop.features_to_shat``, §4, with the recorded P
switches and formation mode), then compares it with the recorded features. The console can
show the recomputed features in place of the recorded ones.
"""
from __future__ import annotations

import math
import threading
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from console.model.features import FeatureExtractor, FeatureParams
from console.model.jacobian import SHAT_NAMES, feature_difference
from console.runtime.loop import features_to_shat
from console.recording.playback import Recording
from console.runtime.shm import CONTACT_CODES, FORMATION_CODES, Channels, put_text

SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 10.0)
RATE_HZ = 50.0
PLOT_WINDOW_S = 60.0


@dataclass
class Recomputed:
    """Features recomputed from the recorded frames, aligned with the recorded features."""

    params: FeatureParams
    time_s: np.ndarray
    s_hat: np.ndarray  # (n, 6)
    cop: np.ndarray
    coc: np.ndarray
    alpha: np.ndarray
    force: np.ndarray
    contact: np.ndarray
    formation: np.ndarray  # codes of CONTACT_CODES
    bad_frames: int = 0
    summary: dict = field(default_factory=dict)  # per feature: max / mean |recomputed - recorded|


def recompute(rec: Recording, params: FeatureParams) -> Recomputed:
    """Features of every recorded frame with ``params`` (docs/method.md §3-4)."""
    fe = rec.arrays("/tactile/features")
    ft, frames = rec.pressure()
    n = len(fe["time_s"])
    layouts = rec.frame_layouts()  # each frame is read on its own layout (docs/method.md §3)
    extractors: dict = {}
    out = dict(s_hat=np.zeros((n, 6)), cop=np.zeros((n, 2)), coc=np.zeros((n, 2)), alpha=np.zeros(n),
               force=np.zeros(n), contact=np.zeros(n, bool), formation=np.zeros(n, np.uint8))
    # the frame of each features message: the same record wrote both, so the same log time
    fi = np.clip(np.searchsorted(ft, fe["time_s"], side="right") - 1, 0, max(len(ft) - 1, 0))
    proj = rec.get("/control/projection")
    ptimes = proj.times(rec.t0_ns)
    s = np.zeros(6)
    bad = 0
    prev = None
    for k in range(n):
        if len(ft) == 0:
            break
        lay = layouts[fi[k]]
        ex = extractors.get(lay)
        if ex is None:
            ex = extractors[lay] = FeatureExtractor(layout=lay, params=params)
        try:
            f = ex.extract(np.asarray(frames[fi[k]], dtype=np.float64))
        except ValueError:
            bad += 1
            f = prev
            if f is None:
                continue
        prev = f
        j = int(np.searchsorted(ptimes, fe["time_s"][k], side="right")) - 1
        pm = proj.msgs[j] if j >= 0 else {}
        features_to_shat(f, pm.get("formation_mode", "auto"), int(pm.get("a1", 1)), int(pm.get("a2", 1)),
                         fe["s_des"][k], s, out["s_hat"][k])
        out["cop"][k], out["coc"][k], out["alpha"][k], out["force"][k] = f.cop, f.coc, f.alpha, f.force
        out["contact"][k] = f.in_contact
        out["formation"][k] = CONTACT_CODES.index(f.formation)
    r = Recomputed(params, fe["time_s"], bad_frames=bad, **out)
    if n:
        d = np.abs(feature_difference(r.s_hat, fe["s_hat"]))
        r.summary = {name: {"max": float(np.nanmax(d[:, i])), "mean": float(np.nanmean(d[:, i]))}
                     for i, name in enumerate(SHAT_NAMES)}
        r.summary["formation_differs"] = int((r.formation != fe["formation"]).sum())
        r.summary["contact_differs"] = int((r.contact != fe["contact"]).sum())
        r.summary["frames"] = n
    return r


class Replay:
    """Plays ``rec`` into the console's channels ``ch`` (state record, feature ring)."""

    def __init__(self, rec: Recording, ch: Channels, rate_hz: float = RATE_HZ):
        self.rec = rec
        self.ch = ch
        self.period = 1.0 / rate_hz
        self.duration = rec.duration_s
        self.time_s = 0.0
        self.playing = False
        self.speed = 1.0
        self.loop_at_end = False
        self.recomputed: Recomputed | None = None
        self.show_recomputed = False
        self.lock = threading.RLock()
        self.version = 0  # bumped on every play / pause / seek / speed / recompute change
        self._r = None
        self._seq = 0
        self._ring_idx = -1  # newest feature sample in the ring
        self._dirty = True
        fe = rec.arrays("/tactile/features")
        self._ft, self._s_hat, self._s_des = fe["time_s"], fe["s_hat"], fe["s_des"]
        self.stop_ev = threading.Event()
        self.thread = threading.Thread(target=self._run, name="replay", daemon=True)

    # -- controls (any thread) ----------------------------------------------------------------
    def play(self) -> None:
        with self.lock:
            if self.time_s >= self.duration:
                self.time_s = 0.0
                self._dirty = True
            self.playing = True
            self.version += 1

    def pause(self) -> None:
        with self.lock:
            self.playing = False
            self.version += 1

    def seek(self, time_s: float) -> None:
        with self.lock:
            self.time_s = float(min(max(time_s, 0.0), self.duration))
            self._dirty = True
            self.version += 1

    def set_speed(self, speed: float) -> None:
        if not (math.isfinite(speed) and 0 < speed <= 100):
            raise ValueError(f"speed must be in (0, 100], got {speed!r}")
        with self.lock:
            self.speed = float(speed)
            self.version += 1

    def step(self, dt: float = 0.01) -> None:
        with self.lock:
            self.playing = False
            self.seek(self.time_s + dt)

    def set_recompute(self, params: FeatureParams | None, show: bool | None = None) -> Recomputed | None:
        r = recompute(self.rec, params) if params is not None else None
        with self.lock:
            if params is not None:
                self.recomputed = r
            if show is not None:
                self.show_recomputed = show
            self._dirty = True
            self.version += 1
        return self.recomputed

    # -- the thread --------------------------------------------------------------------------------
    def start(self) -> "Replay":
        self._publish()
        self.thread.start()
        return self

    def close(self) -> None:
        self.stop_ev.set()
        if self.thread.is_alive():
            self.thread.join(2.0)

    def _run(self) -> None:
        last = time.monotonic()
        while not self.stop_ev.is_set():
            now = time.monotonic()
            dt, last = now - last, now
            with self.lock:
                if self.playing:
                    self.time_s += dt * self.speed
                    if self.time_s >= self.duration:
                        if self.loop_at_end:
                            self.time_s = 0.0
                            self._dirty = True
                        else:
                            self.time_s = self.duration
                            self.playing = False
                            self.version += 1
            try:
                self._publish()
                self._commands()
            except Exception:
                traceback.print_exc()
            self.stop_ev.wait(self.period)

    def _features(self):
        rc = self.recomputed if self.show_recomputed else None
        return (rc.s_hat if rc is not None else self._s_hat), rc

    def _publish(self) -> None:
        with self.lock:
            t = self.time_s
            dirty, self._dirty = self._dirty, False
            playing, speed = self.playing, self.speed
        r = self.rec.state_at(t, self._r)
        self._r = r
        s_hat, rc = self._features()
        i = int(np.searchsorted(self._ft, t, side="right")) - 1
        if rc is not None and i >= 0:
            r["s_hat"] = rc.s_hat[i]
            r["cop"], r["coc"], r["alpha"], r["force"] = rc.cop[i], rc.coc[i], rc.alpha[i], rc.force[i]
            r["contact"] = rc.contact[i]
            r["contact_kind"] = rc.formation[i]
        self._seq += 1
        r["seq"] = self._seq
        r["wall"] = time.monotonic()
        r["sim_paused"] = not playing
        r["param_version"] = self.version
        put_text(r, "backend", "replay")
        state = "playing" if playing else "paused"
        put_text(r, "message", f"replay {t:.2f} / {self.duration:.2f} s, {state} at {speed:g}x"
                 + (" (recomputed features)" if rc is not None else ""))
        # the plots' feature ring: the samples up to t (the last minute after a jump)
        fr = self.ch.features
        if dirty or i < self._ring_idx or i - self._ring_idx > fr.capacity // 2:
            lo = int(np.searchsorted(self._ft, t - PLOT_WINDOW_S, side="left"))
            hi = i + 1
            fr.refill(self._rec_t(lo, hi), s_hat[lo:hi], self._s_des[lo:hi])
        else:
            for k in range(self._ring_idx + 1, i + 1):
                fr.append(float(self._rec_t(k, k + 1)[0]), s_hat[k], self._s_des[k])
        self._ring_idx = i
        self.ch.state.write(r)

    def _rec_t(self, lo: int, hi: int) -> np.ndarray:
        """Times the plots show for samples lo..hi: the recorded backend time of each frame."""
        return self.rec.arrays("/tactile/features")["t"][lo:hi]

    def _commands(self) -> None:
        for cmd in self.ch.commands.drain(16):
            op = cmd.get("op")
            ok, msg = True, ""
            if op == "pause":
                (self.pause if cmd.get("paused", True) else self.play)()
                msg = "replay paused" if not self.playing else "replay playing"
            elif op == "step":
                self.step(float(cmd.get("dt") or 0.01))
                msg = "replay: one frame on"
            elif op == "reset":
                self.seek(0.0)
                msg = "replay at the start"
            elif op in ("quit", "ping"):
                msg = "ok"
            else:
                ok, msg = False, "replaying a recording: nothing to command (load the parameters into a live console)"
            self.ch.replies.put({"id": cmd.get("id"), "ok": ok, "msg": msg, "op": op, "client": cmd.get("client")})


__all__ = ["Replay", "Recomputed", "recompute", "SPEEDS", "FORMATION_CODES"]
