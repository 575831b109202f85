"""The tasks: presets (setpoints, P, phases), per-task metrics, active touch and tapping
(docs/method.md §6). Imports only console.law and console.model."""
