"""Results entries of the Gaussian-image paper (docs/method.md §7): the barycentre servo on the
simulated WTS-0614, Tekscan 4 x 4 film and BioTac electrodes with the same law and gains; a step of
the taught magnitude; the rod drifting sideways under the pad. Registered in
``console/runs/results.py`` ENTRIES."""
from __future__ import annotations

import numpy as np

from console.runs.report import Entry, Run, metrics_of, pyplot, save_figure
from console.tasks.ground_truth import ground_truth

LAYOUTS = ("wts0614", "tekscan-4x4", "biotac")
# bounds of the step and the drift, set before their runs were seen (tests/test_gaussian_experiments.py):
# the paper's "converge to about zero" read through the task's bands (S_y 0.5 mm, S_m 10 %)
STEP_BAND_PCT, STEP_S_Y_MM = 10.0, 0.5
DRIFT_RMS_MM, DRIFT_MAX_MM, DRIFT_S_M_PCT, DRIFT_FOLLOW_MM = 0.5, 1.0, 10.0, 1.0
BIOTAC_NOTE = ("the BioTac is its 19 electrodes on the flat pad (raw, inverted counts through Gaussian receptive "
               "fields), not its curved, fluid-filled finger")


def _verdict(rs):
    parts, ok = [], True
    for r in rs:
        m = metrics_of(r)
        ok &= bool(m.get("converged"))
        t = m.get("converge_time_s")
        parts.append(f"{m['layout']}: S_y {m.get('S_y_mm', float('nan')):+.2f} mm (target 0), S_m within "
                     f"{m.get('magnitude_error_pct', float('nan')):.1f} % of the taught {m.get('S_m_target', float('nan')):.0f}"
                     + (f", within 0.5 mm after {t:.1f} s" if t is not None else ", not within 0.5 mm"))
    return ok, "; ".join(parts) + f" ({BIOTAC_NOTE})"


