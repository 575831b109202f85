"""Recording every run to MCAP, and the channels the Foxglove bridge streams (docs/recording.md).

The data path never touches the 1 kHz loop:

    control process --(shm: state record ring, timing ring)--> Tap thread (console process)
    headless loop   --(hook every 4 ticks: one record into a local ring)--> Tap thread
    Tap: records -> Converter -> JSON messages -> sinks (McapSink: a file; the Foxglove bridge)

- ``Converter`` turns state records (``console.runtime.shm.STATE_DTYPE``) into JSON messages on the
  channels of ``TOPICS``, each with a JSON schema (``SCHEMAS``): high-rate channels per record
  (joint state, commanded torque and pose), per tactile frame (image, features), and latched
  ones (setpoints, P and switches, gains, task phase) whenever they change and once a second;
  events (EMERGENCY STOP, safety changes, every operator command with the browser that sent it)
  and timing statistics once a second.
- ``McapSink`` writes them to an MCAP file with foxglove-sdk's writer (Rust: about 2 us a
  message against 30-90 us for the pure-Python ``mcap`` writer): chunked, zstd, and the open
  chunk is closed and handed to the kernel every half second (of wall time and of recorded
  time), so a killed process loses at most the last second; the file needs no summary to be
  read (``console.recording.playback`` reads it with the ``mcap`` package's streaming reader). A write
  that fails (full disk, unwritable path) raises ``RecordError`` with the path and the
  reason; the tap reports it and drops that sink, the loop goes on.
- ``FoxgloveBridge`` streams the same messages live over the Foxglove WebSocket protocol.
- ``Tap`` is the thread that polls a ``Source`` (new records, events, timing) every 50 ms and
  feeds the sinks. ``RingSource`` reads a ``RecordRing`` (the console's shared one or a
  headless run's local one).

Time: every message carries ``t`` (backend time, s). The MCAP log time is the record's
``epoch`` in ns: wall time in the console; in a headless run, the run's start epoch plus the
simulated time, so a run recorded faster than real time still plays back at its own pace.
"""
from __future__ import annotations

import base64
import collections
import datetime as _dt
import errno
import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from console.model.jacobian import SHAT_NAMES, TWIST_NAMES
from console.runtime.shm import (CONTACT_CODES, FORMATION_CODES, PHASE_CODES, SAFETY_CODES, STATE_DTYPE, RecordRing,
                         text)
from console.runtime.snapshot import fill_state, frame_of, layout_of

FORMAT_VERSION = 1
PROFILE = ""  # no ROS profile: plain JSON channels
FLUSH_S = 0.5  # a chunk is closed at least this often (wall time and recorded time)
POLL_S = 0.05  # the tap's cycle
LATCH_S = 1.0  # latched channels are repeated this often (late Foxglove subscribers, scrubbing)
TF_EVERY = 5  # records per /tf message (50 Hz)
PRESSURE_DECIMALS = 4  # /tactile/frame rounds cells to 0.1 mN; /tactile/image carries them exactly

JOINTS = tuple(f"A{i}" for i in range(1, 8))

# -- channels and their JSON schemas -----------------------------------------------------------
_num = {"type": "number"}
_num_or_null = {"type": ["number", "null"]}
_vec3 = {"type": "object", "properties": {k: _num for k in "xyz"}}
_quat = {"type": "object", "properties": {k: _num for k in "xyzw"}}
_pose = {"type": "object", "properties": {"position": _vec3, "orientation": _quat}}
_time = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_feat = {"type": "object", "properties": {n: _num for n in SHAT_NAMES}}
_feat_null = {"type": "object", "properties": {n: _num_or_null for n in SHAT_NAMES}}
_twist = {"type": "object", "properties": {a: _num for a in TWIST_NAMES}}
_t = {"type": "number", "description": "backend time, s"}


def _obj(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "description": description,
            "type": "object", "properties": props}


