"""Recordings (docs/recording.md): the format (schema), records -> messages (convert), MCAP and Foxglove sinks,
the tap, the headless recorder, reading back (playback), export, replay. Imports console.runtime and below."""
