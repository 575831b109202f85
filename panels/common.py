"""What every panel shares: the per-browser context and widgets bound to the live state.

A panel is built once per browser (``client.gui``), reads the state record the console's
publisher passes to ``update(rec, now)``, and sends operator commands through
``ctx.send(cmd)`` (the console checks the control lock). It never touches a backend.

``Bound`` ties one input widget to one value of the live state:
- an operator edit (an event with a client) marks the widget as being edited; the value is
  sent once the widget has been quiet for ``settle_s`` (a slider released, a number
  confirmed), so a drag sends one command, not fifty;
- while being edited, and for ``hold_s`` after the command left, the widget is never
  overwritten from the state (it does not jump under the operator's hand);
- otherwise ``sync(value)`` shows the live value (other browsers' changes, refusals that
  revert an edit, presets).
Programmatic updates (``handle.value = ...`` runs ``on_update`` with ``client=None``) are ignored.
"""
from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
import warnings
from typing import Any, Callable, Protocol

from viser._messages import GuiImageProps

_DEBUG = bool(os.environ.get("TACTILE_CONSOLE_DEBUG"))


class PanelContext(Protocol):
    client: Any
    gui: Any
    client_id: int

    def send(self, cmd: dict[str, Any], *, safety: bool = False) -> bool: ...

    def has_control(self) -> bool: ...

    def notify(self, title: str, body: str, color: str = "red") -> None: ...


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            fa, fb = float(a), float(b)
        except (TypeError, ValueError):
            return a == b
        if math.isnan(fa) and math.isnan(fb):
            return True
        return abs(fa - fb) <= 1e-9 * max(1.0, abs(fa), abs(fb))
    return a == b


class Text:
    """A markdown or HTML widget whose content goes to the browsers only when it changed: every
    assignment to ``content`` is a message to each of them, and panels refresh many times a second."""

    def __init__(self, handle: Any):
        self.handle = handle
        self.text: str | None = None

    def show(self, text: str) -> None:
        if text != self.text:
            self.text = text
            self.handle.content = text


class Bound:
    def __init__(self, handle: Any, apply: Callable[[Any], None], *, settle_s: float = 0.35,
                 hold_s: float = 0.8):
        self.handle = handle
        self.apply = apply
        self.settle_s = settle_s
        self.hold_s = hold_s
        self.last_edit = 0.0
        self._timer: threading.Timer | None = None
        self._lock = threading.Lock()
        self._shown = handle.value
        handle.on_update(self._on_update)

    def _on_update(self, event: Any) -> None:
        if getattr(event, "client", None) is None:
            return  # our own sync
        if _DEBUG:
            print(f"[bound] edit {getattr(self.handle, 'label', '?')} = {self.handle.value!r}", flush=True)
        with self._lock:
            self.last_edit = time.monotonic()
            if self._timer is not None:
                self._timer.cancel()
            if self.settle_s <= 0:
                self._timer = None
                fire = True
            else:
                self._timer = threading.Timer(self.settle_s, self._fire)
                self._timer.daemon = True
                self._timer.start()
                fire = False
        if fire:
            self._fire()

    def _fire(self) -> None:
        with self._lock:
            self._timer = None
            self.last_edit = time.monotonic()
        value = self.handle.value
        if _DEBUG:
            print(f"[bound] apply {getattr(self.handle, 'label', '?')} = {value!r}", flush=True)
        self._shown = value
        self.apply(value)

    @property
    def editing(self) -> bool:
        return self._timer is not None or time.monotonic() - self.last_edit < self.hold_s

    def sync(self, value: Any) -> None:
        if self.editing:
            return
        if not _same(value, self._shown) or not _same(value, self.handle.value):
            self._shown = value
            self.handle.value = value


def _image_props_are_known() -> bool:
    """Whether viser's image element still carries its encoded bytes in the props
    ``_data``/``_format`` (viser 1.x); checked once, loudly, instead of failing silently."""
    names = {f.name for f in dataclasses.fields(GuiImageProps)}
    return {"_data", "_format"} <= names


_ENCODED_OK: bool | None = None


def set_jpeg(handle, jpeg: bytes, image) -> None:
    """Show already encoded JPEG bytes in a viser image element.

    Encoding once and sending the same bytes to every browser saves a JPEG encode per browser
    per frame (viser's ``image`` setter re-encodes). This writes the element's props directly;
    if a viser release renames them, ``image`` (the public setter) takes over, with a warning.
    """
    global _ENCODED_OK
    if _ENCODED_OK is None:
        _ENCODED_OK = _image_props_are_known()
        if not _ENCODED_OK:
            warnings.warn("viser's image props changed: falling back to re-encoding images per browser")
    if _ENCODED_OK:
        handle._format = "jpeg"
        handle._data = jpeg
    else:
        handle.image = image.copy()