SCHEMAS: dict[str, dict[str, Any]] = {
    "tactile_console.TactileFrame": _obj(
        "tactile_console.TactileFrame",
        "One tactile image in the sensor's unit per cell (newtons for the WTS-0614 and the Tekscan, rounded "
        "to 0.1 mN); layout names the sensor layout (static/layouts/<layout>.json: the WTS-0614's 6 x 14, "
        "the Tekscan's 4 x 4, a list of taxels as 1 x n); row i along {s}y (row 0 at the most negative y), "
        "column j along {s}x.",
        {"t": _t, "frame": {"type": "integer"}, "frame_t": _num_or_null, "layout": {"type": "string"},
         "rows": {"type": "integer"},
         "cols": {"type": "integer"}, "pressure": {"type": "array", "items": {"type": "array", "items": _num}}}),
    "foxglove.RawImage": _obj(
        "foxglove.RawImage",
        "The tactile image exactly (float32 newtons per cell, encoding 32FC1), rows flipped so that "
        "+{s}y is up as in the console's heatmap.",
        {"timestamp": _time, "frame_id": {"type": "string"}, "width": {"type": "integer"},
         "height": {"type": "integer"}, "encoding": {"type": "string"}, "step": {"type": "integer"},
         "data": {"type": "string", "contentEncoding": "base64"}}),
    "tactile_console.Features": _obj(
        "tactile_console.Features",
        "Features of one frame (docs/method.md sections 3-4): s_hat = J_inv s, the setpoint s_des "
        "(null = unused), CoP and CoC in mm in {s}, edge angle alpha in rad, total force in N.",
        {"t": _t, "frame": {"type": "integer"}, "frame_t": _num_or_null, "s_hat": _feat, "s_des": _feat_null,
         "cop": {"type": "array", "items": _num}, "coc": {"type": "array", "items": _num}, "alpha": _num,
         "force": _num, "true_force": _num_or_null, "contact": {"type": "boolean"},
         "formation": {"type": "string", "enum": list(CONTACT_CODES)}}),
    "tactile_console.JointState": _obj(
        "tactile_console.JointState", "Measured joint positions (rad) and velocities (rad/s) of A1..A7.",
        {"t": _t, "ticks": {"type": "integer"}, "name": {"type": "array", "items": {"type": "string"}},
         "position": {"type": "array", "items": _num}, "velocity": {"type": "array", "items": _num}}),
    "tactile_console.Command": _obj(
        "tactile_console.Command",
        "The commanded joint torques (Nm, eq. 1 of docs/method.md) and the pose setpoint x_des of {s} in {g} "
        "beside the measured pose (m, quaternion x y z w).",
        {"t": _t, "ticks": {"type": "integer"}, "tau": {"type": "array", "items": _num}, "pose_des": _pose,
         "pose": _pose}),
    "foxglove.FrameTransforms": _obj(
        "foxglove.FrameTransforms", "{s} (measured) and s_des (setpoint) in the robot base frame {g}.",
        {"transforms": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _time, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
            "translation": _vec3, "rotation": _quat}}}}),
    "tactile_console.Setpoints": _obj(
        "tactile_console.Setpoints", "The setpoints s_des (mm, N, rad; null = unused).",
        {"t": _t, "s_des": _feat_null}),
    "tactile_console.Projection": _obj(
        "tactile_console.Projection",
        "The projection P (active (feature, twist) entries and the 6 x 6 matrix, rows = twist x y z w_x w_y w_z, "
        "columns = s_hat), the J_inv switches a1, a2 and the contact-formation mode (docs/method.md section 4).",
        {"t": _t, "entries": {"type": "array", "items": {"type": "array", "items": {"type": "string"}}},
         "P": {"type": "array", "items": {"type": "array", "items": _num}}, "a1": {"type": "integer"},
         "a2": {"type": "integer"}, "formation_mode": {"type": "string"}}),
    "tactile_console.Gains": _obj(
        "tactile_console.Gains",
        "Servo gains K_P, K_I per twist axis, step limits per servo tick, Cartesian stiffness (N/m, Nm/rad) and "
        "damping ratio.",
        {"t": _t, "kp": _twist, "ki": _twist, "max_step_mm": _num, "max_step_rad": _num, "k_trans": _num,
         "k_rot": _num, "zeta": _num}),
    "tactile_console.Phase": _obj(
        "tactile_console.Phase", "Task, phase and safety state.",
        {"t": _t, "task": {"type": "string"}, "phase": {"type": "string", "enum": list(PHASE_CODES)},
         "phase_name": {"type": "string"}, "safety": {"type": "string", "enum": list(SAFETY_CODES)},
         "reason": {"type": "string"}, "sim_paused": {"type": "boolean"}, "backend": {"type": "string"}}),
    "tactile_console.Event": _obj(
        "tactile_console.Event",
        "Something that happened: kind 'command' (an operator command, the browser that sent it, accepted or "
        "refused), 'safety' (EMERGENCY STOP, hold, ok), 'phase', 'recording', 'params', 'client'.",
        {"t": _num_or_null, "kind": {"type": "string"}, "text": {"type": "string"}, "op": {"type": "string"},
         "args": {"type": "object"}, "client": {"type": ["integer", "string", "null"]},
         "ok": {"type": ["boolean", "null"]}}),
    "tactile_console.Timing": _obj(
        "tactile_console.Timing",
        "Loop timing over the last second: 1 kHz and 100 Hz rates, lateness of the tick start (ms), tick "
        "compute time (us), ticks over 1 ms late (overruns, cumulative).",
        {"t": _t, "ticks": {"type": "integer"}, "rate_1k_hz": _num, "rate_100_hz": _num, "late_p99_ms": _num,
         "late_max_ms": _num, "overruns": {"type": "integer"}, "late_p50_ms": _num, "compute_mean_us": _num,
         "compute_p99_us": _num}),
    "tactile_console.Scene": _obj(
        "tactile_console.Scene", "The scene's primitives for the 3D view (console.runtime.control_process.scene_description).",
        {"t": _num_or_null, "version": {"type": "integer"}, "objects": {"type": "array", "items": {"type": "object"}}}),
}

