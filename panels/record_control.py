"""Recording the session from the console: start / stop an MCAP file on the recorder tap.

``Recording`` (mixed into ``panels.hub.Console``) starts an ``McapSink``
(``console.recording.sinks``) in ``record_dir`` or at a given path and adds it to the tap that
reads every state record from the shared record ring; stopping logs the event, detaches the
sink and closes the file. A sink that fails in the tap's thread (a full disk...) is reported in
the terminal and to every browser, and control goes on. ``record_status`` is what the
Recording panel (``panels/recording.py``) shows. Recording is off while a recording is
replayed.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from console.recording.sinks import McapSink, RecordError, default_record_name
from console.runtime.shm import text


class Recording:
    """Recording control of the console. Uses the console's ``tap``, ``lock``, ``clients``,
    ``rec``, ``task``, ``scene`` and ``session``."""

    def init_recording(self, record_dir: str | os.PathLike | None, can_record: bool) -> None:
        self.record_dir = Path(record_dir) if record_dir else Path("recordings")
        self.can_record = can_record
        self.sink = None  # the MCAP file being written
        self.last_record: dict = {}  # status of the last file, once stopped
        self.record_error: str | None = None

    def task_name(self) -> str:
        return (text(self.rec["task"]) if self.rec is not None else "") or self.task or "session"

    def recording_active(self) -> bool:
        return self.sink is not None

    def start_recording(self, origin: str = "console", path: str | os.PathLike | None = None) -> str | None:
        """Start recording to a new file in ``record_dir`` (or ``path``); returns an error or None."""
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

    def sink_failed(self, sink, msg: str) -> None:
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
