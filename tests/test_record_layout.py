"""Recordings keep the tactile layout (issue 10; console/runtime/snapshot.py, console/recording/convert.py,
console/recording/playback.py, console/recording/replay.py, console/recording/export.py; docs/recording.md).

- the state record carries the layout's name and shape; a frame of another layout goes flat
  into the slot and folds back exactly (``frame_of``, ``layout_of``); a record without a
  layout is the WTS-0614;
- synthetic records of a Tekscan 4 x 4, a BioTac 1 x 19 and a WTS-0614 written to MCAP read
  back in their own shapes, a recording whose layout changed gives each frame its own;
- a headless Tekscan run (``gaussian-barycenter --set layout=tekscan-4x4``) recorded to MCAP:
  the frames read back 4 x 4 and equal the live frames; the replay's state record shows them
  4 x 4; recomputing the features from the recorded frames gives the live features (a 4 x 4
  frame read as 6 x 14 cells would not); the CSV export writes its cells cell_0_0..cell_3_3 and
  refuses cell_5_13 naming the recording's 4 x 4 layout.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                PYTHONUNBUFFERED="1")


def _record(i: int, frame: np.ndarray, layout: str) -> np.ndarray:
    from console.runtime.shm import STATE_DTYPE
    from console.runtime.snapshot import put_frame

    r = np.zeros((), STATE_DTYPE)
    r["t"], r["epoch"], r["ticks"], r["frames"] = 0.004 * i, 1.7e9 + 0.004 * i, 4 * i, i + 1
    r["R_s"] = r["R_des"] = np.eye(3)
    put_frame(r, frame, layout)
    return r


def test_state_record_carries_the_layout():
    from console.runtime.shm import STATE_DTYPE
    from console.runtime.snapshot import frame_of, layout_of, put_frame

    r = np.zeros((), STATE_DTYPE)
    assert layout_of(r).name == "wts0614" and frame_of(r).shape == (6, 14)  # a record of before layouts
    tek = np.arange(16, dtype=float).reshape(4, 4) * 0.1
    put_frame(r, tek, "tekscan-4x4")
    assert layout_of(r).name == "tekscan-4x4" and layout_of(r).pitch_mm == 4.25
    np.testing.assert_array_equal(frame_of(r), tek.astype(np.float32))
    assert (r["pressure"].reshape(-1)[16:] == 0).all()
    bio = np.linspace(3300, 1000, 19).reshape(1, 19)
    put_frame(r, bio, "biotac")
    assert layout_of(r).name == "biotac" and not layout_of(r).is_grid
    np.testing.assert_array_equal(frame_of(r), bio.astype(np.float32))
    put_frame(r, np.ones((6, 14)), "wts0614")
    assert layout_of(r).name == "wts0614" and frame_of(r).shape == (6, 14)
    put_frame(r, np.ones((3, 5)), "my-pad")  # an unknown layout: a plain grid of its shape
    assert layout_of(r).shape == (3, 5) and layout_of(r).name == "my-pad"
    with pytest.raises(ValueError, match="layout 'big': 100 taxels do not fit the state record's 84 cells"):
        put_frame(r, np.ones((10, 10)), "big")


def _write(path: Path, records) -> None:
    from console.recording.convert import Converter
    from console.recording.sinks import McapSink

    conv, sink = Converter(), McapSink(path, session={"task": "test"})
    for r in records:
        sink.write([m for m in conv.record(r) if m[2] is not None])
    sink.close()


@pytest.mark.parametrize("layout, shape", [("tekscan-4x4", (4, 4)), ("biotac", (1, 19)), ("wts0614", (6, 14))])
def test_recording_reads_frames_back_in_their_layout(tmp_path, layout, shape):
    from console.recording.playback import load_recording
    from console.runtime.snapshot import frame_of, layout_of

    rng = np.random.default_rng(0)
    frames = [rng.uniform(0, 3, shape) for _ in range(20)]
    _write(tmp_path / "r.mcap", [_record(i, f, layout) for i, f in enumerate(frames)])
    rec = load_recording(tmp_path / "r.mcap")
    t, got = rec.pressure()
    assert got.shape == (20, *shape) and rec.layout.name == layout
    np.testing.assert_array_equal(got, np.array(frames, np.float32))
    assert rec.get("/tactile/frame").msgs[0]["layout"] == layout
    st = rec.state_at(t[-1])
    assert layout_of(st).name == layout
    np.testing.assert_array_equal(frame_of(st), frames[-1].astype(np.float32))


def test_recording_whose_layout_changed(tmp_path):
    """A task loaded in the console changed the sensor: each frame keeps its own shape."""
    from console.recording.playback import load_recording
    from console.recording.replay import recompute
    from console.model.features import FeatureParams
    from console.runtime.snapshot import frame_of, layout_of

    frames = [np.full((6, 14), 0.2)] * 5 + [np.full((4, 4), 0.5)] * 5
    names = ["wts0614"] * 5 + ["tekscan-4x4"] * 5
    _write(tmp_path / "r.mcap", [_record(i, f, n) for i, (f, n) in enumerate(zip(frames, names))])
    rec = load_recording(tmp_path / "r.mcap")
    t, got = rec.pressure()
    assert [g.shape for g in got] == [(6, 14)] * 5 + [(4, 4)] * 5
    assert [lay.name for lay in rec.frame_layouts()] == names
    assert layout_of(rec.state_at(t[2])).name == "wts0614" and frame_of(rec.state_at(t[-1])).shape == (4, 4)
    rc = recompute(rec, FeatureParams())
    assert rc.bad_frames == 0
    np.testing.assert_allclose(rc.force, [0.2 * 84] * 5 + [0.5 * 16] * 5, rtol=1e-6)


@pytest.fixture(scope="module")
def tekscan_run(tmp_path_factory):
    """A 4 s gaussian-barycenter run on the simulated Tekscan, recorded headless."""
    from console.cli import backend_factory
    from console.tasks.presets import load_preset
    from console.runs.runner import run_task

    path = tmp_path_factory.mktemp("rec") / "tekscan.mcap"
    res = run_task(load_preset("gaussian-barycenter", {"layout": "tekscan-4x4"}), 4.0, backend_factory("sim"),
                   seed=0, record=path)
    assert res.record.get("error") is None, res.record
    return res, path


@pytest.mark.slow
def test_tekscan_run_recorded_replayed_and_exported_in_4_by_4(tekscan_run, tmp_path):
    from console.model.features import FeatureParams
    from console.recording.playback import load_recording
    from console.recording.replay import Replay, recompute
    from console.runtime.shm import Channels
    from console.runtime.snapshot import frame_of, layout_of

    res, path = tekscan_run
    assert res.loop.backend.layout.name == "tekscan-4x4" and res.loop.features.in_contact
    rec = load_recording(path)
    t, frames = rec.pressure()
    assert frames.shape == (res.loop.frames, 4, 4) and rec.layout.name == "tekscan-4x4"
    np.testing.assert_array_equal(frames[-1], res.loop.last_frame.astype(np.float32))  # /tactile/image is exact
    m = rec.get("/tactile/frame").msgs[-1]
    assert (m["rows"], m["cols"], m["layout"]) == (4, 4, "tekscan-4x4")

    # the replay publishes the recorded frames 4 x 4 into the console's state block
    ch = Channels()
    try:
        rp = Replay(rec, ch)
        rp.seek(rec.duration_s)
        rp._publish()
        st = ch.state.read()
        assert layout_of(st).name == "tekscan-4x4"
        np.testing.assert_array_equal(frame_of(st), frames[-1])
    finally:
        ch.close()

    # features recomputed on the recorded 4 x 4 frames are the live ones
    rc = recompute(rec, FeatureParams())
    assert rc.bad_frames == 0
    live = rec.arrays("/tactile/features")
    contact = live["contact"]
    assert contact[-50:].all()
    np.testing.assert_allclose(rc.force, live["force"], atol=1e-4)
    np.testing.assert_allclose(rc.cop[contact], live["cop"][contact], atol=1e-4)

    # export: the Tekscan's cells, and a WTS cell refused naming the layout
    out = tmp_path / "cells.csv"
    p = subprocess.run([PY, "-m", "console", "export", str(path), "--csv", str(out), "--signals",
                        "layout,cell_0_0,cell_3_3,f"], cwd=ROOT, env=_env(), capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    with open(out) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == res.loop.frames and {r["layout"] for r in rows} == {"tekscan-4x4"}
    assert float(rows[-1]["cell_3_3"]) == pytest.approx(float(frames[-1][3, 3]), abs=6e-5)
    assert float(rows[-1]["cell_0_0"]) == pytest.approx(float(frames[-1][0, 0]), abs=6e-5)
    p = subprocess.run([PY, "-m", "console", "export", str(path), "--csv", str(tmp_path / "x.csv"), "--signals",
                        "cell_5_13"], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "cell_5_13 is not a cell of this recording: its frames are 4 x 4 (tekscan-4x4)" in p.stderr