TOPICS: dict[str, str] = {  # topic -> schema name
    "/tactile/frame": "tactile_console.TactileFrame",
    "/tactile/image": "foxglove.RawImage",
    "/tactile/features": "tactile_console.Features",
    "/robot/joint_state": "tactile_console.JointState",
    "/robot/command": "tactile_console.Command",
    "/tf": "foxglove.FrameTransforms",
    "/control/setpoints": "tactile_console.Setpoints",
    "/control/projection": "tactile_console.Projection",
    "/control/gains": "tactile_console.Gains",
    "/task/phase": "tactile_console.Phase",
    "/events": "tactile_console.Event",
    "/timing": "tactile_console.Timing",
    "/scene": "tactile_console.Scene",
}


class RecordError(RuntimeError):
    """A recording could not be written (the message names the file and the reason)."""


def _fin(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _quat_xyzw(R: np.ndarray) -> dict[str, float]:
    """Unit quaternion of a rotation matrix (Shepperd's method), as Foxglove's {x, y, z, w}."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(R, dtype=float).tolist()
    tr = a + e + i
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (h - f) / s, (c - g) / s, (d - b) / s
    elif a > e and a > i:
        s = 2.0 * math.sqrt(1.0 + a - e - i)
        w, x, y, z = (h - f) / s, 0.25 * s, (b + d) / s, (c + g) / s
    elif e > i:
        s = 2.0 * math.sqrt(1.0 + e - a - i)
        w, x, y, z = (c - g) / s, (b + d) / s, 0.25 * s, (f + h) / s
    else:
        s = 2.0 * math.sqrt(1.0 + i - a - e)
        w, x, y, z = (d - b) / s, (c + g) / s, (f + h) / s, 0.25 * s
    return {"x": x, "y": y, "z": z, "w": w}


def quat_to_matrix(q: dict[str, float]) -> np.ndarray:
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _pose(p: np.ndarray, R: np.ndarray) -> dict[str, Any]:
    return {"position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}, "orientation": _quat_xyzw(R)}


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def projection_entries(P: np.ndarray) -> list[list[str]]:
    """Active (feature, twist) entries of a P matrix (rows twist, columns s_hat)."""
    return [[SHAT_NAMES[j], TWIST_NAMES[i]] for i in range(6) for j in range(6) if P[i, j] > 0.5]


try:  # msgspec (a viser dependency) encodes JSON about 6x faster than json, floats round-trip alike
    import msgspec as _msgspec

    def _enc_hook(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(f"cannot encode {type(o).__name__} as JSON")

    _ENCODE = _msgspec.json.Encoder(enc_hook=_enc_hook).encode  # NaN and inf -> null
except ImportError:  # pragma: no cover
    _ENCODE = None


def _dumps(d: dict[str, Any]) -> bytes:
    if _ENCODE is not None:
        return _ENCODE(d)
    return json.dumps(_jsonable(d), separators=(",", ":"), allow_nan=False).encode()


def _span(*names: str) -> slice:
    """Bytes of consecutive fields of a state record (change detection on raw bytes)."""
    f = STATE_DTYPE.fields
    lo = min(f[n][1] for n in names)
    hi = max(f[n][1] + f[n][0].itemsize for n in names)
    return slice(lo, hi)


def _spans(*names: str) -> tuple[slice, ...]:
    return tuple(_span(n) for n in names)


_K_SETPOINTS = _spans("s_des")
_K_PROJECTION = _spans("P", "a1", "a2", "formation_mode")
_K_GAINS = _spans("kp", "ki", "max_step_mm", "max_step_rad", "k_trans", "k_rot", "zeta")
_K_PHASE = _spans("task", "phase", "phase_name", "safety", "reason", "sim_paused", "backend")
_K_SAFETY = _spans("safety", "reason")
_K_PHASE_EVENT = _spans("task", "phase", "phase_name")


def _key(raw: bytes, spans: tuple[slice, ...]) -> bytes:
    return b"".join([raw[s] for s in spans])


_LATCHED_BYTES = np.concatenate([np.arange(s.start, s.stop) for s in
                                 _K_SETPOINTS + _K_PROJECTION + _K_GAINS + _K_PHASE + (_span("scene_version"),)])


Message = tuple[str, int, bytes]  # (topic, log time ns, JSON)


class Converter:
    """State records -> JSON messages, remembering what was sent to send latched channels on change."""

    def __init__(self, scene: Callable[[], list[dict]] | None = None):
        self.scene = scene or (lambda: [])
        self.reset()

    def reset(self) -> None:
        self._ticks = -1
        self._frames = -1
        self._n = 0
        self._latched: dict[str, Any] = {}
        self._latch_ns = 0
        self._safety: tuple | None = None
        self._phase: tuple | None = None
        self._timing: tuple | None = None
        self._scene_version = -1
        self._all_key = b""
        self.last_ns = 0
        self.last_t = 0.0

    def force_latched(self) -> None:
        """The next record re-sends every latched channel (a sink was added)."""
        self._latched.clear()
        self._scene_version = -1
        self._all_key = b""

    def record(self, r: np.ndarray) -> list[Message]:
        out: list[Message] = []
        ns = int(float(r["epoch"]) * 1e9)
        t = float(r["t"])
        self.last_ns, self.last_t = ns, t
        ticks = int(r["ticks"])
        if ticks != self._ticks:
            self._ticks = ticks
            self._n += 1
            out.append(("/robot/joint_state", ns, _dumps({
                "t": t, "ticks": ticks, "name": JOINTS, "position": r["q"].tolist(), "velocity": r["qd"].tolist()})))
            ps, Rs, pd, Rd = r["p_s"], r["R_s"], r["p_des"], r["R_des"]
            out.append(("/robot/command", ns, _dumps({
                "t": t, "ticks": ticks, "tau": r["tau"].tolist(), "pose_des": _pose(pd, Rd), "pose": _pose(ps, Rs)})))
            if self._n % TF_EVERY == 1:
                st = _stamp(ns)
                out.append(("/tf", ns, _dumps({"transforms": [
                    {"timestamp": st, "parent_frame_id": "g", "child_frame_id": "s",
                     "translation": {"x": float(ps[0]), "y": float(ps[1]), "z": float(ps[2])},
                     "rotation": _quat_xyzw(Rs)},
                    {"timestamp": st, "parent_frame_id": "g", "child_frame_id": "s_des",
                     "translation": {"x": float(pd[0]), "y": float(pd[1]), "z": float(pd[2])},
                     "rotation": _quat_xyzw(Rd)}]})))
        frames = int(r["frames"])
        if frames != self._frames:
            self._frames = frames
            out.extend(self._frame(r, ns, t, frames))
        # latched channels and state events: look closer only when one of their bytes changed
        # (or a second passed); parameters change rarely, records come at 250 Hz
        raw = r.reshape(1).view(np.uint8)
        key = raw[_LATCHED_BYTES].tobytes()
        if key != self._all_key or ns - self._latch_ns >= LATCH_S * 1e9:
            self._all_key = key
            b = raw.tobytes()
            out.extend(self._latched_msgs(r, ns, t, b))
            out.extend(self._state_events(r, ns, t, b))
        tim = (float(r["rate_1k"]), float(r["late_p99_ms"]), float(r["late_max_ms"]), int(r["overruns"]))
        if tim != self._timing and float(r["rate_1k"]) > 0:
            self._timing = tim
            out.append(("/timing", ns, None))  # filled in by the tap (it adds the ring's statistics)
        return out

    def timing(self, r: np.ndarray, ns: int, extra: dict[str, float] | None) -> bytes:
        d = {"t": float(r["t"]), "ticks": int(r["ticks"]), "rate_1k_hz": float(r["rate_1k"]),
             "rate_100_hz": float(r["rate_100"]), "late_p99_ms": float(r["late_p99_ms"]),
             "late_max_ms": float(r["late_max_ms"]), "overruns": int(r["overruns"])}
        if extra:
            d.update({k: float(v) for k, v in extra.items() if math.isfinite(float(v))})
        return _dumps(d)

    def _frame(self, r: np.ndarray, ns: int, t: float, frames: int) -> list[Message]:
        p = np.asarray(frame_of(r), dtype=np.float32)
        ft = _fin(r["frame_t"])
        rows, cols = p.shape
        layout = layout_of(r).name
        img = np.ascontiguousarray(p[::-1]).astype("<f4")
        kind = CONTACT_CODES[int(r["contact_kind"])] if bool(r["contact"]) else "none"
        s_des = r["s_des"]
        return [
            ("/tactile/frame", ns, _dumps({"t": t, "frame": frames, "frame_t": ft, "layout": layout,
                                           "rows": rows, "cols": cols,
                                           "pressure": np.round(p.astype(float), PRESSURE_DECIMALS).tolist()})),
            ("/tactile/image", ns, _dumps({"timestamp": _stamp(ns), "frame_id": "s", "width": cols, "height": rows,
                                           "encoding": "32FC1", "step": 4 * cols,
                                           "data": base64.b64encode(img.tobytes()).decode()})),
            ("/tactile/features", ns, _dumps({
                "t": t, "frame": frames, "frame_t": ft,
                "s_hat": dict(zip(SHAT_NAMES, r["s_hat"].tolist())),
                "s_des": dict(zip(SHAT_NAMES, s_des.tolist())),
                "cop": r["cop"].tolist(), "coc": r["coc"].tolist(), "alpha": float(r["alpha"]),
                "force": float(r["force"]), "true_force": _fin(r["true_force"]),
                "contact": bool(r["contact"]), "formation": kind})),
        ]

    def _latched_msgs(self, r: np.ndarray, ns: int, t: float, raw: bytes) -> list[Message]:
        out = []
        again = ns - self._latch_ns >= LATCH_S * 1e9
        if again:
            self._latch_ns = ns
        L = self._latched
        k = _key(raw, _K_SETPOINTS)
        if again or L.get("s") != k:
            L["s"] = k
            out.append(("/control/setpoints", ns, _dumps({"t": t, "s_des": dict(zip(SHAT_NAMES, r["s_des"].tolist()))})))
        k = _key(raw, _K_PROJECTION)
        if again or L.get("p") != k:
            L["p"] = k
            P = np.asarray(r["P"], dtype=float)
            out.append(("/control/projection", ns, _dumps({
                "t": t, "entries": projection_entries(P), "P": P.tolist(), "a1": int(r["a1"]), "a2": int(r["a2"]),
                "formation_mode": FORMATION_CODES[int(r["formation_mode"])]})))
        k = _key(raw, _K_GAINS)
        if again or L.get("g") != k:
            L["g"] = k
            out.append(("/control/gains", ns, _dumps({
                "t": t, "kp": dict(zip(TWIST_NAMES, r["kp"].tolist())), "ki": dict(zip(TWIST_NAMES, r["ki"].tolist())),
                "max_step_mm": float(r["max_step_mm"]), "max_step_rad": float(r["max_step_rad"]),
                "k_trans": float(r["k_trans"]), "k_rot": float(r["k_rot"]), "zeta": float(r["zeta"])})))
        k = _key(raw, _K_PHASE)
        if again or L.get("ph") != k:
            L["ph"] = k
            out.append(("/task/phase", ns, _dumps({
                "t": t, "task": text(r["task"]), "phase": PHASE_CODES[int(r["phase"])],
                "phase_name": text(r["phase_name"]), "safety": SAFETY_CODES[int(r["safety"])],
                "reason": text(r["reason"]), "sim_paused": bool(r["sim_paused"]), "backend": text(r["backend"])})))
        sv = int(r["scene_version"])
        if sv != self._scene_version:
            self._scene_version = sv
            out.append(("/scene", ns, _dumps({"t": t, "version": sv, "objects": _jsonable(self.scene())})))
        return out

    def _state_events(self, r: np.ndarray, ns: int, t: float, raw: bytes) -> list[Message]:
        out = []
        k = _key(raw, _K_SAFETY)
        if k != self._safety:
            state, reason = SAFETY_CODES[int(r["safety"])], text(r["reason"])
            if self._safety is not None or state != "ok":
                name = {"ok": "safety ok", "hold": "HOLD", "estop": "EMERGENCY STOP"}[state]
                out.append(("/events", ns, _dumps({"t": t, "kind": "safety", "text": name + (
                    f": {reason}" if reason else ""), "args": {"state": state, "reason": reason}})))
            self._safety = k
        k = _key(raw, _K_PHASE_EVENT)
        if k != self._phase:
            if self._phase is not None:
                task, phase, name = text(r["task"]), PHASE_CODES[int(r["phase"])], text(r["phase_name"])
                out.append(("/events", ns, _dumps({"t": t, "kind": "phase", "text": f"task {task}: phase {phase} ({name})",
                                                   "args": {"task": task, "phase": phase, "phase_name": name}})))
            self._phase = k
        return out

    def event(self, ev: dict[str, Any]) -> Message:
        """An event from outside the record (an operator command and its reply, recording, ...):
        ``ev`` has ``kind`` and ``text`` and may have ``epoch`` (time.time()), ``op``, ``args``,
        ``client``, ``ok``."""
        epoch = ev.get("epoch")
        ns = int(epoch * 1e9) if epoch is not None else self.last_ns
        d = {"t": self.last_t if self.last_ns else None, "kind": str(ev.get("kind", "event")),
             "text": str(ev.get("text", ""))}
        for k in ("op", "client", "ok"):
            if ev.get(k) is not None:
                d[k] = ev[k]
        if ev.get("args"):
            d["args"] = _jsonable(ev["args"])
        return ("/events", max(ns, 0), _dumps(d))


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return _fin(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if v is None or isinstance(v, (bool, int, str)):
        return v
    return str(v)


# -- sinks ----------------------------------------------------------------------------------------
def _os_reason(e: OSError) -> str:
    if e.errno == errno.ENOSPC:
        return "no space left on the device (disk full)"
    if e.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if e.errno == errno.ENOENT:
        return "no such directory"
    if e.errno == errno.EROFS:
        return "read-only file system"
    return e.strerror or str(e)


def _foxglove():
    """Import foxglove-sdk, its own log quiet: the sinks report their errors themselves."""
    import foxglove

    global _FOXGLOVE_QUIET
    if not _FOXGLOVE_QUIET:
        _FOXGLOVE_QUIET = True
        try:
            foxglove.set_log_level("CRITICAL")
        except Exception:
            pass
    return foxglove


_FOXGLOVE_QUIET = False


def _channels(ctx) -> dict[str, Any]:
    """One foxglove-sdk channel per topic in ``ctx``, JSON with its JSON schema."""
    fg = _foxglove()
    out = {}
    for topic, sname in TOPICS.items():
        schema = fg.Schema(name=sname, encoding="jsonschema", data=json.dumps(SCHEMAS[sname]).encode())
        out[topic] = fg.Channel(topic, schema=schema, message_encoding="json", context=ctx)
    return out


class _File:
    """The file foxglove-sdk's MCAP writer writes through: remembers the OSError of a failed
    write or flush so the sink can say why (the writer itself only says that a write failed)."""

    def __init__(self, path: Path):
        self.f = open(path, "wb")
        self.error: OSError | None = None

    def write(self, b) -> int:
        try:
            return self.f.write(b)
        except OSError as e:
            self.error = self.error or e
            raise

    def flush(self) -> None:
        try:
            self.f.flush()
        except OSError as e:
            self.error = self.error or e
            raise

    def seek(self, off: int, whence: int = 0) -> int:
        try:  # a buffered seek writes the buffer out first
            return self.f.seek(off, whence)
        except OSError as e:
            self.error = self.error or e
            raise

    def tell(self) -> int:
        try:
            return self.f.tell()
        except OSError as e:
            self.error = self.error or e
            raise

    def close(self) -> None:
        try:
            self.f.close()
        except OSError as e:
            self.error = self.error or e


class McapSink:
    """One MCAP file written incrementally by foxglove-sdk's writer (chunked, zstd)."""

    kind = "mcap"

    def __init__(self, path: str | os.PathLike, session: dict[str, Any] | None = None,
                 chunk_size: int = 256 * 1024):
        fg = _foxglove()
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.path = Path(path)
        self.error: str | None = None
        self.messages = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self._flushed_ns: int | None = None
        self._flushed_wall = time.monotonic()
        self._closed = False
        # foxglove-sdk's writer holds its own lock while it calls back into Python (our file
        # object) and does not release the GIL while waiting for it: two threads in the writer at
        # once deadlock. The tap writes, another thread closes: one at a time.
        self._lock = threading.Lock()
        try:
            if not self.path.parent.exists():
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = _File(self.path)
        except OSError as e:
            raise RecordError(f"cannot record to {self.path}: {_os_reason(e)}") from None
        try:
            self._ctx = fg.Context()
            opts = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=chunk_size, compression_threads=0,
                                    profile=PROFILE)
            self._w = fg.open_mcap(self._f, context=self._ctx, writer_options=opts)
            self._ch = _channels(self._ctx)
            meta = {"format_version": str(FORMAT_VERSION), "writer": "tactile-console (foxglove-sdk)",
                    "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
            for k, v in (session or {}).items():
                meta[str(k)] = v if isinstance(v, str) else json.dumps(_jsonable(v))
            self._w.write_metadata("session", meta)
            self._w.flush()
        except (OSError, RuntimeError) as e:
            self._fail(e)

    def _fail(self, e: Exception) -> None:
        cause = self._f.error or (e if isinstance(e, OSError) else None)
        self.error = f"recording to {self.path} failed: {_os_reason(cause) if cause else e}"
        self._closed = True
        try:
            self._w.close()
        except Exception:
            pass
        self._f.close()
        raise RecordError(self.error) from None

    def write(self, msgs: Iterable[Message]) -> None:
        with self._lock:
            self._write(msgs)

    def _write(self, msgs: Iterable[Message]) -> None:
        if self._closed:
            return
        ch = self._ch
        n = 0
        for topic, ns, data in msgs:
            c = ch.get(topic)
            if c is None:
                continue
            c.log(data, log_time=ns)
            n += 1
            if self.first_ns is None:
                self.first_ns = self._flushed_ns = ns
            elif ns < self.first_ns:
                self.first_ns = ns
            if self.last_ns is None or ns > self.last_ns:
                self.last_ns = ns
        self.messages += n
        if self._f.error is not None:
            self._fail(self._f.error)

    def maybe_flush(self, force: bool = False) -> None:
        """Close the open chunk if half a second (wall or recorded) passed since the last flush."""
        with self._lock:
            self._maybe_flush(force)

    def _maybe_flush(self, force: bool) -> None:
        if self._closed:
            return
        now = time.monotonic()
        rec_due = (self.last_ns is not None and self._flushed_ns is not None
                   and self.last_ns - self._flushed_ns >= FLUSH_S * 1e9)
        if force or rec_due or now - self._flushed_wall >= FLUSH_S:
            try:
                self._w.flush()
            except (OSError, RuntimeError) as e:
                self._fail(e)
            if self._f.error is not None:
                self._fail(self._f.error)
            self._flushed_wall = now
            self._flushed_ns = self.last_ns

    @property
    def duration_s(self) -> float:
        if self.first_ns is None or self.last_ns is None:
            return 0.0
        return (self.last_ns - self.first_ns) * 1e-9

    @property
    def size_bytes(self) -> int:
        try:
            return self.path.stat().st_size
        except OSError:
            return 0

    def close(self) -> None:
        with self._lock:
            self._close()

    def _close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._w.close()
        except (OSError, RuntimeError) as e:
            cause = self._f.error
            self.error = f"recording to {self.path} failed: {_os_reason(cause) if cause else e}"
            self._f.close()
            raise RecordError(self.error) from None
        self._f.close()
        if self._f.error is not None:
            self.error = f"recording to {self.path} failed: {_os_reason(self._f.error)}"
            raise RecordError(self.error)


class FoxgloveBridge:
    """The live bridge: the same channels streamed to the Foxglove app over its WebSocket
    protocol (foxglove-sdk's server), bound to 127.0.0.1 unless told otherwise."""

    kind = "foxglove"

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "tactile-console"):
        fg = _foxglove()
        self.host = host
        self._ctx = fg.Context()
        self._ch = _channels(self._ctx)
        try:
            self.server = fg.start_server(name=name, host=host, port=port, context=self._ctx)
        except Exception as e:  # port busy, bad address
            raise RecordError(f"cannot start the Foxglove bridge on {host}:{port}: {e}") from None
        self.port = self.server.port
        self.messages = 0
        self._lock = threading.Lock()  # as McapSink: one thread in foxglove-sdk at a time

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def write(self, msgs: Iterable[Message]) -> None:
        with self._lock:
            ch = self._ch
            if ch is None:
                return
            for topic, ns, data in msgs:
                c = ch.get(topic)
                if c is not None:
                    c.log(data, log_time=ns)
                    self.messages += 1

    def maybe_flush(self, force: bool = False) -> None:
        """Nothing to flush: messages leave at once."""

    def close(self) -> None:
        with self._lock:
            self._ch = None
            try:
                self.server.stop()
            except Exception:
                pass


