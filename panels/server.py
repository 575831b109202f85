"""The browser console: a viser server over the control process (README: architecture).

    serve(host, port, task, backend_factory, backend_name, seed, *, record_dir, record,
          foxglove_port, foxglove_host, params, replay) -> exit code

- starts the control process ('spawn') with its shared-memory channels (``console.runtime.shm``) and
  waits for the scene description it sends over a pipe;
- starts the viser server, builds the panels for every browser that connects, and keeps one
  control lock: the first browser (or whoever presses "Take control") operates, the others
  are view-only and told so; EMERGENCY STOP works from every browser;
- a publisher thread (``PUBLISH_HZ``) reads the state record, renders the heatmap once per
  tactile frame, updates each browser's panels and each browser's 3D scene at that browser's
  own pace (``panels.pacing``), and measures every setpoint step (``console.tasks.step_watch``);
- a reply thread delivers accepted / refused messages to the browser that sent the command;
- a heartbeat thread stamps the shared heartbeat the control process watches;
- a recorder tap thread (``console.recording.tap.Tap``) reads every state record from the shared
  record ring and feeds the MCAP file while recording (Record button, ``--record DIR``) and
  the Foxglove bridge (``--foxglove``), with every operator command in the event log;
- with ``--replay run.mcap`` there is no control process: ``console.recording.replay.Replay`` writes
  the recorded state into the same shared memory, and the Replay panel drives it.

Nothing here can stall the control loop: commands go into a shared-memory ring that the
control process drains at 100 Hz without waiting; the console only reads the state.
"""
from __future__ import annotations

import ipaddress
import multiprocessing as mp
import os
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from console.runtime import control_process
from console.runtime.backend import BackendFactory
from console.runtime.shm import Channels

PUBLISH_HZ = 40.0  # heatmap at up to 40 frames/s
PLOT_EVERY = 4  # publisher cycles per plot data refresh (10 Hz; each browser redraws at its own pace)
SCENE_EVERY = 16  # publisher cycles per update of the shared 3D part (point cloud, ellipse: 2.5 Hz);
# the moving part is per browser, at its own pace (panels.pacing: 30 Hz by default)
TEXT_EVERY = 4  # publisher cycles per text-panel update (10 Hz): markdown re-renders are costly in the page
SCENE_POLL_HZ = 90.0  # wake-ups of the per-browser 3D sender (each browser at its own pace, panels.pacing)
HEARTBEAT_HZ = 10.0


def _is_loopback(host: str) -> bool:
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _port_free(host: str, port: int) -> bool:
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def pick_port(host: str, port: int, tries: int = 20) -> int:
    """``port`` if free, else the next free one (printed); raises OSError if none."""
    if port == 0:
        return 0
    for p in range(port, min(port + tries, 65536)):
        if _port_free(host, p):
            if p != port:
                print(f"tactile-console: port {port} is busy; using the next free port {p}", flush=True)
            return p
    raise OSError(f"ports {port}-{port + tries - 1} on {host} are all busy; choose another with --port")


