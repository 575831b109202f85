"""The search space of a tune: which parameters, over which ranges or values (docs/method.md §12).

A tunable name is either

- a **task parameter** declared in the preset's ``params`` (``kp_alpha``, ``stiffness_n_m``...:
  numbers with a declared range; ``"tunable": true`` marks the ones searched by default), or
- a **console parameter**: the servo gains and the impedance the loop itself accepts, as the
  parameter file names them (``console/runtime/params_file.py``): ``kp.<axis>``, ``ki.<axis>``
  (axis x, y, z, w_x, w_y, w_z), ``max_step_mm``, ``max_step_rad``, ``k_trans``, ``k_rot``,
  ``zeta``; their ranges are the loop's limits.

``--param`` text (``parse_param``):

    NAME=LO:HI          uniform in [LO, HI] (search), integers for an integer parameter
    NAME=LO:HI:log      log-uniform (LO > 0)
    NAME=v1,v2,...      these values only (a categorical choice in a search; the grid's values)
    NAME=v              fixed at v
    NAME=LO:HI:N[:log]  with --grid: N points from LO to HI, linear or log spaced

Everything is checked before anything starts: an unknown name, LO >= HI, or a value outside
the parameter's declared range raises ``ValueError`` naming the parameter and its range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from console.law.impedance import ImpedanceParams
from console.model.jacobian import TWIST_NAMES
from console.runtime.loop import preset_gains, preset_impedance
from console.tasks.presets import TaskPreset
from console.law.servo import GAIN_LIMITS, MAX_STEP

GRID_DEFAULT_POINTS = 3  # --grid without --param: three values of each declared tunable parameter


def console_params() -> dict[str, tuple[float, float, str]]:
    """The console parameters a tune may search: name -> (lo, hi, unit), the loop's own limits."""
    out: dict[str, tuple[float, float, str]] = {}
    for key in ("kp", "ki"):
        lo, hi = GAIN_LIMITS[key]
        for axis in TWIST_NAMES:
            unit = ("mm" if axis in ("x", "y", "z") else "rad") + " per feature unit" + ("/s" if key == "ki" else "")
            out[f"{key}.{axis}"] = (lo, hi, unit)
    out["max_step_mm"] = (1e-3, MAX_STEP["max_step_mm"], "mm/tick")
    out["max_step_rad"] = (1e-4, MAX_STEP["max_step_rad"], "rad/tick")
    units = {"k_trans": "N/m", "k_rot": "Nm/rad", "zeta": ""}
    for k, (lo, hi) in ImpedanceParams.LIMITS.items():
        out[k] = (lo, hi, units[k])
    return out


@dataclass(frozen=True)
class ParamSpace:
    """One searched parameter: a range (``lo``..``hi``, ``log``) or a list of ``values``."""

    name: str
    lo: float | None = None
    hi: float | None = None
    log: bool = False
    values: tuple = ()
    integer: bool = False
    declared: tuple[float, float] = (-math.inf, math.inf)  # the parameter's valid range
    unit: str = ""

    @property
    def key(self) -> str:
        """The name as a Ray Tune config key (no dots)."""
        return self.name.replace(".", "__")

    def text(self) -> str:
        if self.values:
            return f"{self.name} in {{{', '.join(f'{v:g}' for v in self.values)}}}"
        return f"{self.name} in [{self.lo:g}, {self.hi:g}]{' log' if self.log else ''}"

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "lo": self.lo, "hi": self.hi, "log": self.log, "values": list(self.values),
                "integer": self.integer, "declared": list(self.declared), "unit": self.unit}


def _range_text(lo: float, hi: float, unit: str) -> str:
    return f"[{lo:g}, {hi:g}]{' ' + unit if unit else ''}"


def declared(preset: TaskPreset, name: str) -> tuple[float, float, str, bool]:
    """(lo, hi, unit, integer) of the tunable ``name`` of ``preset``; ``ValueError`` for an
    unknown or non-numeric name, listing the valid ones."""
    if name in preset.params:
        p = preset.params[name]
        if p.kind not in ("int", "float"):
            raise ValueError(f"--param {name}: task parameter {name} is {p.kind} ({p.range_text()}), "
                             "not a number; only numbers can be tuned")
        return float(p.lo), float(p.hi), p.unit, p.kind == "int"
    cp = console_params()
    if name in cp:
        lo, hi, unit = cp[name]
        return lo, hi, unit, False
    numeric = [n for n, p in preset.params.items() if p.kind in ("int", "float")]
    raise ValueError(f"--param {name}: unknown parameter for task {preset.name}; valid: task parameters "
                     f"{', '.join(numeric) or 'none'}; console parameters kp.<axis>, ki.<axis> "
                     f"(axes {', '.join(TWIST_NAMES)}), max_step_mm, max_step_rad, k_trans, k_rot, zeta")


def _num(name: str, text: str, rng: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"--param {name}: {text!r} is not a number; valid range {rng}") from None
    if not math.isfinite(v):
        raise ValueError(f"--param {name}: {text!r} is not a finite number; valid range {rng}")
    return v