# -- sources and the tap ------------------------------------------------------------------------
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
                import traceback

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


class LoopPublisher:
    """The headless counterpart of the control process's ``publish()``: called by
    ``ControlLoop.run(hook=...)`` every ``PUBLISH_EVERY`` ticks, it fills one state record
    (``console.runtime.snapshot.fill_state``) and appends it to the record ring shared with the
    recorder process (a copy of about 1.5 kB); the recorder does everything else.

    Lockstep runs (not real time) wait while the recorder is more than ``max_backlog`` records
    behind, so a run killed at any moment has at most the last second unwritten; real-time
    runs never wait (a slow recorder loses records and counts them)."""

    PUBLISH_EVERY = 4
    STATS_EVERY = 1000  # ticks

    def __init__(self, loop, block, realtime: bool, alive: Callable[[], bool] = lambda: True,
                 max_backlog: int = 50):
        self.loop = loop
        self.backend = loop.backend
        self.block = block
        self.ring = block.ring
        self.realtime = realtime
        self.alive = alive
        self.max_backlog = max_backlog
        self.rec = np.zeros((), STATE_DTYPE)
        self.rec["scene_version"] = 1
        self._frames = -1
        self.epoch0: float | None = None  # epoch of backend time 0, taken at the first record
        self._stats_wall = time.perf_counter()
        self._stats_ticks = 0
        self._stats_frames = 0
        self.waited_s = 0.0

    def __call__(self) -> None:
        r, L = self.rec, self.loop
        self._frames = fill_state(r, L, self.backend, self._frames)
        ticks = L.timing.n
        r["wall"] = time.monotonic()
        if self.epoch0 is None:
            self.epoch0 = time.time() - float(r["t"])
            self._stats_wall = time.perf_counter()
        r["epoch"] = self.epoch0 + float(r["t"])
        r["seq"] += 1
        r["ticks"] = ticks
        if ticks - self._stats_ticks >= self.STATS_EVERY:
            self._stats(r, ticks)
        if not self.realtime:
            self._wait()
        self.ring.append(r)

    def _stats(self, r: np.ndarray, ticks: int) -> None:
        L, tm = self.loop, self.loop.timing
        now = time.perf_counter()
        dt = now - self._stats_wall
        if dt > 0:
            r["rate_1k"] = (ticks - self._stats_ticks) / dt
            r["rate_100"] = max(L.frames - self._stats_frames, 0) / dt
        k = min(tm.n, tm.capacity, self.STATS_EVERY)
        idx = np.arange(tm.n - k, tm.n) % tm.capacity
        r["late_p99_ms"] = float(np.percentile(tm.late_s[idx], 99)) * 1e3
        r["late_max_ms"] = float(tm.late_s[idx].max()) * 1e3
        r["overruns"] = tm.overruns
        self._stats_wall, self._stats_ticks, self._stats_frames = now, ticks, L.frames

    def _wait(self) -> None:
        b = self.block
        if b.failed or self.ring.count - b.consumed <= self.max_backlog:
            return
        t0 = time.perf_counter()
        check = t0 + 0.1
        while self.ring.count - b.consumed > self.max_backlog and not b.failed:
            time.sleep(0.0005)
            now = time.perf_counter()
            if now > check:
                check = now + 0.1
                if not self.alive():
                    b.failed = True
        self.waited_s += time.perf_counter() - t0