class ClientUI:
    """One browser: its panels and what it may do."""

    def __init__(self, console: "Console", client):
        from panels import (bringup, estimates, gains, guide, heatmap, law, plots, projection, recording, setpoints,
                            status, task, view3d)
        from panels.active_touch import ActiveTouchPanel

        self.console = console
        self.client = client
        self.client_id = client.client_id
        self.gui = client.gui
        gui = self.gui
        # this browser's moving 3D scene, at its own pace (panels.pacing)
        self.scene = view3d.ClientScene(client, console.scene3d, console.heatmap)
        self.lockbar = status.LockBar(self)
        self.estop = status.EstopBar(self)
        extra = []
        if console.replay is not None:
            from panels.replay import ReplayPanel

            with gui.add_folder("Replay"):
                self.replay = ReplayPanel(self, console.replay)
            extra.append(self.replay)
        self.heatmap = heatmap.HeatmapPanel(self, console.heatmap)
        self.setpoints = setpoints.SetpointsPanel(self)
        # Folders, not a tab group: viser's dock tabs are drag handles that a busy page may not
        # activate on a click, and every panel stays reachable by scrolling.
        with gui.add_folder("Feature plots"):
            self.plots = plots.PlotsPanel(self, console.plot_data, console.steps, self.scene.pacer)
            self.plots.bands = dict(console.bands)
        with gui.add_folder("Control law: P, J_inv and the chain"):
            self.projection = projection.ProjectionPanel(self)
            self.law = law.LawPanel(self)
        with gui.add_folder("Guided mode"):
            self.guide = guide.GuidePanel(self, self.projection)
        with gui.add_folder("Gains", expand_by_default=False):
            self.gains = gains.GainsPanel(self)
        with gui.add_folder("Task"):
            self.task = task.TaskPanel(self)
        with gui.add_folder("Estimates"):
            self.estimates = estimates.EstimatesPanel(self, console.estimates, console.scene3d.scene_info)
        with gui.add_folder("Active touch"):
            self.active_touch = ActiveTouchPanel(self, console.active_touch)
        extra.append(self.active_touch)
        with gui.add_folder("Status"):
            self.status = status.StatusPanel(self)
        with gui.add_folder("Recording and parameter files", expand_by_default=False):
            self.recording = recording.RecordingPanel(self)
            self.params = recording.ParamsPanel(self)
        with gui.add_folder("Tune", expand_by_default=False):
            from panels.tune import TunePanel

            self.tune = TunePanel(self)
        with gui.add_folder("View"):
            self.camera = view3d.CameraPanel(self, self.scene)
        on_devices = console.rec is not None and bool(bytes(console.rec["diag"]).strip(b"\0"))
        with gui.add_folder("Bring-up", expand_by_default=on_devices):
            self.bringup = bringup.BringupPanel(self)
        self.panels = [self.lockbar, self.estop, *extra, self.heatmap, self.setpoints, self.plots, self.projection,
                       self.law, self.guide, self.gains, self.task, self.estimates, self.status, self.recording,
                       self.params, self.camera, self.bringup, self.tune]
        self._texts = (self.estop, self.status, self.task, self.bringup, self.estimates, self.law, self.guide,
                       self.camera)
        self._errors: set[str] = set()
        self._key = None

    def _changed(self, rec) -> bool:
        """Safety / phase / parameter changes update the text panels at once, not at 10 Hz."""
        key = (int(rec["safety"]), int(rec["phase"]), int(rec["param_version"]), int(rec["sim_paused"]))
        if key != self._key:
            self._key = key
            return True
        return False

    # -- PanelContext ----------------------------------------------------------------------
    def send(self, cmd: dict[str, Any], *, safety: bool = False) -> bool:
        return self.console.submit(self, cmd, safety=safety)

    def has_control(self) -> bool:
        return self.console.lock_owner == self.client_id

    def lock_owner_label(self) -> str:
        o = self.console.lock_owner
        return "none" if o is None else f"#{o}"

    def take_control(self) -> None:
        self.console.take_control(self)

    def notify(self, title: str, body: str, color: str = "red") -> None:
        try:
            self.client.add_notification(title, body, auto_close_seconds=6.0, color=color)
        except Exception:
            pass

    def show_reply(self, reply: dict) -> None:
        self.projection.show_reply(reply)
        self.gains.show_reply(reply)
        self.params.show_reply(reply)
        if not reply.get("ok"):
            self.notify("Refused", str(reply.get("msg")))

    def update(self, rec, now: float, plots: bool, texts: bool = True) -> None:
        if texts and self.scene.pacer.lowered:  # a browser that lags: its texts at half the rate
            self._slow_texts = not getattr(self, "_slow_texts", False)
            texts = self._slow_texts
        texts = self._changed(rec) or texts
        for p in self.panels:
            if p is self.plots and not plots:
                continue
            if not texts and p in self._texts:
                continue
            self._run(p.update, rec, now)
        if texts:
            self._run(self.plots.update_texts, rec, now)

    def update_scene(self, rec, now: float) -> bool:
        """This browser's 3D update, if its pace says one is due (panels.pacing)."""
        return bool(self._run(self.scene.maybe_update, rec, now))

    def _run(self, f, rec, now):
        try:
            return f(rec, now)
        except Exception as e:  # a panel bug must not stop the publisher
            key = f"{getattr(f, '__qualname__', f)}: {e}"
            if key not in self._errors:
                self._errors.add(key)
                traceback.print_exc()
            return None


