"""The bench's timing helpers: a paced call happens once a period, the console rows say both
ratios (no test asserts how long anything takes: benchmarks report)."""
import time

import numpy as np

from console.runs.bench import console_rows
from console.runtime.timing import cost_us, paced_cost_us


def test_a_paced_call_starts_a_period_each():
    starts = []
    t0 = time.perf_counter()
    us = paced_cost_us(lambda: starts.append(time.perf_counter()), 20, period_s=0.002)
    wall = time.perf_counter() - t0
    assert len(starts) == 21  # one warm-up call, then one per period
    # the k-th paced call never starts before its period (a late one is followed by an early
    # one: the pacer keeps to its schedule, as the control process's 1 kHz clock does)
    since = np.asarray(starts[2:]) - starts[1]
    assert np.all(since >= 0.002 * np.arange(1, 20) - 1e-4), since
    assert wall >= 19 * 0.002
    assert 0.0 < us < 2000.0 and np.isfinite(us)


def test_back_to_back_calls_do_not_wait():
    calls = []
    cost_us(lambda: calls.append(1), 50)
    assert len(calls) == 51


def test_console_rows_give_the_paced_ratio_beside_the_issues():
    res = {"loop": {"compute_mean_us": 150.0, "tick_mean_us": 120.0, "over_1ms_share": 0.001}}
    rows = console_rows(res, 40.0, 120.0)
    text = "\n".join(rows)
    assert "3.8x 40 us" in text and "NOT met" in text  # the issue's own ratio, judged as it says
    assert "1.25x the headless tick paced at 1 kHz, 120 us" in text
    assert "paced" not in "\n".join(console_rows(res, 40.0))  # without a paced figure: not printed


def test_the_stage_timings_leave_the_servoing_loop_as_it_was():
    """``tactile-console bench`` times the servo law, the features and the safety check on copies:
    3000 servo updates with one error on the live loop wound its integral up and moved its
    setpoint 11.9 mm, and the whole tick was then timed on an arm heading there."""
    from console.cli import backend_factory
    from console.runs.bench import stage_costs

    costs, loop = stage_costs(backend_factory("sim"), n=3000)
    assert {"whole tick (mean)", "servo law (per frame)", "mj_step (per tick)", "sensor sample (per frame)"} <= set(costs)
    st = loop.backend.read_state()
    kin = loop.impedance.kinematics(st.q, st.qd)
    offset = kin.R.T @ (loop.servo.ref.p - kin.p)  # the setpoint from the pad, in {s}
    assert np.linalg.norm(offset[:2]) < 2e-3  # beside the pad: no lateral wind-up
    assert 2e-3 < offset[2] < 8e-3  # into the rod by the spring's press for 5 N (1000 N/m), not lifted
    loop.run(0.3)
    assert loop.features.in_contact and abs(loop.features.force - 5.0) < 1.0  # still servoing at 5 N
