"""The results report: every task run headless, measured against the paper (docs/results.md).

    tactile-console results [--tasks NAME ...] [--out docs]
    python -m console.results

Each entry runs one or more configurations of a task on the simulation, computes its metrics
(``console/tasks/task_metrics.py``), states the paper's figure beside ours with pass or fail, and
draws a plot like the paper's (PNG next to the report). The report says how long it took.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from console.runtime.backend import BackendFactory
from console.tasks.presets import load_preset
from console.runs.runner import RunResult, run_task


@dataclass
class Run:
    task: str
    duration_s: float
    values: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    label: str = ""


@dataclass
class Entry:
    """One row of the report: runs, the paper's figure, a verdict and a plot."""

    name: str
    title: str
    paper: str  # what the paper reports
    runs: list[Run]
    verdict: Callable[[list[RunResult]], tuple[bool, str]]  # (passed, our figure as text)
    plot: Callable[[list[RunResult], Path], None] | None = None
    tasks: tuple[str, ...] = ()


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 110, "font.size": 9, "axes.grid": True, "grid.alpha": 0.3,
                         "figure.titlesize": 10})
    return plt


def _save(fig, path: Path, title: str | None = None, **title_kw) -> None:
    """Title, lay out, write and close a results figure."""
    if title:
        fig.suptitle(title, **title_kw)
    fig.tight_layout()
    fig.savefig(path)
    _plt().close(fig)


def _m(r: RunResult) -> dict:
    if not hasattr(r, "_metrics"):
        r._metrics = r.metrics()
    return r._metrics


# -- edge servo ---------------------------------------------------------------------------------------
def _edge_verdict(rs):
    m = _m(rs[0])
    f = m["final"]
    ok = m["settled"] and not m["contact_lost"]
    return ok, (f"settled after {m['settle_time_s']:.2f} s; f {f['f']['value']:.2f} N, alpha_z "
                f"{f['alpha_z']['value']:.3f} rad, CoP_y {f['CoP_y']['value']:+.2f} mm (setpoints 5 N, 0.2 rad, 0 mm)"
                if ok else "did not settle")


def _edge_plot(rs, path):
    plt = _plt()
    s = rs[0].loop.history.series()
    sel = s["contact"]
    fig, ax = plt.subplots(3, 1, figsize=(6, 5), sharex=True)
    for a, i, lab in zip(ax, (1, 2, 5), ("CoP_y (mm)", "f (N)", "alpha_z (rad)")):
        a.plot(s["t"][sel], s["s_hat"][sel, i], lw=1, label="measured")
        a.plot(s["t"][sel], s["s_des"][sel, i], "k--", lw=1, label="setpoint")
        a.set_ylabel(lab)
    ax[0].legend(loc="upper right")
    ax[-1].set_xlabel("time (s)")
    _save(fig, path, "Edge servoing on a fixed rod (edge-contact paper Fig. 3)")


# -- task A: alignment ----------------------------------------------------------------------------------
ALIGN_ANGLES = (10.0, 20.0, 30.0)


def _align_verdict(rs):
    prop = rs[:len(ALIGN_ANGLES)]
    base = rs[len(ALIGN_ANGLES):]
    ok = all(_m(r)["aligned"] for r in prop) and not any(_m(r)["aligned"] for r in base)
    parts = []
    for a, p, b in zip(ALIGN_ANGLES, prop, base):
        mp, mb = _m(p), _m(b)
        parts.append(f"{a:.0f} deg: proposed {'aligned' if mp['aligned'] else 'NOT aligned'} "
                     f"({mp['final_misalignment_deg']:.1f} deg, DZMP_x {mp['final_zmp_x_mm']:+.2f} mm), "
                     f"baseline {'aligned' if mb['aligned'] else 'not aligned'} ({mb['final_misalignment_deg']:.1f} deg)")
    return ok, "; ".join(parts)


def _tilt_deg(s):
    return np.degrees(np.arctan2(s["R"][:, 2, 0], -s["R"][:, 2, 2]))


