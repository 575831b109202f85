"""The recorder's public names in one place, for callers written against the one-module recorder
(docs/recording.md). New code imports from the module that does the job:

    console.recording.schema    the record format: TOPICS, SCHEMAS, FORMAT_VERSION, JSON, quaternions
    console.recording.convert   state records -> JSON messages (Converter)
    console.recording.sinks     messages -> an MCAP file (McapSink) or the Foxglove app (FoxgloveBridge)
    console.recording.tap       the thread from a record ring to the sinks (RingSource, Tap)
    console.recording.headless  a headless run's recorder process (LoopPublisher, HeadlessRecorder)

Reading a recording back is ``console.recording.playback``. This module only re-exports: the
names are the same objects (patch a class here and it is patched everywhere), but a module
constant rebound here changes nothing in the module that uses it.
"""
from __future__ import annotations

from console.recording.convert import LATCH_S, TF_EVERY, Converter, projection_entries
from console.recording.headless import HeadlessRecorder, LoopPublisher, recorder_main
from console.recording.schema import (FORMAT_VERSION, JOINTS, PRESSURE_DECIMALS, PROFILE, SCHEMAS, TOPICS, Message,
                                      quat_to_matrix)
from console.recording.sinks import FLUSH_S, FoxgloveBridge, McapSink, RecordError, WatchedFile, default_record_name
from console.recording.tap import POLL_S, RingSource, Tap, ring_timing
from console.runtime.shm import STATE_DTYPE


__all__ = ["TOPICS", "SCHEMAS", "Converter", "McapSink", "RecordError", "RingSource", "Tap", "STATE_DTYPE",
           "default_record_name", "ring_timing", "projection_entries", "quat_to_matrix",
           "FORMAT_VERSION", "PROFILE", "FLUSH_S", "POLL_S", "LATCH_S", "TF_EVERY", "PRESSURE_DECIMALS", "JOINTS",
           "Message", "FoxgloveBridge", "WatchedFile", "LoopPublisher", "HeadlessRecorder", "recorder_main"]
