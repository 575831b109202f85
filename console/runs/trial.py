"""One trial of a tune: a task's parameter set evaluated over seeds, headless (docs/method.md §12).

``TuneSpec`` says what is searched and how a run is judged; ``build`` turns a trial's values into
the preset, gains and impedance of a run; ``evaluate`` runs them once per seed and reduces the
runs to the objective (median over the seeds) and figures. No Ray here: ``console/runs/tune.py``
drives many trials, ``console/runs/tune_report.py`` writes their report.
"""
from __future__ import annotations

import math
import os
import statistics
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from console.runtime.backend import BackendFactory
from console.runtime.loop import preset_gains, preset_impedance
from console.runs.runner import run_task
from console.model.jacobian import SHAT_NAMES, TWIST_NAMES
from console.tasks.presets import load_preset
from console.law.states import PHASES
from console.runs.tune_space import ParamSpace, split

SERVO = PHASES.index("servo")
MM_FEATURES = [SHAT_NAMES.index(n) for n in ("CoP_x", "CoP_y", "ZMP_x", "ZMP_y")]
# name -> (natural direction, unit); any other numeric key of the task's metrics works too (--mode)
OBJECTIVES: dict[str, tuple[str, str]] = {
    "settle_time_s": ("min", "s"), "force_error_n": ("min", "N"), "rms_error_mm": ("min", "mm"),
    "max_force_n": ("min", "N"), "final_misalignment_deg": ("min", "deg"),
    "stiffness_within_10pct_share": ("max", ""), "explored_mm": ("max", "mm"),
    "ellipse_axes_error_max_pct": ("min", "%"),
}
FIGURES = ("settle_time_s", "force_error_n", "rms_error_mm", "max_force_n")


@dataclass
class TuneSpec:
    """Everything a tune needs; ``to_dict`` is what the Ray workers get."""

    task: str
    space: list[ParamSpace]
    objective: str = "settle_time_s"
    mode: str = "min"
    seeds: tuple[int, ...] = (0, 1, 2)
    holdout: tuple[int, ...] = ()
    duration_s: float = 6.0
    trials: int = 32
    grid: bool = False
    address: str | None = None
    workers: int | None = None
    out: Path = Path("tune-out")
    search_seed: int = 0
    fixed: dict[str, Any] = field(default_factory=dict)  # task parameters held at a value (--set)

    def worker_spec(self, factory: BackendFactory) -> dict[str, Any]:
        return {"task": self.task, "objective": self.objective, "mode": self.mode, "seeds": list(self.seeds),
                "duration_s": self.duration_s, "fixed": dict(self.fixed), "factory": factory,
                "names": {s.key: s.name for s in self.space}}


def check_objective(name: str) -> str:
    if name not in OBJECTIVES:
        raise ValueError(f"--objective {name!r} unknown; valid: {', '.join(OBJECTIVES)}")
    return OBJECTIVES[name][0]


# -- one trial: the runs over the seeds (no Ray here) ---------------------------------------------
def rms_error_mm(result) -> float | None:
    """RMS of s_des - s_hat over the servo frames, on the active features measured in mm
    (CoP_x, CoP_y, ZMP_x, ZMP_y); None if none is servoed."""
    h = result.loop.history
    n = h.n
    if n == 0:
        return None
    sel = h.phase[:n] == SERVO
    act = h.active[:n][:, MM_FEATURES] & sel[:, None]
    if not act.any():
        return None
    e = (h.s_des[:n] - h.s_hat[:n])[:, MM_FEATURES][act]
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e ** 2))) if e.size else None


def run_figures(result, objective: str) -> dict[str, Any]:
    """A run's figures, its objective value and whether it failed (and why)."""
    m = result.metrics()
    fig: dict[str, Any] = {"seed": result.seed, "settle_time_s": m["settle_time_s"],
                           "force_error_n": m.get("force_error_n"), "rms_error_mm": rms_error_mm(result),
                           "max_force_n": float(m["max_force_n"]), "contact_lost": bool(m["contact_lost"]),
                           "safety": m["safety"]["state"], "wall_s": float(m["wall_time_s"])}
    if objective in fig:
        value = fig[objective]
    elif objective == "ellipse_axes_error_max_pct":
        err = m.get("ellipse_axes_error_pct")
        value = max(err) if err else None
    else:
        value = m.get(objective)
    value = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None
    reason = ""
    if fig["contact_lost"]:
        lost = m.get("contact_lost_at_s") or []
        reason = "contact lost" + (f" at {lost[0]:.2f} s" if lost else "")
    elif fig["max_force_n"] > result.preset.max_force_n or m["safety"]["trips"]:
        reason = (f"force limit: {fig['max_force_n']:.1f} N > {result.preset.max_force_n:g} N"
                  if fig["max_force_n"] > result.preset.max_force_n else f"safety: {m['safety']['reason']}")
    elif value is None or not math.isfinite(value):
        reason = "never settled" if objective == "settle_time_s" else f"no {objective}"
    fig.update(objective=value if not reason else None, failed=bool(reason), reason=reason)
    return fig


def build(task: str, values: dict[str, Any], fixed: dict[str, Any] | None = None):
    """(preset, gains, impedance) of a trial's values: task parameters through the preset, the
    console's gains and impedance overriding the preset's."""

    base = load_preset(task)
    o = split(values, base.params)
    preset = load_preset(task, {**(fixed or {}), **o.task})
    g, imp = preset_gains(preset), preset_impedance(preset)
    for k, v in o.gains.items():
        if "." in k:
            key, axis = k.split(".")
            getattr(g, key)[TWIST_NAMES.index(axis)] = v
        else:
            setattr(g, k, v)
    g.validate()
    imp = replace(imp, **o.impedance)
    imp.validate()
    return preset, g, imp


def evaluate(task: str, values: dict[str, Any], seeds: list[int], duration_s: float, objective: str,
             factory: BackendFactory, fixed: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run ``task`` with ``values`` once per seed; the trial's record (objective = median over
    the seeds, None when any run failed)."""

    t0 = time.perf_counter()
    runs = []
    try:
        for seed in seeds:
            preset, g, imp = build(task, values, fixed)  # fresh gains per run
            runs.append(run_figures(run_task(preset, duration_s, factory, seed=seed, gains=g, impedance=imp),
                                    objective))
    except Exception as e:  # a bad combination must not end the tune: a failed trial with the reason
        runs.append({"seed": seeds[len(runs)], "failed": True, "objective": None,
                     "reason": f"error: {type(e).__name__}: {e}"})
    failed = [r for r in runs if r["failed"]]
    out: dict[str, Any] = {"values": dict(values), "runs": runs, "failed": bool(failed),
                           "reason": "; ".join(f"seed {r['seed']}: {r['reason']}" for r in failed),
                           "objective": None if failed else statistics.median(r["objective"] for r in runs),
                           "wall_s": time.perf_counter() - t0, "host": os.uname().nodename, "pid": os.getpid()}
    for k in FIGURES:
        vals = [r[k] for r in runs if isinstance(r.get(k), (int, float))]
        out[k] = statistics.median(vals) if vals and len(vals) == len(runs) else None
    out["contact_lost"] = any(r.get("contact_lost") for r in runs)
    return out
