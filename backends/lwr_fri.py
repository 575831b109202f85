"""The KUKA LWR 4+ over FRI, host side (docs/method.md §8, §9).

``FriArm(FriParams(host, port, mode))`` listens on the host's FRI port for the KRC's
measurement datagrams (``backends/fri_protocol.py``). The robot's packets set the clock: the
control loop's ``step()`` blocks until the next measurement arrives, the tick computes the
command, and ``command_torque`` answers that measurement at once (``reflSeq`` = its
``sendSeq``), so the answer time is the tick's compute time. Every measurement is answered
exactly once (``received`` = ``answered`` in ``diagnostics()``, also after faults).

Modes (a choice, ``FriParams.mode``):
- ``joint`` (joint impedance): the host's eq. 1 torque is sent as ``addJntTrq`` with
  ``jntPos`` = the measured joint positions and joint stiffness/damping ``joint_stiffness`` /
  ``joint_damping`` (0 by default: the torque alone acts). The KRC compensates gravity itself,
  so the backend declares ``compensates_gravity`` and the loop leaves g(q) out of eq. 1.
- ``cartesian`` (Cartesian impedance): the loop's x_des is sent as ``cartPos`` with its
  stiffness and damping ratio as ``cartStiffness`` / ``cartDamping``; the KRC closes the loop.
  The KRC's TCP must be the sensor frame {s} and its base the robot base (docs/bringup.md).

``cmdFlags`` are fixed per mode and never change. Before command mode the commands carry the
measured state (jntPos = q, cartPos = the measured pose, no added torque), so the switch is
bumpless. The host asks the KRL program for command mode in the KRL block of its answers:
$FRI_FRM_INT[1] (intData[0]) = 1 start or 2 stop, $FRI_FRM_INT[2] (intData[1]) = the control
strategy, 30 joint impedance or 20 Cartesian impedance (``static/krl/tactile_fri.src``, the
convention of public FRI clients; docs/bringup.md "On the KRC"), and waits for CMD in the control
mode of that strategy. The KRL program reports where it is in $FRI_TO_INT[1] and [2]
(``krl_status``, ``krl_strategy`` in ``diagnostics()``).

The robot state is checked as public FRI clients check it, before asking for command mode and in
every cycle of it: all seven drives on (``robot.power`` = 0x7F), no drive error, no drive warning
(``fp.robot_state_problem``). Before command mode a problem keeps the request withdrawn and the
hold says why ("waiting: drive 5 off (power 0x6f)").

Faults, each latched until the operator re-arms (``rearm``): the link quality below
``min_quality`` (BAD: UNACCEPTABLE holds, as in public FRI clients), lost measurements in
command mode (sequence gaps beyond ``max_lost``; before it they only withdraw the request), no
measurement for ``timeout_s`` (5 ms; the same before command mode), a state change out of CMD, a KRC error ("KRC error
0x0010", at any time), a drive off or a drive warning in command mode ("drive 5 off", "KRC
warning 0x0004"), a control mode other than asked.
On a fault the driver holds: it withdraws its command-mode request (the KRC then holds the arm
itself in MON) and, while the KRC is still in CMD, commands the posture of the moment with the
hold stiffness and no added torque; ``step`` raises ``BackendError(latched=True)`` with the
reason every cycle, so the loop holds and the console shows why. ``rearm`` is refused while
the cause persists; after it (and at the start) the driver holds (not latched), asks for CMD
once the KRC has reported PERFECT quality for ``request_after_s``, and holds until the KRC is
there: answers missed while the loop started or a fault cleared would otherwise still count in
the KRC's quality window during the first cycles of command mode.

Rate limits on what is sent: ``addJntTrq`` changes by at most ``max_torque_step`` Nm per cycle,
``cartPos`` by at most ``max_cart_step_m`` / ``max_cart_step_rad`` per cycle.
"""
from __future__ import annotations

import os
import select
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from backends import fri_protocol as fp
from console.runtime.backend import BackendError, RobotState

RING = 1 << 16


# -- the per-cycle arithmetic, compiled, each beside its numpy reference -------------------------
def take_joints_ref(msr_q, msr_tau, q_prev, qd, inv_dt, alpha, first):
    """(q, qd, tau) of a measurement: qd = alpha (q - q_prev) / dt + (1 - alpha) qd_prev (alpha = 1:
    the plain finite difference over the measurements' sample time; the first one: qd = 0)."""
    q = np.asarray(msr_q, float)
    qd = np.zeros_like(q) if first else alpha * (q - q_prev) * inv_dt + (1.0 - alpha) * qd
    return q, qd, np.asarray(msr_tau, float)


