"""One state record (``console.shm.STATE_DTYPE``) from a running loop: the part of a record that
the loop and its backend know (README: architecture).

The control process publishes it every 4 ticks into the shared state block; a headless run
that records (``console.runner``) fills the same record at the same rate into a local record
ring. So the console, the recorder and the Foxglove bridge read one format whichever way the
loop runs. The caller fills what only it knows: ``wall``, ``epoch``, ``seq``, ``ticks``,
``sim_paused``, ``overruns``, the rate and lateness statistics, ``param_version``,
``last_cmd_id``, ``scene_version`` and ``message``.
"""
from __future__ import annotations

import math

import numpy as np

from console.shm import CONTACT_CODES, FORMATION_CODES, PHASE_CODES, SAFETY_CODES, put_text
from console.states import OK


def fill_state(r: np.ndarray, loop, backend, frames_seen: int) -> int:
    """Fill ``r`` (a 0-d STATE_DTYPE array) from ``loop`` and ``backend``; the tactile image and
    the features only when the loop processed a new frame since ``frames_seen``. Returns the
    loop's frame count (the next call's ``frames_seen``)."""
    L = loop
    st = backend.read_state()
    kin = L.impedance.kin
    r["t"] = st.t
    r["frames"] = L.frames
    r["q"] = st.q
    r["qd"] = st.qd
    r["tau"] = st.tau
    r["p_s"] = kin.p
    r["R_s"] = kin.R
    r["p_des"] = L.x_des.p
    r["R_des"] = L.x_des.R
    if L.frames != frames_seen and L.last_frame is not None:
        frames_seen = L.frames
        r["pressure"] = L.last_frame
        ft = L._last_frame_t
        r["frame_t"] = ft if ft is not None else math.nan
        f = L.features
        if f is not None:
            r["cop"], r["coc"], r["alpha"], r["force"] = f.cop, f.coc, f.alpha, f.force
            r["contact"] = f.in_contact
            r["contact_kind"] = CONTACT_CODES.index(f.formation) if f.formation in CONTACT_CODES else 0
        if backend.is_simulation:
            r["true_force"] = backend.truth().get("contact_force_n", 0.0)
    r["s_hat"] = L.s_hat
    r["s_des"] = L.s_des
    r["P"] = L.P.matrix
    r["e_s"], r["u_s"] = L.servo.e_s, L.servo.u_s
    r["phase_index"], r["phase_count"] = L.phase_index, len(L.preset.phases)
    r["a1"], r["a2"] = L.a1, L.a2
    r["formation_mode"] = FORMATION_CODES.index(L.formation_mode)
    safety = L.safety.state
    r["safety"] = SAFETY_CODES.index(safety)
    r["phase"] = PHASE_CODES.index("hold" if safety != OK else ("paused" if L.paused else L.phase))
    g = L.servo.gains
    r["kp"], r["ki"] = g.kp, g.ki
    r["max_step_mm"], r["max_step_rad"] = g.max_step_mm, g.max_step_rad
    ip = L.impedance.params
    r["k_trans"], r["k_rot"], r["zeta"] = ip.k_trans, ip.k_rot, ip.zeta
    put_text(r, "task", L.preset.name)
    put_text(r, "phase_name", L.phase_name)
    put_text(r, "backend", backend.name)
    put_text(r, "reason", L.safety.reason)
    return frames_seen