class HeadlessRecorder:
    """Records a headless run: the loop's hook (``publisher``) fills the shared ring, a recorder
    process (``recorder_main``, spawned) writes the MCAP file. Not sharing the interpreter
    keeps the recorder's JSON and compression work off the loop's core and its GIL.

    Errors are printed by the recorder process as they happen (``tactile-console: error:
    recording to ... failed: ...``) and returned by ``stop()``; the run goes on."""

    def __init__(self, loop, path: str | os.PathLike, realtime: bool, session: dict[str, Any],
                 events: list[dict[str, Any]] | None = None):
        import multiprocessing as mp

        from console.runtime.shm import RecordRingBlock

        self.path = Path(path)
        self.block = RecordRingBlock(create=True)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=recorder_main, name="tactile-recorder", daemon=False,
                                args=(self.block.name, str(self.path), session, events or [], realtime,
                                      os.getpid(), child))
        self.proc.start()
        child.close()
        self.publisher = LoopPublisher(loop, self.block, realtime, alive=self.proc.is_alive)
        self.status: dict[str, Any] = {}
        self._wait_started()

    def _wait_started(self, timeout_s: float = 60.0) -> None:
        """Until the file is open (an unwritable path fails here, before the run starts)."""
        if self._conn.poll(timeout_s):
            try:
                self.status.update(self._conn.recv())
            except EOFError:
                self.status["error"] = "the recorder process stopped"
        else:
            self.status["error"] = "the recorder process did not start"
        if self.status.get("error"):
            self.block.failed = True

    @property
    def error(self) -> str | None:
        return self.status.get("error")

    def stop(self, timeout_s: float = 60.0) -> dict[str, Any]:
        self.block.done = True
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
            self.status.setdefault("error", f"the recorder did not finish {self.path} in {timeout_s:.0f} s")
        while self._conn.poll(0):
            try:
                self.status.update(self._conn.recv())
            except EOFError:
                break
        if self.proc.exitcode not in (0, None) and not self.status.get("error"):
            self.status["error"] = f"the recorder process failed (exit code {self.proc.exitcode})"
        self.status["loop_waited_s"] = round(self.publisher.waited_s, 3)
        self.block.close()
        return self.status


