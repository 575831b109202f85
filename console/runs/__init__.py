"""Runs without the browser: the headless runner, results report, training, tuning on Ray, benches.
Imports every layer above (recording, runtime, tasks, law, model); never backends or panels."""
