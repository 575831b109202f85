"""Where the messages go: an MCAP file (``McapSink``) or the Foxglove app live (``FoxgloveBridge``),
both through foxglove-sdk, on the channels and schemas of ``console.recording.schema``
(docs/recording.md).

- ``McapSink`` writes an MCAP file with foxglove-sdk's writer (Rust: about 2 us a message against
  30-90 us for the pure-Python ``mcap`` writer): chunked, zstd, and the open chunk is closed and
  handed to the kernel every ``FLUSH_S`` (of wall time and of recorded time), so a killed process
  loses at most the last second; the file needs no summary to be read
  (``console.recording.playback`` reads it with the ``mcap`` package's streaming reader). It
  writes through a ``WatchedFile`` so that a write that fails (full disk, unwritable path)
  raises ``RecordError`` with the path and the reason.
- ``FoxgloveBridge`` streams the same messages live over the Foxglove WebSocket protocol.
- ``default_record_name`` names a new recording ``<task>-YYYYmmdd-HHMMSS.mcap``.

A sink has ``write(messages)``, ``maybe_flush(force)`` and ``close()``; ``console.recording.tap``
feeds it.
"""
from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import threading
import time
from pathlib import Path
from typing import Any, Iterable

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from console.recording.schema import FORMAT_VERSION, PROFILE, SCHEMAS, TOPICS, Message, jsonable

FLUSH_S = 0.5  # a chunk is closed at least this often (wall time and recorded time)


class RecordError(RuntimeError):
    """A recording could not be written (the message names the file and the reason)."""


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
    """foxglove-sdk, its own log quiet (set once): the sinks report their errors themselves."""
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


class WatchedFile:
    """The file foxglove-sdk's MCAP writer writes through: ``error`` keeps the first OSError of a
    failed write, flush, seek or tell so the sink can say why (the writer itself only says that a
    write failed)."""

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
            self._f = WatchedFile(self.path)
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
                meta[str(k)] = v if isinstance(v, str) else json.dumps(jsonable(v))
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

