"""The names of the controller's states, in one place (docs/method.md §5, §9).

Their order is also their code in the shared-memory state record (``console/runtime/shm.py``).
"""
from __future__ import annotations

PHASES = ("approach", "servo", "hold", "paused")  # the loop's phase (ControlLoop.phase)
PHASE_CODE = {name: i for i, name in enumerate(PHASES)}  # a phase's index in PHASES (the history's code)
SAFETY_STATES = ("ok", "hold", "estop")  # SafetyMonitor.state
OK, HOLD, ESTOP = SAFETY_STATES
FORMATION_MODES = ("auto", "point", "edge")  # how the contact formation is decided
CONTACT_FORMATIONS = ("none", "point", "edge")  # what the features saw (TactileFeatures.formation)
