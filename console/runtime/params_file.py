"""Parameter files: the console's setpoints, P and switches, gains and impedance as TOML
(docs/recording.md; the quantities of docs/method.md sections 4-5 and eq. 1).

    # tactile-console parameters
    [setpoints]                  # mm, N, rad; a setpoint left out (or "-") is unused
    CoP_y = 0.0
    f = 5.0
    alpha_z = 0.2

    [projection]                 # active P entries (feature, twist axis), J_inv switches
    entries = [["CoP_y", "y"], ["f", "z"], ["alpha_z", "w_z"]]
    a1 = 1
    a2 = 1
    formation = "auto"           # auto | point | edge

    [gains]                      # per twist axis x, y, z, w_x, w_y, w_z
    kp = [0.3, 0.3, 0.6, 0.004, 0.004, 0.2]
    ki = [0.5, 0.5, 6.0, 0.01, 0.01, 0.5]
    max_step_mm = 0.5
    max_step_rad = 0.01

    [impedance]
    k_trans = 1000.0             # N/m
    k_rot = 50.0                 # Nm/rad
    zeta = 0.7

    [task]                       # task parameters: passed through untouched
    name = value

Every table is optional: a file with only ``[gains]`` changes only the gains. A setpoints table
gives all six setpoints (the ones left out become unused). ``load_params_file`` validates
everything with the ranges the loop itself enforces and raises ``ParamsFileError`` naming the
file, the line and the field ("params.toml line 7: gains.kp must have 6 numbers"); a refused
file changes nothing. ``dump_params`` writes the format back (a small writer for this flat
schema: no dependency for writing TOML), ``params_from_record`` takes the values from a live
state record; ``console.runtime.commands.apply_params`` applies them to a ``ControlLoop``.
"""
from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from console.law.impedance import ImpedanceParams
from console.model.jacobian import SHAT_NAMES, TWIST_NAMES, UNITS, Projection
from console.tasks.presets import SETPOINT_RANGES, check_setpoint
from console.law.servo import GAIN_LIMITS, MAX_STEP
from console.law.states import FORMATION_MODES
from console.runtime.shm import FORMATION_CODES

SECTIONS = ("setpoints", "projection", "gains", "impedance", "task")
KEYS = {
    "setpoints": SHAT_NAMES,
    "projection": ("entries", "a1", "a2", "formation"),
    "gains": ("kp", "ki", "max_step_mm", "max_step_rad"),
    "impedance": ("k_trans", "k_rot", "zeta"),
}
UNUSED = "-"


class ParamsFileError(ValueError):
    """A parameter file that cannot be used; the message names the file, the line and the field."""


