"""The control loop: 1 kHz Cartesian impedance, 100 Hz tactile servo, task phases, safety.

One tick (``ControlLoop.tick``), every ``backend.dt`` = 1 ms:

    state  = backend.read_state()                       joint state
    kin    = impedance.kinematics(q, qd)                 FK of {s} (Pinocchio, the controller's model)
    frame  = backend.poll_tactile()                      new tactile image? (100 Hz)
      -> features (§3), s_hat = J_inv s (§4), task phase, servo law -> x_des (§5)
    safety.check(...)                                    force, workspace, joints, watchdog
    tau    = impedance.compute(q, qd, x_des)             eq. 1
    backend.command_torque(tau); backend.step()

Phases: "approach" (guarded move along {s}z until the force exceeds the contact threshold),
"servo" (the preset's phases in order), "hold" (safety or operator stop: pose frozen, tactile
command zeroed), "paused" (operator: pose frozen). Losing contact while servoing returns to a
guarded approach from where the arm is.

Operator commands (``set_setpoint``, ``set_projection``, ...) are validated here and raise
``ValueError`` with a message; a refused command changes nothing.

A backend that raises ``BackendError`` (lost link, device error) puts the loop on hold with the
error as the reason; the tick goes on (the hold commands the measured pose) and the hold clears
once the backend answers again. Section numbers (§) are those of docs/method.md.
"""
from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field

import numpy as np

from console import features as features_mod
from console import impedance as impedance_mod
from console import robot
from console import servo as servo_mod
from console.backend import Backend, BackendError
from console.features import FeatureExtractor, FeatureParams, TactileFeatures
from console.impedance import CartesianImpedance, ImpedanceParams
from console.jacobian import SHAT_NAMES, transform_features
from console.pacer import Pacer
from console.presets import SETPOINT_RANGES, TaskPreset, check_setpoint
from console.safety import SafetyLimits, SafetyMonitor
from console.servo import Pose, ServoGains, TactileServo
from console.states import ESTOP, FORMATION_MODES, HOLD, OK, PHASES
LOST_FRAMES = 5  # consecutive no-contact frames (50 ms) while servoing that count as a lost contact


def formation_of(feats: TactileFeatures, mode: str) -> str:
    """The contact formation the loop acts on: the features' own ("auto") or the operator's."""
    if not feats.in_contact:
        return "none"
    return feats.formation if mode == "auto" else mode


def features_to_shat(feats: TactileFeatures, mode: str, a1: int, a2: int, s_des: np.ndarray,
                     s: np.ndarray, out: np.ndarray) -> bool:
    """s = (CoP, f, CoC, alpha) of one frame, then s_hat = J_inv s into ``out`` (docs/method.md
    §4); returns whether the frame counts as an edge. Also used by the replay to recompute
    s_hat from recorded frames."""
    s[0], s[1], s[2] = feats.cop[0], feats.cop[1], feats.force
    s[3], s[4], s[5] = feats.coc[0], feats.coc[1], feats.alpha
    edge = formation_of(feats, mode) == "edge"
    # J_inv switches: the phase's a1/a2 apply once an edge is seen (ZMP seed: a1 = 0 until
    # the edge is long enough to measure); forced by the operator's formation mode.
    transform_features(s, a1 if edge else 0, a2 if edge else 0, out=out)
    if not edge:  # alpha_z is defined only for an elongated contact: no error from it
        out[5] = s_des[5] if np.isfinite(s_des[5]) else 0.0
    return edge


@dataclass
class TimingStats:
    """Compute time of each tick (and lateness when paced to the wall clock), bounded ring."""

    capacity: int = 200_000
    compute_s: np.ndarray = field(init=False)
    late_s: np.ndarray = field(init=False)
    n: int = 0
    overruns: int = 0  # ticks that started more than one period late

    def __post_init__(self) -> None:
        self.compute_s = np.zeros(self.capacity)
        self.late_s = np.zeros(self.capacity)

    def add(self, compute: float, late: float, period: float) -> None:
        i = self.n % self.capacity
        self.compute_s[i] = compute
        self.late_s[i] = late
        self.n += 1
        if late > period:
            self.overruns += 1

    def summary(self) -> dict[str, float]:
        k = min(self.n, self.capacity)
        if k == 0:
            return {"ticks": 0}
        c, l = self.compute_s[:k], self.late_s[:k]
        return {
            "ticks": self.n,
            "compute_mean_us": float(c.mean() * 1e6),
            "compute_p99_us": float(np.percentile(c, 99) * 1e6),
            "compute_max_us": float(c.max() * 1e6),
            "late_p99_ms": float(np.percentile(l, 99) * 1e3),
            "late_max_ms": float(l.max() * 1e3),
            "overruns": self.overruns,
        }


