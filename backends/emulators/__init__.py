"""Emulated devices for tests and bring-up rehearsal without hardware (docs/bringup.md)."""