class Console:
    """The console process's state: browsers and the control lock, the publisher, the recorder
    tap (``console.recording.tap.Tap``: recording to MCAP and the Foxglove bridge, fed from the shared
    record ring), the replay (``console.recording.replay.Replay``) when one is shown instead of a live loop."""

    def __init__(self, server, ch: Channels, proc, conn, scene: list[dict], *, task: str = "",
                 record_dir: str | os.PathLike | None = None, bridge=None, replay=None,
                 session: dict | None = None):
        from console.recording.tap import RingSource, Tap, ring_timing
        from panels.estimates import EstimateData
        from panels.heatmap import HeatmapRenderer
        from panels.plots import PlotData
        from panels.view3d import Scene3D

        self.server = server
        self.ch = ch
        self.proc = proc
        self.conn = conn
        self.scene = scene
        self.task = task
        self.replay = replay
        self.session = dict(session or {})
        self.record_dir = Path(record_dir) if record_dir else Path("recordings")
        self.can_record = replay is None
        self.sink = None  # the MCAP file being written
        self.last_record: dict = {}  # status of the last file, once stopped
        self.record_error: str | None = None
        self.task_params: dict | None = None  # the [task] table of the last parameter file
        self.pending_cmd: dict[int, dict] = {}
        self.bridge = bridge
        self.lock = threading.RLock()
        self.send_lock = threading.Lock()
        self.clients: dict[int, ClientUI] = {}
        self.lock_owner: int | None = None
        self.next_id = 1
        self.pending: dict[int, int] = {}  # command id -> client id
        self.stop = threading.Event()
        self.heatmap = HeatmapRenderer()
        self.plot_data = PlotData(ch.features)
        from console.tasks.step_watch import StepWatch

        self.steps = StepWatch()  # step responses of every setpoint step (console.tasks.step_watch)
        self.bands: dict[str, float] = dict(self.steps.bands)
        self._bands_task = None
        self.scene3d = Scene3D(server, scene)
        self.estimates = EstimateData()
        from panels.active_touch import ActiveTouch3D, ActiveTouchData

        self.active_touch = ActiveTouchData()
        self.active_touch_3d = ActiveTouch3D(server, self.active_touch)
        self._cloud_version = -1
        self._cloud_at = 0.0
        self._ellipse_shown = None
        self.rec = None
        self.cycles = 0
        self.scene_updates = 0
        src = RingSource(ch.state.records, timing=lambda: ring_timing(*ch.state.timing(1000)[:2]),
                         scene=lambda: self.scene)
        self.tap = Tap(src, on_error=self._sink_failed)
        if bridge is not None:
            self.tap.add_sink(bridge)
        self.tap.start()
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        self.threads = [threading.Thread(target=f, name=n, daemon=True) for f, n in
                        ((self._publisher, "publisher"), (self._scener, "scene"), (self._replies, "replies"),
                         (self._pipe, "pipe"))]
        for t in self.threads:
            t.start()

    # -- recording (console.recording.sinks) ---------------------------------------------------------
    def task_name(self) -> str:
        from console.runtime.shm import text

        return (text(self.rec["task"]) if self.rec is not None else "") or self.task or "session"

    def recording_active(self) -> bool:
        return self.sink is not None

    def start_recording(self, origin: str = "console", path: str | os.PathLike | None = None) -> str | None:
        """Start recording to a new file in ``record_dir`` (or ``path``); returns an error or None."""
        from console.recording.sinks import McapSink, RecordError, default_record_name

        if not self.can_record:
            return "recording is off while replaying a recording"
        with self.lock:
            if self.sink is not None:
                return None
            try:
                target = Path(path) if path else default_record_name(self.record_dir, self.task_name())
                sink = McapSink(target, session=dict(self.session, source="console", task=self.task_name(),
                                                     scene=self.scene, started_by=origin))
            except (RecordError, OSError) as e:
                self.record_error = str(e)
                print(f"tactile-console: error: {e}; control goes on", file=sys.stderr, flush=True)
                return str(e)
            self.record_error = None
            self.sink = sink
            self.tap.add_sink(sink)
        self.tap.event("recording", f"recording started by {origin} to {target}", client=origin)
        print(f"tactile-console: recording to {target}", flush=True)
        return None

    def stop_recording(self, origin: str = "console") -> None:
        with self.lock:
            sink = self.sink
        if sink is None:
            return
        self.tap.event("recording", f"recording stopped by {origin}", client=origin)
        time.sleep(1.5 * self.tap.poll_s)  # let the tap write the event
        self.tap.remove_sink(sink)
        with self.lock:
            self.sink = None
        try:
            sink.close()
        except Exception as e:
            self.record_error = str(e)
            print(f"tactile-console: error: {e}", file=sys.stderr, flush=True)
        self.last_record = {"path": str(sink.path), "bytes": sink.size_bytes, "duration_s": sink.duration_s,
                            "messages": sink.messages}
        print(f"tactile-console: recorded {sink.duration_s:.1f} s to {sink.path}", flush=True)

    def _sink_failed(self, sink, msg: str) -> None:
        """A sink failed in the tap's thread (full disk...): say so everywhere; control goes on."""
        print(f"tactile-console: error: {msg}; control goes on", file=sys.stderr, flush=True)
        if sink is not None and sink is self.sink:
            with self.lock:
                self.sink = None
                self.record_error = msg
            self.last_record = {"path": str(sink.path), "bytes": sink.size_bytes, "duration_s": sink.duration_s,
                                "messages": sink.messages}
        with self.lock:
            clients = list(self.clients.values())
        for c in clients:
            c.notify("Recording stopped", msg)

    def record_status(self) -> dict:
        sink = self.sink
        base = {"dir": str(self.record_dir), "error": self.record_error}
        if sink is not None:
            return dict(base, active=True, path=str(sink.path), bytes=sink.size_bytes, duration_s=sink.duration_s,
                        messages=sink.messages)
        return dict(base, active=False, **self.last_record)

    # -- parameter files (console.runtime.params_file) ----------------------------------------------------
    def apply_params(self, p: dict, ui: "ClientUI | None" = None) -> tuple[bool, str]:
        """Send a validated parameter file's tables to the control process (``op: params``),
        setpoints with P first; ``ui`` None = the command line (``--params``)."""
        if self.replay is not None:
            return False, "replaying a recording: load the parameters into a live console"
        if ui is not None and not ui.has_control():
            return False, "view only: loading parameters needs the control lock"
        if "task" in p:
            self.task_params = p["task"]
        src = str(p.get("source", ""))[-80:]
        groups = [("setpoints", "projection"), ("gains",), ("impedance",)]
        cmds = []
        for g in groups:
            cmd = {k: p[k] for k in g if k in p}
            if cmd:
                cmds.append(dict(cmd, op="params", source=src))
        if not cmds:
            return False, "the file has no setpoints, projection, gains or impedance table"
        for cmd in cmds:
            ok = self.submit(ui, cmd) if ui is not None else self._submit_internal(cmd, "command line")
            if not ok:
                return False, "the command queue refused the parameters"
        return True, f"{len(cmds)} table group(s) sent"

    def _submit_internal(self, cmd: dict, origin: str) -> bool:
        with self.send_lock:
            cid = self.next_id
            self.next_id += 1
            msg = dict(cmd, id=cid, client=origin)
            self.pending_cmd[cid] = msg
            try:
                return self.ch.commands.put(msg)
            except ValueError as e:
                print(f"tactile-console: error: {e}", file=sys.stderr)
                return False

    # -- clients and the control lock ------------------------------------------------------
    def _on_connect(self, client) -> None:
        ui = ClientUI(self, client)
        with self.lock:
            self.clients[client.client_id] = ui
            if self.lock_owner is None:
                self.lock_owner = client.client_id
        self.tap.event("client", f"browser #{client.client_id} connected"
                       + (" (holds the control lock)" if self.lock_owner == client.client_id else ""),
                       client=client.client_id)
        if self.rec is not None:
            ui.update(self.rec, time.monotonic(), True)

    def _on_disconnect(self, client) -> None:
        self.tap.event("client", f"browser #{client.client_id} disconnected", client=client.client_id)
        with self.lock:
            self.clients.pop(client.client_id, None)
            if self.lock_owner == client.client_id:
                self.lock_owner = None  # nobody operates until someone takes control

    def take_control(self, ui: ClientUI) -> None:
        with self.lock:
            prev = self.lock_owner
            self.lock_owner = ui.client_id
            others = [c for cid, c in self.clients.items() if cid == prev and cid != ui.client_id]
        self.tap.event("client", f"browser #{ui.client_id} took the control lock", client=ui.client_id)
        for c in others:
            c.notify("Control taken", f"browser #{ui.client_id} took the control lock; you are view-only now",
                     color="yellow")

    def submit(self, ui: ClientUI, cmd: dict[str, Any], *, safety: bool = False) -> bool:
        if not safety and not ui.has_control():
            ui.notify("View only", "This browser is view-only: another browser holds the control lock. "
                      "Press 'Take control' to operate.", color="yellow")
            return False
        with self.send_lock:
            cid = self.next_id
            self.next_id += 1
            self.pending[cid] = ui.client_id
            msg = dict(cmd, id=cid, client=ui.client_id)
            self.pending_cmd[cid] = msg
            try:
                ok = self.ch.commands.put(msg)
            except ValueError as e:
                ok = False
                ui.notify("Refused", str(e))
        if not ok:
            ui.notify("Busy", "the command queue is full; try again")
        return ok

    # -- threads -------------------------------------------------------------------------
    def _pipe(self) -> None:
        while not self.stop.is_set() and self.conn is not None:
            try:
                if self.conn.poll(0.2):
                    msg = self.conn.recv()
                    if "scene" in msg:
                        self.scene = msg["scene"]
                        self.scene3d.set_scene(msg["scene"], msg.get("version", 0))
                    elif "estimates" in msg:
                        self.estimates.add(msg["estimates"], msg.get("version", 0))
                        self.active_touch.add(msg["estimates"], msg.get("version", 0))
            except (EOFError, OSError):
                return
            except Exception:  # a bad message must not end the pipe reader
                traceback.print_exc()

    def _replies(self) -> None:
        while not self.stop.is_set():
            got = self.ch.replies.drain(64)
            for r in got:
                with self.lock:
                    cid = self.pending.pop(int(r.get("id") or 0), None)
                    ui = self.clients.get(cid) if cid is not None else None
                    cmd = self.pending_cmd.pop(int(r.get("id") or 0), None)
                self._log_command(r, cmd)
                if ui is not None:
                    try:
                        ui.show_reply(r)
                    except Exception:
                        traceback.print_exc()
            self.stop.wait(0.005)

    def _log_command(self, reply: dict, cmd: dict | None) -> None:
        """Every operator command into the event log: what, from which browser, the outcome."""
        op = reply.get("op") or (cmd or {}).get("op")
        if op in ("ping", "quit"):
            return
        client = reply.get("client", (cmd or {}).get("client"))
        who = f"browser #{client}" if isinstance(client, int) else str(client or "?")
        args = {k: v for k, v in (cmd or {}).items() if k not in ("op", "id", "client")}
        ok = bool(reply.get("ok"))
        name = "EMERGENCY STOP" if op == "estop" else str(op)
        self.tap.event("command", f"{name} by {who}: {'' if ok else 'refused: '}{reply.get('msg', '')}",
                       op=str(op), args=args, client=client, ok=ok)
        if not ok and client == "command line":
            print(f"tactile-console: error: --params refused: {reply.get('msg')}", file=sys.stderr, flush=True)

    def _publisher(self) -> None:
        period = 1.0 / PUBLISH_HZ
        next_t = time.monotonic()
        last_frames = -1
        while not self.stop.is_set():
            try:
                rec = self.ch.state.read()
            except TimeoutError:
                rec = None
            if rec is not None:
                self.rec = rec
                if int(rec["frames"]) != last_frames:
                    last_frames = int(rec["frames"])
                    self.heatmap.render_record(rec)  # on the record's layout (panels/heatmap.py)
                plots = self.cycles % PLOT_EVERY == 0
                with self.lock:
                    clients = list(self.clients.values())
                if plots:
                    self._task_bands(rec, clients)
                    wanted = {w for w in (c.plots.wanted() for c in clients) if w is not None}
                    images = {c.plots.wanted() for c in clients if c.plots.wants_image()}
                    try:
                        self.plot_data.refresh(wanted, images)
                        t, s, d = self.ch.features.latest(int(110 * (self.steps.eval_s + 1)))
                        self.steps.feed(t, s, d)
                    except Exception:
                        traceback.print_exc()
                now = time.monotonic()
                texts = self.cycles % TEXT_EVERY == 0
                for c in clients:
                    c.update(rec, now, plots, texts)
                if self.cycles % SCENE_EVERY == SCENE_EVERY // 2 and clients:
                    try:
                        self._update_estimates_3d()
                    except Exception:
                        traceback.print_exc()
                if self.cycles % SCENE_EVERY == 0:
                    try:
                        self.estimates.refresh(now)
                    except Exception:
                        traceback.print_exc()
                self.cycles += 1
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -0.5:
                next_t = time.monotonic()
            self.stop.wait(max(delay, 0.001))

    def _scener(self) -> None:
        """Each browser's 3D scene at its own pace (``panels.pacing``), apart from the 40 Hz
        publisher so that a late publisher cycle does not cost the 3D its rate: wakes at
        ``SCENE_POLL_HZ`` and sends every browser whose update is due the newest state."""
        period = 1.0 / SCENE_POLL_HZ
        while not self.stop.is_set():
            t0 = time.monotonic()
            with self.lock:
                clients = list(self.clients.values())
            if clients:
                try:
                    rec = self.ch.state.read()
                except TimeoutError:
                    rec = None
                if rec is not None:
                    self.scene3d.track(rec)
                    for c in clients:
                        if c.update_scene(rec, time.monotonic()):
                            self.scene_updates += 1
            self.stop.wait(max(period - (time.monotonic() - t0), 0.002))

    def _task_bands(self, rec, clients) -> None:
        """The settle bands of the task running (its preset's ``bands``), for the charts and
        the step responses; the step responses start over with a new task."""
        from console.tasks.presets import load_preset
        from console.runtime.shm import text

        task = text(rec["task"])
        if task == self._bands_task:
            return
        self._bands_task = task
        try:
            bands = load_preset(task).bands
        except ValueError:
            bands = {}
        self.steps.reset(bands)
        self.bands = dict(self.steps.bands)
        for c in clients:
            c.plots.bands = dict(self.bands)

    def _update_estimates_3d(self) -> None:
        """The contact point cloud (at most 2 Hz, when new frames came) and the reconstructed
        ellipse section; every browser draws them with its own next scene update."""
        est = self.estimates
        now = time.monotonic()
        if est.version != self._cloud_version and now - self._cloud_at >= 0.5:  # at most 2 Hz
            self._cloud_version, self._cloud_at = est.version, now
            self.scene3d.set_cloud(est.cloud())
        self.active_touch_3d.update()
        ell = est.ellipse
        if ell is not self._ellipse_shown:
            self._ellipse_shown = ell
            self.scene3d.set_ellipse(ell)

    def close(self) -> None:
        if self.sink is not None:
            self.stop_recording("console stopping")
        self.stop.set()
        for t in self.threads:
            t.join(1.0)
        for err in self.tap.close():
            print(f"tactile-console: error: {err}", file=sys.stderr)
        if self.replay is not None:
            self.replay.close()


