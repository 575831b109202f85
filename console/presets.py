"""Task presets: the setpoints, projection entries and phases of each task (SPEC section 6).

A preset is a JSON file in ``static/presets/``. Its ``phases`` list the servo phases in order;
each has ``s_des`` (``null`` = '-' in the SPEC, unused), ``P`` as (feature, twist) pairs,
the switches ``a1``/``a2``, the contact-formation mode, and optionally ``until`` (a condition
that moves to the next phase, e.g. ``"edge"`` once an edge contact formation is seen).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from console.jacobian import SHAT_NAMES, Projection
from console.states import FORMATION_MODES

PRESET_DIR = Path(__file__).resolve().parent.parent / "static" / "presets"

# Operator-facing ranges of the six setpoints (units as in SHAT_NAMES order).
SETPOINT_RANGES: dict[str, tuple[float, float]] = {
    "CoP_x": (-23.8, 23.8),  # mm, half the active length of the WTS-0614
    "CoP_y": (-10.2, 10.2),  # mm, half the active width
    "f": (0.0, 15.0),  # N
    "ZMP_x": (-10.0, 10.0),  # mm
    "ZMP_y": (-5.0, 5.0),  # mm
    "alpha_z": (-math.pi / 2, math.pi / 2),  # rad
}


def check_setpoint(name: str, value: float) -> float:
    """Validate one setpoint value, raising ``ValueError`` with the valid range."""
    if name not in SETPOINT_RANGES:
        raise ValueError(f"unknown setpoint {name!r}; valid: {', '.join(SHAT_NAMES)}")
    lo, hi = SETPOINT_RANGES[name]
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"setpoint {name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"setpoint {name} = {value!r} is outside [{lo:g}, {hi:g}]")
    return v


@dataclass
class Phase:
    name: str
    s_des: np.ndarray  # (6,) in SHAT_NAMES order, NaN = unused
    P: Projection
    a1: int = 1
    a2: int = 1
    formation: str = "auto"
    until: str | None = None  # "edge": go to the next phase once an edge formation is seen

    @classmethod
    def from_dict(cls, d: dict) -> "Phase":
        s = np.full(6, np.nan)
        for k, v in (d.get("s_des") or {}).items():
            if v is not None:
                value = check_setpoint(k, v)  # raises for unknown names too
                s[SHAT_NAMES.index(k)] = value
        P = Projection.from_entries([tuple(e) for e in d.get("P", [])])
        missing = [f for f in P.active_features() if not np.isfinite(s[SHAT_NAMES.index(f)])]
        if missing:
            raise ValueError(f"phase {d.get('name')!r}: active feature(s) {', '.join(missing)} need a setpoint")
        formation = d.get("formation", "auto")
        if formation not in FORMATION_MODES:
            raise ValueError(f"formation must be one of {FORMATION_MODES}, got {formation!r}")
        return cls(d.get("name", "servo"), s, P, int(d.get("a1", 1)), int(d.get("a2", 1)),
                   formation, d.get("until"))


@dataclass
class TaskPreset:
    name: str
    title: str
    scene: str
    phases: list[Phase]
    approach_speed_mm_s: float = 10.0
    approach_max_travel_mm: float = 60.0
    contact_force_n: float = 0.3
    bands: dict[str, float] = field(default_factory=dict)
    max_force_n: float = 20.0
    description: str = ""

    @classmethod
    def from_json(cls, path: Path) -> "TaskPreset":
        d = json.loads(Path(path).read_text())
        ap = d.get("approach", {})
        return cls(
            name=d["name"], title=d.get("title", d["name"]), scene=d["scene"],
            phases=[Phase.from_dict(p) for p in d["phases"]],
            approach_speed_mm_s=float(ap.get("speed_mm_s", 10.0)),
            approach_max_travel_mm=float(ap.get("max_travel_mm", 60.0)),
            contact_force_n=float(ap.get("contact_force_n", 0.3)),
            bands={k: float(v) for k, v in d.get("bands", {}).items()},
            max_force_n=float(d.get("safety", {}).get("max_force_n", 20.0)),
            description=d.get("description", ""),
        )


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.json"))


def load_preset(name: str) -> TaskPreset:
    path = PRESET_DIR / f"{name}.json"
    if not path.exists():
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(preset_names())}")
    return TaskPreset.from_json(path)
