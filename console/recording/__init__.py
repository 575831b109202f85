"""Recordings: the MCAP writer and reader, the Foxglove bridge, export and replay (docs/recording.md).
Imports console.runtime (its records) and the layers below it."""
