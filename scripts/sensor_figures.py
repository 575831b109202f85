"""Figures of the simulated WTS-0614 (docs/sim-sensor.md), measured on the MuJoCo plant.

    PYTHONPATH=$PWD python scripts/sensor_figures.py [cop] [band] [std] [settle] [mismatch]

cop       edge-servo settled (seed 0, 8 s), then the held rotation of the setpoint tilted
          about {s}y or {s}x by 1, 2, 4 mrad against the rod; after 2 s, means over the last
          second of the CoP of MuJoCo's contact forces on the cover ("truth"), of the sensor's
          true cells (before the sensor effects) and of the frames the controller received.
band      the rod pressed along {s}x at about 5 N, centred (between rows 2 and 3) and half a
          pitch off (along the centre of row 2): rows lit per column (cells above the feature
          extractor's binarization threshold, max(0.05 N, 5 % of the peak)), and the share of
          the load outside the two (one) rows under the rod.
std       edge-servo 14 s, seeds 0-4: standard deviation of ZMP_x and CoC_x over the last 4 s.
settle    edge-servo 14 s, seeds 0-4: settle time, final features, max force.
mismatch  the same with every plant mismatch preset of backends/sim.py (if there are any).

Every section prints its figures; nothing is written.
"""
from __future__ import annotations

import sys

import mujoco
import numpy as np
import pinocchio as pin

from backends import lwr_model as L
from backends.sim import SimBackend
from backends.sim_sensor import SensorParams, SimTactileSensor
from console.loop import ControlLoop
from console.presets import load_preset
from console.runner import run_task


def truth_cop(backend) -> tuple[float, np.ndarray]:
    """Total force pressing the cover along -{s}z and its centre of pressure in {s} (mm), from
    ``mj_contactForce`` of every cover contact (normal forces only)."""
    m, d = backend.model, backend.data
    cover = {m.geom(n).id for n in L.COVER_GEOMS}
    sid = m.site(L.SENSOR_FRAME).id
    p_s, R_s = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
    f6, total, mom = np.zeros(6), 0.0, np.zeros(2)
    for k in range(d.ncon):
        c = d.contact[k]
        on1, on2 = c.geom[0] in cover, c.geom[1] in cover
        if not (on1 or on2):
            continue
        mujoco.mj_contactForce(m, d, k, f6)
        fn = f6[0] * (c.frame[:3] @ R_s[:, 2]) * (1.0 if on1 else -1.0)
        x = R_s.T @ (c.pos - p_s)
        total += fn
        mom += fn * x[:2]
    return total, (mom / total * 1e3 if total > 0 else np.zeros(2))


def image_cop(img: np.ndarray) -> np.ndarray:
    f = img.sum()
    return np.array([img.sum(axis=0) @ L.CELL_X_M, img.sum(axis=1) @ L.CELL_Y_M]) / f * 1e3


def cop_under_tilt(tilt: float, axis: int, seed: int = 0, settle_s: float = 8.0, hold_s: float = 2.0):
    preset = load_preset("edge-servo")
    b = SimBackend(preset.scene, SensorParams(seed=seed), seed=seed)
    loop = ControlLoop(b, preset, history_s=settle_s + hold_s + 1.0)
    loop.run(settle_s)
    w = np.zeros(3)
    w[axis] = tilt
    loop.servo.ref.R[:] = loop.servo.ref.R @ pin.exp3(w)  # the held rows keep this tilt
    rows = []
    n = int(round(hold_s / b.dt))
    for i in range(n):
        loop.tick()
        if i >= n // 2 and b._steps % b._steps_per_frame == 0:
            f, c = truth_cop(b)
            cells = getattr(b.sensor, "_true", None)
            rows.append(np.concatenate([[f], c, [cells.sum()], image_cop(cells),
                                        [loop.last_frame.sum()], image_cop(loop.last_frame)]))
    return np.mean(rows, axis=0)


def section_cop() -> None:
    print("CoP under a tilt of the held setpoint (edge-servo, seed 0); mm, N")
    print("  axis tilt   truth F  CoP_x  CoP_y | true cells F  CoP_x  CoP_y | frames F  CoP_x  CoP_y")
    for axis in (1, 0):
        for tilt in (1e-3, 2e-3, 4e-3):
            r = cop_under_tilt(tilt, axis)
            print(f"  {'xy'[axis]}    {tilt * 1e3:.0f} mrad {r[0]:6.2f} {r[1]:6.2f} {r[2]:6.2f} |"
                  f"       {r[3]:6.2f} {r[4]:6.2f} {r[5]:6.2f} |   {r[6]:6.2f} {r[7]:6.2f} {r[8]:6.2f}")


