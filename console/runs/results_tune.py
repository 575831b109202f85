"""The tune of edge-servo in the results report (docs/results/tune-edge-servo.md, docs/method.md §12).

Two steps, both re-runnable:

1. ``tactile-console tune --task edge-servo --trials 100 --seeds 0,1,2 --duration 6 --results docs``
   searches (Ray Tune, Optuna) and stores the tune beside the report: ``docs/results/
   tune-edge-servo.toml`` (the best values, a parameter file) and ``tune-edge-servo.json``
   (every trial), then runs step 2.
2. ``tactile-console results --tasks tune-edge-servo`` (this entry) re-runs the stored best values
   and the defaults on the held-out seeds (not used in the search), with ``run_task`` like every
   other entry: pass if the tuned values settle at least 20 % faster (median) with no contact
   lost; its plot is the tune's map (parallel coordinates) beside the held-out settle times.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from console.model.paths import DOCS_DIR
from console.runs.report import Entry, Run, metrics_of, pyplot, save_figure
from console.runs.trial import TuneSpec
from console.runs.tune_report import plot_map
from console.runs.tune_space import ParamSpace
from console.tasks.presets import load_params_toml

DOCS_RESULTS = DOCS_DIR / "results"
MIN_GAIN = 0.20  # the tuned values settle at least 20 % faster than the defaults
DEFAULT_HOLDOUT = (3, 4, 5)


def _stored(task: str, where: Path = DOCS_RESULTS) -> tuple[dict, dict]:
    """(best values, tune document) stored for ``task`` in ``where``; empty if the tune was not run."""
    toml, js = where / f"tune-{task}.toml", where / f"tune-{task}.json"
    values = load_params_toml(toml) if toml.exists() else {}
    doc = json.loads(js.read_text()) if js.exists() else {}
    return values, doc


def tune_entry(task: str, where: Path = DOCS_RESULTS) -> Entry:
    """The report entry of the tune of ``task`` stored in ``where``."""
    values, doc = _stored(task, where)
    seeds = tuple(doc.get("holdout_seeds") or DEFAULT_HOLDOUT)
    duration = float(doc.get("duration_s", 6.0))
    runs = ([Run(task, duration, {}, seed=s, label=f"defaults, seed {s}") for s in seeds]
            + [Run(task, duration, dict(values), seed=s, label=f"tuned, seed {s}") for s in seeds])
    n = len(seeds)

    def verdict(rs):
        if not values:
            return False, f"no stored tune: run `tactile-console tune --task {task} --results docs`"
        d = [metrics_of(r)["settle_time_s"] for r in rs[:n]]
        t = [metrics_of(r)["settle_time_s"] for r in rs[n:]]
        lost = sum(metrics_of(r)["contact_lost"] for r in rs[n:])
        if any(v is None for v in d + t):
            return False, f"a run did not settle (defaults {d}, tuned {t})"
        md, mt = float(np.median(d)), float(np.median(t))
        gain = (md - mt) / md
        ok = gain >= MIN_GAIN and lost == 0
        k = len(doc.get("space", []))
        return ok, (f"{len(doc.get('trials', []))} trials over {k} parameters (seeds "
                    f"{', '.join(map(str, doc.get('seeds', [])))}); on held-out seeds {', '.join(map(str, seeds))} "
                    f"the tuned values settle in {mt:.2f} s against {md:.2f} s with the defaults (median; "
                    f"{100 * gain:.0f} % faster, per seed {', '.join(f'{a:.2f}/{b:.2f}' for a, b in zip(d, t))} s), "
                    f"contact lost in {lost} of {n} tuned runs; tuned: "
                    + ", ".join(f"{k} = {v:.4g}" for k, v in values.items())
                    + f". Search: `tactile-console tune --task {task} --trials {len(doc.get('trials', []))} --seeds "
                    f"{','.join(map(str, doc.get('seeds', [])))} --duration {duration:g} --results docs`; one held-out "
                    f"run: `tactile-console run --task {task} --params docs/results/tune-{task}.toml --seed {seeds[0]} "
                    f"--duration {duration:g}`")

    def plot(rs, path):
        plt = pyplot()
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [2.2, 1]})
        if doc.get("trials"):
            space = [ParamSpace(s["name"], s["lo"], s["hi"], s["log"], tuple(s["values"]), s["integer"],
                                tuple(s["declared"]), s["unit"]) for s in doc["space"]]
            spec = TuneSpec(task, space, doc["objective"], doc["mode"], tuple(doc["seeds"]))
            plot_map(None, spec, doc["trials"], doc["defaults"], ax=ax[0],
                     title=f"tune of {task}: {len(doc['trials'])} trials, settle time (median of seeds "
                           f"{', '.join(map(str, doc['seeds']))})")
        x = np.arange(n)
        d = [metrics_of(r)["settle_time_s"] or np.nan for r in rs[:n]]
        t = [metrics_of(r)["settle_time_s"] or np.nan for r in rs[n:]]
        ax[1].bar(x - 0.2, d, 0.4, label="defaults", color="0.6")
        ax[1].bar(x + 0.2, t, 0.4, label="tuned", color="tab:red")
        ax[1].set_xticks(x)
        ax[1].set_xticklabels([f"seed {s}" for s in seeds])
        ax[1].set_ylabel("settle time (s)")
        ax[1].set_title("held-out seeds (not used in the search)", fontsize=9)
        ax[1].legend()
        save_figure(fig, path, f"Tuning {task} on Ray Tune with Optuna: map of the search, defaults against the best values")

    return Entry(f"tune-{task}", f"Tuned gains: {task}",
                 "the active-touch seed chose its gains by hand from four pairs (learning them is future work); "
                 "target: settle >= 20 % faster than the defaults on held-out seeds, no contact lost",
                 runs, verdict, plot, (f"tune-{task}",))


def entries() -> list:
    """The entries ``console/runs/results.py`` registers."""
    return [tune_entry("edge-servo")]