def _dump_timing(ch: Channels) -> None:
    """TACTILE_TIMING_OUT=path: write the newest TACTILE_TIMING_TICKS (default 60000) ticks'
    lateness / compute statistics as JSON at exit (used by bench/console_bench.py)."""
    path = os.environ.get("TACTILE_TIMING_OUT")
    if not path:
        return
    import json

    n = int(os.environ.get("TACTILE_TIMING_TICKS", "60000"))
    late, comp, total = ch.state.timing(n)
    out = {"ticks_total": total, "ticks": int(late.size)}
    if late.size:
        out.update(late_p99_ms=float(np.percentile(late, 99) * 1e3), late_p999_ms=float(np.percentile(late, 99.9) * 1e3),
                   late_max_ms=float(late.max() * 1e3), over_1ms_share=float((late > 1e-3).mean()),
                   over_1ms=int((late > 1e-3).sum()), compute_mean_us=float(comp.mean() * 1e6),
                   compute_p99_us=float(np.percentile(comp, 99) * 1e6))
    try:
        with open(path, "w") as f:
            json.dump(out, f, indent=2)
    except OSError as e:
        print(f"tactile-console: cannot write timing to {path}: {e}", file=sys.stderr)


def _start_control(ch: Channels, task, backend_factory: BackendFactory, seed: int | None):
    """Spawn the control process and wait for its scene; (proc, pipe, scene, stop_heartbeat) or None."""
    ctx = mp.get_context("spawn")
    parent_conn, child_conn = ctx.Pipe()
    proc = ctx.Process(target=control_process.main, name="tactile-control",
                       args=(ch.names, task, backend_factory, seed, os.getpid(), child_conn), daemon=True)
    beating = threading.Event()

    def _heartbeat() -> None:  # from before the child starts until the console closes
        while not beating.is_set():
            ch.state.beat()
            beating.wait(1.0 / HEARTBEAT_HZ)

    hb = threading.Thread(target=_heartbeat, name="heartbeat", daemon=True)
    hb.start()
    proc.start()
    scene: list[dict] = []
    deadline = time.monotonic() + 120.0
    ready = False
    try:
        while time.monotonic() < deadline and proc.is_alive():
            if parent_conn.poll(0.2):
                msg = parent_conn.recv()
                if "error" in msg:
                    print(f"tactile-console: error: control process failed: {msg['error']}", file=sys.stderr)
                    break
                if "scene" in msg:
                    scene = msg["scene"]
                if msg.get("ready"):
                    ready = True
                    break
            ch.state.beat()
    except (EOFError, OSError):
        pass
    if not ready:
        beating.set()
        proc.terminate()
        proc.join(2)
        print("tactile-console: error: the control process did not start", file=sys.stderr)
        return None
    return proc, parent_conn, scene, beating