def _key_line(text: str, section: str, key: str | None) -> int | None:
    """The line (1-based) of ``section.key`` (or of the ``[section]`` header) in the TOML text."""
    current = None
    header = None
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        m = re.match(r"^\[\s*([A-Za-z0-9_.\"-]+)\s*\]$", line)
        if m:
            current = m.group(1).strip('"')
            if current == section and header is None:
                header = n
                if key is None:
                    return n
            continue
        if key is None:
            continue
        m = re.match(r"^([A-Za-z0-9_\"'.-]+)\s*=", line)
        if m:
            k = m.group(1).strip("\"'")
            if current == section and k == key:
                return n
            if current is None and k in (f"{section}.{key}",):
                return n
    return header


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def parse_params(text: str, name: str = "params.toml") -> dict[str, Any]:
    """Validate the TOML ``text`` of a parameter file; ``name`` is used in the messages."""

    def err(section: str | None, key: str | None, msg: str):
        line = _key_line(text, section, key) if (section or key) else None
        where = f"{name} line {line}" if line else name
        raise ParamsFileError(f"{where}: {msg}")

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(e))
        if m:
            raise ParamsFileError(f"{name} line {m.group(1)}: not valid TOML: {msg}") from None
        raise ParamsFileError(f"{name}: not valid TOML: {msg}") from None
    out: dict[str, Any] = {}
    for sec, body in data.items():
        if not isinstance(body, dict):
            err(None, sec, f"key {sec} outside a table; the tables are {', '.join('[' + s + ']' for s in SECTIONS)}")
        if sec not in SECTIONS:
            err(sec, None, f"unknown table [{sec}]; valid: {', '.join('[' + s + ']' for s in SECTIONS)}")
        if sec == "task":
            out["task"] = body  # the task's own parameters: not ours to judge
            continue
        for k in body:
            if k not in KEYS[sec]:
                err(sec, k, f"unknown key {sec}.{k}; valid: {', '.join(KEYS[sec])}")

    sp = data.get("setpoints")
    if sp is not None:
        s: dict[str, float | None] = {}
        for n in SHAT_NAMES:
            v = sp.get(n, UNUSED)
            if v == UNUSED:
                s[n] = None
                continue
            if not _is_num(v):
                err("setpoints", n, f"setpoints.{n} must be a number ({UNITS[n]}) or \"{UNUSED}\" (unused), got {v!r}")
            try:
                s[n] = check_setpoint(n, float(v))
            except ValueError:
                lo, hi = SETPOINT_RANGES[n]
                err("setpoints", n, f"setpoints.{n} = {v!r} is outside [{lo:g}, {hi:g}]")
        out["setpoints"] = s

    pr = data.get("projection")
    if pr is not None:
        p: dict[str, Any] = {}
        if "entries" in pr:
            ents = pr["entries"]
            if not isinstance(ents, list) or not all(
                    isinstance(e, list) and len(e) == 2 and all(isinstance(x, str) for x in e) for e in ents):
                err("projection", "entries", 'projection.entries must be a list of ["feature", "axis"] pairs, '
                    'e.g. [["CoP_y", "y"], ["f", "z"]]')
            try:
                Projection.from_entries([tuple(e) for e in ents])
            except ValueError as e:
                err("projection", "entries", f"projection.entries: {e}")
            p["entries"] = [list(e) for e in ents]
        for k in ("a1", "a2"):
            if k in pr:
                v = pr[k]
                if isinstance(v, bool):
                    v = int(v)
                if v not in (0, 1) or not isinstance(v, int):
                    err("projection", k, f"projection.{k} must be 0 or 1, got {pr[k]!r}")
                p[k] = v
        if "formation" in pr:
            if pr["formation"] not in FORMATION_MODES:
                err("projection", "formation", f"projection.formation must be one of {', '.join(FORMATION_MODES)}, "
                    f"got {pr['formation']!r}")
            p["formation"] = pr["formation"]
        out["projection"] = p
        if sp is not None and "entries" in p:
            active = {f for f, _ in p["entries"]}
            missing = [f for f in SHAT_NAMES if f in active and out["setpoints"][f] is None]
            if missing:
                err("setpoints", None, f"active P entries need a setpoint: {', '.join(missing)} "
                    f"(set setpoints.{missing[0]} or remove it from projection.entries)")

    g = data.get("gains")
    if g is not None:
        gg: dict[str, Any] = {}
        for k in ("kp", "ki"):
            if k in g:
                v = g[k]
                if not isinstance(v, list) or len(v) != 6 or not all(_is_num(x) for x in v):
                    err("gains", k, f"gains.{k} must have 6 numbers (axes {', '.join(TWIST_NAMES)})")
                lo, hi = GAIN_LIMITS[k]
                bad = [TWIST_NAMES[i] for i, x in enumerate(v) if not (math.isfinite(x) and lo <= x <= hi)]
                if bad:
                    err("gains", k, f"gains.{k} must be within [{lo:g}, {hi:g}] per axis; out of range: {', '.join(bad)}")
                gg[k] = [float(x) for x in v]
        for k, hi in MAX_STEP.items():
            if k in g:
                v = g[k]
                if not _is_num(v) or not (math.isfinite(v) and 0 < v <= hi):
                    err("gains", k, f"gains.{k} must be a number in (0, {hi:g}], got {v!r}")
                gg[k] = float(v)
        out["gains"] = gg

    im = data.get("impedance")
    if im is not None:
        ii: dict[str, float] = {}
        for k, (lo, hi) in ImpedanceParams.LIMITS.items():
            if k in im:
                v = im[k]
                if not _is_num(v) or not (math.isfinite(v) and lo <= v <= hi):
                    err("impedance", k, f"impedance.{k} must be a number in [{lo:g}, {hi:g}], got {v!r}")
                ii[k] = float(v)
        out["impedance"] = ii
    return out


