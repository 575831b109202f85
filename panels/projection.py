"""Projection P as the papers draw it, the J_inv switches a1/a2 and the contact-formation mode.

P is shown as a clickable 6 x 6 grid (rows = twist axes x, y, z, w_x, w_y, w_z in {s}; columns =
s_hat features), the way docs/method.md §4 writes it:

- an entry the method allows toggles on a click (``op: projection``, the same command the
  control loop has always taken); an active entry is filled;
- an entry the method does not use is greyed, and says why on hover;
- the one-per-row rule is visible: a row that holds an entry is marked (a dot by its name), its
  other allowed entries are crossed out and say on hover that they would be refused, naming
  the entry that holds the row; the control loop enforces the rule
  (``Projection.set``), and a refusal (which names the entry that holds the row) is shown under
  the grid and as a notification;
- the columns of the features that P uses are highlighted (the guided mode points at them).

The grid is HTML (``gui.add_html``); a click reaches the console through a hidden text input of
this panel (the page's own message channel, ``window.__viserMutable.sendMessage``), whose
value names the entry.
"""
from __future__ import annotations

import html

import numpy as np

from console.model.jacobian import ALLOWED_ENTRIES, SHAT_NAMES, TWIST_NAMES
from panels.common import Bound

FORMATION = ("auto", "point", "edge")
SHORT = {"alpha_z": "α_z"}
GRID_CSS = (
    "<style>.pgrid{border-collapse:collapse;font:11px monospace;margin:2px 0}"
    ".pgrid th,.pgrid td{border:1px solid #bbb;padding:2px 3px;text-align:center;min-width:30px}"
    ".pgrid td.on{background:#1f77b4;color:#fff;font-weight:bold;cursor:pointer}"
    ".pgrid td.free{background:#fff;color:#333;cursor:pointer}"
    ".pgrid td.held{background:#f4f4f4;color:#999;cursor:pointer}"
    ".pgrid td.no{background:#ddd;color:#aaa;cursor:not-allowed}"
    ".pgrid th.used{background:#ffe9a8}.pgrid th.row{text-align:left;white-space:nowrap}"
    ".pgrid td.on.hl{outline:3px solid #ff9f1c;outline-offset:-3px}</style>")


def forbidden_reason(feature: str, axis: str) -> str:
    """Why P[feature, axis] may not be set (docs/method.md §4)."""
    axes = [a for f, a in ALLOWED_ENTRIES if f == feature]
    feats = [f for f, a in ALLOWED_ENTRIES if a == axis]
    return (f"P[{feature},{axis}] is not an entry the method uses (docs/method.md §4): {feature} drives "
            f"{', '.join(axes)}; twist {axis} is driven by {' or '.join(feats)}")


def grid_html(P: np.ndarray, target_uuid: str, highlight: bool = False) -> str:
    """The P grid for the live matrix ``P`` (rows twist, columns s_hat)."""
    used = set(np.nonzero(P.any(axis=0))[0])
    out = [GRID_CSS, '<table class="pgrid" data-grid="P"><tr><th>twist \\ s_hat</th>']
    for c, f in enumerate(SHAT_NAMES):
        out.append(f'<th class="{"used" if c in used else ""}" title="{f}">{html.escape(SHORT.get(f, f))}</th>')
    out.append("</tr>")
    for r, axis in enumerate(TWIST_NAMES):
        held = [SHAT_NAMES[c] for c in np.nonzero(P[r] > 0.5)[0]]
        tip = (f"row {axis} holds P[{held[0]},{axis}]: at most one active entry per row" if held
               else f"row {axis} is free: it holds its pose until an entry is set")
        out.append(f'<tr><th class="row" title="{html.escape(tip)}">{axis}{" &#9679;" if held else ""}</th>')
        for c, f in enumerate(SHAT_NAMES):
            key = f"{f},{axis}"
            on = P[r, c] > 0.5
            if (f, axis) not in ALLOWED_ENTRIES:
                cls, tip, click = "no", forbidden_reason(f, axis), ""
            else:
                if on:
                    cls, tip = "on" + (" hl" if highlight else ""), f"P[{f},{axis}] active: twist {axis} follows the {f} error; click to clear"
                elif held:
                    cls, tip = "held", (f"row {axis} holds P[{held[0]},{axis}]: P[{f},{axis}] would be refused "
                                        f"(one entry per row); clear P[{held[0]},{axis}] first")
                else:
                    cls, tip = "free", f"click to set P[{f},{axis}]: twist {axis} follows the {f} error"
                click = (f' onclick="window.__viserMutable.sendMessage({{type:\'GuiUpdateMessage\',uuid:\'{target_uuid}\','
                         f'updates:{{value:\'{key},{"off" if on else "on"},\'+Date.now()}}}})"')
            text = {"on": "1", "free": "0", "held": "&times;"}.get(cls.split()[0], "&middot;")
            out.append(f'<td class="{cls}" data-p="{key}" title="{html.escape(tip)}"{click}>{text}</td>')
        out.append("</tr>")
    out.append("</table>")
    return "".join(out)


class ProjectionPanel:
    def __init__(self, ctx, container=None):
        self.ctx = ctx
        gui = ctx.gui
        gui.add_markdown("**P** (rows = twist axis in {s}, columns = s_hat feature; at most one active entry "
                         "per row). Click an entry to toggle it; greyed entries are not used by the method "
                         "(hover for why).")
        self.clicks = gui.add_text("P entry clicked", initial_value="", visible=False)
        self.clicks.on_update(self._clicked)
        self.grid = gui.add_html("")
        self.message = gui.add_markdown("")
        self.a1 = Bound(gui.add_checkbox("a1 (ZMP_x = CoC_x - CoP_x)", initial_value=True),
                        lambda v: ctx.send({"op": "switches", "a1": int(bool(v))}), settle_s=0.0)
        self.a2 = Bound(gui.add_checkbox("a2 (ZMP_y = CoC_y - CoP_y)", initial_value=True),
                        lambda v: ctx.send({"op": "switches", "a2": int(bool(v))}), settle_s=0.0)
        self.mode = Bound(gui.add_dropdown("Contact formation", FORMATION, initial_value="auto"),
                          lambda v: ctx.send({"op": "formation", "mode": v}), settle_s=0.0)
        self._P = None
        self.highlight = False

    def _clicked(self, event) -> None:
        if getattr(event, "client", None) is None:
            return
        parts = str(self.clicks.value).split(",")
        if len(parts) < 3:
            return
        feat, axis, state = parts[0], parts[1], parts[2]
        if feat not in SHAT_NAMES or axis not in TWIST_NAMES:
            self.ctx.notify("Refused", f"unknown P entry {feat},{axis}")
            return
        self._toggle(feat, axis, state == "on")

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
        P = np.asarray(rec["P"], float)
        key = (P.tobytes(), self.highlight)
        if key != self._P:
            self._P = key
            self.grid.content = grid_html(P, self.clicks._impl.uuid, self.highlight)
        self.a1.sync(bool(rec["a1"]))
        self.a2.sync(bool(rec["a2"]))
        self.mode.sync(FORMATION[int(rec["formation_mode"])])
