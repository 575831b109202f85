"""The runtime: the 1 kHz loop, the Backend interface, the control process and its shared memory,
pacing, real-time priority, operator commands, parameter files. Imports tasks, law, model."""