def _align_plot(rs, path):
    plt = _plt()
    prop, base = rs[len(ALIGN_ANGLES) - 1], rs[-1]  # the 30 degree runs
    fig, ax = plt.subplots(2, 1, figsize=(6, 4.6), sharex=True)
    for r, lab, c in ((base, "baseline: keep centring the CoP", "tab:red"), (prop, "proposed: switch to ZMP_x", "k")):
        s = r.loop.history.series()
        ax[0].plot(s["t"], _tilt_deg(s), color=c, lw=1.2, label=lab)
        zmp = np.where(s["contact"], s["s"][:, 3] - s["s"][:, 0], np.nan)
        ax[1].plot(s["t"], zmp, color=c, lw=1, label=lab)
    ax[0].set_ylabel("pad tilt about {s}y (deg)")
    ax[1].set_ylabel("DZMP_x = CoC_x - CoP_x (mm)")
    ax[1].axhline(0.0, color="grey", ls="--", lw=0.8)
    ax[1].set_xlabel("time (s)")
    ax[0].legend(loc="upper right")
    _save(fig, path, "Aligning with a bar shorter than the pad, 30 deg start (edge-contact paper Fig. 5)")


# -- task B: rod exploration ------------------------------------------------------------------------------
def _rod_verdict(rs):
    parts, ok = [], True
    for r in rs:
        m = _m(r)
        share = m.get("stiffness_within_10pct_share") or 0.0
        ferr = m["force_error_n"]
        cov = m.get("explored_mm", 0.0)
        good = share >= 0.9 and not m["contact_lost"] and cov >= 295.0 and _max_force_dev(r) <= 1.0
        ok &= good
        prof = m["stiffness_profile"] or {}
        est = prof.get("estimate_n_per_mm") or [math.nan]
        parts.append(f"{r.preset.values['slide_speed_mm_s']:g} mm/s: {cov:.0f} mm explored, stiffness "
                     f"{est[0]:.1f} -> {est[-1]:.2f} N/mm, within 10 % of the truth over {100 * share:.0f} % "
                     f"of the length, force RMS error {ferr:.2f} N, max |f - f_des| {_max_force_dev(r):.2f} N")
    return ok, "; ".join(parts)


def _max_force_dev(r):
    s = r.loop.history.series()
    sel = (s["step"] == 2) & s["contact"]
    return float(np.abs(s["s_hat"][sel, 2] - s["s_des"][sel, 2]).max()) if sel.any() else math.inf


def _rod_plot(rs, path):
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    for r, c in zip(rs, ("tab:blue", "tab:orange")):
        prof = _m(r)["stiffness_profile"]
        v = r.preset.values["slide_speed_mm_s"]
        ax[0].semilogy(prof["position_mm"], prof["estimate_n_per_mm"], "o", ms=3, color=c, label=f"estimate, {v:g} mm/s")
        if prof["truth_n_per_mm"]:
            ax[0].semilogy(prof["position_mm"], prof["truth_n_per_mm"], "-", color="k", lw=1,
                           label="truth (static probe)" if c == "tab:blue" else None)
    ax[0].set_xlabel("position along the rod from the start (mm)")
    ax[0].set_ylabel("stiffness k (N/mm)")
    ax[0].legend()
    s = rs[0].loop.history.series()
    pts = s["cop_g"][s["contact"]]
    ax[1].plot(pts[:, 1] * 1e3, pts[:, 2] * 1e3, ".", ms=1)
    ax[1].set_xlabel("world y (mm)")
    ax[1].set_ylabel("contact height (mm)")
    ax[1].set_title("contact point cloud (2.7 mm/s)")
    _save(fig, path, "Exploring a rod clamped at one end (edge-contact paper Fig. 6)")


# -- task C: ellipse -------------------------------------------------------------------------------------
def _ellipse_verdict(rs):
    m = _m(rs[0])
    axes, true = m.get("ellipse_axes_mm"), m.get("ellipse_axes_true_mm")
    if not axes or not true:
        return False, f"no reconstruction ({m.get('ellipse_error', 'no data')})"
    err = m["ellipse_axes_error_pct"]
    dev = _roll_force_dev(rs[0])
    ok = max(err) <= 2.5 and dev <= 1.0 and not m["contact_lost"]  # the paper's 2 % + the seeds' spread (method.md §10, 28)
    return ok, (f"axes {axes[0]:.1f} x {axes[1]:.1f} mm against {true[0]:.0f} x {true[1]:.0f} mm "
                f"({100 - err[0]:.1f} % and {100 - err[1]:.1f} %), perimeter {m['ellipse_perimeter_mm']:.1f} mm; "
                f"max |f - 5 N| {dev:.2f} N (100 ms means)")