@dataclass
class History:
    """Per tactile frame: time, s_hat, setpoint, active columns, phase; preallocated."""

    capacity: int
    t: np.ndarray = field(init=False)
    s_hat: np.ndarray = field(init=False)
    s_des: np.ndarray = field(init=False)
    active: np.ndarray = field(init=False)
    phase: np.ndarray = field(init=False)  # index into PHASES
    contact: np.ndarray = field(init=False)
    n: int = 0

    def __post_init__(self) -> None:
        c = self.capacity
        self.t = np.zeros(c)
        self.s_hat = np.zeros((c, 6))
        self.s_des = np.full((c, 6), np.nan)
        self.active = np.zeros((c, 6), dtype=bool)
        self.phase = np.zeros(c, dtype=np.int8)
        self.contact = np.zeros(c, dtype=bool)

    def add(self, t: float, s_hat: np.ndarray, s_des: np.ndarray, active: np.ndarray,
            phase: int, contact: bool) -> None:
        if self.n >= self.capacity:  # keep the newest: shift by half (rare, bounded memory)
            h = self.capacity // 2
            for a in (self.t, self.s_hat, self.s_des, self.active, self.phase, self.contact):
                a[:h] = a[self.n - h:self.n]
            self.n = h
        i = self.n
        self.t[i] = t
        self.s_hat[i] = s_hat
        self.s_des[i] = s_des
        self.active[i] = active
        self.phase[i] = phase
        self.contact[i] = contact
        self.n += 1


