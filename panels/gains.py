"""Gains: K_P and K_I per twist axis, impedance stiffness and damping ratio, step limits.

Inputs carry no browser-side limits on purpose: the control process validates every value
(``ServoGains.validate``, ``ImpedanceParams.validate``, ``console.runtime.commands``) and refuses an
out-of-range one with a message naming the allowed range; the widget then returns to the
live value.
"""
from __future__ import annotations

from console.law.impedance import ImpedanceParams
from console.model.jacobian import TWIST_NAMES
from console.law.servo import GAIN_LIMITS, ServoGains
from panels.common import Bound

# the fields show the law's defaults until the loop's own values arrive (one home: console/law/)
_IMP = ImpedanceParams()
_GAINS = ServoGains()

UNITS_KP = {"x": "mm/unit", "y": "mm/unit", "z": "mm/N", "w_x": "rad/unit", "w_y": "rad/unit", "w_z": "rad/rad"}


class GainsPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.kp, self.ki = {}, {}
        self.message = None
        lo, hi = GAIN_LIMITS["kp"]
        gui.add_markdown(f"K_P in [{lo:g}, {hi:g}], K_I in [{GAIN_LIMITS['ki'][0]:g}, {GAIN_LIMITS['ki'][1]:g}] per axis.")
        for i, ax in enumerate(TWIST_NAMES):
            self.kp[ax] = Bound(gui.add_number(f"K_P {ax} [{UNITS_KP[ax]}]", initial_value=0.0, step=0.001),
                                lambda v, a=ax: ctx.send({"op": "gains", "axis": a, "kp": float(v)}))
        for i, ax in enumerate(TWIST_NAMES):
            self.ki[ax] = Bound(gui.add_number(f"K_I {ax} [{UNITS_KP[ax]}/s]", initial_value=0.0, step=0.001),
                                lambda v, a=ax: ctx.send({"op": "gains", "axis": a, "ki": float(v)}))
        L = ImpedanceParams.LIMITS
        gui.add_markdown(f"Impedance: k_trans [{L['k_trans'][0]:g}, {L['k_trans'][1]:g}] N/m, "
                         f"k_rot [{L['k_rot'][0]:g}, {L['k_rot'][1]:g}] Nm/rad, damping ratio zeta "
                         f"[{L['zeta'][0]:g}, {L['zeta'][1]:g}] (D = 2 zeta sqrt(K Lambda), translation and rotation).")
        self.k_trans = Bound(gui.add_number("stiffness translation [N/m]", initial_value=_IMP.k_trans, step=1.0),
                             lambda v: ctx.send({"op": "impedance", "k_trans": float(v)}))
        self.k_rot = Bound(gui.add_number("stiffness rotation [Nm/rad]", initial_value=_IMP.k_rot, step=0.1),
                           lambda v: ctx.send({"op": "impedance", "k_rot": float(v)}))
        self.zeta = Bound(gui.add_number("damping ratio zeta [-]", initial_value=_IMP.zeta, step=0.01),
                          lambda v: ctx.send({"op": "impedance", "zeta": float(v)}))
        self.max_step_mm = Bound(gui.add_number("step limit [mm/servo tick]", initial_value=_GAINS.max_step_mm, step=0.01),
                                 lambda v: ctx.send({"op": "gains", "max_step_mm": float(v)}))
        self.max_step_rad = Bound(gui.add_number("step limit [rad/servo tick]", initial_value=_GAINS.max_step_rad, step=0.001),
                                  lambda v: ctx.send({"op": "gains", "max_step_rad": float(v)}))
        self.message = gui.add_markdown("")

    def show_reply(self, reply: dict) -> None:
        if reply.get("op") in ("gains", "impedance"):
            self.message.content = ("OK: " if reply.get("ok") else "**Refused:** ") + str(reply.get("msg"))

    def update(self, rec, now: float) -> None:
        for i, ax in enumerate(TWIST_NAMES):
            self.kp[ax].sync(round(float(rec["kp"][i]), 6))
            self.ki[ax].sync(round(float(rec["ki"][i]), 6))
        self.k_trans.sync(round(float(rec["k_trans"]), 6))
        self.k_rot.sync(round(float(rec["k_rot"]), 6))
        self.zeta.sync(round(float(rec["zeta"]), 6))
        self.max_step_mm.sync(round(float(rec["max_step_mm"]), 6))
        self.max_step_rad.sync(round(float(rec["max_step_rad"]), 6))
