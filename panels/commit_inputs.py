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

The editing keys reach the box (the text changes as typed) but not the page's handlers, so
the arrow keys move the caret and no longer step a box's value on each press (a step per
key press is a value per keystroke); Escape, the EMERGENCY STOP key, and Tab pass. A slider's track is not affected: a drag reaches the console through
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
  window.__tactilePass = (fn) => { passing = true; try { fn(); } finally { passing = false; } };  // tests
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
    const typed = el.value;
    committed.set(el, typed);
    hide();
    // As the formatter would have seen "select all, type the new text": the old text selected
    // and a key pressed (it records the caret), then the new text, the caret at its end.
    const set = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    passing = true;
    try {
      set.call(el, old);
      el.setSelectionRange(0, old.length);
      el.dispatchEvent(new KeyboardEvent("keydown", { key: "Unidentified", bubbles: true }));
      set.call(el, typed);
      el.setSelectionRange(typed.length, typed.length);
      el.dispatchEvent(new Event("input", { bubbles: true }));
    } finally { passing = false; }
  };
  // Editing keys reach the browser (the text changes as typed) but not the page's handlers: the
  // number box's formatter remembers the caret of every key it sees and, at the commit, reads
  // the whole new text against that stale caret (a "3" retyped as "2.5" was dropped). Escape
  // (the EMERGENCY STOP key) and Tab pass.
  const EDIT_KEYS = new Set(["Backspace", "Delete", "ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "Home", "End"]);
  window.addEventListener("keydown", (e) => {
    const el = e.target;
    if (passing || !gated(el)) return;
    if (e.key === "Enter") {
      commit(el);
      e.stopImmediatePropagation();
    } else if (e.key.length === 1 || EDIT_KEYS.has(e.key)) {
      e.stopImmediatePropagation();
    }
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
