"""The edge-contact paper's experiments A-C as tasks, measured against ground truth (docs/method.md §6),
and the task parameters' validation on the command line."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from console.cli import backend_factory
from console.law.estimators import ellipse_from_rolling, rolling_contact_curve, step_response
from backends.sim_model import TABLE_TOP_Z
from console.tasks.presets import Wave, load_preset, task_params
from console.runs.results_zmp import step_settled
from console.runs.runner import run_task

ROOT = Path(__file__).resolve().parent.parent


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "console", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


# -- task parameters ------------------------------------------------------------------------------------
def test_parameters_are_declared_with_ranges():
    p = task_params("align-edge")["initial_misalignment_deg"]
    assert p.lo == 0.0 and p.hi >= 30.0 and p.unit == "deg"
    pre = load_preset("align-edge", {"initial_misalignment_deg": "30"})
    assert pre.start.rot_deg[1] == 30.0 and pre.values["initial_misalignment_deg"] == 30.0


@pytest.mark.parametrize("args, message", [
    (["--set", "initial_misalignment_deg=50"], "initial_misalignment_deg = '50' is not valid; valid: [0, 35] deg"),
    (["--set", "initial_misalignment_deg=abc"], "initial_misalignment_deg = 'abc' is not valid"),
    (["--set", "no_such=1"], "unknown task parameter 'no_such' for task align-edge; valid: force_n"),
    (["--set", "novalue"], "--set takes NAME=VALUE"),
])
def test_bad_set_is_refused_naming_the_parameter(args, message):
    p = _cli("run", "--task", "align-edge", "--duration", "1", *args)
    assert p.returncode == 2, p.stderr
    assert message in p.stderr and "Traceback" not in p.stderr
    assert "simulated" not in p.stdout


def test_params_file_task_table(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[task]\ninitial_misalignment_deg = 99\n")
    p = _cli("run", "--task", "align-edge", "--duration", "1", "--params", str(bad))
    assert p.returncode == 2 and "initial_misalignment_deg = 99 is not valid; valid: [0, 35] deg" in p.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text("[task]\ninitial_misalignment_deg = = 3\n")
    p = _cli("run", "--task", "align-edge", "--duration", "1", "--params", str(broken))
    assert p.returncode == 2 and "broken.toml" in p.stderr and "Traceback" not in p.stderr


# -- estimators on synthetic data ---------------------------------------------------------------------
def test_ellipse_from_its_rolling_curve():
    phi = np.linspace(-0.15, 0.15, 301)
    x, z = rolling_contact_curve(0.030, 0.011, phi)
    rng = np.random.default_rng(0)
    est = ellipse_from_rolling(x + rng.normal(0, 2e-5, x.size), z + rng.normal(0, 1e-5, z.size))
    assert est["major_mm"] == pytest.approx(60.0, rel=0.01)
    assert est["minor_mm"] == pytest.approx(22.0, rel=0.005)
    with pytest.raises(ValueError, match="did not lift"):
        ellipse_from_rolling(np.linspace(-1e-3, 1e-3, 50), np.full(50, 0.022))


def test_wave_starts_at_its_phase():
    """Task C's roll starts lying flat: its CoP_x wave starts a quarter period in, at the centre."""
    w = Wave.from_dict({"feature": "CoP_x", "shape": "triangle", "amplitude": 18.0, "period_s": 40.0, "phase": 0.25})
    assert [w.value(t) for t in (0.0, 10.0, 20.0, 30.0, 40.0)] == pytest.approx([0.0, 18.0, 0.0, -18.0, 0.0])
    assert Wave.from_dict({"feature": "CoP_x", "shape": "triangle", "amplitude": 1.0}).value(0.0) == -1.0
    with pytest.raises(ValueError, match="wave phase"):
        Wave.from_dict({"feature": "CoP_x", "phase": 1.0})


def test_step_response_of_a_second_order_system():
    t = np.linspace(0, 5, 5001)
    w, z = 4.0, 0.5
    wd = w * np.sqrt(1 - z * z)
    y = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    m = step_response(t, y, 0.0, 0.0, 1.0)
    assert m["overshoot_pct"] == pytest.approx(100 * np.exp(-np.pi * z / np.sqrt(1 - z * z)), abs=0.2)
    assert 0.2 < m["rise_time_s"] < 0.5 and m["steady_state_error"] == pytest.approx(0.0, abs=1e-3)



