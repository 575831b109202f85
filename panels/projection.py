"""Projection P, the J_inv switches a1/a2 and the contact-formation mode.

One checkbox per P entry that docs/method.md §4 allows, grouped by twist row. The rule "at most
one active entry per row" is enforced by the control loop (``Projection.set``): a toggle that
would conflict is refused, the refusal (which names the entry already active in that row)
is shown as a notification and in this panel, and the checkbox returns to the live P.
"""
from __future__ import annotations

from console.jacobian import ALLOWED_ENTRIES, SHAT_NAMES, TWIST_NAMES
from panels.common import Bound

FORMATION = ("auto", "point", "edge")


class ProjectionPanel:
    def __init__(self, ctx, container=None):
        self.ctx = ctx
        gui = ctx.gui
        self.boxes: dict[tuple[str, str], Bound] = {}
        self.message = None
        gui.add_markdown("Rows = twist axis in {s}, columns = s_hat feature. "
                         "At most one active entry per row.")
        for axis in TWIST_NAMES:
            entries = [e for e in ALLOWED_ENTRIES if e[1] == axis]
            for feat, ax in entries:
                h = gui.add_checkbox(f"P[{feat},{ax}]", initial_value=False,
                                     hint=f"drive twist {ax} from the {feat} error")
                self.boxes[(feat, ax)] = Bound(h, lambda v, f=feat, a=ax: self._toggle(f, a, v),
                                               settle_s=0.0, hold_s=0.6)
        self.message = gui.add_markdown("")
        self.a1 = Bound(gui.add_checkbox("a1 (ZMP_x = CoC_x - CoP_x)", initial_value=True),
                        lambda v: ctx.send({"op": "switches", "a1": int(bool(v))}), settle_s=0.0)
        self.a2 = Bound(gui.add_checkbox("a2 (ZMP_y = CoC_y - CoP_y)", initial_value=True),
                        lambda v: ctx.send({"op": "switches", "a2": int(bool(v))}), settle_s=0.0)
        self.mode = Bound(gui.add_dropdown("Contact formation", FORMATION, initial_value="auto"),
                          lambda v: ctx.send({"op": "formation", "mode": v}), settle_s=0.0)

    def _toggle(self, feat: str, axis: str, on: bool) -> None:
        self.ctx.send({"op": "projection", "feature": feat, "axis": axis, "on": bool(on)})

    def show_reply(self, reply: dict) -> None:
        if reply.get("op") != "projection":
            return
        if reply.get("ok"):
            self.message.content = f"OK: {reply.get('msg')}"
        else:
            self.message.content = f"**Refused:** {reply.get('msg')}"

    def update(self, rec, now: float) -> None:
        P = rec["P"]
        for (feat, axis), b in self.boxes.items():
            b.sync(bool(P[TWIST_NAMES.index(axis), SHAT_NAMES.index(feat)] > 0.5))
        self.a1.sync(bool(rec["a1"]))
        self.a2.sync(bool(rec["a2"]))
        self.mode.sync(FORMATION[int(rec["formation_mode"])])