@njit(cache=True)
def take_joints(msr_q, msr_tau, q, qd, out_q, out_tau, inv_dt, alpha, first):
    """``take_joints_ref`` in place: q holds the previous measurement's joints on entry and
    this one's on return (as out_q); qd, out_tau = msr_tau."""
    for j in range(q.shape[0]):
        v = float(msr_q[j])
        if first:
            qd[j] = 0.0
        else:
            qd[j] = alpha * (v - q[j]) * inv_dt + (1.0 - alpha) * qd[j]
        q[j] = v
        out_q[j] = v
        out_tau[j] = msr_tau[j]


def limit_step_ref(tau, tau_sent, lim):
    """The torque to send: tau_sent moved towards tau by at most lim per joint; (new, limited?)."""
    step = np.asarray(tau, float) - tau_sent
    return tau_sent + np.clip(step, -lim, lim), bool(np.abs(step).max() > lim)


@njit(cache=True)
def limit_step(tau, tau_sent, lim, out):
    """``limit_step_ref`` in place: updates tau_sent, writes it into out (the command's
    addJntTrq); True if some joint was limited."""
    limited = False
    for j in range(tau.shape[0]):
        d = tau[j] - tau_sent[j]
        if d > lim:
            d, limited = lim, True
        elif d < -lim:
            d, limited = -lim, True
        tau_sent[j] += d
        out[j] = tau_sent[j]
    return limited


def warm_up() -> None:
    """Load the compiled kernels before the first measurement is due."""
    z7, f7 = np.zeros(7), np.zeros(7, np.float32)
    take_joints(f7, f7, z7, z7.copy(), z7.copy(), z7.copy(), 1000.0, 1.0, True)
    limit_step(z7, z7.copy(), 1.0, f7)