def _barycentre_plot(rs, labels, path, title, s_m_lw=1.0, s_m_ylim=None, legend_size=None):
    """S_y and S_m's error over the servo phase of each run in ``rs`` (one line per label)."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
    for r, lab in zip(rs, labels):
        s = r.loop.history.series()
        sel = s["contact"] & (s["step"] == 1)
        ax[0].plot(s["t"][sel], s["s_hat"][sel, 1], lw=1, label=lab)
        ax[1].plot(s["t"][sel], 100 * (s["s_hat"][sel, 2] / s["s_des"][sel, 2] - 1.0), lw=s_m_lw, label=lab)
    ax[0].axhline(0.0, color="k", ls="--", lw=1)
    ax[1].axhline(0.0, color="k", ls="--", lw=1)
    ax[0].set_ylabel("S_y (mm)")
    ax[1].set_ylabel("S_m / S*_m - 1 (%)")
    if s_m_ylim is not None:
        ax[1].set_ylim(*s_m_ylim)
    ax[1].set_xlabel("time (s)")
    ax[0].legend(loc="lower right", fontsize=legend_size)
    save_figure(fig, path, title)


def _plot(rs, path):
    _barycentre_plot(rs, [r.loop.backend.layout.name for r in rs], path,
                     "Barycentre servo on the Gaussian image: WTS-0614, Tekscan 4 x 4, BioTac (same law, same gains)")


# -- a step of the taught magnitude ------------------------------------------------------------------
def step_ok(m: dict) -> bool:
    st = m.get("magnitude_steps") or []
    return len(st) == 2 and not m["contact_lost"] and all(
        s["in_band_s"] is not None and s["in_band_s"] < s["duration_s"]
        and abs(s["final_S_m_error_pct"]) <= STEP_BAND_PCT and abs(s["final_S_y_error_mm"]) <= STEP_S_Y_MM for s in st)


def _f(v, spec=".2f"):
    return "n/a" if v is None else format(v, spec)


def _step_verdict(rs):
    parts, ok = [], True
    for r in rs:
        m = metrics_of(r)
        ok &= step_ok(m)
        st = m.get("magnitude_steps") or []
        one = [f"{s['size_pct']:+.0f} %: rise {_f(s['rise_time_s'])} s, overshoot {_f(s['overshoot_pct'], '.1f')} %, "
               f"within 10 % after {_f(s['in_band_s'])} s, settled (5 % of the step) after {_f(s['settling_time_s'])} s, "
               f"S_m {s['final_S_m_error_pct']:+.1f} % and S_y {s['final_S_y_error_mm']:+.2f} mm at the end" for s in st]
        parts.append(f"{m['layout']}: " + ("; ".join(one) if one else "no step measured")
                     + (" (contact lost)" if m["contact_lost"] else ""))
    return ok, (f"S*_m x{rs[0].preset.values['magnitude_step']:g} of the taught, then back, "
                f"{rs[0].preset.values['hold_s']:g} s each: " + ". ".join(parts)
                + f" (bounds: within {STEP_BAND_PCT:g} % of the new target inside the phase, S_y within {STEP_S_Y_MM:g} mm)")


def _step_plot(rs, path):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for r in rs:
        s = r.loop.history.series()
        mu = r.loop.gauss.params.mu_mm_per_grey
        sel = s["contact"] & (s["step"] >= 1)
        lab = r.loop.backend.layout.name
        taught = s["s_des"][sel, 2][0]
        line = ax[0].plot(s["t"][sel], s["s_hat"][sel, 2] / taught, lw=0.8, label=f"{lab} (taught S_m {taught / mu:.0f})")
        ax[0].plot(s["t"][sel], s["s_des"][sel, 2] / taught, color=line[0].get_color(), lw=1.2, ls="--")
        ax[1].plot(s["t"][sel], s["s_hat"][sel, 1], lw=0.8, label=lab)
    ax[0].set_ylabel("S_m / taught S*_m")
    ax[1].set_ylabel("S_y (mm)")
    ax[1].axhline(0.0, color="k", ls="--", lw=0.8)
    ax[1].set_xlabel("time (s)  (dashed: the target)")
    ax[0].legend(loc="upper left", fontsize=7)
    save_figure(fig, path, "A step of the taught magnitude S*_m (Gaussian-image paper, the planned change of forces)")


# -- the rod drifting sideways ---------------------------------------------------------------------
def drift_ok(m: dict) -> bool:
    return bool(m.get("drift_measured")) and not m["contact_lost"] and not m["drift_contact_lost"] \
        and m["drift_S_y_rms_mm"] <= DRIFT_RMS_MM and m["drift_S_y_max_mm"] <= DRIFT_MAX_MM \
        and m["drift_S_m_rms_pct"] <= DRIFT_S_M_PCT \
        and abs(abs(m["pad_travel_sy_mm"]) - abs(m["rod_travel_mm"])) <= DRIFT_FOLLOW_MM


def _drift_verdict(rs):
    parts, ok = [], True
    for r in rs:
        m = metrics_of(r)
        ok &= drift_ok(m)
        if not m.get("drift_measured"):
            parts.append(f"{m['layout']}: no drift measured")
            continue
        parts.append(f"{m['layout']}: S_y error {m['drift_S_y_rms_mm']:.2f} mm RMS, {m['drift_S_y_max_mm']:.2f} mm max "
                     f"(mean {m['drift_S_y_mean_mm']:+.2f} mm: the lag of the ramp), S_m {m['drift_S_m_rms_pct']:.1f} % RMS, "
                     f"the pad followed {abs(m['pad_travel_sy_mm']):.1f} mm"
                     + ("; contact LOST" if m["contact_lost"] or m["drift_contact_lost"] else ""))
    m0 = metrics_of(rs[0])
    head = (f"the rod moves {m0.get('rod_travel_mm', float('nan')):.1f} mm across itself at "
            f"{m0.get('drift_speed_mm_s', float('nan')):.1f} mm/s under the pad (100 ms means over the drift)")
    return ok, (f"{head}: " + "; ".join(parts) + f" (bounds: {DRIFT_RMS_MM:g} mm RMS, {DRIFT_MAX_MM:g} mm max, "
                f"S_m {DRIFT_S_M_PCT:g} %, the pad within {DRIFT_FOLLOW_MM:g} mm of the rod's travel)")


def _drift_plot(rs, path):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for r in rs:
        s = r.loop.history.series()
        sel = s["contact"] & (s["step"] == 1)
        lab = r.loop.backend.layout.name
        ax[1].plot(s["t"][sel], s["s_hat"][sel, 1] - s["s_des"][sel, 1], lw=0.8, label=lab)
        R0 = s["R"][sel][0]
        ax[0].plot(s["t"][sel], 1e3 * (s["p"][sel] - s["p"][sel][0]) @ R0[:, 1], lw=0.8, label=f"pad along {{s}}y, {lab}")
    log = ground_truth(rs[0].loop, "log") or {}
    m0 = metrics_of(rs[0])
    if "rod_x_mm" in log and m0.get("drift_measured"):  # {g}x is {s}y at the pad's home: drawn from where the pad was
        s = rs[0].loop.history.series()
        sel = s["contact"] & (s["step"] == 1)
        pad = 1e3 * (s["p"][sel] - s["p"][sel][0]) @ s["R"][sel][0][:, 1]
        at0 = float(np.interp(m0["drift_t_s"][0], s["t"][sel], pad))
        ax[0].plot(log["t"], at0 + np.asarray(log["rod_x_mm"]), "k--", lw=1, label="the rod (truth), along {s}y")
    ax[0].set_ylabel("travel (mm)")
    ax[0].legend(loc="upper left", fontsize=7)
    ax[1].set_ylabel("S_y - S*_y (mm)")
    ax[1].axhline(0.0, color="k", lw=0.6)
    for b in (-DRIFT_RMS_MM, DRIFT_RMS_MM):
        ax[1].axhline(b, color="grey", ls=":", lw=0.8)
    ax[1].set_xlabel("time (s)")
    save_figure(fig, path, "The rod drifts sideways under the pad: the barycentre servo follows (Gaussian-image paper)")


# -- the BioTac on the Shadow-like phalanx (docs/method.md §1b) ---------------------------------------
PHALANX = "biotac-phalanx"
# its own gains, from the stability bound before its runs were seen (docs/method.md §1b): the y row's stiffness
# K kp_y must beat the curve's lateral push F / R (3 N / 7 mm at 1 N/mm: kp_y > 0.43; 1.0 for a margin), and the
# z row a quarter of the flat pad's for the phalanx's 2-3 x larger S_m per newton
PHALANX_GAINS = {"kp_y": 1.0, "kp_z": 0.0125}
PHALANX_LABELS = ("biotac, flat pad", f"{PHALANX}, the preset's gains", f"{PHALANX}, its gains")


def on_rod(result) -> bool | None:
    """Whether the fingertip ends on the rod (truth): its apex ({s}) at most half the rod's 5 mm radius below the
    rod's axis; on the table it is a radius below. A barycentre servo that rolled off the rod onto the table can
    hold S_y = 0 there (None without truth)."""
    pose = ground_truth(result.loop, "body_pose", body="rod_body")
    if pose is None:
        return None
    apex = result.loop.history.series()["p"][-1]
    return bool(apex[2] > np.asarray(pose[0])[2] - 0.0025)


def _phalanx_runs() -> list[Run]:
    flat, preset, own = PHALANX_LABELS
    return [Run("gaussian-barycenter", 15.0, {"layout": "biotac"}, label=flat),
            Run("gaussian-barycenter", 15.0, {}, label=preset, sensor=PHALANX),
            Run("gaussian-barycenter", 15.0, dict(PHALANX_GAINS), label=own, sensor=PHALANX)]


def _phalanx_verdict(rs):
    parts = []
    for r, lab in zip(rs, PHALANX_LABELS):
        m = metrics_of(r)
        t = m.get("converge_time_s")
        parts.append(f"{lab}: "
                     f"S_y {m.get('S_y_mm', float('nan')):+.2f} mm, S_m within "
                     f"{m.get('magnitude_error_pct', float('nan')):.1f} % of the taught, true force at most "
                     f"{m.get('max_contact_force_true_n', float('nan')):.1f} N"
                     + (f", within 0.5 mm after {t:.1f} s" if t is not None else ", not within 0.5 mm")
                     + (", contact LOST" if m.get("contact_lost") else "")
                     + (", but OFF THE ROD: it rolled off onto the table" if on_rod(r) is False else ""))
    ok = bool(metrics_of(rs[-1]).get("converged")) and on_rod(rs[-1]) is not False
    gains = ", ".join(f"{k} {v:g}" for k, v in PHALANX_GAINS.items())
    return ok, ("; ".join(parts) + f" (its gains: {gains}; with the preset's, the curve's lateral push beats the y "
                "row's stiffness and the finger rolls off the rod)")


def _phalanx_plot(rs, path):
    # the preset's gains ring by +-30 % and spike past the rod: S_m's axis is clipped to +-60 %
    _barycentre_plot(rs, PHALANX_LABELS, path, "BioTac: flat pad vs Shadow-like phalanx (r 7 mm, 25 mm)",
                     s_m_lw=0.6, s_m_ylim=(-60.0, 60.0), legend_size=7)


ENTRIES = [
    Entry("gaussian-barycenter", "Barycentre servo on Gaussian tactile images (WTS-0614, Tekscan 4 x 4, BioTac)",
          "errors in position and magnitude converge to about zero on a Tekscan and a BioTac finger "
          "(Figs. 8, 10; no numbers); one cycle under 10 ms",
          [Run("gaussian-barycenter", 15.0, {"layout": lay}, label=lay) for lay in LAYOUTS],
          _verdict, _plot, ("gaussian-barycenter",)),
    Entry("gaussian-magnitude-step", "Gaussian images: a step of the taught magnitude",
          "the target forces can be changed in a planned way; the magnitude error converges, not perfectly: the "
          "sensors' drift (Figs. 8, 10; no numbers)",
          [Run("gaussian-magnitude-step", 24.0, {"layout": lay}, label=lay) for lay in LAYOUTS],
          _step_verdict, _step_plot, ("gaussian-magnitude-step",)),
    Entry("gaussian-drift", "Gaussian images: the contact drifts sideways",
          "the fingers react to changes of the contacts (sliding, external forces) and keep them (Figs. 11-16, "
          "bimanual tasks; no numbers)",
          [Run("gaussian-drift", 24.0, {"layout": lay}, label=lay) for lay in LAYOUTS],
          _drift_verdict, _drift_plot, ("gaussian-drift",)),
    Entry("gaussian-barycenter-phalanx", "Barycentre servo with the BioTac on a Shadow-like distal phalanx",
          "Shadow fingertips, the distal phalanx a semi-cylinder of radius 7 mm and height 25 mm, with BioTac "
          "sensors: errors in position and magnitude converge to about zero (Figs. 8, 10; no numbers)",
          _phalanx_runs(), _phalanx_verdict, _phalanx_plot, ("gaussian-barycenter",)),
]