def press(m, force, offset=(0.0, 0.0), T=1.2, K=1000.0):
    """The rod pressed along {s}x (tests/test_sim_sensor.py's press, yaw 0)."""
    d = mujoco.MjData(m)
    d.qpos[:] = L.Q_HOME
    mujoco.mj_forward(m, d)
    sid = m.site(L.SENSOR_FRAME).id
    jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
    R_des = L.HOME_SENSOR_ROT
    rod_top = L.ROD_CENTER[2] + L.ROD_RADIUS_M
    dt = m.opt.timestep
    for k in range(int(T / dt)):
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        p, R = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
        z = max(rod_top - force / K, 0.130 - 0.05 * k * dt)
        p_des = np.array([L.ROD_CENTER[0] + offset[0], L.ROD_CENTER[1] + offset[1], z])
        er = 0.5 * sum(np.cross(R[:, i], R_des[:, i]) for i in range(3))
        F = K * (p_des - p) - 2.8 * np.sqrt(K) * (jp @ d.qvel)
        M = 100.0 * er - 5.0 * (jr @ d.qvel)
        d.ctrl[:] = np.clip(d.qfrc_bias + jp.T @ F + jr.T @ M - 1.0 * d.qvel, -L.TAU_MAX, L.TAU_MAX)
        mujoco.mj_step(m, d)
    return d


def section_band() -> None:
    m = mujoco.MjModel.from_xml_path(L.SCENE_PATHS["rod_on_table"])
    sen = SimTactileSensor(m, SensorParams(border_sensitivity=1.0, noise_std_n=0.0, drift_n_per_s=0.0))
    print("band of the rod pressed along {s}x (rows lit per column, mean over the 14 columns)")
    # {s}x = world y, {s}y = world x: a world-x offset of the setpoint moves the rod along {s}y
    for name, off, under in (("centred (between rows 2, 3)", 0.0, [2, 3]),
                             ("along the centre of row 2", L.CELL_PITCH_M / 2, [2])):
        d = press(m, 5.5, offset=(off, 0.0))
        f = sen.cell_forces(d)
        lit = f > max(0.05, 0.05 * f.max())
        outside = 1.0 - f[under].sum() / f.sum()
        rows = f.sum(axis=1) / f.sum()
        print(f"  {name}: F {f.sum():.2f} N, rows lit {lit.sum(axis=0).mean():.2f} "
              f"(min {lit.sum(axis=0).min()}, max {lit.sum(axis=0).max()}), load outside the rows "
              f"under the rod {100 * outside:.0f} %, row shares {np.round(rows, 3).tolist()}")


def _runs(**kw):
    return {seed: run_task("edge-servo", 14.0, seed=seed, **kw) for seed in range(5)}


def section_std(runs=None) -> None:
    runs = runs or _runs()
    print("steady-state std over the last 4 s of edge-servo (mm)")
    zs, cs = [], []
    for seed, r in runs.items():
        h = r.loop.history
        late = h.t[: h.n] > h.t[h.n - 1] - 4.0
        s = h.s_hat[: h.n][late]
        zmp_x, coc_x = s[:, 3], s[:, 3] + s[:, 0]  # edge formation, a1 = 1: ZMP_x = CoC_x - CoP_x
        zs.append(zmp_x.std())
        cs.append(coc_x.std())
        print(f"  seed {seed}: ZMP_x std {zmp_x.std():.3f}, CoC_x std {coc_x.std():.3f}, "
              f"CoP_x std {s[:, 0].std():.3f}, CoC_x distinct values {len(np.unique(np.round(coc_x, 6)))}")
    print(f"  mean: ZMP_x std {np.mean(zs):.3f}, CoC_x std {np.mean(cs):.3f}")


def section_settle(label="defaults", **kw) -> None:
    runs = _runs(**kw)
    print(f"edge-servo 14 s, {label}")
    for seed, r in runs.items():
        m = r.metrics()
        f = m["final"]
        print(f"  seed {seed}: settle {m['settle_time_s'] if m['settle_time_s'] is None else round(m['settle_time_s'], 2)} s, "
              f"alpha_z {f['alpha_z']['value']:.4f}, f {f['f']['value']:.3f}, CoP_y {f['CoP_y']['value']:.3f}, "
              f"max force {m['max_force_n']:.2f}, lost {m['contact_lost']}, safety {m['safety']['state']}")
    return runs


def section_mismatch() -> None:
    import backends.sim as sim

    presets = getattr(sim, "MISMATCH_PRESETS", {})
    if not presets:
        print("no mismatch presets in this version")
        return
    for name in presets:
        section_settle(f"plant mismatch {name!r}", mismatch=name)


def main(argv: list[str]) -> int:
    which = argv or ["cop", "band", "std", "settle", "mismatch"]
    for w in which:
        if w == "cop":
            section_cop()
        elif w == "band":
            section_band()
        elif w == "std":
            section_std()
        elif w == "settle":
            section_std(section_settle())
        elif w == "mismatch":
            section_mismatch()
        else:
            print(f"unknown section {w!r}")
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