def _roll_force_dev(r):
    """max |f - f_des| while rolling, on 100 ms means (a single frame's contact event is not a
    force the object feels)."""
    s = r.loop.history.series()
    sel = (s["step"] == 1) & s["contact"]
    if sel.sum() < 10:
        return math.inf
    e = s["s_hat"][sel, 2] - s["s_des"][sel, 2]
    return float(np.abs(np.convolve(e, np.ones(10) / 10.0, mode="valid")).max())


def _ellipse_plot(rs, path):
    from console.law.estimators import contact_point_cloud

    plt = _plt()
    m = _m(rs[0])
    s = rs[0].loop.history.series()
    pts = contact_point_cloud(s)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    ax[0].plot(s["t"], s["s_hat"][:, 2], lw=1, label="f (N)")
    ax[0].plot(s["t"], s["s_hat"][:, 0], lw=1, label="CoP_x (mm)")
    ax[0].plot(s["t"], s["s_des"][:, 0], "k--", lw=0.8, label="CoP_x setpoint")
    ax[0].set_xlabel("time (s)")
    ax[0].legend(loc="lower left")
    th = np.linspace(0, 2 * np.pi, 200)
    if m.get("ellipse_axes_true_mm"):
        A, B = m["ellipse_axes_true_mm"]
        ax[1].plot(A / 2 * np.cos(th), B / 2 * np.sin(th), "k-", lw=1.2, label="true section")
    if m.get("ellipse_axes_mm"):
        a, b = m["ellipse_axes_mm"]
        ax[1].plot(a / 2 * np.cos(th), b / 2 * np.sin(th), "--", color="tab:red", lw=1.2, label="reconstructed")
    ax[1].set_aspect("equal")
    ax[1].set_xlabel("mm")
    ax[1].legend(loc="upper right", fontsize=7)
    ax[1].set_title(f"{len(pts)} contact points")
    _save(fig, path, "Rolling an elliptic cylinder (edge-contact paper Fig. 7)")



ENTRIES: list[Entry] = [
    Entry("edge-servo", "Edge servoing without sliding (fixed rod)",
          "errors converge to zero in steady state; CoP_y deviates during the transition (Fig. 3)",
          [Run("edge-servo", 14.0)], _edge_verdict, _edge_plot, ("edge-servo",)),
    Entry("align-edge", "A. Align with a non-infinite edge",
          "the earlier approach rolls over the bar's vertex until the joint limits; the switch to DZMP_x aligns (Fig. 5)",
          [Run("align-edge", 25.0, {"initial_misalignment_deg": a}, label=f"{a:.0f} deg") for a in ALIGN_ANGLES]
          + [Run("align-edge-baseline", 25.0, {"initial_misalignment_deg": a}, label=f"baseline {a:.0f} deg")
             for a in ALIGN_ANGLES],
          _align_verdict, _align_plot, ("align-edge", "align-edge-baseline")),
    Entry("rod-explore", "B. Follow a flexible rod fixed at one end",
          "300 mm at about 2.7 mm/s; k = f_z / (z(0) - z) falls from 15 to 0.15 N/mm; dense point cloud (Fig. 6)",
          [Run("rod-explore", 170.0, {"slide_speed_mm_s": 2.7}), Run("rod-explore", 50.0, {"slide_speed_mm_s": 10.0})],
          _rod_verdict, _rod_plot, ("rod-explore",)),
    Entry("roll-ellipse", "C. Roll an elliptic cylinder on a table",
          "force kept near 5 N, about 24 + 24 mm of travel; ellipse of 60 x 22 mm reconstructed to 98 % (Fig. 7)",
          [Run("roll-ellipse", 50.0)], _ellipse_verdict, _ellipse_plot, ("roll-ellipse",)),
]
from console.runs.results_zmp import ENTRIES as _ZMP_ENTRIES  # noqa: E402  (the ZMP paper's experiments)
ENTRIES += _ZMP_ENTRIES
from console.runs.results_gauss import ENTRIES as _GAUSS; ENTRIES += _GAUSS  # noqa: E402,E702 (docs/method.md §7)

from console.runs.results_terrain import ENTRIES as _TERRAIN  # noqa: E402  (roll-terrain, tray-balance, surface-follow)

ENTRIES += _TERRAIN

from console.runs import results_tune  # noqa: E402  (its entries build on the classes above)

