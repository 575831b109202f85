"""The control loop: 1 kHz Cartesian impedance, 100 Hz tactile servo, task phases, safety.

One tick (``ControlLoop.tick``), every ``backend.dt`` = 1 ms:

    state  = backend.read_state()                       joint state
    kin    = impedance.kinematics(q, qd)                 FK of {s} (console/model/chain.py, compiled)
    frame  = backend.poll_tactile()                      new tactile image? (100 Hz)
      -> features (§3), s_hat = J_inv s (§4), task phase, servo law -> x_des (§5)
    safety.check(...)                                    force, workspace, joints, watchdog
    tau    = impedance.compute(q, qd, x_des)             eq. 1
    backend.command_torque(tau); backend.step()

(the command through the robot's control interface, ``console/runtime/control_interface.py``:
eq. 1's torque as above, or a joint position target every command cycle for a
position-controlled arm)

On a device clock (FRI, ``paced_by_device``) the tick starts with ``backend.step()`` (the wait
for the robot's packet), and the frame and the setpoint's motion (approach, task controller,
jog) come after ``command_torque``: the packet's answer waits only for the state, the
kinematics, safety and eq. 1, and x_des moves for the next tick (§8).

Phases: "approach" (guarded move along {s}z until the force exceeds the contact threshold),
"servo" (the preset's phases in order), "hold" (safety or operator stop: pose frozen, tactile
command zeroed), "paused" (operator: pose frozen). Losing contact while servoing returns to a
guarded approach from where the arm is.

Operator commands (``set_setpoint``, ``set_projection``, ...) are validated here and raise
``ValueError`` with a message; a refused command changes nothing. A new setpoint, servo gain or
impedance is a target the loop ramps to at the rates of ``RampLimits`` (console/runtime/ramp.py,
§9): s_des is the operator's setpoint, ``s_ref`` the reference the servo follows on its way
there; ``target_gains`` and ``target_impedance`` are what the operator set.

A backend that raises ``BackendError`` (lost link, device error) puts the loop on hold with the
error as the reason; the tick goes on (the hold commands the measured pose) and the hold clears
once the backend answers again, or, for a latched error (a hardware fault, §9), once the
operator re-arms and the backend agrees (``Backend.rearm``).

On hardware the loop runs unchanged: a backend whose robot compensates gravity
(``compensates_gravity``) gets eq. 1 without g(q); one that closes the impedance loop itself
(``wants_pose``) also gets x_des with the stiffness every tick (``command_pose``). While paused
the operator may jog x_des in small Cartesian steps (``jog``), rate-limited and inside the
workspace box (§9). Section numbers (§) are those of docs/method.md.

This module holds the controller's state machine (``ControlLoop``); its parts live beside it
and are re-exported here (``__all__``): a frame's s_hat (``shat.py``), a preset's gains and
impedance (``preset_params.py``), the start move and the jog (``motion.py``), the frame record
(``history.py``), tick timing (``timing.py``), the driver that runs ticks (``driver.py``). The
loop reads ground truth only through ``truth`` (console/runtime/truth.py; None on hardware),
for the ``max_true_force`` statistic.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from pinocchio import exp3 as pin_exp3, log3 as pin_log3

from console.law import impedance as impedance_mod
from console.law import safety as safety_mod
from console.law import servo as servo_mod
from console.law.approach import LineHold
from console.law.hybrid import HybridExplorer
from console.law.impedance import CartesianImpedance, ImpedanceParams
from console.law.safety import SafetyLimits, SafetyMonitor
from console.law.servo import SIGN_MATRIX, Pose, ServoGains, TactileServo
from console.law.states import ESTOP, FORMATION_MODES, HOLD, OK, PHASE_CODE
from console.model import features as features_mod
from console.model import gaussian_image as gaussian_image_mod
from console.model.features import FeatureExtractor, FeatureParams, TactileFeatures
from console.model.gaussian_image import GaussianImager
from console.model.jacobian import SHAT_NAMES, TWIST_NAMES
from console.runtime import driver
from console.runtime import history as history_mod
from console.runtime.backend import Backend, BackendError
from console.runtime.control_interface import ControlInterface, make_interface
from console.runtime.history import History
from console.runtime.motion import (JOG_AXES, JOG_MAX_STEP, JOG_SPEED, LIFT_CLEARANCE_M, check_jog, jog_step,
                                    jog_target, lift_over)
from console.runtime.preset_params import gaussian_params, preset_gains, preset_impedance
from console.runtime.ramp import RAMP_EVERY, Ramp, RampLimits
from console.runtime.shat import features_to_shat, formation_of
from console.runtime.timing import TimingStats
from console.runtime.truth import truth_of
from console.tasks.presets import SETPOINT_RANGES, TaskPreset, check_setpoint
from console.tasks.tapping import make_task_controller

__all__ = ["ControlLoop", "LOST_FRAMES", "JOG_AXES", "JOG_MAX_STEP", "JOG_SPEED", "LIFT_CLEARANCE_M", "History",
           "TimingStats", "features_to_shat", "formation_of", "gaussian_params", "lift_over", "preset_gains",
           "preset_impedance"]

LOST_FRAMES = 5  # consecutive no-contact frames (50 ms) while servoing that count as a lost contact


class ControlLoop:
    """Owns the controller state and runs ticks against a backend."""

    def __init__(self, backend: Backend, preset: TaskPreset, *,
                 gains: ServoGains | None = None, impedance: ImpedanceParams | None = None,
                 features: FeatureParams | None = None, safety: SafetyLimits | None = None,
                 history_s: float = 600.0, ramp: RampLimits | None = None, creep: bool | None = None):
        for kernels in (features_mod, impedance_mod, servo_mod, gaussian_image_mod, safety_mod, history_mod):
            kernels.warm_up()  # load the compiled kernels now, not as a late tick mid-run
        self.backend = backend
        self.truth = truth_of(backend)  # the plant's ground truth (a simulation), else None: metrics only
        self.dt = backend.dt
        rd = self.robot = backend.robot_description  # the arm: its model, limits and interface
        self.model = rd.controller_model(backend.sensor_description)  # {s} on the sensor's face
        if impedance is None:
            impedance = preset_impedance(preset)
        if backend.compensates_gravity:  # the KRC adds g(q) itself: do not add it twice
            impedance = replace(impedance, gravity=False)
        self.impedance = CartesianImpedance(
            self.model, rd.sensor_frame, rd.tau_max, rd.q_min, rd.q_max, rd.home_for(backend.sensor_description),
            impedance)
        self.control: ControlInterface = make_interface(rd, backend, self.impedance)  # torque or position
        self.servo = TactileServo(gains if gains is not None else preset_gains(preset),
                                  dt=1.0 / backend.tactile_rate_hz, row_scale=self.control.row_scale)
        # operator changes ramp (console/runtime/ramp.py): the targets, and the values in use
        self.ramp_limits = ramp if ramp is not None else RampLimits()
        self.s_des = np.full(6, np.nan)  # the setpoint (the operator's or the task's)
        self.s_ref = np.full(6, np.nan)  # the servo's reference: s_des, or on a ramp towards it
        g, lim = self.servo.gains, self.ramp_limits
        self.target_gains = replace(g, kp=g.kp.copy(), ki=g.ki.copy())
        ip = self.impedance.params
        self.target_impedance = np.array([ip.k_trans, ip.k_rot, ip.zeta])
        self._impedance_now = self.target_impedance.copy()
        self.setpoint_ramp = Ramp(self.s_des, self.s_ref, lim.setpoint_rates())
        self._gain_ramps = (Ramp(self.target_gains.kp, g.kp, lim.gain_rates("kp")),
                            Ramp(self.target_gains.ki, g.ki, lim.gain_rates("ki")))
        self._impedance_ramp = Ramp(self.target_impedance, self._impedance_now, lim.impedance_rates())
        self._ramps = (self.setpoint_ramp, *self._gain_ramps, self._impedance_ramp)
        self._ramp_k = 0
        self._ramp_on = False  # some ramp is active: stepped every RAMP_EVERY ticks
        self.ticked = False  # a change before the first tick applies at once (nothing moves yet)
        self.extractor = FeatureExtractor(layout=backend.layout, params=features or FeatureParams())
        self.gauss: GaussianImager | None = None  # the §7 feature source, built for a preset that uses it
        self.gauss_features = np.zeros(3)  # S_x, S_y (mm), S_m (grey levels) of the last frame
        # the preset's force limit (N) in the sensor's units (1 for a force sensor; the TacTip's summed mm)
        limits = safety or SafetyLimits(max_force_n=preset.max_force_n * backend.sensor_description.units_per_n)
        self.safety = SafetyMonitor(limits, rd.q_min.copy(), rd.q_max.copy(), rd.qd_max.copy())
        self.timing = TimingStats()
        self.history = History(int(history_s * backend.tactile_rate_hz) + 16)
        self.hybrid = HybridExplorer(rate_hz=backend.tactile_rate_hz, n_joints=rd.n_joints)  # phases with "hybrid" (surface-follow)
        self.line = LineHold(self.dt)  # the guarded approach keeps to its line (§5, the line hold)
        self.x_des = Pose()
        self.backend_error = ""  # the message of the last BackendError, until the backend answers
        self.s_hat = np.zeros(6)
        self._s = np.zeros(6)
        self.features: TactileFeatures | None = None
        self.last_frame: np.ndarray | None = None
        self._jog: tuple[np.ndarray, np.ndarray] | None = None
        self._stepped = False
        # On a device clock a tick waits for the packet first and answers it before anything
        # else: the 50 Hz refresh of damping and null space, a new tactile frame's features and
        # servo step, and the control process's work between ticks all follow the command, so
        # that they never lengthen the answer to a packet (§8); a frame moves x_des 2 ms later.
        self._defer = backend.paced_by_device
        # The approach's creep before the expected touch (§5): on a device by default, where a stiff
        # object's impact is real; the simulation keeps the papers' constant approach speed.
        self.creep = backend.paced_by_device if creep is None else bool(creep)
        self._creep_from_m: float | None = None  # the approach's travel at which the creep starts
        self._approach_p0: np.ndarray | None = None  # the approach line (_start_approach)
        self._approach_dir: np.ndarray | None = None
        self._waits_first = False  # set after a device-clocked loop's first tick
        self._pending_p, self._pending_R = np.zeros(3), np.eye(3)  # a perceived frame's pose (_take_frame)
        self._edge = False
        self.impedance.defer_slow = self._defer
        self.load_preset(preset)

    # -- task state ----------------------------------------------------------------------
    def load_preset(self, preset: TaskPreset) -> None:
        """Start ``preset`` from the backend's current state (approach phase)."""
        self.preset = preset
        self.gauss = None
        if any(ph.features == "gaussian" for ph in preset.phases):
            self.gauss = GaussianImager(self.backend.layout, gaussian_params(preset))
        b = self.backend  # tapping (active touch) on the rig's sensor, else None
        self.task_controller = make_task_controller(preset, self.dt, b.layout, b.robot_description.name,
                                                    b.sensor_description.name)
        self.finished = False  # the task controller is done: headless runs stop early
        self.safety.limits.max_force_n = preset.max_force_n * self.backend.sensor_description.units_per_n
        self.phase_index = 0
        self._apply_phase(backend_time=self.backend.read_state().t)
        self.contact_lost = False
        self.lost_events: list[float] = []
        self.lost_count = 0
        self.servo_start_t: float | None = None
        self.frames = 0
        self._pending_t: float | None = None  # a perceived frame's time, its servo step due next tick
        self.max_force = 0.0
        self.max_true_force = 0.0
        self.paused = False
        self._last_frame_t = None
        st = self.backend.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        self.x_des.assign(kin.p, kin.R)
        self._start_approach(st.t, kin.p, kin.R)

    def _apply_phase(self, backend_time: float) -> None:
        ph = self.preset.phases[self.phase_index]
        if self.phase_index == 0:
            self._taught = np.full(6, np.nan)  # the last latched value of each setpoint (``rescale``)
        self.s_des[:] = ph.s_des  # the task's setpoints: no ramp (in place: the ramp holds this array)
        for name, k in ph.rescale:  # a multiple of the taught target (presets.py checks that one was latched)
            i = SHAT_NAMES.index(name)
            self.s_des[i] = k * self._taught[i]
        self.setpoint_ramp.snap()
        self.P = ph.P.copy()
        self.a1, self.a2 = ph.a1, ph.a2
        self.formation_mode = ph.formation
        self.phase_name = ph.name
        self.feature_source = ph.features
        self.servo.accumulate[:] = [axis in ph.integrate for axis in TWIST_NAMES]
        self._phase_t0 = backend_time
        self._phase_p0: np.ndarray | None = None  # set at the phase's first servo frame (with _phase_t0)
        self._slide_pending = ph.slide is not None
        self.hybrid.configure(ph.hybrid)

    def _start_approach(self, t: float, p: np.ndarray, R: np.ndarray, move=None) -> None:
        """Guarded approach from (p, R): first to the preset's start pose (in free space, only
        the first time) or by a phase's ``move``, then along {s}z until the contact force
        exceeds its threshold."""
        self.phase = "approach"
        self.hybrid.stop()
        self._approach_t0 = t
        st = self.preset.start if move is None else move
        self._move_from = (p.copy(), R.copy())
        if move is not None or (self.servo_start_t is None and not st.is_identity):
            R1 = R @ pin_exp3(np.radians(st.rot_deg))
            p1 = p + 1e-3 * np.asarray(st.offset_mm)
            self._move_to, self._move_s = (p1, R1), st.duration_s
        else:
            self._move_to, self._move_s = (p.copy(), R.copy()), 0.0
        self._approach_p0 = self._move_to[0].copy()
        self._approach_dir = self._move_to[1][:, 2].copy()  # {s}z in {g}: towards the object
        self.line.start(self._approach_p0, self._approach_dir)
        standoff = self.preset.approach_standoff_mm  # from the task's start pose: the run's first approach only
        first = move is None and self.servo_start_t is None
        self._creep_from_m = (max(standoff - self.preset.approach_creep_margin_mm, 0.0) * 1e-3
                              if self.creep and first and standoff is not None else None)
        self._leaving = move is not None  # a phase's move starts in contact: that contact is not the touch

    def _start_servo(self, t: float, p: np.ndarray, R: np.ndarray, bumpless: bool = False) -> None:
        """Servo from the setpoint (p, R); ``bumpless`` keeps pressing as the approach did."""
        self.phase = "servo"
        self.servo.reset(p, R, bumpless=bumpless)
        if self.servo_start_t is None:
            self.servo_start_t = t

    # -- operator commands (validated; a refused command changes nothing) ------------------
    def set_setpoint(self, name: str, value: float) -> None:
        """The operator's setpoint ``name``; the servo's reference ramps to it (``RampLimits``)."""
        v = check_setpoint(name, value)  # raises for unknown names and out-of-range values
        i = SHAT_NAMES.index(name)
        self.s_des[i] = v
        self._arm(self.setpoint_ramp, i)

    def set_setpoints(self, s_des: np.ndarray) -> None:
        """All six setpoints (checked by the caller; NaN = unused), each ramping to its value."""
        self.s_des[:] = s_des
        self._arm(self.setpoint_ramp)

    def set_gains(self, gains: ServoGains) -> None:
        """New servo gains (validated by the caller): K_P and K_I ramp to them, the step limits
        apply at once (they bound the motion)."""
        t, g = self.target_gains, self.servo.gains
        t.kp[:], t.ki[:] = gains.kp, gains.ki
        for obj in (t, g):
            obj.max_step_mm, obj.max_step_rad = gains.max_step_mm, gains.max_step_rad
        for r in self._gain_ramps:
            self._arm(r)

    def set_impedance(self, k_trans: float, k_rot: float, zeta: float) -> None:
        """New stiffness (N/m, Nm/rad) and damping ratio (validated by the caller), ramped to."""
        self.target_impedance[:] = (k_trans, k_rot, zeta)
        self._arm(self._impedance_ramp)
        self._apply_impedance()

    def _arm(self, ramp: Ramp, i: int | None = None) -> None:
        if self.ticked:
            ramp.arm(i)
            self._ramp_on = self._ramp_on or ramp.active
        else:
            ramp.snap(i)

    def _apply_impedance(self) -> None:
        k = self._impedance_now
        ip = self.impedance.params
        if (ip.k_trans, ip.k_rot, ip.zeta) != (k[0], k[1], k[2]):
            self.impedance.set_stiffness(float(k[0]), float(k[1]), float(k[2]))

    @property
    def ramping(self) -> int:
        """What is on its way to the operator's value: bit 0 setpoints, 1 servo gains, 2 impedance."""
        if not self._ramp_on:
            return 0
        return (int(self.setpoint_ramp.active) | (int(any(r.active for r in self._gain_ramps)) << 1)
                | (int(self._impedance_ramp.active) << 2))

    def _step_ramps(self) -> None:
        """Every ``RAMP_EVERY`` ticks while a ramp is active: its values one step closer."""
        self._ramp_k += 1
        if self._ramp_k < RAMP_EVERY:
            return
        self._ramp_k = 0
        dt = RAMP_EVERY * self.dt
        on = False
        for r in self._ramps:
            if r.active:
                r.step(dt)
                on = on or r.active
        self._apply_impedance()
        self._ramp_on = on

    def set_projection(self, feature: str, axis: str, on: bool) -> None:
        """Toggle P[feature, axis]. A feature switched on without a setpoint keeps its
        current value as setpoint (it holds where it is)."""
        self.P.set(feature, axis, on)  # raises for disallowed or conflicting entries
        i = SHAT_NAMES.index(feature)
        if on and not np.isfinite(self.s_des[i]):
            lo, hi = SETPOINT_RANGES[feature]
            self.s_des[i] = float(np.clip(self.s_hat[i], lo, hi))
            self.setpoint_ramp.snap(i)  # where it is: nothing to ramp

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
        ok, why = self.backend.rearm()
        if not ok:
            return False, f"cannot re-arm: {why}"
        st = self.backend.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        ok, msg = self.safety.rearm(st.q, kin.p, self.features.force if self.features else 0.0, st.qd)
        if ok:
            self.x_des.assign(kin.p, kin.R)
            if self._in_contact():
                self._start_servo(st.t, kin.p, kin.R)
            else:
                self._start_approach(st.t, kin.p, kin.R)
        return ok, msg

    def jog(self, axis: str, step: float) -> str:
        """Move x_des by ``step`` (mm, or rad for rx/ry/rz) along/about an axis of {g}; only while
        paused and not holding. The setpoint moves there at ``JOG_SPEED`` (rate limit)."""
        v = check_jog(axis, step)
        if self.safety.state != OK:
            raise ValueError(f"cannot jog while holding ({self.safety.reason}); re-arm first")
        if not self.paused:
            raise ValueError("jog only while paused: press Pause first")
        p, R = (self._jog[0].copy(), self._jog[1].copy()) if self._jog else (self.x_des.p.copy(), self.x_des.R.copy())
        lim = self.safety.limits
        self._jog = jog_target(axis, v, p, R, lim.workspace_min, lim.workspace_max)
        return f"jog {axis} {v:+g} {'rad' if axis.startswith('r') else 'mm'}"

    def _jog_step(self) -> None:
        if jog_step(self.x_des, *self._jog, self.dt):
            self._jog = None

    def set_paused(self, paused: bool) -> None:
        self._jog = None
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
        self._jog = None
        self.hybrid.stop()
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
        self._stepped = False
        try:
            self._tick()
        except BackendError as e:
            self._backend_failed(str(e), e.latched)

    def _backend_failed(self, msg: str, latched: bool = False) -> None:
        """Hold; answer the device with the hold torque, and step unless the failing call was
        the tick's own step (a device-clocked step fails after its next cycle began: one tick
        is still one cycle)."""
        self.backend_error = msg
        self._jog = None
        self.safety.hold(f"backend: {msg}", latched=latched, replace=True)
        try:  # hold where the arm is, if the state can still be read
            st = self.backend.read_state()
            kin = self.impedance.kinematics(st.q, st.qd)
            self.x_des.assign(kin.p, kin.R)
            self.servo.reset(kin.p, kin.R)
            self.control.hold(st, kin)
            if not self._stepped:
                self.backend.step()
        except BackendError:
            pass

    def _tick(self) -> None:
        b = self.backend
        failed = False
        first = self._waits_first
        if first:  # a device clock: wait for its packet first, so that whatever runs between
            self._stepped = True  # ticks (publishing, commands) follows an answer
            try:
                b.step()
            except BackendError as e:  # held and answered; the tick still reads its frame
                self._backend_failed(str(e), e.latched)
                failed = True
        st = b.read_state()
        kin = self.impedance.kinematics(st.q, st.qd)
        if self.backend_error and not failed:  # the backend answers again: release its hold
            self.backend_error = ""
            if self.safety.state == HOLD and self.safety.reason.startswith("backend:"):
                self.safety.release_hold()
        if not self._defer:
            self._take_frame(st.t, kin)
            self._move_setpoint(st.t, kin)
        force = self.features.force if self.features is not None else 0.0
        prev = self.safety.state
        if self.safety.check(st.q, kin.p, force, st.qd) == ESTOP and prev != ESTOP:
            self.x_des.assign(kin.p, kin.R)
            self.servo.reset(kin.p, kin.R)
        hyb = self.hybrid.engaged and self.safety.state == OK and not self.paused and self.phase == "servo"
        p_des = self.hybrid.position_setpoint(kin.p, self.x_des.p) if hyb else self.x_des.p
        self.control.command(st, kin, self.x_des, p_des, self.hybrid if hyb else None)  # eq. 1, or a target
        if self._defer:  # a device clock: the frame, the setpoint's motion for the next tick
            framed = self._take_frame(st.t, kin)  # and the slow refresh once the command is out,
            self._move_setpoint(st.t, kin)  # on a tick without frame work (a tick or two later)
            if not framed:
                self.control.after_command(st.q)
        self.ticked = True
        if self._ramp_on:  # an operator change on its way (console/runtime/ramp.py)
            self._step_ramps()
        if not first:  # the simulation's lockstep; a device's first tick (the driver still
            self._stepped = True  # answers for itself while the loop's first tick warms up)
            self._waits_first = self._defer
            b.step()

    def _move_setpoint(self, t: float, kin) -> None:
        """x_des's motion of one tick: the guarded approach, a task controller, or a jog."""
        if self.safety.state == OK and not self.paused and self.phase == "approach":
            self._approach_step(t, kin.p)
        elif self.task_controller is not None and self.phase == "servo" and not self.holding:
            self.task_controller.tick(t, kin.p, kin.R, self.x_des)
            self.finished = self.task_controller.done
        elif self._jog is not None and self.paused and self.safety.state == OK:
            self._jog_step()

    def _take_frame(self, t: float, kin) -> bool:
        """A new tactile frame's features and servo step, or the tactile watchdog's hold; True
        if a frame was worked on.

        On a device clock the step is split over two ticks, each after its packet's answer: the
        frame's features now, its servo step at the next tick (with the pose of this one), so
        that neither half delays the next packet's answer (§8)."""
        if self._pending_t is not None:
            t_frame, self._pending_t = self._pending_t, None
            self._act(t_frame, self._pending_p, self._pending_R)
            return True  # the next frame comes 10 ticks later
        frame = self.backend.poll_tactile()
        if frame is not None:
            if not self._defer:
                self._on_frame(t, frame.pressure, kin.p, kin.R)
            elif self._perceive(t, frame.pressure):
                self._pending_t = t
                self._pending_p[:], self._pending_R[:] = kin.p, kin.R
            return True
        if (self.phase in ("servo", "approach") and not self.paused and self._last_frame_t is not None
                and t - self._last_frame_t > self.safety.limits.tactile_timeout_s):
            self.safety.hold(f"no tactile frame for {1e3 * (t - self._last_frame_t):.0f} ms",
                             clears_with_frames=True)
            self._freeze()
        return False

    def approach_travel_m(self) -> float | None:
        """The setpoint's travel along the approach line from its start (m); None before the first approach."""
        if self._approach_dir is None:
            return None
        return float(np.dot(self.x_des.p - self._approach_p0, self._approach_dir))

    def _approach_step(self, t: float, p: np.ndarray) -> None:
        """Advance the setpoint by one tick of approach speed (from where it is: a hold that
        reset it to the measured pose never makes it jump), holding the measured position ``p``
        on the approach's line (§5, the line hold: ``console/law/approach.py``)."""
        pre = self.preset
        el = t - self._approach_t0
        if el < self._move_s:  # to the start pose, over the top: up, across, down
            (p0, R0), (p1, R1) = self._move_from, self._move_to
            self.x_des.p[:] = lift_over(p0, p1, el / self._move_s, LIFT_CLEARANCE_M)
            a = 0.5 - 0.5 * np.cos(np.pi * el / self._move_s)
            self.x_des.R[:] = R0 @ pin_exp3(a * pin_log3(R0.T @ R1))
            return
        travel = self.approach_travel_m()
        if travel > pre.approach_max_travel_mm * 1e-3:
            self.safety.hold(f"no contact within {pre.approach_max_travel_mm:.0f} mm of approach")
            self._freeze()
            return
        speed = pre.approach_speed_mm_s
        if self._creep_from_m is not None and travel >= self._creep_from_m:  # the creep (§5)
            speed = min(speed, pre.approach_creep_speed_mm_s)
        self.line.step(self.x_des.p, p, speed * 1e-3 * self.dt)

    def _on_frame(self, t: float, pressure: np.ndarray, p: np.ndarray, R: np.ndarray) -> None:
        """One tactile frame: its features (``_perceive``), then the phase logic and the servo
        law (``_act``)."""
        if self._perceive(t, pressure):
            self._act(t, p, R)

    def _perceive(self, t: float, pressure: np.ndarray) -> bool:
        """Features (§3) and s_hat (§4) of a frame; False for a bad frame (counted, held on)."""
        self._last_frame_t = t
        try:
            feats = self.extractor.extract(pressure)
        except ValueError as e:  # a bad frame: keep the last setpoint, count it
            self.safety.frame_bad(str(e))
            if self.safety.state == HOLD:
                self._freeze()
            return False
        self.safety.frame_ok()
        self.features = feats
        self.last_frame = pressure
        self.frames += 1
        self.max_force = max(self.max_force, feats.force)
        tf = self.truth.truth().get("contact_force_n") if self.truth is not None else None
        if tf is not None:
            self.max_true_force = max(self.max_true_force, tf)
        self._edge = features_to_shat(feats, self.formation_mode, self.a1, self.a2, self.s_des, self._s, self.s_hat)
        if self.gauss is not None:
            self._gaussian_source(pressure)
        return True

    def _act(self, t: float, p: np.ndarray, R: np.ndarray) -> None:
        """The perceived frame's phase logic and servo step (§5), and its history row."""
        feats = self.features
        if not self.holding:
            self._advance(t, feats, self._edge, p, R)
        phase_code = PHASE_CODE["hold" if self.safety.state != OK else ("paused" if self.paused else self.phase)]
        self.history.add(t, self.s_hat, self.s_des, self.P.used_columns(), phase_code, self.phase_index,
                         feats.in_contact, p, R, self._s, self._spring_force(R))

    def _advance(self, t: float, feats: TactileFeatures, edge: bool, p: np.ndarray, R: np.ndarray) -> None:
        """Phase logic and the servo law for one frame (not while holding)."""
        if self.phase == "approach":
            if self._leaving and t - self._approach_t0 < self._move_s:
                return
            if feats.force > self.preset.contact_force_n:
                self.line.release(self.x_des.p, p)  # the servo inherits the press, not the friction's push
                self._start_servo(t, self.x_des.p, self.x_des.R, bumpless=True)
                if self.task_controller is not None:
                    self.task_controller.start(t, p, R, self.x_des)
            return
        if self.task_controller is not None:  # the task controller moves the arm (tapping)
            self.task_controller.on_frame(t, self.last_frame)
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
        if self._phase_p0 is None:  # the phase's first servo frame: its time and travel start here
            self._phase_p0 = p.copy()
            self._phase_t0 = t
            self._latch(ph)
        if self._phase_done(ph, t, edge, p) and self.phase_index + 1 < len(self.preset.phases):
            self.phase_index += 1
            self._apply_phase(t)
            ph = self.preset.phases[self.phase_index]
            if ph.move is not None:  # leave the contact, move, touch again: the phase starts there
                self._start_approach(t, p, R, ph.move)
                return
            self._phase_p0 = p.copy()
            self.servo.reset(self.x_des.p, self.x_des.R, bumpless=True)
            if self.gauss is not None:  # s_hat from the new phase's feature source
                features_to_shat(feats, self.formation_mode, self.a1, self.a2, self.s_des, self._s, self.s_hat)
                self._gaussian_source(self.last_frame)
            self._latch(ph)
        if ph.slide is not None and self._slide_pending:
            self._start_slide(ph)
        if ph.wave is not None:  # a setpoint that moves with time (square or triangle wave)
            i = SHAT_NAMES.index(ph.wave.feature)
            self.s_des[i] = ph.wave.value(t - self._phase_t0)
            if self.setpoint_ramp.armed[i]:
                self.setpoint_ramp.snap(i)
        if ph.hybrid is not None:  # the surface-following paper's safety rule: the phase's position limits
            why = self.hybrid.outside_limits(p)
            if why:
                self.safety.hold(f"phase {ph.name!r}: {why}")
                self._freeze()
                return
        self.setpoint_ramp.follow()  # the task's own setpoint changes reach the reference at once
        try:
            x = self.servo.update(self.s_hat, self.s_ref, self.P, p, R)
        except ValueError as e:  # e.g. an active feature without a setpoint: hold, say why
            self.safety.hold(str(e))
            self._freeze()
            return
        if ph.hybrid is not None:  # translation from the hybrid law, rotation from the servo
            self.x_des.assign(self.hybrid.update(feats.force, p, R), x.R)
            return
        self.x_des.assign(x.p, x.R)

    def _gaussian_source(self, pressure: np.ndarray) -> None:
        """The Gaussian image's features of this frame (docs/method.md §7); in a phase whose
        feature source is "gaussian" they replace s_hat's CoP_x, CoP_y and f columns by S_x,
        S_y (mm) and mu S_m (mm): the barycentre servo is the same PI law (§5) on them."""
        g = self.gauss_features
        self.gauss.features(pressure, g)
        if self.feature_source == "gaussian":
            self.s_hat[0], self.s_hat[1], self.s_hat[2] = g[0], g[1], self.gauss.params.mu_mm_per_grey * g[2]

    def _latch(self, ph) -> None:
        """A phase's ``latch`` setpoints take the measured value (the Gaussian-image paper's
        taught target: the image of a contact the operator or a first phase made)."""
        for name in ph.latch:
            i = SHAT_NAMES.index(name)
            self.s_des[i] = self._taught[i] = self.s_hat[i]
            self.setpoint_ramp.snap(i)

    def _start_slide(self, ph) -> None:
        """The setpoint offset that makes an accumulating row slide at the phase's speed:
        the row moves by K_P G e per servo tick, so e = v / (rate K_P G) (docs/method.md §5),
        taken from where the contact is when the phase begins."""
        sl = ph.slide
        r, c = TWIST_NAMES.index(sl["axis"]), SHAT_NAMES.index(sl["feature"])
        kp = float(self.servo.gains.kp[r])
        if kp <= 0.0:
            raise ValueError(f"sliding along {sl['axis']} needs K_P > 0 on that row")
        e = sl["speed_mm_s"] / (self.backend.tactile_rate_hz * kp * SIGN_MATRIX[r, c])
        lo, hi = SETPOINT_RANGES[sl["feature"]]
        self.s_des[c] = float(np.clip(self.s_hat[c] + e, lo, hi))
        self.setpoint_ramp.snap(c)
        self._slide_pending = False

    def _spring_force(self, R: np.ndarray) -> float:
        """The impedance's commanded force along {s}z (N): at rest, the force pressing the object
        (docs/method.md §5, eq. 1), a force reference that needs no sensor."""
        w = self.impedance.wrench
        return float(w[0] * R[0, 2] + w[1] * R[1, 2] + w[2] * R[2, 2])

    def _phase_done(self, ph, t: float, edge: bool, p: np.ndarray) -> bool:
        """The phase's ``until`` condition (docs/method.md §6)."""
        u = ph.until
        if u is None:
            return False
        if u == "edge":
            return edge
        if "edge" in u:
            c, f = u["edge"], self.features
            return (edge and abs(f.alpha) <= float(c.get("max_alpha_rad", np.pi / 2))
                    and f.n_cells >= int(c.get("min_cells", 0)))
        if "time_s" in u:
            return t - self._phase_t0 >= u["time_s"]
        return float(np.linalg.norm(p - self._phase_p0)) * 1e3 >= u["travel_mm"]

    def _formation(self, feats: TactileFeatures) -> str:
        return formation_of(feats, self.formation_mode)

    # -- running ------------------------------------------------------------------------------
    def run(self, duration_s: float, realtime: bool = False, hook=None, hook_every: int = 4) -> None:
        """Run ``duration_s`` of backend time, as fast as possible or paced to the wall clock
        (``console/runtime/driver.py``); ``hook()`` after every ``hook_every``-th tick."""
        driver.run(self, duration_s, realtime, hook, hook_every)
