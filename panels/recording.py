"""Recording and parameter files (docs/recording.md).

- Record: buttons that start / stop recording the session to MCAP (``console.recording.sinks``) in
  the console's recording directory (``serve --record DIR``; default ``./recordings``), and
  a status line: file, size, duration, messages, or the error that stopped it (full disk,
  unwritable directory). Recording runs in the console process from the shared-memory
  record ring and never touches the control loop. Needs the control lock to start or stop.
- Parameters: "Save parameters" downloads the live setpoints, P and switches, gains and
  impedance as TOML (``console.runtime.params_file``); "Load parameters" uploads one, which is
  validated first (a bad file is refused with the line and the field at fault) and then
  applied table by table through the control process.
"""
from __future__ import annotations

import time

from console.runtime.params_file import ParamsFileError, dump_params, params_from_record, parse_params
from panels.common import Text


def _size(n: int) -> str:
    return f"{n / 1e6:.2f} MB" if n >= 1e6 else f"{n / 1e3:.0f} kB"


class RecordingPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        con = ctx.console
        self.start = gui.add_button("Start recording", color="red", icon=None, disabled=not con.can_record,
                                    hint=f"record this session to MCAP in {con.record_dir}")
        self.start.on_click(lambda e: self._toggle(True))
        self.stop = gui.add_button("Stop recording", icon=None, visible=False)
        self.stop.on_click(lambda e: self._toggle(False))
        self.info = Text(gui.add_markdown(""))
        self._active = None
        self._last = 0.0

    def _toggle(self, on: bool) -> None:
        con = self.ctx.console
        if not self.ctx.has_control():
            self.ctx.notify("View only", "Recording needs the control lock: press 'Take control'.", color="yellow")
            return
        if not on:
            con.stop_recording(origin=f"browser #{self.ctx.client_id}")
        elif not con.recording_active():
            err = con.start_recording(origin=f"browser #{self.ctx.client_id}")
            if err:
                self.ctx.notify("Recording failed", err)
        self.update(None, time.monotonic(), force=True)

    def update(self, rec, now: float, force: bool = False) -> None:
        if not force and now - self._last < 0.5:
            return
        self._last = now
        st = self.ctx.console.record_status()
        active = st.get("active", False)
        if active != self._active:
            self._active = active
            self.start.visible = not active
            self.stop.visible = active
        if not self.ctx.console.can_record:
            t = "Recording is off while replaying a recording."
        elif active:
            t = (f"**Recording** to `{st['path']}`  \n{_size(st['bytes'])}, {st['duration_s']:.1f} s, "
                 f"{st['messages']} messages")
        elif st.get("error"):
            t = f"**Recording stopped: {st['error']}**"
        elif st.get("path"):
            t = f"Recorded `{st['path']}`: {_size(st['bytes'])}, {st['duration_s']:.1f} s"
        else:
            t = f"Not recording (directory `{st['dir']}`)."
        self.info.show(t)


class ParamsPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.save = gui.add_button("Save parameters (TOML)", icon=None,
                                   hint="download the live setpoints, P, switches, gains and impedance")
        self.save.on_click(lambda e: self._save())
        self.load = gui.add_upload_button("Load parameters (TOML)", icon=None, mime_type="*/*",
                                          hint="a file saved here or written by hand (docs/recording.md)")
        self.load.on_upload(lambda e: self._load())
        self.message = gui.add_markdown("")

    def _save(self) -> None:
        con = self.ctx.console
        rec = con.rec
        if rec is None:
            self.ctx.notify("Nothing to save", "no state from the control loop yet", color="yellow")
            return
        p = params_from_record(rec)
        if con.task_params:
            p["task"] = con.task_params
        text = dump_params(p, header=f"tactile-console parameters, task {con.task_name()}")
        name = f"{con.task_name()}-params.toml"
        try:
            self.ctx.client.send_file_download(name, text.encode(), save_immediately=True)
        except Exception as e:
            self.ctx.notify("Download failed", str(e))
            return
        self.message.content = f"Saved `{name}`."

    def _load(self) -> None:
        up = self.load.value
        name = getattr(up, "name", "params.toml") or "params.toml"
        try:
            text = up.content.decode("utf-8")
        except (AttributeError, UnicodeDecodeError):
            self._refuse(f"{name} is not a text file")
            return
        try:
            p = parse_params(text, name)
        except ParamsFileError as e:
            self._refuse(str(e))
            return
        p["source"] = name
        ok, msg = self.ctx.console.apply_params(p, self.ctx)
        if ok:
            self.message.content = f"Loading `{name}`: {msg}"
        else:
            self._refuse(msg)

    def _refuse(self, msg: str) -> None:
        self.message.content = f"**Refused:** {msg}"
        self.ctx.notify("Parameter file refused", msg)

    def show_reply(self, reply: dict) -> None:
        if reply.get("op") == "params":
            self.message.content = ("OK: " if reply.get("ok") else "**Refused:** ") + str(reply.get("msg"))

    def update(self, rec, now: float) -> None:
        """Nothing live to show."""
