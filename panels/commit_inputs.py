"""Number boxes that commit on Enter or when left, never per keystroke (issue: half-typed values).

viser's number boxes (``gui.add_number`` and the box beside every slider) send their value to
the console on every keystroke: typing "12" into ``f [N]`` would command 1 N first. A small
script in the page (``install(gui)``, once per browser) holds a box's keystrokes back from the
page's own handlers while it is edited and:

- shows the uncommitted text as pending (the box tinted, a note under it: "pending: Enter or
  leave the box to apply");
- commits it on Enter or when the box loses focus: one change event with the whole value, so
  the console sees one value, the one the operator typed;
- refuses a text that is not a number (``abc``, ``1.2.3``, an empty box) with a note naming
  it, and puts the last committed value back; nothing is sent.

Arrow keys that step a box's value are held back while its text is pending (they would step
the old value). A slider's track is not affected: a drag reaches the console through
``panels.common.Bound``, which sends once the slider is quiet (released or held still).

The script is given to the page as the error handler of an image that cannot load (viser's
HTML element does not run ``<script>`` tags); it installs itself once per page.
"""
from __future__ import annotations

import html

PENDING_NOTE = "pending: Enter or leave the box to apply"

SCRIPT = r"""
(() => {
  if (window.__tactileCommit) return;
  window.__tactileCommit = true;
  const PENDING = "data-tactile-pending";
  const style = document.createElement("style");
  style.textContent = "input[" + PENDING + "]{background:#fff1cc !important;box-shadow:inset 0 0 0 1px #d9901a}";
  document.head.appendChild(style);
  const note = document.createElement("div");
  note.id = "tactile-input-note";
  note.setAttribute("role", "status");
  note.style.cssText = "position:fixed;z-index:10000;display:none;padding:1px 6px;border-radius:3px;" +
    "font:11px/1.4 sans-serif;pointer-events:none;max-width:320px;white-space:normal";
  document.body.appendChild(note);
  let noteTimer = 0;
  const show = (el, text, bad) => {
    const r = el.getBoundingClientRect();
    note.textContent = text;
    note.style.background = bad ? "#c92a2a" : "#fff1cc";
    note.style.color = bad ? "#fff" : "#5c3c00";
    note.style.display = "block";  // measured, then placed under the box, its right edge on the box's
    note.style.left = Math.max(2, Math.min(r.right - note.offsetWidth, window.innerWidth - note.offsetWidth - 2)) + "px";
    note.style.top = (r.bottom + 2) + "px";
    clearTimeout(noteTimer);
    if (bad) noteTimer = setTimeout(() => { note.style.display = "none"; }, 6000);
  };
  const hide = () => { clearTimeout(noteTimer); note.style.display = "none"; };
  const gated = (el) => el instanceof HTMLInputElement && el.closest(".mantine-NumberInput-root") !== null;
  const committed = new WeakMap();  // box -> the text the page's handlers last saw
  let passing = false;  // our own change event: let it through
  window.addEventListener("focusin", (e) => {
    const el = e.target;
    if (gated(el) && !el.hasAttribute(PENDING)) committed.set(el, el.value);
  }, true);
  window.addEventListener("input", (e) => {
    const el = e.target;
    if (passing || !gated(el)) return;
    e.stopImmediatePropagation();
    if (!committed.has(el)) committed.set(el, el.defaultValue);
    if (el.value === committed.get(el)) {
      el.removeAttribute(PENDING);
      hide();
    } else {
      el.setAttribute(PENDING, "");
      show(el, PENDING_NOTE, false);
    }
  }, true);
  const commit = (el) => {
    if (!el.hasAttribute(PENDING)) return;
    el.removeAttribute(PENDING);
    const text = el.value.trim();
    const old = committed.has(el) ? committed.get(el) : "";
    if (text === "" || !Number.isFinite(Number(text))) {
      el.value = old;  // the page's handlers never saw the typed text
      show(el, (text === "" ? "an empty box is not a number" : "\u201c" + text + "\u201d is not a number") +
        ": nothing sent, the value stays " + old, true);
      return;
    }
    committed.set(el, el.value);
    hide();
    passing = true;
    try { el.dispatchEvent(new Event("input", { bubbles: true })); } finally { passing = false; }
  };
  window.addEventListener("keydown", (e) => {
    const el = e.target;
    if (!gated(el)) return;
    if (e.key === "Enter") commit(el);
    else if ((e.key === "ArrowUp" || e.key === "ArrowDown") && el.hasAttribute(PENDING)) e.stopImmediatePropagation();
  }, true);
  window.addEventListener("blur", (e) => { if (gated(e.target)) commit(e.target); }, true);
})();
""".replace("PENDING_NOTE", repr(PENDING_NOTE).replace("'", '"'))


def page_html() -> str:
    """The HTML element that installs ``SCRIPT`` in the page (an image that fails to load)."""
    return f'<img alt="" src="data:," style="display:none" onerror="{html.escape(SCRIPT, quote=True)}">'


def install(gui) -> None:
    """Add the script to this browser's page (``gui``: a client's ``client.gui``)."""
    gui.add_html(page_html())
