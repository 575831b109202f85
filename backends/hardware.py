"""One backend for the real devices: the LWR 4+ over FRI and/or the WTS-0614 over serial (docs/method.md §8).

    HardwareBackend(arm=FriArm(...), sensor=WtsSensor(...))   "hardware": the whole rig
    HardwareBackend(arm=None, sensor=WtsSensor(...))          "sensor-only": no arm
    HardwareBackend(arm=FriArm(...), sensor=None)             "arm-only": no tactile sensor

The same ``ControlLoop`` as the simulation runs on it. With an arm, the FRI measurements set the
clock (``paced_by_device``: ``step`` blocks until the next one); without one, ``step`` paces
itself to 1 kHz of wall clock and the arm stands at the home posture (nothing is commanded).
A backend without a sensor or without an arm never starts a task (``has_tactile`` /
``has_arm``): the console only offers what it can do safely (jog, or the sensor's heatmap and
calibration).
"""
from __future__ import annotations

import sys

import numpy as np

from console.model import robot
from console.runtime.backend import Backend, RobotState, TactileFrame
from console.runtime.pacer import Pacer


SWITCH_INTERVAL_S = 0.0002


class HardwareBackend(Backend):
    is_simulation = False
    paced_by_device = True

    def __init__(self, arm=None, sensor=None, scene: str = "rod_on_table"):
        if arm is None and sensor is None:
            raise ValueError("a hardware backend needs an arm, a sensor or both")
        self.arm = arm
        self.sensor = sensor
        self.scene = scene  # the task's scene name (for the console: no model of the real world)
        self.has_arm = arm is not None
        self.has_tactile = sensor is not None
        self.name = "hardware" if arm and sensor else ("arm-only" if arm else "sensor-only")
        self.compensates_gravity = arm is not None and arm.p.mode == "joint"
        self.wants_pose = arm is not None and arm.p.mode == "cartesian"
        self.dt = arm.sample_time if arm is not None else 0.001
        self.tactile_rate_hz = sensor.p.rate_hz if sensor is not None else 100.0
        self._static = RobotState(q=robot.Q_HOME.copy())
        self._pacer = Pacer(self.dt) if arm is None else None
        self._ticks = 0
        if arm is not None and sensor is not None:
            # The sensor's reader thread must never keep the FRI loop from its 1 ms answer: a
            # thread waiting for the GIL gets it after this interval at the latest (default 5 ms).
            sys.setswitchinterval(SWITCH_INTERVAL_S)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset on a real rig (a latched fault stays until re-armed)."""

    def read_state(self) -> RobotState:
        if self.arm is not None:
            return self.arm.read_state()
        self._static.t = self._ticks * self.dt
        return self._static

    def poll_tactile(self) -> TactileFrame | None:
        return self.sensor.poll() if self.sensor is not None else None

    def command_torque(self, tau: np.ndarray) -> None:
        if self.arm is not None:
            self.arm.command_torque(tau)

    def command_pose(self, p, R, k_trans, k_rot, zeta) -> None:
        if self.arm is not None:
            self.arm.command_pose(p, R, k_trans, k_rot, zeta)

    def step(self) -> None:
        if self.arm is not None:
            self.arm.step()
            return
        self._pacer.wait()
        self._pacer.done()
        self._ticks += 1

    def rearm(self) -> tuple[bool, str]:
        return self.arm.rearm() if self.arm is not None else (True, "")

    def diagnostics(self) -> dict:
        d: dict = {"kind": self.name}
        if self.arm is not None:
            d["fri"] = self.arm.diagnostics()
        if self.sensor is not None:
            d["wts"] = self.sensor.diagnostics()
        return d

    def device_command(self, cmd: dict) -> str:
        target = cmd.get("target")
        if target == "sensor":
            if self.sensor is None:
                raise ValueError(f"the {self.name} backend has no tactile sensor")
            args = {k: v for k, v in cmd.items() if k not in ("op", "target", "action", "id", "client")}
            return self.sensor.command(str(cmd.get("action")), **args)
        raise ValueError(f"unknown device {target!r}; valid: sensor")

    def close(self) -> None:
        for dev in (self.arm, self.sensor):
            if dev is not None:
                dev.close()