class ControlLoop:
    """Owns the controller state and runs ticks against a backend."""

    def __init__(self, backend: Backend, preset: TaskPreset, *,
                 gains: ServoGains | None = None, impedance: ImpedanceParams | None = None,
                 features: FeatureParams | None = None, safety: SafetyLimits | None = None,
                 history_s: float = 600.0):
        for kernels in (features_mod, impedance_mod, servo_mod):
            kernels.warm_up()  # load the compiled kernels now, not as a late tick mid-run
        self.backend = backend
        self.dt = backend.dt
        self.model = robot.controller_model()
        self.impedance = CartesianImpedance(
            self.model, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN,
            robot.Q_MAX, robot.Q_HOME, impedance)
        self.servo = TactileServo(gains, dt=1.0 / backend.tactile_rate_hz)
        self.extractor = FeatureExtractor(params=features or FeatureParams())
        limits = safety or SafetyLimits(max_force_n=preset.max_force_n)
        self.safety = SafetyMonitor(limits, robot.Q_MIN.copy(), robot.Q_MAX.copy(), robot.QD_MAX.copy())
        self.timing = TimingStats()
        self.history = History(int(history_s * backend.tactile_rate_hz) + 16)
        self.x_des = Pose()
        self.backend_error = ""  # the message of the last BackendError, until the backend answers
        self.s_hat = np.zeros(6)
        self._s = np.zeros(6)
        self.features: TactileFeatures | None = None
        self.last_frame: np.ndarray | None = None
        self.load_preset(preset)

    # -- task state ----------------------------------------------------------------------
    def load_preset(self, preset: TaskPreset) -> None:
        """Start ``preset`` from the backend's current state (approach phase)."""
        self.preset = preset
        self.safety.limits.max_force_n = preset.max_force_n
        self.phase_index = 0
        self._apply_phase()
        self.contact_lost = False
        self.lost_events: list[float] = []
        self.lost_count = 0
        self.servo_start_t: float | None = None
        self.frames = 0
        self.max_force = 0.0
        self.max_true_force = 0.0
        self.paused = False
        self._last_frame_t = None
        st = self.backend.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        self.x_des.assign(kin.p, kin.R)
        self._start_approach(st.t, kin.p, kin.R)

    def _apply_phase(self) -> None:
        ph = self.preset.phases[self.phase_index]
        self.s_des = ph.s_des.copy()
        self.P = ph.P.copy()
        self.a1, self.a2 = ph.a1, ph.a2
        self.formation_mode = ph.formation
        self.phase_name = ph.name

    def _start_approach(self, t: float, p: np.ndarray, R: np.ndarray) -> None:
        self.phase = "approach"
        self._approach_t0 = t
        self._approach_p0 = p.copy()
        self._approach_dir = R[:, 2].copy()  # {s}z in {g}: towards the object

    def _start_servo(self, t: float, p: np.ndarray, R: np.ndarray, bumpless: bool = False) -> None:
        """Servo from the setpoint (p, R); ``bumpless`` keeps pressing as the approach did."""
        self.phase = "servo"
        self.servo.reset(p, R, bumpless=bumpless)
        if self.servo_start_t is None:
            self.servo_start_t = t

    # -- operator commands (validated; a refused command changes nothing) ------------------
    def set_setpoint(self, name: str, value: float) -> None:
        v = check_setpoint(name, value)  # raises for unknown names and out-of-range values
        self.s_des[SHAT_NAMES.index(name)] = v

    def set_projection(self, feature: str, axis: str, on: bool) -> None:
        """Toggle P[feature, axis]. A feature switched on without a setpoint keeps its
        current value as setpoint (it holds where it is)."""
        self.P.set(feature, axis, on)  # raises for disallowed or conflicting entries
        i = SHAT_NAMES.index(feature)
        if on and not np.isfinite(self.s_des[i]):
            lo, hi = SETPOINT_RANGES[feature]
            self.s_des[i] = float(np.clip(self.s_hat[i], lo, hi))

    def set_switches(self, a1: int | None = None, a2: int | None = None) -> None:
        for name, v in (("a1", a1), ("a2", a2)):
            if v is not None and v not in (0, 1):
                raise ValueError(f"{name} must be 0 or 1, got {v!r}")
        self.a1 = self.a1 if a1 is None else int(a1)
        self.a2 = self.a2 if a2 is None else int(a2)

    def set_formation_mode(self, mode: str) -> None:
        if mode not in FORMATION_MODES:
            raise ValueError(f"formation mode must be one of {', '.join(FORMATION_MODES)}, got {mode!r}")
        self.formation_mode = mode

    def emergency_stop(self, reason: str = "operator EMERGENCY STOP") -> None:
        self.safety.trip(reason)
        self._freeze()

    def rearm(self) -> tuple[bool, str]:
        st = self.backend.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        ok, msg = self.safety.rearm(st.q, kin.p, self.features.force if self.features else 0.0)
        if ok:
            self.x_des.assign(kin.p, kin.R)
            if self._in_contact():
                self._start_servo(st.t, kin.p, kin.R)
            else:
                self._start_approach(st.t, kin.p, kin.R)
        return ok, msg

    def set_paused(self, paused: bool) -> None:
        if paused and not self.paused:
            self._freeze()
        if not paused and self.paused:
            st = self.backend.read_state()
            kin = self.impedance.kinematics(st.q, st.qd)
            if self.phase == "servo":
                self.servo.reset(kin.p, kin.R)
            else:
                self._start_approach(st.t, kin.p, kin.R)
        self.paused = paused

    def _freeze(self) -> None:
        st = self.backend.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        self.x_des.assign(kin.p, kin.R)
        self.servo.reset(kin.p, kin.R)

    def _in_contact(self) -> bool:
        return self.features is not None and self.features.in_contact

    @property
    def holding(self) -> bool:
        return self.safety.state != OK or self.paused

    # -- the tick ---------------------------------------------------------------------------
    def tick(self) -> None:
        """One control period; a ``BackendError`` holds the pose and is reported, never raised."""
        try:
            self._tick()
        except BackendError as e:
            self._backend_failed(str(e))

    def _backend_failed(self, msg: str) -> None:
        self.backend_error = msg
        self.safety.hold(f"backend: {msg}")
        try:  # hold where the arm is, if the state can still be read
            st = self.backend.read_state()
            kin = self.impedance.kinematics(st.q, st.qd)
            self.x_des.assign(kin.p, kin.R)
            self.servo.reset(kin.p, kin.R)
            self.backend.command_torque(self.impedance.torque(st.q, st.qd, kin.p, kin.R))
            self.backend.step()
        except BackendError:
            pass

    def _tick(self) -> None:
        b = self.backend
        st = b.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        if self.backend_error:  # the backend answers again: release its hold
            self.backend_error = ""
            if self.safety.state == HOLD and self.safety.reason.startswith("backend:"):
                self.safety.release_hold()
        frame = b.poll_tactile()
        if frame is not None:
            self._on_frame(st.t, frame.pressure, kin.p, kin.R)
        elif (self.phase == "servo" and self._last_frame_t is not None
              and st.t - self._last_frame_t > self.safety.limits.tactile_timeout_s):
            self.safety.hold(f"no tactile frame for {1e3 * (st.t - self._last_frame_t):.0f} ms")
        if self.safety.state == OK and not self.paused and self.phase == "approach":
            self._approach_step(st.t)
        force = self.features.force if self.features is not None else 0.0
        prev = self.safety.state
        if self.safety.check(st.q, kin.p, force, st.qd) == ESTOP and prev != ESTOP:
            self.x_des.assign(kin.p, kin.R)
            self.servo.reset(kin.p, kin.R)
        tau = self.impedance.torque(st.q, st.qd, self.x_des.p, self.x_des.R)
        b.command_torque(tau)
        b.step()

    def _approach_step(self, t: float) -> None:
        pre = self.preset
        travel = pre.approach_speed_mm_s * 1e-3 * (t - self._approach_t0)
        if travel > pre.approach_max_travel_mm * 1e-3:
            self.safety.hold(f"no contact within {pre.approach_max_travel_mm:.0f} mm of approach")
            return
        self.x_des.p[:] = self._approach_p0 + travel * self._approach_dir

    def _on_frame(self, t: float, pressure: np.ndarray, p: np.ndarray, R: np.ndarray) -> None:
        self._last_frame_t = t
        try:
            feats = self.extractor.extract(pressure)
        except ValueError as e:  # a bad frame: keep the last setpoint, count it
            self.safety.frame_bad(str(e))
            if self.safety.state == HOLD:
                self._freeze()
            return
        self.safety.frame_ok()
        self.features = feats
        self.last_frame = pressure
        self.frames += 1
        self.max_force = max(self.max_force, feats.force)
        tf = self.backend.truth().get("contact_force_n") if self.backend.is_simulation else None
        if tf is not None:
            self.max_true_force = max(self.max_true_force, tf)

        edge = features_to_shat(feats, self.formation_mode, self.a1, self.a2, self.s_des, self._s, self.s_hat)

        if not self.holding:
            self._advance(t, feats, edge, p, R)
        phase_code = PHASES.index("hold" if self.safety.state != OK else ("paused" if self.paused else self.phase))
        self.history.add(t, self.s_hat, self.s_des, self.P.matrix.any(axis=0), phase_code, feats.in_contact)

    def _advance(self, t: float, feats: TactileFeatures, edge: bool, p: np.ndarray, R: np.ndarray) -> None:
        """Phase logic and the servo law for one frame (not while holding)."""
        if self.phase == "approach":
            if feats.force > self.preset.contact_force_n:
                self._start_servo(t, self.x_des.p, self.x_des.R, bumpless=True)
            return
        if not feats.in_contact:
            self.lost_count += 1
            if self.lost_count >= LOST_FRAMES:  # contact lost: guarded approach from here
                self.contact_lost = True
                self.lost_events.append(t)
                self._start_approach(t, p, R)
            return
        self.lost_count = 0
        ph = self.preset.phases[self.phase_index]
        if ph.until == "edge" and edge and self.phase_index + 1 < len(self.preset.phases):
            self.phase_index += 1
            self._apply_phase()
            self.servo.reset(self.x_des.p, self.x_des.R, bumpless=True)
        try:
            x = self.servo.update(self.s_hat, self.s_des, self.P, p, R)
        except ValueError as e:  # e.g. an active feature without a setpoint: hold, say why
            self.safety.hold(str(e))
            self._freeze()
            return
        self.x_des.assign(x.p, x.R)

    def _formation(self, feats: TactileFeatures) -> str:
        return formation_of(feats, self.formation_mode)

    # -- running ------------------------------------------------------------------------------
    def run(self, duration_s: float, realtime: bool = False, hook=None, hook_every: int = 4) -> None:
        """Run ``duration_s`` of backend time, as fast as possible or paced to the wall clock.

        ``hook()``, if given, is called after every ``hook_every``-th tick, outside the timed
        tick (a recorder copying the state, ``console.record.LoopPublisher``)."""
        n = int(round(duration_s / self.dt))
        period = self.dt
        clock, tick, record = time.perf_counter, self.tick, self.timing.add
        if not realtime and hook is None:  # lockstep, as fast as possible
            for _ in range(n):
                start = clock()
                tick()
                record(clock() - start, 0.0, period)
            return
        if not realtime:
            for i in range(n):
                start = clock()
                tick()
                record(clock() - start, 0.0, period)
                if i % hook_every == 0:
                    hook()
            return
        gc_was_on = gc.isenabled()
        gc.disable()  # a full collection can pause for milliseconds: young generation once a second
        pacer = Pacer(period)
        for i in range(n):
            if i % 1000 == 500:
                gc.collect(0)
            late = pacer.wait()
            start = clock()
            tick()
            record(clock() - start, late, period)
            if hook is not None and i % hook_every == 0:
                hook()
            pacer.done()
        if gc_was_on:
            gc.enable()
