"""A tune's results in its output directory (docs/method.md §12):

- ``trials.csv`` and ``trials.json``: every trial's values, objective (median over the seeds),
  failed flag and reason, and figures (settle time, force error, RMS error, max force, contact
  lost), each run per seed in the JSON;
- ``map.png``: the objective over the parameters: along the axis for one, a 2-D map for two,
  parallel coordinates for more (failed trials drawn as crosses / grey lines);
- ``best.toml``: the best values as a parameter file (``console/runtime/params_file.py``) that
  ``run --params``, ``serve --params`` and the console's Load parameters read: the task's
  parameters in ``[task]``, the gains and impedance they give (with any console parameter the
  tune set) in ``[gains]`` and ``[impedance]``;
- ``summary.md``: the best values beside the defaults, both re-run on held-out seeds.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from console.runtime.params_file import dump_params
from console.runs.report import FIGURE_DPI
from console.runs.trial import OBJECTIVES, build
from console.runs.tune_space import split

FIG_COLUMNS = ("settle_time_s", "force_error_n", "rms_error_mm", "max_force_n", "contact_lost", "wall_s")


def best_trial(trials: list[dict], mode: str) -> dict | None:
    ok = [t for t in trials if t.get("objective") is not None]
    if not ok:
        return None
    return min(ok, key=lambda t: t["objective"] if mode == "min" else -t["objective"])


def best_params(spec, values: dict[str, Any]) -> dict[str, Any]:
    """The parameter-file content of ``values`` (task parameters plus the gains and impedance)."""

    preset, g, imp = build(spec.task, values, spec.fixed)
    task = {**spec.fixed, **split(values, preset.params).task}
    return {"task": task,
            "gains": {"kp": [float(x) for x in g.kp], "ki": [float(x) for x in g.ki],
                      "max_step_mm": float(g.max_step_mm), "max_step_rad": float(g.max_step_rad)},
            "impedance": {"k_trans": float(imp.k_trans), "k_rot": float(imp.k_rot), "zeta": float(imp.zeta)}}


def write_csv(path: Path, spec, trials: list[dict]) -> None:
    names = [s.name for s in spec.space]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["trial", "status", spec.objective + " (objective)", *names, *FIG_COLUMNS, "objective_per_seed",
                    "reason"])
        for t in trials:
            per = ";".join("" if r.get("objective") is None else f"{r['objective']:.6g}" for r in t.get("runs", []))
            w.writerow([t["trial"], "failed" if t["failed"] else "ok",
                        "" if t["objective"] is None else f"{t['objective']:.6g}",
                        *[t["values"].get(n) for n in names],
                        *["" if t.get(k) is None else t.get(k) for k in FIG_COLUMNS], per, t.get("reason", "")])


def _norm(s, v):
    lo, hi = (s.lo, s.hi) if s.lo is not None and s.hi is not None and s.hi > s.lo else (min(s.values), max(s.values))
    if hi <= lo:
        return 0.5
    if s.log and lo > 0:
        return (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return (v - lo) / (hi - lo)


def plot_map(path: Path | None, spec, trials: list[dict], defaults: dict[str, Any], title: str = "",
             ax=None) -> None:
    """The objective over the parameters (module docstring); into ``ax`` if given, else a figure
    of its own saved to ``path``."""
    import matplotlib  # lazy: matplotlib loads only when a figure is drawn

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib loads only when a figure is drawn

    own = ax is None

    space = spec.space
    ok = [t for t in trials if t["objective"] is not None]
    bad = [t for t in trials if t["objective"] is None]
    best = best_trial(trials, spec.mode)
    objs = np.array([t["objective"] for t in ok]) if ok else np.zeros(0)
    # the colour scale up to the 90th percentile: a few slow trials must not wash out the good ones
    vmin, vmax = (float(objs.min()), float(np.percentile(objs, 90))) if objs.size else (0.0, 1.0)
    vmax = vmax if vmax > vmin else vmin + 1e-9
    cmap = plt.get_cmap("viridis" if spec.mode == "min" else "viridis_r")
    label = f"{spec.objective} (median over seeds {', '.join(map(str, spec.seeds))})"
    if len(space) == 1:
        s = space[0]
        fig, ax = plt.subplots(figsize=(6, 3.8)) if own else (ax.figure, ax)
        ax.plot([t["values"][s.name] for t in ok], objs, "o", color="tab:blue", label="trials")
        top = vmax + 0.1 * (vmax - vmin or 1.0)
        if bad:
            ax.plot([t["values"][s.name] for t in bad], [top] * len(bad), "x", color="tab:red", label="failed")
        if best:
            ax.plot([best["values"][s.name]], [best["objective"]], "*", ms=14, color="gold", mec="k", label="best")
        ax.axvline(defaults[s.name], color="grey", ls="--", lw=1, label="default")
        if s.log:
            ax.set_xscale("log")
        ax.set_xlabel(f"{s.name} ({s.unit})" if s.unit else s.name)
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    elif len(space) == 2:
        sx, sy = space
        fig, ax = plt.subplots(figsize=(6.4, 5)) if own else (ax.figure, ax)
        xs = np.array([t["values"][sx.name] for t in ok], float)
        ys = np.array([t["values"][sy.name] for t in ok], float)
        if len(ok) >= 6:
            try:
                tx = np.log(xs) if sx.log else xs
                ty = np.log(ys) if sy.log else ys
                import matplotlib.tri as mtri  # lazy: matplotlib loads only when a figure is drawn

                tri = mtri.Triangulation((tx - tx.min()) / (np.ptp(tx) or 1), (ty - ty.min()) / (np.ptp(ty) or 1))
                tri = mtri.Triangulation(xs, ys, tri.triangles)
                ax.tricontourf(tri, objs, levels=12, cmap=cmap, alpha=0.45)
            except (ValueError, RuntimeError):
                pass  # collinear points: the scatter alone
        sc = ax.scatter(xs, ys, c=objs, cmap=cmap, vmin=vmin, vmax=vmax, s=40, edgecolors="k", linewidths=0.5)
        if bad:
            ax.plot([t["values"][sx.name] for t in bad], [t["values"][sy.name] for t in bad], "x", color="tab:red",
                    ms=7, label="failed (contact lost, force limit, never settled)")
        if best:
            ax.plot([best["values"][sx.name]], [best["values"][sy.name]], "*", ms=16, color="gold", mec="k",
                    label=f"best {best['objective']:.3g}")
        ax.plot([defaults[sx.name]], [defaults[sy.name]], "s", ms=8, mfc="none", mec="k", label="default")
        if sx.log:
            ax.set_xscale("log")
        if sy.log:
            ax.set_yscale("log")
        for s, setlim in ((sx, ax.set_xlim), (sy, ax.set_ylim)):
            lo, hi = (s.lo, s.hi) if s.lo is not None else (min(s.values), max(s.values))
            if not hi > lo:
                continue
            pad = (hi / lo) ** 0.03 if s.log else 0.03 * (hi - lo)
            setlim((lo / pad, hi * pad) if s.log else (lo - pad, hi + pad))
        ax.set_xlabel(f"{sx.name} ({sx.unit})" if sx.unit else sx.name)
        ax.set_ylabel(f"{sy.name} ({sy.unit})" if sy.unit else sy.name)
        fig.colorbar(sc, ax=ax, label=label)
        ax.legend(fontsize=7, loc="best")
    else:
        fig, ax = plt.subplots(figsize=(max(6.0, 1.5 * len(space)), 4.6)) if own else (ax.figure, ax)
        xs = np.arange(len(space))
        for t in bad:
            ax.plot(xs, [_norm(s, t["values"][s.name]) for s in space], color="0.75", lw=0.7, ls="--", zorder=1)
        order = sorted(ok, key=lambda t: -t["objective"] if spec.mode == "min" else t["objective"])
        for t in order:  # the best drawn last, on top
            c = cmap((t["objective"] - vmin) / ((vmax - vmin) or 1.0))
            ax.plot(xs, [_norm(s, t["values"][s.name]) for s in space], color=c, lw=1.0, alpha=0.85, zorder=2)
        ax.plot(xs, [_norm(s, defaults[s.name]) for s in space], "k--", lw=1.5, zorder=3, label="default")
        if best:
            ax.plot(xs, [_norm(s, best["values"][s.name]) for s in space], color="tab:red", lw=2.5, zorder=4,
                    label=f"best {best['objective']:.3g}")
        ax.set_xticks(xs)
        ax.set_xticklabels([f"{s.name}\n[{(s.lo if s.lo is not None else min(s.values)):.3g}, "
                            f"{(s.hi if s.hi is not None else max(s.values)):.3g}]{' log' if s.log else ''}"
                            for s in space], fontsize=7)
        ax.set_yticks([0, 0.5, 1])
        ax.set_yticklabels(["lo", "", "hi"])
        ax.set_ylim(-0.05, 1.05)
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(vmin, vmax))
        fig.colorbar(sm, ax=ax, label=label)
        ax.plot([], [], color="0.75", ls="--", label=f"failed ({len(bad)})")
        ax.legend(fontsize=7, loc="upper right")
    head = title or f"tune of {spec.task}: {len(trials)} trials ({len(bad)} failed)"
    if not own:
        ax.set_title(head, fontsize=9)
        return
    fig.suptitle(head)
    fig.tight_layout()
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)


def _fmt(v, unit: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.4g}{' ' + unit if unit else ''}"


def holdout_table(spec, holdout: dict[str, dict] | None) -> list[str]:
    """Markdown rows: default and best values on each held-out seed, medians and the change."""
    if not holdout:
        return []
    unit = OBJECTIVES[spec.objective][1]
    d, b = holdout["defaults"], holdout["best"]
    lines = [f"| held-out seed | {spec.objective}, defaults | {spec.objective}, best | contact lost (defaults / best) |",
             "|---|---|---|---|"]
    for rd, rb in zip(d["runs"], b["runs"]):
        lines.append(f"| {rd['seed']} | {_fmt(rd.get('objective'), unit)}{' (' + rd['reason'] + ')' if rd.get('failed') else ''} "
                     f"| {_fmt(rb.get('objective'), unit)}{' (' + rb['reason'] + ')' if rb.get('failed') else ''} "
                     f"| {_fmt(rd.get('contact_lost'))} / {_fmt(rb.get('contact_lost'))} |")
    change = improvement(spec, holdout)
    lines.append(f"| **median** | **{_fmt(d['objective'], unit)}** | **{_fmt(b['objective'], unit)}** | "
                 f"{'' if change is None else (f'best {change:.0%} better' if change >= 0 else f'best {-change:.0%} worse')} |")
    return lines


def improvement(spec, holdout: dict[str, dict] | None) -> float | None:
    """(default - best) / default for a minimised objective (the other way round for max)."""
    if not holdout:
        return None
    d, b = holdout["defaults"]["objective"], holdout["best"]["objective"]
    if d is None or b is None or d == 0:
        return None
    return (d - b) / abs(d) if spec.mode == "min" else (b - d) / abs(d)


def summary_lines(spec, trials: list[dict], defaults: dict[str, Any], holdout: dict | None) -> list[str]:
    unit = OBJECTIVES[spec.objective][1]
    best = best_trial(trials, spec.mode)
    failed = sum(t["failed"] for t in trials)
    lines = [f"Tune of `{spec.task}`: {len(trials)} trials ({failed} failed), "
             f"{'grid' if spec.grid else 'Optuna TPE'}, objective `{spec.objective}` ({spec.mode}), median over "
             f"seeds {', '.join(map(str, spec.seeds))}, {spec.duration_s:g} s per run.", ""]
    if best is None:
        return lines + ["No trial succeeded."]
    lines += ["| parameter | range | default | best |", "|---|---|---|---|"]
    for s in spec.space:
        rng = (f"{{{', '.join(f'{v:g}' for v in s.values)}}}" if s.values and not spec.grid
               else f"[{s.lo:g}, {s.hi:g}]{' log' if s.log else ''}")
        lines.append(f"| `{s.name}` | {rng} {s.unit} | {defaults[s.name]:.4g} | {best['values'][s.name]:.4g} |")
    default_trial = next((t for t in trials if all(
        math.isclose(float(t["values"][k]), float(v), rel_tol=1e-9) for k, v in defaults.items())), None)
    lines += ["", f"Best trial #{best['trial']}: {spec.objective} {_fmt(best['objective'], unit)}"
              + (f"; the defaults in the search: {_fmt(default_trial['objective'], unit)}"
                 + (f" ({default_trial['reason']})" if default_trial["failed"] else "") if default_trial else "")]
    if holdout:
        lines += ["", *holdout_table(spec, holdout)]
    return lines


def summary_text(spec, trials, defaults, holdout) -> str:
    return "\n".join(summary_lines(spec, trials, defaults, holdout))


def write_all(spec, trials: list[dict], defaults: dict[str, Any], holdout: dict | None, wall_s: float) -> list[Path]:
    """Every result file in ``spec.out``; returns their paths."""
    out = spec.out
    files = [out / "trials.csv", out / "trials.json", out / "map.png", out / "summary.md"]
    write_csv(files[0], spec, trials)
    best = best_trial(trials, spec.mode)
    doc = {"task": spec.task, "objective": spec.objective, "mode": spec.mode, "seeds": list(spec.seeds),
           "holdout_seeds": list(spec.holdout), "duration_s": spec.duration_s, "grid": spec.grid,
           "search": "grid" if spec.grid else "optuna-tpe", "search_seed": spec.search_seed,
           "fixed": spec.fixed, "space": [s.to_dict() for s in spec.space], "defaults": defaults,
           "trials": trials, "best": best, "holdout": holdout, "improvement": improvement(spec, holdout),
           "wall_s": wall_s, "address": spec.address}
    files[1].write_text(json.dumps(doc, indent=1, default=float, allow_nan=False))
    plot_map(files[2], spec, trials, defaults)
    files[3].write_text("\n".join(summary_lines(spec, trials, defaults, holdout)) + "\n")
    if best is not None:
        path = out / "best.toml"
        header = (f"tactile-console parameters: best of a tune of {spec.task}, {spec.objective} "
                  f"{best['objective']:.4g} (median over seeds {', '.join(map(str, spec.seeds))})")
        path.write_text(dump_params(best_params(spec, best["values"]), header=header))
        files.append(path)
    return files