def load_params_file(path: str | Path) -> dict[str, Any]:
    """Read and validate a parameter file: a dict with the tables present (``setpoints``,
    ``projection``, ``gains``, ``impedance``, ``task``) and ``source`` (the path). Raises
    ``ParamsFileError`` (the line and field at fault)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ParamsFileError(f"cannot read {path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise ParamsFileError(f"{path} is not a text file") from None
    out = parse_params(text, path.name)
    out["source"] = str(path)
    return out


# -- writing -----------------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, np.generic):
        return _toml_value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def dump_params(p: dict[str, Any], header: str = "tactile-console parameters") -> str:
    """The TOML text of a parameter dict (``load_params_file`` reads it back)."""
    lines = [f"# {header} (docs/recording.md)"]
    sp = p.get("setpoints")
    if sp is not None:
        lines += ["", "[setpoints]  # mm, N, rad; a setpoint left out is unused"]
        for n in SHAT_NAMES:
            v = sp.get(n)
            if v is not None and math.isfinite(v):
                lines.append(f"{n} = {_toml_value(float(v))}")
    pr = p.get("projection")
    if pr is not None:
        lines += ["", "[projection]  # active P entries (feature, twist axis); J_inv switches a1, a2"]
        for k in KEYS["projection"]:
            if k in pr:
                lines.append(f"{k} = {_toml_value(pr[k])}")
    g = p.get("gains")
    if g is not None:
        lines += ["", f"[gains]  # per twist axis {', '.join(TWIST_NAMES)}"]
        for k in KEYS["gains"]:
            if k in g:
                v = g[k]
                lines.append(f"{k} = {_toml_value([float(x) for x in v] if k in ('kp', 'ki') else float(v))}")
    im = p.get("impedance")
    if im is not None:
        lines += ["", "[impedance]  # N/m, Nm/rad, damping ratio"]
        for k in KEYS["impedance"]:
            if k in im:
                lines.append(f"{k} = {_toml_value(float(im[k]))}")
    t = p.get("task")
    if t:
        lines += ["", "[task]  # task parameters, passed through"]
        for k, v in t.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def params_from_record(rec) -> dict[str, Any]:
    """The parameters a state record (``console.runtime.shm.STATE_DTYPE``) shows."""

    P = np.asarray(rec["P"])
    s_des = np.asarray(rec["s_des"], float)
    return {
        "setpoints": {n: (float(v) if math.isfinite(v) else None) for n, v in zip(SHAT_NAMES, s_des)},
        "projection": {"entries": [[SHAT_NAMES[j], TWIST_NAMES[i]] for i in range(6) for j in range(6) if P[i, j] > 0.5],
                       "a1": int(rec["a1"]), "a2": int(rec["a2"]),
                       "formation": FORMATION_CODES[int(rec["formation_mode"])]},
        "gains": {"kp": [float(x) for x in rec["kp"]], "ki": [float(x) for x in rec["ki"]],
                  "max_step_mm": float(rec["max_step_mm"]), "max_step_rad": float(rec["max_step_rad"])},
        "impedance": {"k_trans": float(rec["k_trans"]), "k_rot": float(rec["k_rot"]), "zeta": float(rec["zeta"])},
    }