def parse_param(text: str, preset: TaskPreset, grid: bool = False) -> ParamSpace:
    """One ``--param NAME=SPEC`` (module docstring) for ``preset``; ``ValueError`` names the
    parameter and its valid range."""
    name, sep, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not name or not spec:
        raise ValueError(f"--param takes NAME=LO:HI[:log] or NAME=v1,v2,..., got {text!r}")
    lo_d, hi_d, unit, integer = declared(preset, name)
    rng = _range_text(lo_d, hi_d, unit)

    def inside(v: float) -> float:
        if not lo_d <= v <= hi_d:
            raise ValueError(f"--param {name}: {v:g} is outside the parameter's range {rng}")
        if integer and v != round(v):
            raise ValueError(f"--param {name}: {v:g} is not an integer; valid range {rng}")
        return int(round(v)) if integer else v

    common = dict(integer=integer, declared=(lo_d, hi_d), unit=unit)
    if ":" not in spec:
        values = tuple(inside(_num(name, t.strip(), rng)) for t in spec.split(",") if t.strip())
        if not values:
            raise ValueError(f"--param {name}: no values in {spec!r}; valid range {rng}")
        if len(set(values)) != len(values):
            raise ValueError(f"--param {name}: repeated values in {spec!r}")
        return ParamSpace(name, min(values), max(values), values=values, **common)
    parts = [p.strip() for p in spec.split(":")]
    log = bool(parts) and parts[-1].lower() == "log"
    if log:
        parts = parts[:-1]
    n_points = None
    if len(parts) == 3 and grid:
        try:
            n_points = int(parts[2])
        except ValueError:
            raise ValueError(f"--param {name}: the number of grid points must be an integer, got {parts[2]!r}") from None
        if n_points < 2:
            raise ValueError(f"--param {name}: a grid needs at least 2 points, got {n_points}")
        parts = parts[:2]
    if len(parts) != 2:
        form = "LO:HI:N[:log] or v1,v2,..." if grid else "LO:HI[:log] or v1,v2,..."
        raise ValueError(f"--param {name}: expected {form}, got {spec!r}; valid range {rng}")
    lo, hi = (inside(_num(name, t, rng)) for t in parts)
    if not lo < hi:
        raise ValueError(f"--param {name}: LO {lo:g} must be below HI {hi:g}; valid range {rng}")
    if log and lo <= 0:
        raise ValueError(f"--param {name}: a log range needs LO > 0, got {lo:g}; valid range {rng}")
    if grid:
        n = n_points or GRID_DEFAULT_POINTS
        pts = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
        values = tuple(sorted({int(round(v)) for v in pts})) if integer else tuple(float(v) for v in pts)
        return ParamSpace(name, lo, hi, log, values, **common)
    return ParamSpace(name, lo, hi, log, **common)


def default_space(preset: TaskPreset, grid: bool = False) -> list[ParamSpace]:
    """The preset's declared tunable parameters over their declared ranges (log when the range
    spans more than a decade and starts above 0)."""
    out = []
    for p in preset.params.values():
        if not p.tunable or p.kind not in ("int", "float"):
            continue
        log = p.lo > 0 and p.hi / p.lo >= 10.0
        out.append(parse_param(f"{p.name}={p.lo!r}:{p.hi!r}{':log' if log else ''}", preset, grid))
    if not out:
        raise ValueError(f"task {preset.name} declares no tunable parameters; give them with --param NAME=LO:HI "
                         "(task parameters or kp.<axis>, ki.<axis>, k_trans, ...)")
    return out


def check_space(space: list[ParamSpace]) -> None:
    names = [s.name for s in space]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"--param {dup[0]} is given more than once")


def default_values(preset: TaskPreset, space: list[ParamSpace]) -> dict[str, float]:
    """Each searched parameter's value when nobody tunes it (the preset's, the loop's)."""

    g, imp = preset_gains(preset), preset_impedance(preset)
    out: dict[str, float] = {}
    for s in space:
        if s.name in preset.params:
            out[s.name] = preset.values[s.name]
        elif s.name.startswith(("kp.", "ki.")):
            key, axis = s.name.split(".")
            out[s.name] = float(getattr(g, key)[TWIST_NAMES.index(axis)])
        elif s.name in ("max_step_mm", "max_step_rad"):
            out[s.name] = float(getattr(g, s.name))
        else:
            out[s.name] = float(getattr(imp, s.name))
    return out


@dataclass
class Overrides:
    """A trial's values split into the task's parameters and the console's (gains, impedance)."""

    task: dict[str, Any] = field(default_factory=dict)
    gains: dict[str, float] = field(default_factory=dict)  # "kp.z", "max_step_rad", ...
    impedance: dict[str, float] = field(default_factory=dict)


def split(values: dict[str, Any], preset_params: dict) -> Overrides:
    o = Overrides()
    for k, v in values.items():
        if k in preset_params:
            o.task[k] = v
        elif k.startswith(("kp.", "ki.")) or k in ("max_step_mm", "max_step_rad"):
            o.gains[k] = float(v)
        else:
            o.impedance[k] = float(v)
    return o