def serve(host: str, port: int, task: str, backend_factory: BackendFactory | None, backend_name: str,
          seed: int | None = 0, *, record_dir: str | os.PathLike | None = None, record: bool = False,
          foxglove_port: int | None = None, foxglove_host: str = "127.0.0.1", params: dict | None = None,
          replay: str | os.PathLike | None = None, task_values: dict | None = None) -> int:
    """Run the console until Ctrl-C / SIGTERM; returns the exit code.

    ``backend_factory(scene, seed)`` builds the plant in the control process (picklable: the
    command line passes a ``functools.partial`` of its own module-level factory).
    ``record``: start recording to ``record_dir`` at once (the Record button toggles it);
    ``foxglove_port``: stream live to the Foxglove app (``console.recording.sinks.FoxgloveBridge``);
    ``params``: a parameter file (``console.runtime.params_file``) applied once the loop runs;
    ``replay``: show this recording instead of a live loop (no control process, no physics)."""
    from console.tasks.presets import load_preset

    rec = None
    if replay is not None:
        from console.recording.playback import RecordingError, load_recording

        try:
            rec = load_recording(replay)
        except RecordingError as e:
            print(f"tactile-console: error: {e}", file=sys.stderr)
            return 1
        task = str(rec.session.get("task") or task)
        backend_name = f"replay of {Path(replay).name}"
    else:
        try:
            preset = load_preset(task, task_values)
        except ValueError as e:
            print(f"tactile-console: error: {e}", file=sys.stderr)
            return 2
    if not _is_loopback(host):
        print(f"tactile-console: WARNING: binding {host}: anyone who can reach this address and port "
              "can move the arm.", file=sys.stderr, flush=True)
    try:
        port = pick_port(host, port)
    except OSError as e:
        print(f"tactile-console: error: {e}", file=sys.stderr)
        return 1

    ch = Channels()
    proc = parent_conn = beating = player = bridge = None
    if rec is not None:
        from console.recording.replay import Replay

        scene = rec.scene()
        player = Replay(rec, ch).start()
    else:
        started = _start_control(ch, preset, backend_factory, seed)
        if started is None:
            ch.close()
            return 1
        proc, parent_conn, scene, beating = started
    if foxglove_port is not None:
        from console.recording.sinks import FoxgloveBridge, RecordError

        if not _is_loopback(foxglove_host):
            print(f"tactile-console: WARNING: the Foxglove bridge binds {foxglove_host}: anyone who can reach it "
                  "sees the live data.", file=sys.stderr, flush=True)
        try:
            bridge = FoxgloveBridge(foxglove_host, foxglove_port)
        except RecordError as e:
            print(f"tactile-console: error: {e}", file=sys.stderr)
            bridge = None
            _stop_control(ch, proc, beating, player)
            ch.close()
            return 1

    import viser

    stop = threading.Event()

    def _term(signum, frame):  # noqa: ARG001
        stop.set()

    prev = signal.signal(signal.SIGTERM, _term)
    server = None
    console = None
    try:
        server = viser.ViserServer(host=host, port=port, label="Tactile servoing console", verbose=False)
        server.gui.configure_theme(control_width="large", show_share_button=False, show_logo=False)
        console = Console(server, ch, proc, parent_conn, scene, task=task, record_dir=record_dir, bridge=bridge,
                          replay=player, session={"backend": backend_name, "seed": "" if seed is None else str(seed)})
        shown = "localhost" if host in ("127.0.0.1", "localhost") else host
        what = f"replay of {replay}" if rec is not None else f"task {task} on backend {backend_name}"
        print(f"tactile-console: {what}; open http://{shown}:{server.get_port()}", flush=True)
        if bridge is not None:
            print(f"tactile-console: Foxglove bridge on {bridge.url} (Foxglove app: open connection, "
                  "Foxglove WebSocket)", flush=True)
        if record and rec is None:
            console.start_recording(origin="--record")
        if params and rec is None:
            ok, msg = console.apply_params(params)
            print(f"tactile-console: parameters from {params.get('source', '--params')}: {msg}",
                  file=sys.stdout if ok else sys.stderr, flush=True)
        while not stop.is_set():
            if proc is not None and not proc.is_alive():
                print("tactile-console: error: the control process stopped", file=sys.stderr)
                return 1
            stop.wait(0.2)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, prev)
        if console is not None and console.sink is not None:
            console.stop_recording("console stopping")
        _stop_control(ch, proc, beating, player)
        if console is not None:
            console.close()
        elif bridge is not None:
            bridge.close()
        if server is not None:
            server.stop()
        if proc is not None:
            _dump_timing(ch)
        ch.close()
        print("tactile-console: stopped", flush=True)


def _stop_control(ch: Channels, proc, beating, player) -> None:
    if player is not None:
        player.close()
    if proc is None:
        return
    try:
        ch.commands.put({"id": 0, "op": "quit"})
    except Exception:
        pass
    proc.join(3.0)
    beating.set()
    if proc.is_alive():
        proc.terminate()
        proc.join(2.0)
