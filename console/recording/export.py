"""Export a recording (or the console's visible plot window) as CSV (docs/recording.md).

    tactile-console export run.mcap --csv out.csv [--from S] [--to S] [--signals CoP_x,f,q1 ...]

Columns: ``time_s`` (seconds from the start of the recording), ``t`` (backend time of the row,
s), then the chosen signals (``console.recording.playback.SIGNALS``; default the six s_hat features, their
setpoints, the force and the contact flag). Rows are the messages of the busiest channel among
the chosen signals (per tactile frame for features, 250 Hz for joints and torques) between
``--from`` and ``--to``; a signal of another channel shows its newest value at or before the row
(empty before its first message). Numbers are written with Python's shortest round-trip
representation, so a value reads back exactly as recorded.
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from console.model.jacobian import SHAT_NAMES
from console.recording.playback import DEFAULT_SIGNALS, SIGNALS, Recording, load_recording, signal


def check_signals(names: Iterable[str]) -> list[str]:
    """The names, or ValueError listing the valid ones."""
    names = [n.strip() for n in names if n.strip()]
    bad = [n for n in names if signal(n) is None]
    if bad:
        raise ValueError(f"unknown signal(s) {', '.join(bad)}; valid: {signal_list()}")
    return names


def signal_list() -> str:
    """The valid signal names, the 84 tactile cells folded into one pattern."""
    names = [n for n in SIGNALS if not n.startswith("cell_")]
    return ", ".join(names) + (", cell_R_C (the recorded layout's cells: R 0-5, C 0-13 on the WTS-0614, "
                               "R 0-3, C 0-3 on the Tekscan 4 x 4, R 0, C 0-18 on the BioTac)")


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return "" if math.isnan(f) else repr(f)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return str(v)


def rows(rec: Recording, signals: Sequence[str], t_from: float | None = None, t_to: float | None = None):
    """(header, list of rows) of the export."""
    signals = check_signals(signals)
    topics = [signal(s)[0] for s in signals]
    base = max(dict.fromkeys(topics), key=lambda tp: len(rec.get(tp)))
    bt = rec.times(base)
    lo = 0 if t_from is None else int(np.searchsorted(bt, t_from, side="left"))
    hi = len(bt) if t_to is None else int(np.searchsorted(bt, t_to, side="right"))
    sel = np.arange(lo, max(lo, hi))
    row_t = bt[sel]
    bmsgs = rec.get(base).msgs
    cols = [row_t.tolist(), [bmsgs[i].get("t") for i in sel]]
    cache: dict[str, np.ndarray] = {}
    for s in signals:
        topic, fn = signal(s)
        vals = cache.get(s)
        if vals is None:
            vals = cache[s] = fn(rec)
        if topic == base:
            cols.append([vals[i] for i in sel])
        else:
            idx = np.searchsorted(rec.times(topic), row_t, side="right") - 1
            cols.append([vals[i] if i >= 0 else None for i in idx])
    header = ["time_s", "t"] + list(signals)
    return header, list(zip(*cols)) if len(sel) else []


def export_csv(path: str | Path, out: str | Path, signals: Sequence[str] | None = None,
               t_from: float | None = None, t_to: float | None = None) -> int:
    """Write the CSV; returns the number of rows. Raises ValueError (bad signal, bad range) and
    ``console.recording.playback.RecordingError`` (unreadable file)."""
    if t_from is not None and t_to is not None and t_to < t_from:
        raise ValueError(f"--to {t_to:g} is before --from {t_from:g}")
    sig = check_signals(signals) if signals else list(DEFAULT_SIGNALS)
    rec = load_recording(path)
    header, data = rows(rec, sig, t_from, t_to)
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in data:
            w.writerow([_cell(v) for v in r])
    return len(data)


def window_csv(t: np.ndarray, s_hat: np.ndarray, s_des: np.ndarray) -> bytes:
    """The console's visible plot window (feature ring samples) as CSV bytes: t, the six
    features and their setpoints (empty = unused)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["t"] + list(SHAT_NAMES) + [f"{n}_des" for n in SHAT_NAMES])
    for i in range(len(t)):
        w.writerow([_cell(float(t[i]))] + [_cell(float(v)) for v in s_hat[i]] + [_cell(float(v)) for v in s_des[i]])
    return buf.getvalue().encode()