@dataclass
class FriParams:
    host: str = "0.0.0.0"  # the host's address the KRC sends to (bind address)
    port: int = fp.DEFAULT_PORT  # the host's FRI port
    mode: str = "joint"  # "joint" (addJntTrq = eq. 1) or "cartesian" (cartPos = x_des)
    timeout_s: float = 0.005  # no measurement for this long: hold (watchdog)
    connect_timeout_s: float = 15.0  # first packet and command mode at start
    cmd_timeout_s: float = 5.0  # command mode after a re-arm
    max_lost: int = 0  # lost measurements tolerated in a row before holding
    late_s: float = 0.0015  # a measurement later than this after the previous one counts as late
    # a measurement arriving this much later than its sequence number says (more than send
    # jitter): the joint velocity is taken over the arrival interval, not one period
    stall_s: float = 0.003
    # hold below this: BAD, as public FRI clients do (quality above UNACCEPTABLE), the level at which
    # the KRC itself refuses commanding and drops to MON; QUALITY_OK holds earlier
    min_quality: int = fp.QUALITY_BAD
    joint_stiffness: float = 0.0  # Nm/rad while the host's torque commands (joint mode)
    joint_damping: float = 0.0  # damping ratio (joint mode)
    hold_stiffness: float = 600.0  # Nm/rad: the hold at the posture of a fault while still in CMD
    hold_damping: float = 0.7
    max_torque_step: float = 2.0  # Nm per cycle
    max_cart_step_m: float = 0.0005  # per cycle (0.5 m/s)
    max_cart_step_rad: float = 0.005  # per cycle (5 rad/s)
    velocity_filter_hz: float = 0.0  # low-pass of the finite-difference joint velocity; 0 = none
    request_after_s: float = 0.3  # ask for command mode once the KRC has reported PERFECT quality this long
    request_anyway_s: float = 2.0  # ... or, after this long, at min_quality
    spin_s: float = 0.0003  # poll the socket this long either side of a measurement's due time (SCHED_FIFO only)

    def __post_init__(self) -> None:
        if self.mode not in ("joint", "cartesian"):
            raise ValueError(f"FRI mode must be joint or cartesian, got {self.mode!r}")
        for name, hi in (("spin_s", 0.001), ("request_after_s", 60.0), ("request_anyway_s", 60.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v < hi):
                raise ValueError(f"FRI {name} must be within [0, {hi:g}) s, got {v!r}")


class FriArm:
    """The arm half of a hardware backend."""

    def __init__(self, params: FriParams, lazy: bool = False):
        """``lazy``: bind now, wait for the KRC at the first ``read_state`` (after the control
        loop's slow set-up, so the keeper thread answers while nothing else runs)."""
        self.p = params
        self.strategy = fp.STRATEGY_JNT_IMP if params.mode == "joint" else fp.STRATEGY_CART_IMP
        self.mode = fp.STRATEGY_MODE[self.strategy]  # the control mode (FRI_CTRL) the KRC reports then
        self.flags = fp.FLAGS_JOINT_IMPEDANCE if params.mode == "joint" else fp.FLAGS_CART_IMPEDANCE
        env = os.environ.get("TACTILE_FRI_SPIN_US")
        try:
            self._spin_s = params.spin_s if env is None else float(env) * 1e-6
        except ValueError:
            raise BackendError(f"FRI: TACTILE_FRI_SPIN_US must be microseconds, got {env!r}") from None
        if not 0.0 <= self._spin_s < 0.001:
            raise BackendError(f"FRI: the socket polling window must be within [0, 1000) us, got {self._spin_s * 1e6:g}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        fp.enable_arrival_stamps(self.sock)  # without them the answer time counts from recvmsg
        try:
            self.sock.bind((params.host, params.port))
        except OSError as e:
            raise BackendError(f"FRI: cannot listen on {params.host}:{params.port}: {e}") from None
        self.sock.setblocking(False)  # waits are in select (_recv)
        # Datagrams land in a scratch buffer and only an accepted measurement is copied into
        # _rx, which the views below read: a corrupt datagram never overwrites the last good one.
        self._scratch = bytearray(fp.MSR_SIZE + 64)
        self._rx = bytearray(fp.MSR_SIZE + 64)
        self._scratch_msr, self._rx_msr = memoryview(self._scratch)[:fp.MSR_SIZE], memoryview(self._rx)[:fp.MSR_SIZE]
        self._msr = np.ndarray((), fp.MSR_DTYPE, buffer=self._rx)  # a view: parsed in place
        warm_up()
        try:  # polling at normal priority only loses the core to the scheduler's fairness
            if os.sched_getscheduler(0) != os.SCHED_FIFO:
                self._spin_s = 0.0
        except (AttributeError, OSError):
            self._spin_s = 0.0
        self._cmd = fp.new_command()
        self._cmd["cmd"]["cmdFlags"] = self.flags  # constant (the KRC refuses a change in CMD)
        self._cmd_bytes = self._cmd.reshape(1).view(np.uint8)
        self._scalars: tuple | None = None  # fp.MSR_SCALARS of the newest datagram
        self._gains_sent = ""  # which joint stiffness/damping the command carries: run or hold
        # views on the fields used every cycle (a structured field lookup costs a microsecond)
        m, c = self._msr, self._cmd
        self._m_q, self._m_tau = m["data"]["msrJntPos"], m["data"]["msrJntTrq"]
        self._m_cart = m["data"]["msrCartPos"]
        cc = c["cmd"]
        self._c_jpos, self._c_trq = cc["jntPos"], cc["addJntTrq"]
        self._c_jstiff, self._c_jdamp = cc["jntStiffness"], cc["jntDamping"]
        self._c_cart, self._c_cstiff, self._c_cdamp, self._c_ft = cc["cartPos"], cc["cartStiffness"], cc["cartDamping"], cc["addTcpFT"]
        self.peer = None
        self.state = RobotState()
        self.q = np.zeros(7)  # the newest measurement's joints (the previous one's while it is taken in)
        self._q_first = True  # no previous measurement: no velocity yet
        self._pose_cmd = None  # x_des from the loop (Cartesian mode)
        self._pose_sent = None
        self._cart_gains = (1000.0, 50.0, 0.7)
        self._tau_sent = np.zeros(7)
        self._q_hold = np.zeros(7)
        self._pose_hold = None
        self.fri_state = fp.STATE_OFF
        self.quality = fp.QUALITY_UNACCEPTABLE
        self.control = fp.MODE_OTHER
        self.power = 0
        self.error_flag = 0
        self.warning = 0
        self.robot_problem = "no measurement yet"  # fp.robot_state_problem of the newest measurement
        self.krl_status = fp.KRL_STATUS_NONE  # $FRI_TO_INT[1] of the newest measurement
        self.krl_strategy = 0  # $FRI_TO_INT[2]
        self.hold = ""  # why the driver holds without a latched fault (waiting for command mode)
        self.krc_stats = np.zeros((), fp.STATS_DTYPE)
        self.sample_time = 0.001
        self.request = 0  # 1: our answers ask for command mode ($FRI_FRM_INT[1] = 1), else they say stop (2)
        self.fault = ""  # latched reason, cleared by rearm()
        self.fault_log: list[tuple[float, str]] = []  # (t, reason) of the first 100 faults
        self.waiting_since: float | None = None  # after a re-arm, until the KRC is in CMD
        self._perfect_since: float | None = None  # while waiting: since when the KRC reports PERFECT
        self.cmd_timeout_s = params.cmd_timeout_s
        self.commanding = False  # in CMD in the mode we asked for, no fault
        self.answered = True
        self.received = 0
        self.answers = 0
        self.lost = 0
        self.late = 0
        self.bad = 0
        self.foreign = 0
        self.duplicates = 0
        self.timeouts = 0
        self.rate_limited = 0
        self.faults = 0
        self.last_seq: int | None = None
        self.t_rx = 0.0  # time.time() of the newest measurement's arrival (kernel stamp)
        self.punctual = 1.0  # the recent share of measurements within the polling window (``_recv``)
        self._t_rx_prev = 0.0
        self.stalls = 0  # measurements whose velocity took the arrival interval (``stall_s``)
        self._t_rx_mono = 0.0
        self._send_seq = 0
        self._ticks = 0  # sample periods since the first measurement
        self.answer_s = np.zeros(RING, np.float32)  # arrival (kernel) -> command sent
        self.answer_user_s = np.zeros(RING, np.float32)  # recv returned -> command sent
        self.n_answer = 0
        self._alpha = 1.0
        self._keeper: threading.Thread | None = None
        self._keeper_stop = threading.Event()
        self._connected = False
        if not lazy:
            self._connect()

    # -- receiving ---------------------------------------------------------------------------
    def _recv(self, timeout: float, spin: bool = False) -> bool:
        """Receive the next measurement into ``self._msr``; False on timeout. The socket is
        non-blocking: a datagram already queued costs one system call, and the wait is a
        ``select`` (microsecond timeouts; a socket timeout rounds up to whole milliseconds).

        ``spin`` (the control loop's wait, when ``spin_s`` > 0 and the process runs SCHED_FIFO):
        from ``spin_s`` before the measurement is due (the previous one's kernel arrival stamp
        + the sample time) until ``spin_s`` after, poll the socket instead of sleeping on it:
        an idle core takes 50-200 us to wake up for a datagram on a virtual machine
        (docs/performance.md). Outside that window the wait sleeps. Only while the KRC is
        punctual: when most recent measurements came outside the window (a KRC whose sends
        jitter by milliseconds), polling would only burn the core at real-time priority, up to
        the kernel's real-time throttling, which then stops every real-time process on it for
        tens of milliseconds; the wait sleeps until the KRC is punctual again."""
        sock, clock = self.sock, time.perf_counter
        now = clock()
        t_end = now + timeout
        spin_from = spin_until = t_end
        due_wall = self.t_rx + self.sample_time
        if spin and self._spin_s > 0 and self.t_rx and self.punctual >= 0.5:
            due = now + (due_wall - time.time())  # the stamps' wall clock
            spin_from, spin_until = due - self._spin_s, min(due + self._spin_s, t_end)
        rx, anc_size = [self._scratch], fp.ANCILLARY_SIZE
        while True:
            try:
                n, anc, _, addr = sock.recvmsg_into(rx, anc_size)
            except BlockingIOError:
                now = clock()
                if now >= t_end:
                    return False
                if spin_from <= now < spin_until:
                    continue  # the measurement is due: poll
                try:
                    select.select((sock,), (), (), (min(spin_from, t_end) if now < spin_from else t_end) - now)
                except OSError as e:
                    raise BackendError(f"FRI: socket error {e}") from None
                continue
            except OSError as e:
                raise BackendError(f"FRI: socket error {e}") from None
            t_user = clock()
            t_wall = time.time()
            t_k = fp.arrival_time(anc) or t_wall
            sc = fp.MSR_SCALARS.unpack(self._scratch)
            if fp.check_measurement(n, sc):
                self.bad += 1
                continue
            if self.peer is None:
                self.peer = addr
            elif addr != self.peer:
                self.foreign += 1
                continue
            self._rx_msr[:] = self._scratch_msr
            self._scalars = sc
            self._t_user = t_user
            t_rx = min(t_k, t_wall)
            if spin and self.t_rx:  # how often the measurement comes within the polling window (EMA, ~50 cycles)
                inside = abs(t_rx - due_wall) <= self._spin_s
                self.punctual += 0.02 * ((1.0 if inside else 0.0) - self.punctual)
            self._t_rx_prev, self.t_rx = self.t_rx, t_rx
            return True

    def _process(self) -> str:
        """Take the new measurement into the state; returns a fault reason or ''."""
        seq, _, _, fri_state, quality, ts, power, control, error, warning = self._scalars
        gap = 1
        why = ""
        if self.last_seq is not None:
            gap = fp.seq_delta(seq, self.last_seq)
            if gap == 0 or gap > 0x8000:
                self.duplicates += 1
                return "\0dup"
            if gap > 1:
                self.lost += gap - 1
                if gap - 1 > self.p.max_lost:
                    why = f"{gap - 1} FRI measurement(s) lost (sendSeq {self.last_seq} -> {seq})"
        now = time.monotonic()
        if self._t_rx_mono and now - self._t_rx_mono > self.p.late_s:
            self.late += 1
        self._t_rx_mono = now
        self.last_seq = seq
        self.received += 1
        self.answered = False
        if 1e-4 <= ts <= 0.1:
            self.sample_time = ts
        self._ticks += gap
        st = self.state
        st.t = self._ticks * self.sample_time
        dt = gap * self.sample_time
        if self._t_rx_prev and self.t_rx - self._t_rx_prev - dt > self.p.stall_s:
            # the packet came far later than its sequence number says: a KRC that stopped
            # sampling, not one whose send jittered; the motion since the previous measurement
            # took that long, and over one period it would read as a runaway
            dt = self.t_rx - self._t_rx_prev
            self.stalls += 1
        take_joints(self._m_q, self._m_tau, self.q, st.qd, st.q, st.tau, 1.0 / dt, self._alpha, self._q_first)
        self._q_first = False
        prev_state = self.fri_state
        self.fri_state, self.quality, self.control = fri_state, quality, control
        if (power, error, warning) != (self.power, self.error_flag, self.warning):
            self.power, self.error_flag, self.warning = power, error, warning
            self.robot_problem = fp.robot_state_problem(power, error, warning)
        self.krl_status, self.krl_strategy = fp.MSR_KRL.unpack_from(self._rx, fp.MSR_KRL_OFFSET)
        if not why and error:
            why = self.robot_problem
        if not why and self.commanding:
            if fri_state != fp.STATE_CMD:
                why = (f"FRI state changed {fp.STATE_NAMES.get(prev_state, prev_state)} -> "
                       f"{fp.STATE_NAMES.get(fri_state, fri_state)}")
            elif quality < self.p.min_quality:
                why = f"FRI quality dropped to {fp.QUALITY_NAMES.get(quality, quality)}"
            elif control != self.mode:
                why = f"KRC in {fp.MODE_NAMES.get(control, control)} mode, expected {fp.MODE_NAMES[self.mode]}"
            elif self.robot_problem:
                why = self.robot_problem
        return why

    def _latch(self, why: str) -> None:
        if not self.fault:
            self.faults += 1
            self.fault = why
            if len(self.fault_log) < 100:
                self.fault_log.append((self.state.t, why))
            self._q_hold[:] = self.q
            self._pose_hold = self._measured_pose()
            self._tau_sent[:] = 0.0
        self.commanding = False
        self.waiting_since = None
        self.request = 0

    def _measured_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return fp.frame_to_pose(self._m_cart)

    # -- answering -----------------------------------------------------------------------------
    def _answer(self, tau: np.ndarray | None) -> None:
        if self.answered or self.peer is None:
            return
        self._send_seq = (self._send_seq + 1) & 0xFFFF
        buf = self._cmd_bytes
        fp.CMD_SEQ.pack_into(buf, self._send_seq, self.last_seq)
        fp.CMD_KRL.pack_into(buf, fp.CMD_KRL_OFFSET, fp.KRL_CMD_START if self.request else fp.KRL_CMD_STOP,
                             self.strategy)
        live = self.commanding and tau is not None
        if self.mode == fp.MODE_JNT_IMP:
            gains = "hold" if self.fault else "run"
            if gains != self._gains_sent:  # stiffness and damping change only with a fault
                self._gains_sent = gains
                k, z = (self.p.hold_stiffness, self.p.hold_damping) if self.fault else \
                    (self.p.joint_stiffness, self.p.joint_damping)
                self._c_jstiff[:], self._c_jdamp[:] = k, z
            if self.fault:
                self._c_jpos[:] = self._q_hold
                self._c_trq[:] = 0.0
            else:
                self._c_jpos[:] = self._m_q
                if live:
                    if limit_step(tau, self._tau_sent, self.p.max_torque_step, self._c_trq):
                        self.rate_limited += 1
                else:
                    self._tau_sent[:] = 0.0
                    self._c_trq[:] = 0.0
        else:
            kt, kr, z = self._cart_gains
            if self.fault and self._pose_hold is not None:
                p, R = self._pose_hold
            elif live and self._pose_cmd is not None:
                p, R = self._limit_pose(*self._pose_cmd)
            else:
                p, R = self._measured_pose()
            self._pose_sent = (p.copy(), R.copy())
            fp.pose_to_frame(p, R, self._c_cart)
            self._c_cstiff[:3], self._c_cstiff[3:] = kt, kr
            self._c_cdamp[:] = z
            self._c_ft[:] = 0.0
        try:
            self.sock.sendto(buf, self.peer)
        except OSError as e:
            raise BackendError(f"FRI: cannot answer: {e}") from None
        t_user = time.perf_counter()
        t_wall = time.time()
        i = self.n_answer & (RING - 1)
        self.answer_s[i] = t_wall - self.t_rx
        self.answer_user_s[i] = t_user - self._t_user
        self.n_answer += 1
        self.answered = True
        self.answers += 1

    def _limit_pose(self, p: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._pose_sent is None:
            return p, R
        p0, R0 = self._pose_sent
        d = p - p0
        n = float(np.linalg.norm(d))
        limited = False
        if n > self.p.max_cart_step_m:
            p = p0 + d * (self.p.max_cart_step_m / n)
            limited = True
        w = pin.log3(R0.T @ R)
        a = float(np.linalg.norm(w))
        if a > self.p.max_cart_step_rad:
            R = R0 @ pin.exp3(w * (self.p.max_cart_step_rad / a))
            limited = True
        if limited:
            self.rate_limited += 1
        return p, R

    # -- life cycle -----------------------------------------------------------------------------
    def _connect(self) -> None:
        """Wait for the KRC's first measurements, then answer them from a keeper thread with the
        measured state (no command mode yet) until the control loop takes over (``_take_over``):
        building the loop takes seconds, and every packet must be answered meanwhile."""
        p = self.p
        self._connected = True
        t_end = time.monotonic() + p.connect_timeout_s
        if p.velocity_filter_hz > 0:
            self._alpha = float(1.0 - np.exp(-2 * np.pi * p.velocity_filter_hz * 0.001))
        while time.monotonic() < t_end and self.received < 20:
            if not self._recv(0.2):
                continue
            if self._process() == "\0dup":
                continue
            self._answer(None)
        if self.received < 20:
            self.sock.close()
            raise BackendError(f"FRI: no measurements from the KRC on {p.host}:{p.port} within "
                               f"{p.connect_timeout_s:.0f} s (is the KRL program running friOpen?)")
        self._keeper = threading.Thread(target=self._keep, name="fri-keeper", daemon=True)
        self._keeper.start()

    def _keep(self) -> None:
        while not self._keeper_stop.is_set():
            try:
                if not self._recv(0.002):
                    continue
                if self._process() == "\0dup":
                    continue
                self._answer(None)
            except BackendError:
                return

    def _take_over(self) -> None:
        """The control loop's first cycle: stop the keeper, ask for command mode and wait for it
        (held, not latched) like after a re-arm."""
        self._keeper_stop.set()
        self._keeper.join()
        self._keeper = None
        self._wait_for_command_mode(self.p.connect_timeout_s)

    def _wait_for_command_mode(self, timeout_s: float) -> None:
        """Hold, then ask for command mode once the link is clean (``_request_when_clean``)."""
        self.request = 0
        self.waiting_since = time.monotonic()
        self._perfect_since = None
        self.cmd_timeout_s = timeout_s

    def _request_when_clean(self) -> None:
        """Set the command-mode request once the KRC has reported PERFECT quality for
        ``request_after_s`` (or ``min_quality`` after ``request_anyway_s``). The KRC's quality
        covers its recent cycles: answers missed while the loop was starting (or while a fault
        was being cleared) would still count against the first cycles in command mode, and a
        few more there drop it back to MON."""
        now = time.monotonic()
        if self.quality == fp.QUALITY_PERFECT and not self.robot_problem:
            if self._perfect_since is None:
                self._perfect_since = now
        else:
            self._perfect_since = None
        clean = self._perfect_since is not None and now - self._perfect_since >= self.p.request_after_s
        if self.robot_problem:
            return
        if clean or (now - self.waiting_since >= self.p.request_anyway_s and self.quality >= self.p.min_quality):
            self.request = 1

    def read_state(self) -> RobotState:
        if not self._connected:
            self._connect()
        return self.state

    def step(self) -> None:
        """Answer the current measurement if the loop did not (hold), then wait for the next one."""
        if not self._connected:
            self._connect()
        if self._keeper is not None:
            self._take_over()
        if not self.answered:
            self._answer(None)
        while True:
            if not self._recv(self.p.timeout_s, spin=True):
                self.timeouts += 1
                why = f"no FRI measurement for {self.p.timeout_s * 1e3:.0f} ms"
                if not self.commanding and self.waiting_since is not None:  # as a loss before command mode
                    self.request = 0
                    self._perfect_since = None
                    self.hold = f"waiting: {why}"
                    raise BackendError(self.hold)
                self._latch(why)
                raise BackendError(self.fault, latched=True)
            why = self._process()
            if why != "\0dup":
                break
        if why and not self.commanding and self.waiting_since is not None and not self.error_flag:
            # lost measurements before command mode: the KRC holds the arm in MON, nothing to
            # latch; withdraw the request and wait for a clean link again
            self.request = 0
            self._perfect_since = None
            self.hold = f"waiting: {why}"
            raise BackendError(self.hold)
        if why:
            self._latch(why)
        if self.fault:
            raise BackendError(self.fault, latched=True)
        if self.waiting_since is not None:
            if self.request and self.robot_problem:  # a drive went off or warns while we asked: withdraw
                self.request = 0
                self._perfect_since = None
            if not self.request:
                self._request_when_clean()
            if self.fri_state == fp.STATE_CMD and self.control == self.mode and self.request and not self.robot_problem:
                self.waiting_since = None
                self.commanding = True
                self.hold = ""
                self._tau_sent[:] = 0.0
                self._pose_sent = None
                return
            if time.monotonic() - self.waiting_since > self.cmd_timeout_s:
                self._latch(f"the KRC did not enter command mode within {self.cmd_timeout_s:.0f} s "
                            f"({self._krc_summary()})")
                raise BackendError(self.fault, latched=True)
            if self.robot_problem:
                self.hold = f"waiting: {self.robot_problem}"
            elif not self.request:
                self.hold = (f"waiting for a clean FRI link before asking for command mode "
                             f"(quality {fp.QUALITY_NAMES.get(self.quality)})")
            else:
                self.hold = f"waiting for FRI command mode ({self._krc_summary()})"
            raise BackendError(self.hold)

    def _krc_summary(self) -> str:
        """The KRC's side in one line: state, quality, control mode, robot state, KRL program."""
        return (f"state {fp.STATE_NAMES.get(self.fri_state, self.fri_state)}, "
                f"quality {fp.QUALITY_NAMES.get(self.quality, self.quality)}, "
                f"control {fp.MODE_NAMES.get(self.control, self.control)}, "
                f"robot {self.robot_problem or 'ok'}, "
                f"KRL program {fp.KRL_STATUS_NAMES.get(self.krl_status, self.krl_status)}")

    def command_torque(self, tau: np.ndarray) -> None:
        if self._keeper is None:
            self._answer(tau)

    def command_pose(self, p: np.ndarray, R: np.ndarray, k_trans: float, k_rot: float, zeta: float) -> None:
        self._pose_cmd = (p, R)
        self._cart_gains = (float(k_trans), float(k_rot), float(zeta))

    def rearm(self) -> tuple[bool, str]:
        """Clear a latched fault if its cause is gone; then ask for command mode again."""
        if not self.fault:
            return True, ""
        age = time.monotonic() - self._t_rx_mono
        if age > 0.05:
            return False, f"no FRI measurement for {age * 1e3:.0f} ms"
        if self.robot_problem:
            return False, f"the robot reports {self.robot_problem}"
        if self.quality < self.p.min_quality:
            return False, f"FRI quality is {fp.QUALITY_NAMES.get(self.quality)} (needs {fp.QUALITY_NAMES[self.p.min_quality]})"
        self.fault = ""
        self._wait_for_command_mode(self.p.cmd_timeout_s)
        return True, "FRI: command mode requested once the link is clean"

    # -- reporting ---------------------------------------------------------------------------------
    def answer_times(self, last: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(kernel arrival -> sent, recv returned -> sent) in seconds, oldest first."""
        n = min(self.n_answer, RING)
        if last is not None:
            n = min(n, last)
        idx = np.arange(self.n_answer - n, self.n_answer) & (RING - 1)
        return self.answer_s[idx].astype(float), self.answer_user_s[idx].astype(float)

    def diagnostics(self) -> dict:
        a, u = self.answer_times(1000)
        s = self._msr["intf"]["stat"]
        age = (time.monotonic() - self._t_rx_mono) * 1e3 if self._t_rx_mono else None
        return {
            "link": "no packets" if self.peer is None else (
                "lost" if age is not None and age > 50 else "connected"),
            "peer": f"{self.peer[0]}:{self.peer[1]}" if self.peer else "",
            "listen": f"{self.p.host}:{self.p.port}",
            "state": fp.STATE_NAMES.get(self.fri_state, str(self.fri_state)),
            "quality": fp.QUALITY_NAMES.get(self.quality, str(self.quality)),
            "control": fp.MODE_NAMES.get(self.control, str(self.control)),
            "mode": self.p.mode, "commanding": self.commanding,
            "fault": self.fault, "faults": self.faults,
            "waiting": self.waiting_since is not None,
            "hold": "" if self.commanding or self.fault else self.hold,
            "power": f"0x{self.power:02x}", "drives_off": fp.drives_off(self.power),
            "krc_error": f"0x{self.error_flag:04x}", "krc_warning": f"0x{self.warning:04x}",
            "robot": self.robot_problem or "ok",
            "krl_request": "start" if self.request else "stop", "krl_strategy_asked": self.strategy,
            "krl_status": fp.KRL_STATUS_NAMES.get(self.krl_status, str(self.krl_status)),
            "krl_strategy": self.krl_strategy,
            "received": self.received, "answered": self.answers, "lost": self.lost, "late": self.late,
            "bad": self.bad, "timeouts": self.timeouts, "foreign": self.foreign, "duplicates": self.duplicates,
            "rate_limited": self.rate_limited, "stalls": self.stalls,
            "answer_p50_ms": round(float(np.percentile(a, 50)) * 1e3, 4) if a.size else None,
            "answer_p99_ms": round(float(np.percentile(a, 99)) * 1e3, 4) if a.size else None,
            "answer_max_ms": round(float(a.max()) * 1e3, 4) if a.size else None,
            "answer_user_p99_ms": round(float(np.percentile(u, 99)) * 1e3, 4) if u.size else None,
            "packet_age_ms": None if age is None else round(age, 2),
            "polling": (f"+-{self._spin_s * 1e6:.0f} us" if self.punctual >= 0.5 else "asleep (the KRC's sends jitter)")
            if self._spin_s > 0 else "off",
            "krc_answer_rate": round(float(s["answerRate"]), 4), "krc_miss_counter": int(s["missCounter"]),
            "krc_latency_ms": round(float(s["latency"]) * 1e3, 4),
        }

    def close(self) -> None:
        """Withdraw the command-mode request for a few cycles (the KRC holds in MON), then close."""
        if self.sock.fileno() < 0:
            return
        if self._keeper is not None:
            self._keeper_stop.set()
            self._keeper.join()
            self._keeper = None
        self.request = 0
        self.commanding = False
        try:
            if not self.answered:
                self._answer(None)
            t_end = time.monotonic() + 0.05
            while time.monotonic() < t_end and self.fri_state == fp.STATE_CMD:
                if not self._recv(0.005):
                    break
                if self._process() == "\0dup":
                    continue
                self._answer(None)
        except BackendError:
            pass
        self.sock.close()
        out = os.environ.get("TACTILE_FRI_ANSWERS_OUT")  # the benchmark's answer times (bench/fri_bench.py)
        if out:
            a, u = self.answer_times()
            try:
                np.savez(out, kernel=a, user=u, received=self.received, answered=self.answers, lost=self.lost,
                         late=self.late, faults=self.faults,
                         fault_log=np.array([f"{t:.3f} s {why}" for t, why in self.fault_log], dtype=str))
            except OSError:
                pass
