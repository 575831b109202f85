"""Backends: the MuJoCo simulation, the KUKA FRI and Weiss WTS drivers, their emulators.
Each implements console.runtime's Backend (the sim also its Truth); imports console, never panels."""
