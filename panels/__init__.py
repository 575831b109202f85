"""Panels: the viser browser console, one module per panel, drawing what console.runtime publishes.
Imports console (runtime, tasks, law, model, recording, runs), never backends."""
