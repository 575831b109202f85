"""Results entry of the Gaussian-image task (docs/method.md §7): the barycentre servo on the
simulated WTS-0614 and on the simulated Tekscan 4 x 4 film, with the same law and gains.
Registered in ``console/runs/results.py`` ENTRIES."""
from __future__ import annotations

from console.runs.report import Entry, Run, metrics_of, pyplot, save_figure

LAYOUTS = ("wts0614", "tekscan-4x4")


def _verdict(rs):
    parts, ok = [], True
    for r in rs:
        m = metrics_of(r)
        ok &= bool(m.get("converged"))
        t = m.get("converge_time_s")
        parts.append(f"{m['layout']}: S_y {m.get('S_y_mm', float('nan')):+.2f} mm (target 0), S_m within "
                     f"{m.get('magnitude_error_pct', float('nan')):.1f} % of the taught {m.get('S_m_target', float('nan')):.0f}"
                     + (f", within 0.5 mm after {t:.1f} s" if t is not None else ", not within 0.5 mm"))
    return ok, "; ".join(parts)


def _plot(rs, path):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
    for r in rs:
        s = r.loop.history.series()
        sel = s["contact"] & (s["step"] == 1)
        lab = r.loop.backend.layout.name
        ax[0].plot(s["t"][sel], s["s_hat"][sel, 1], lw=1, label=lab)
        ax[1].plot(s["t"][sel], 100 * (s["s_hat"][sel, 2] / s["s_des"][sel, 2] - 1.0), lw=1, label=lab)
    ax[0].axhline(0.0, color="k", ls="--", lw=1)
    ax[1].axhline(0.0, color="k", ls="--", lw=1)
    ax[0].set_ylabel("S_y (mm)")
    ax[1].set_ylabel("S_m / S*_m - 1 (%)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(loc="lower right")
    save_figure(fig, path, "Barycentre servo on the Gaussian image: WTS-0614 and Tekscan 4 x 4 (same law, same gains)")


ENTRIES = [
    Entry("gaussian-barycenter", "Barycentre servo on Gaussian tactile images (WTS-0614 and Tekscan 4 x 4)",
          "errors in position and magnitude converge to about zero on a Tekscan and a BioTac finger "
          "(Figs. 8, 10; no numbers); one cycle under 10 ms",
          [Run("gaussian-barycenter", 15.0, {"layout": lay}, label=lay) for lay in LAYOUTS],
          _verdict, _plot, ("gaussian-barycenter",)),
]