def test_a_step_that_ends_outside_its_band_is_not_settled():
    """Settled means inside the band (5 % of the step) to the end, over at least the window's
    last 10 %: a response that drifts back into the band at its last sample only (e_ss outside
    the band, as step-coc-force's CoP_y +2.5 mm step once read: e_ss 0.15 against 0.125) is not."""
    t = np.linspace(0.0, 2.85, 286)
    y = 2.5 * (1.0 - np.exp(-t / 0.2)) - 0.15  # stays 0.15 short of the 2.5 mm step ...
    y[-1] = 2.5 - 0.1  # ... and one sample inside the 0.125 band at the end
    m = step_response(t, y, 0.0, 0.0, 2.5)
    assert m["steady_state_error"] == pytest.approx(0.15, abs=0.01)
    assert m["settling_time_s"] is None
    s = {"feature": "CoP_y", "size": 2.5, "rise_time_s": 0.5, "overshoot_pct": 0.0, **m}
    assert not step_settled(s)
    assert not step_settled(dict(s, settling_time_s=2.84))  # the old verdict's numbers
    # the same step that stays in the band over the tail settles, where it entered the band
    y2 = 2.5 * (1.0 - np.exp(-t / 0.2))
    m2 = step_response(t, y2, 0.0, 0.0, 2.5)
    assert m2["settling_time_s"] == pytest.approx(0.2 * np.log(20.0), abs=0.02)
    assert step_settled(dict(s, **m2))
    # inside the band only in the tail's second half: not settled either
    y3 = y2.copy()
    y3[: int(0.95 * t.size)] -= 0.2
    assert step_response(t, y3, 0.0, 0.0, 2.5)["settling_time_s"] is None

# -- the experiments ------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("angle", [10.0, 20.0, 30.0])
def test_align_edge_aligns_where_the_baseline_does_not(angle):
    sim = backend_factory("sim")
    prop = run_task(load_preset("align-edge", {"initial_misalignment_deg": angle}), 25.0, sim).metrics()
    base = run_task(load_preset("align-edge-baseline", {"initial_misalignment_deg": angle}), 25.0, sim).metrics()
    assert prop["aligned"] and abs(prop["final_zmp_x_mm"]) < 0.5 and prop["final_misalignment_deg"] < 3.0
    assert not prop["contact_lost"] and prop["safety"]["state"] == "ok"
    assert not base["aligned"] and base["final_misalignment_deg"] > 5.0


@pytest.mark.slow
@pytest.mark.parametrize("speed, duration", [(2.7, 170.0), (10.0, 50.0)])
def test_rod_explore_estimates_the_stiffness_along_300_mm(speed, duration):
    r = run_task(load_preset("rod-explore", {"slide_speed_mm_s": speed}), duration, backend_factory("sim"))
    m = r.metrics()
    prof = m["stiffness_profile"]
    assert m["explored_mm"] >= 295.0 and not m["contact_lost"]
    assert m["stiffness_within_10pct_share"] >= 0.9, list(zip(prof["estimate_n_per_mm"], prof["truth_n_per_mm"]))
    assert prof["truth_n_per_mm"][0] > 10.0 and prof["truth_n_per_mm"][-1] < 0.25  # about 15 -> 0.15 N/mm
    s = r.loop.history.series()
    sel = (s["step"] == 2) & s["contact"]
    assert np.abs(s["s_hat"][sel, 2] - s["s_des"][sel, 2]).max() <= 1.0
    json.dumps(m["stiffness_profile"])  # the metrics JSON keys as the issue names them


@pytest.fixture(scope="module")
def roll_ellipse_seed4(tmp_path_factory):
    """``tactile-console run --task roll-ellipse --seed 4 --metrics m.json``: the task's own
    duration (its run_duration_s: the roll, then the table touch)."""
    out = tmp_path_factory.mktemp("roll") / "m.json"
    p = _cli("run", "--task", "roll-ellipse", "--seed", "4", "--metrics", str(out), timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads(out.read_text())


@pytest.mark.slow
def test_roll_ellipse_reconstructs_both_axes_within_2_percent(roll_ellipse_seed4):
    """The paper reconstructs the 60 x 22 mm ellipse to 98 %. The section comes from the contact
    point cloud alone: heights from the table the pad touches after the roll (not the scene's
    table), the lowest contacts = the minor axis, the climb of the contact (the section turned
    by about 11-14 deg each way, the pad lifted 3.5-3.8 mm) = the major axis. The force stays
    near 5 N (100 ms means), the contact is never lost, and the section really turned (not a
    pad sliding over it: docs/method.md §6, task C)."""
    m = roll_ellipse_seed4
    assert m["sim_time_s"] == pytest.approx(load_preset("roll-ellipse").run_duration_s, abs=0.01)
    assert not m["contact_lost"] and m["safety"]["state"] == "ok"
    assert m["table_height_m"] == pytest.approx(TABLE_TOP_Z, abs=1e-4)  # the touch found the table
    assert max(m["ellipse_axes_error_pct"]) <= 2.0, m["ellipse_axes_mm"]
    assert m["ellipse_axes_true_mm"] == [60.0, 22.0]
    assert min(m["roll_angle_deg"]) >= 10.0, m["roll_angle_deg"]
    assert m["roll_force_max_dev_n"] <= 1.0  # 100 ms means


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the WTS-0614 is 47.6 mm long: with the pad level (the paper's P) the "
                   "CoP sits s + int w (>= half the pad's travel) off centre, so 24 mm each way without slip needs "
                   "it 29.5 mm off centre, and slip adds travel only by turning the section less (docs/method.md §6); the "
                   "pad's edge allows about 19 mm of travel in all (docs/method.md §6, task C)")
def test_roll_ellipse_travels_as_the_paper(roll_ellipse_seed4):
    """The paper's pad travels about 24 + 24 mm (issue 21: roll_travel_mm >= 40)."""
    assert roll_ellipse_seed4["roll_travel_mm"] >= 40.0