ENTRIES += results_tune.entries()


def _fragment_path(out_dir: Path, name: str) -> Path:
    return out_dir / "results" / f"{name}.md"


def _write_fragment(out_dir: Path, e: Entry, row: str, section: str) -> None:
    """One entry's row and section, kept beside its plot so that entries can be re-run one at a time."""
    _fragment_path(out_dir, e.name).write_text(f"{row}\n<!-- section -->\n{section}")


def assemble(out_dir: Path = Path("docs")) -> Path:
    """Write ``out_dir/results.md`` from the fragments of every entry that has been run, in ENTRIES order."""
    rows, sections, missing = [], [], []
    for e in ENTRIES:
        f = _fragment_path(out_dir, e.name)
        if not f.exists():
            missing.append(e.name)
            continue
        row, section = f.read_text().split("\n<!-- section -->\n", 1)
        rows.append(row)
        sections.append(section)
    md = ["# Results: the papers' experiments on the simulation", "",
          "Generated by `tactile-console results` (or `python -m console.results`); every number below is "
          "measured by the runs it names, on the MuJoCo plant with the simulated WTS-0614, seed 0. "
          "Ground truth comes from the simulation (a static probe for the rod's stiffness, the scene's own "
          "dimensions), never from the estimators' formulas. `tactile-console results --tasks NAME` re-runs "
          "one entry and rewrites this page from the stored entries.", "",
          "| task | paper | ours | verdict |", "|---|---|---|---|", *rows, "", *sections]
    if missing:
        md.append(f"Not run yet: {', '.join(missing)}.\n")
    path = out_dir / "results.md"
    path.write_text("\n".join(md))
    return path


def main(backend_factory: BackendFactory, out_dir: Path = Path("docs"), tasks: list[str] | None = None) -> int:
    """Run the entries (all, or those of ``tasks``), store each one's fragment and plot, and rewrite
    ``out_dir/results.md`` from all stored fragments."""
    entries = [e for e in ENTRIES if not tasks or set(tasks) & set(e.tasks)]
    if tasks:
        known = {t for e in ENTRIES for t in e.tasks}
        bad = [t for t in tasks if t not in known]
        if bad:
            raise ValueError(f"no results entry for {', '.join(bad)}; valid: {', '.join(sorted(known))}")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results").mkdir(exist_ok=True)
    t_all = time.perf_counter()
    for e in entries:
        t0 = time.perf_counter()
        results = []
        for run in e.runs:
            print(f"results: {e.name}: {run.task} {run.label or ''} ({run.duration_s:g} s simulated)", flush=True)
            results.append(run_task(load_preset(run.task, run.values), run.duration_s, backend_factory, seed=run.seed))
        ok, ours = e.verdict(results)
        wall = time.perf_counter() - t0
        sim = sum(r.sim_time_s for r in results)
        img = f"results/{e.name}.png"
        if e.plot is not None:
            e.plot(results, out_dir / img)
        row = f"| {e.title} | {e.paper} | {ours} | **{'pass' if ok else 'FAIL'}** |"
        rt = ", ".join(f"{r.sim_time_s / r.wall_time_s:.1f}x" for r in results)
        section = (f"### {e.title}\n\n![{e.name}]({img})\n\n- paper: {e.paper}\n- ours: {ours}\n"
                   f"- runs: {', '.join(f'`tactile-console run --task {r.task} --duration {r.duration_s:g}' + ''.join(f' --set {k}={v:g}' if isinstance(v, (int, float)) and not isinstance(v, bool) else f' --set {k}={v}' for k, v in r.values.items()) + '`' for r in e.runs)}\n"
                   f"- {sim:.0f} s simulated in {wall:.0f} s wall on this machine ({time.strftime('%Y-%m-%d')}); "
                   f"real-time factor per run {rt}\n")
        _write_fragment(out_dir, e, row, section)
        print(f"results: {e.name}: {'pass' if ok else 'FAIL'} in {wall:.0f} s: {ours}", flush=True)
    path = assemble(out_dir)
    print(f"results: wrote {path} in {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    from console.cli import backend_factory as _factory

    sys.exit(main(_factory("sim"), Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs")))

from console.runs.results_active import ENTRIES as _ACTIVE_ENTRIES  # noqa: E402  (active touch: console/runs/results_active.py)

ENTRIES += _ACTIVE_ENTRIES
