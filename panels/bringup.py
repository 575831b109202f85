"""Bring-up: the devices' state, sensor calibration and jog (docs/bringup.md; docs/method.md §8, §9).

Reads the backend's diagnostics the control process publishes as JSON in the state record
(``rec["diag"]``): FRI link, interface state, quality, control mode, why the driver holds (a
latched fault, or what it waits for before command mode: "waiting: drive 5 off"), the robot's
drives (power, error and warning words), the KRL program's handshake (what the host asks, what
the program reports in $FRI_TO_INT), packet statistics (received, answered, lost, late, answer
time) and the KRC's own statistics; the sensor's port, matrix,
type, firmware, temperature, frame statistics (dropped CRC / truncated frames, reconnects) and
calibration. The safety state and its reason are repeated at the top, with what the operator
can do about it (re-arm once a latched fault is fixed).

Sensor controls (a backend with a tactile sensor; the live heatmap is the console's Tactile
image): tare on the device, per-cell zero from unloaded frames, per-cell gain from a known load
(a flat plate of F newtons over the whole pad), save / load the calibration file, threshold.

Sensor orientation (a backend with a tactile sensor): choose a corner of the pad by its name in
{s} ("+x +y": the corner at the far end of the 14-cell side and of the 6-cell side), press that
corner cell with a fingertip and press **Check the pressed corner**: the panel says which native
cell lit and whether the mapping in use (cell order, flipped rows, flipped columns) puts it at
that corner, and how many of the eight possible mappings match every press so far (two corners
next to each other leave one). **Use the matching mapping** applies it; **Save calibration**
keeps it with the calibration file, which the next start loads.

Jog (a backend with an arm, while paused): small Cartesian steps of the setpoint in {g}; each
button moves one step per press and keeps stepping while held (hold-to-move: releasing it stops
within one step). The loop refuses a jog while holding or running, and outside the workspace.
"""
from __future__ import annotations

import json

from console.runtime.shm import SAFETY_CODES, text
from panels.common import Text

JOG_HZ = 4.0  # steps per second while a jog button is held
JOG_BUTTONS = (("x", "+x"), ("x", "-x"), ("y", "+y"), ("y", "-y"), ("z", "+z"), ("z", "-z"),
               ("rz", "+rz"), ("rz", "-rz"))


def diagnostics(rec) -> dict:
    raw = rec["diag"].tobytes() if hasattr(rec["diag"], "tobytes") else bytes(rec["diag"])
    raw = raw.split(b"\0", 1)[0]
    if not raw:
        return {}
    try:
        return json.loads(raw)
    except ValueError:
        return {"error": "unreadable diagnostics"}


def _v(d: dict, k: str, unit: str = "", fmt: str = "{}") -> str:
    v = d.get(k)
    return "-" if v is None or v == "" else fmt.format(v) + unit


def bringup_text(rec) -> str:
    """The panel's markdown for one state record (a pure function: tested without a browser)."""
    d = diagnostics(rec)
    safety = SAFETY_CODES[int(rec["safety"])]
    reason = text(rec["reason"])
    lines = []
    head = {"ok": "ok", "hold": "**HOLD**", "estop": "**EMERGENCY STOP**"}[safety]
    if safety == "hold" and rec["latched"]:
        head += ", latched: fix the cause, then **Re-arm**"
    lines.append(f"safety: {head}{' (' + reason + ')' if reason else ''}  ")
    if not d:
        lines.append("backend **" + text(rec["backend"]) + "**: no device diagnostics (simulation)")
        return "\n".join(lines)
    if "error" in d:
        lines.append(f"diagnostics: {d['error']}")
    f = d.get("fri")
    if f:
        fault = f.get("fault")
        hold = f.get("hold")
        robot_state = f.get("robot")
        off = f.get("drives_off") or []
        lines += ["", "**FRI (LWR 4+)**", "", "| | |", "|---|---|",
                  f"| link | {_v(f, 'link')} from {_v(f, 'peer')} (listening on {_v(f, 'listen')}) |",
                  f"| interface state | {_v(f, 'state')}{' (waiting for CMD)' if f.get('waiting') else ''} |",
                  f"| quality | {_v(f, 'quality')} |",
                  f"| control mode | {_v(f, 'control')} (host mode {_v(f, 'mode')}) |",
                  f"| fault | {'**' + fault + '**' if fault else 'none'} ({_v(f, 'faults')} so far) |",
                  f"| holding because | {'**' + hold + '**' if hold else ('the fault above' if fault else 'not holding')} |",
                  f"| robot | {robot_state if robot_state in (None, 'ok') else '**' + robot_state + '**'}: power "
                  f"{_v(f, 'power')} ({('drive ' if len(off) == 1 else 'drives ') + ', '.join(map(str, off)) + ' off' if off else 'all 7 drives on'}), "
                  f"error {_v(f, 'krc_error')}, warning {_v(f, 'krc_warning')} |",
                  f"| KRL program | {_v(f, 'krl_status')}; strategy {_v(f, 'krl_strategy')} "
                  f"(host asks: {_v(f, 'krl_request')}, strategy {_v(f, 'krl_strategy_asked')}) |",
                  f"| packets received / answered | {_v(f, 'received')} / {_v(f, 'answered')} |",
                  f"| lost / late / bad / timeouts | {_v(f, 'lost')} / {_v(f, 'late')} / {_v(f, 'bad')} / {_v(f, 'timeouts')} |",
                  f"| answer time p50 / p99 / max (1 s) | {_v(f, 'answer_p50_ms')} / {_v(f, 'answer_p99_ms')} / "
                  f"{_v(f, 'answer_max_ms')} ms |",
                  f"| KRC: answer rate, misses, latency | {_v(f, 'krc_answer_rate')}, {_v(f, 'krc_miss_counter')}, "
                  f"{_v(f, 'krc_latency_ms')} ms |",
                  f"| rate-limited commands | {_v(f, 'rate_limited')} |"]
    w = d.get("wts")
    if w:
        lines += ["", "**WTS-0614**", "", "| | |", "|---|---|",
                  f"| port | {_v(w, 'device')}: {'connected' if w.get('connected') else '**' + str(w.get('state')) + '**'} |",
                  f"| matrix | {_v(w, 'matrix')} |",
                  f"| sensor | {_v(w, 'type')}, firmware {_v(w, 'firmware')}, serial {_v(w, 'serial')} |",
                  f"| temperature | {_v(w, 'temperature_c', ' degC')} |",
                  f"| threshold / front-end gain | {_v(w, 'threshold')} / {_v(w, 'frontend_gain')} |",
                  f"| frames, rate, age | {_v(w, 'frames')}, {_v(w, 'rate_hz', ' Hz')}, {_v(w, 'frame_age_ms', ' ms')} |",
                  f"| dropped (CRC / truncated) | {_v(w, 'dropped')} ({_v(w, 'crc_errors')} / {_v(w, 'truncated')}) |",
                  f"| reconnects | {_v(w, 'reconnects')} |",
                  f"| calibration | {_v(w, 'calibration')} |",
                  f"| cell mapping | {_v(w, 'mapping')} |",
                  f"| orientation check | {_v(w, 'orientation')} |",
                  f"| refused commands | {_v(w, 'refused')} |",
                  f"| last sensor command | {_v(w, 'last_command')} |"]
    return "\n".join(lines)


class BringupPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.md = Text(gui.add_markdown(""))
        self._caps = None
        with gui.add_folder("Sensor calibration", expand_by_default=False) as self.sensor_folder:
            b = gui.add_button("Tare (on the sensor)")
            b.on_click(lambda e: self._sensor("tare"))
            b = gui.add_button("Zero every cell (unloaded, 50 frames)")
            b.on_click(lambda e: self._sensor("zero"))
            self.load_n = gui.add_number("Known load on a flat plate (N)", initial_value=2.0, min=0.1, max=100.0, step=0.1)
            b = gui.add_button("Calibrate gains from the known load")
            b.on_click(lambda e: self._sensor("calibrate", load_n=float(self.load_n.value)))
            b = gui.add_button("Save calibration")
            b.on_click(lambda e: self._sensor("save"))
            b = gui.add_button("Load calibration")
            b.on_click(lambda e: self._sensor("load"))
            b = gui.add_button("Reset calibration to default")
            b.on_click(lambda e: self._sensor("reset_calibration"))
            # the bound is the device's full scale, from its diagnostics (update); the sensor refuses more
            self.threshold = gui.add_number("Threshold (counts)", initial_value=0, min=0, step=1)
            self._full_scale = None
            b = gui.add_button("Set threshold")
            b.on_click(lambda e: self._sensor("threshold", value=int(self.threshold.value)))
        with gui.add_folder("Sensor orientation", expand_by_default=False) as self.orient_folder:
            # the corner names come with the sensor's diagnostics (update)
            self.corner = gui.add_dropdown("Corner pressed (in {s})", options=("+x +y",), initial_value="+x +y")
            self._corners = None
            b = gui.add_button("Check the pressed corner")
            b.on_click(lambda e: self._sensor("orient", corner=str(self.corner.value)))
            b = gui.add_button("Use the matching mapping")
            b.on_click(lambda e: self._sensor("orient_apply"))
            b = gui.add_button("Forget the presses")
            b.on_click(lambda e: self._sensor("orient_reset"))
        with gui.add_folder("Jog (while paused)", expand_by_default=False) as self.jog_folder:
            self.step_mm = gui.add_slider("Jog step (mm)", min=0.5, max=5.0, step=0.5, initial_value=1.0)
            self.step_rad = gui.add_slider("Jog step (rad)", min=0.005, max=0.05, step=0.005, initial_value=0.01)
            for axis, label in JOG_BUTTONS:
                btn = gui.add_button(f"hold to move {label}")
                sign = 1.0 if label.startswith("+") else -1.0
                btn.on_hold(lambda e, a=axis, s=sign: self._jog(a, s), callback_hz=JOG_HZ)

    def _sensor(self, action: str, **args) -> None:
        self.ctx.send({"op": "device", "target": "sensor", "action": action, **args})

    def _jog(self, axis: str, sign: float) -> None:
        step = float(self.step_rad.value if axis.startswith("r") else self.step_mm.value)
        self.ctx.send({"op": "jog", "axis": axis, "step": sign * step})

    def update(self, rec, now: float) -> None:
        caps = (bool(rec["has_arm"]), bool(rec["has_tactile"]), bool(rec["diag"].tobytes().strip(b"\0")))
        if caps != self._caps:
            self._caps = caps
            self.sensor_folder.visible = caps[1] and caps[2]
            self.orient_folder.visible = caps[1] and caps[2]
            self.jog_folder.visible = caps[0] and caps[2]
        if caps[1]:
            w = diagnostics(rec).get("wts") or {}
            fs = w.get("full_scale")
            if fs and fs != self._full_scale:
                self._full_scale = fs
                self.threshold.max = fs
            corners = tuple(w.get("corners") or ())
            if corners and corners != self._corners:
                self._corners = corners
                self.corner.options = corners
        t = bringup_text(rec)
        self.md.show(t)