def recorder_main(block_name: str, path: str, session: dict[str, Any], events: list[dict[str, Any]],
                  realtime: bool, parent_pid: int, conn) -> None:
    """The recorder process of a headless run: ring -> MCAP until the run is done (or gone)."""
    import signal
    import sys

    from console.runtime.shm import RecordRingBlock

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the run, which then stops us
    block = RecordRingBlock(block_name)
    scene = session.get("scene") or []
    src = RingSource(block.ring, scene=lambda: scene, from_start=True)
    status: dict[str, Any] = {"path": path, "error": None}

    def failed(sink, msg):
        status["error"] = msg
        block.failed = True
        print(f"tactile-console: error: {msg}; the run goes on without recording", file=sys.stderr, flush=True)

    tap = Tap(src, on_error=failed)
    try:
        sink = McapSink(path, session=session)
    except RecordError as e:
        failed(None, str(e))
        conn.send(status)
        block.close()
        return
    conn.send({"started": True})
    tap.add_sink(sink)
    poll = POLL_S if realtime else 0.002
    gone = False
    while True:
        done = block.done
        tap.cycle()
        block.consumed = src.seen
        if events and tap.conv.last_ns:  # the run's own events, at the time of its first record
            for ev in events:
                tap.event(ev.get("kind", "event"), ev.get("text", ""), epoch=tap.conv.last_ns * 1e-9,
                          **{k: v for k, v in ev.items() if k not in ("kind", "text", "epoch")})
            events = []
        if done and src.seen >= block.ring.count:
            break
        if os.getppid() != parent_pid:  # the run was killed: write what is there, finish the file
            if gone:
                break
            gone = True
            continue
        if not tap.sinks and status["error"]:  # failed: keep consuming so the run never waits
            block.consumed = block.ring.count
        time.sleep(poll)
    errors = tap.close()
    if errors and not status["error"]:
        status["error"] = errors[0]
    status.update(messages=sink.messages, bytes=sink.size_bytes, duration_s=sink.duration_s,
                  records=tap.records, lost_records=src.lost, recorder_busy_s=round(tap.busy_s, 3))
    try:
        conn.send(status)
    except (OSError, EOFError):
        pass
    block.close()


def default_record_name(directory: str | os.PathLike, task: str) -> Path:
    """``DIR/<task>-YYYYmmdd-HHMMSS.mcap`` (a suffix if that exists)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    d = Path(directory)
    p = d / f"{task}-{stamp}.mcap"
    k = 1
    while p.exists():
        k += 1
        p = d / f"{task}-{stamp}-{k}.mcap"
    return p


__all__ = ["TOPICS", "SCHEMAS", "Converter", "McapSink", "RecordError", "RingSource", "Tap", "STATE_DTYPE",
           "default_record_name", "ring_timing", "projection_entries", "quat_to_matrix"]
