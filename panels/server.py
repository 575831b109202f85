"""The browser console: a viser server over the control process (README: architecture).

    serve(host, port, task, backend_factory, backend_name, seed, *, record_dir, record,
          foxglove_port, foxglove_host, params, replay) -> exit code

``serve`` composes the parts, each in its own module:

- ``panels.control_lifecycle``: starts the control process ('spawn') with its shared-memory
  channels (``console.runtime.shm``), waits for the scene description it sends over a pipe, and
  keeps the heartbeat the control process watches; stops it at the end;
- ``panels.ports``: warns when the address is not loopback, takes the next free port;
- ``panels.hub.Console``: the viser server's browsers and one control lock (the first browser,
  or whoever presses "Take control", operates; the others are view-only and told so;
  EMERGENCY STOP works from every browser); a reply thread delivers accepted / refused
  messages to the browser that sent the command; a recorder tap thread
  (``console.recording.tap.Tap``) reads every state record from the shared record ring and
  feeds the MCAP file while recording (Record button, ``--record DIR``,
  ``panels.record_control``) and the Foxglove bridge (``--foxglove``), with every operator
  command in the event log;
- ``panels.publish``: a publisher thread (``PUBLISH_HZ``) reads the state record, renders the
  heatmap once per tactile frame, updates each browser's panels and each browser's 3D scene
  at that browser's own pace (``panels.pacing``), and measures every setpoint step
  (``console.tasks.step_watch``);
- ``panels.page.ClientUI``: the panels of one browser;
- with ``--replay run.mcap`` there is no control process: ``console.recording.replay.Replay``
  writes the recorded state into the same shared memory, and the Replay panel drives it.

Nothing here can stall the control loop: commands go into a shared-memory ring that the
control process drains at 100 Hz without waiting; the console only reads the state.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

import viser

from console.recording.playback import RecordingError, load_recording
from console.recording.sinks import FoxgloveBridge, RecordError
from console.recording.replay import Replay
from console.runtime.backend import BackendFactory
from console.runtime.shm import Channels
from console.tasks.presets import load_preset
from panels.control_lifecycle import HEARTBEAT_HZ, Started, dump_timing, start_control, stop_control
from panels.hub import Console
from panels.page import ClientUI
from panels.ports import is_loopback, pick_port
from panels.publish import PLOT_EVERY, PUBLISH_HZ, SCENE_EVERY, SCENE_POLL_HZ, TEXT_EVERY

__all__ = ["serve", "Console", "ClientUI", "Started", "start_control", "stop_control", "dump_timing", "pick_port",
           "is_loopback", "PUBLISH_HZ", "PLOT_EVERY", "SCENE_EVERY", "TEXT_EVERY", "SCENE_POLL_HZ", "HEARTBEAT_HZ"]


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
    rec = None
    if replay is not None:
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
    if not is_loopback(host):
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
        scene = rec.scene()
        player = Replay(rec, ch).start()
    else:
        started = start_control(ch, preset, backend_factory, seed)
        if started is None:
            ch.close()
            return 1
        proc, parent_conn, scene, beating = started
    if foxglove_port is not None:
        if not is_loopback(foxglove_host):
            print(f"tactile-console: WARNING: the Foxglove bridge binds {foxglove_host}: anyone who can reach it "
                  "sees the live data.", file=sys.stderr, flush=True)
        try:
            bridge = FoxgloveBridge(foxglove_host, foxglove_port)
        except RecordError as e:
            print(f"tactile-console: error: {e}", file=sys.stderr)
            bridge = None
            stop_control(ch, proc, beating, player)
            ch.close()
            return 1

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
        stop_control(ch, proc, beating, player)
        if console is not None:
            console.close()
        elif bridge is not None:
            bridge.close()
        if server is not None:
            server.stop()
        if proc is not None:
            dump_timing(ch)
        ch.close()
        print("tactile-console: stopped", flush=True)
