"""Operator commands applied to a ``ControlLoop`` (the hooks the loop itself does not have).

``apply(loop, cmd)`` takes one command as the console sends it (a dict with ``op`` and its
arguments) and returns the reply text; a refused command raises ``ValueError`` with the
message the operator sees and changes nothing. Task-level commands that rebuild the loop
(``pause``, ``step``, ``reset``, ``load_task``) are handled by the control process; this
module owns everything that acts on one loop instance.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from console.model.jacobian import TWIST_NAMES, UNITS
from console.law.servo import ServoGains



def _num(v: Any, name: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return x


def check_gains(loop, *, kp=None, ki=None, max_step_mm=None, max_step_rad=None, axis=None) -> ServoGains:
    """The gains ``set_gains`` would set, validated (raises ValueError with the limits)."""
    g = loop.servo.gains
    new_kp, new_ki = g.kp.copy(), g.ki.copy()
    if axis is not None:
        if axis not in TWIST_NAMES:
            raise ValueError(f"unknown axis {axis!r}; valid: {', '.join(TWIST_NAMES)}")
        i = TWIST_NAMES.index(axis)
        if kp is not None:
            new_kp[i] = _num(kp, f"K_P[{axis}]")
        if ki is not None:
            new_ki[i] = _num(ki, f"K_I[{axis}]")
    else:
        if kp is not None:
            new_kp = np.asarray(kp, dtype=float).reshape(6)
        if ki is not None:
            new_ki = np.asarray(ki, dtype=float).reshape(6)
    cand = ServoGains(  # validates (raises ValueError with the limits)
        kp=new_kp, ki=new_ki,
        max_step_mm=g.max_step_mm if max_step_mm is None else _num(max_step_mm, "max_step_mm"),
        max_step_rad=g.max_step_rad if max_step_rad is None else _num(max_step_rad, "max_step_rad"),
        max_offset_mm=g.max_offset_mm, max_offset_rad=g.max_offset_rad)
    if cand.max_step_mm > 5.0 or cand.max_step_rad > 0.1:
        raise ValueError(f"step limits must be at most 5 mm and 0.1 rad per servo tick, got "
                         f"{cand.max_step_mm:g} mm and {cand.max_step_rad:g} rad")
    return cand


def set_gains(loop, *, kp=None, ki=None, max_step_mm=None, max_step_rad=None, axis=None) -> str:
    """Change servo gains. ``kp``/``ki`` are 6-vectors, or scalars for one ``axis``."""
    cand = check_gains(loop, kp=kp, ki=ki, max_step_mm=max_step_mm, max_step_rad=max_step_rad, axis=axis)
    g = loop.servo.gains
    g.kp[:] = cand.kp
    g.ki[:] = cand.ki
    g.max_step_mm, g.max_step_rad = cand.max_step_mm, cand.max_step_rad
    return "gains set"


def check_impedance(loop, *, k_trans=None, k_rot=None, zeta=None):
    """The impedance parameters ``set_impedance`` would set, validated."""
    p = loop.impedance.params
    cand = replace(p, k_trans=p.k_trans if k_trans is None else _num(k_trans, "k_trans"),
                   k_rot=p.k_rot if k_rot is None else _num(k_rot, "k_rot"),
                   zeta=p.zeta if zeta is None else _num(zeta, "zeta"))
    cand.validate()  # raises with the allowed range
    return cand


def set_impedance(loop, *, k_trans=None, k_rot=None, zeta=None) -> str:
    """Change the Cartesian stiffness (N/m, Nm/rad) and damping ratio; validated before use."""
    cand = check_impedance(loop, k_trans=k_trans, k_rot=k_rot, zeta=zeta)
    loop.impedance.set_stiffness(cand.k_trans, cand.k_rot, cand.zeta)
    return "impedance set"


def apply(loop, cmd: dict[str, Any]) -> str:
    """Apply one operator command to ``loop``; returns the reply, raises ValueError to refuse."""
    op = cmd.get("op")
    if op == "setpoint":
        name = cmd.get("name")
        loop.set_setpoint(name, cmd.get("value"))
        return f"{name} setpoint = {float(cmd['value']):g} {UNITS.get(name, '')}"
    if op == "projection":
        feat, axis, on = cmd.get("feature"), cmd.get("axis"), bool(cmd.get("on"))
        loop.set_projection(feat, axis, on)
        return f"P[{feat},{axis}] {'on' if on else 'off'}"
    if op == "switches":
        loop.set_switches(cmd.get("a1"), cmd.get("a2"))
        return f"a1 = {loop.a1}, a2 = {loop.a2}"
    if op == "formation":
        loop.set_formation_mode(cmd.get("mode"))
        return f"contact formation: {loop.formation_mode}"
    if op == "estop":
        loop.emergency_stop(cmd.get("reason") or "operator EMERGENCY STOP")
        return "EMERGENCY STOP: holding the pose, tactile command zeroed"
    if op == "rearm":
        ok, msg = loop.rearm()
        if not ok:
            raise ValueError(msg)
        return msg
    if op == "gains":
        return set_gains(loop, kp=cmd.get("kp"), ki=cmd.get("ki"), max_step_mm=cmd.get("max_step_mm"),
                         max_step_rad=cmd.get("max_step_rad"), axis=cmd.get("axis"))
    if op == "jog":
        return loop.jog(cmd.get("axis"), cmd.get("step"))
    if op == "impedance":
        return set_impedance(loop, k_trans=cmd.get("k_trans"), k_rot=cmd.get("k_rot"), zeta=cmd.get("zeta"))
    if op == "params":  # tables of a parameter file (console.runtime.params_file), applied together or not at all
        from console.runtime.params_file import apply_params

        tables = {k: cmd[k] for k in ("setpoints", "projection", "gains", "impedance") if k in cmd}
        if not tables:
            raise ValueError("params: no setpoints, projection, gains or impedance table")
        apply_params(loop, tables)
        return f"parameters set ({', '.join(tables)})" + (f" from {cmd['source']}" if cmd.get("source") else "")
    raise ValueError(f"unknown command {op!r}")


__all__ = ["apply", "set_gains", "set_impedance", "check_gains", "check_impedance"]
