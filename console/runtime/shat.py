"""One tactile frame's features as the loop acts on them: the contact formation (the features'
own or the operator's) and s = (CoP, f, CoC, alpha) -> s_hat = J_inv s (docs/method.md §4).
Used by the loop on every frame and by the replay to recompute s_hat from recorded frames.
"""
from __future__ import annotations

import numpy as np

from console.model.features import TactileFeatures
from console.model.jacobian import transform_features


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
    # J_inv switches: the phase's a1/a2 apply once an edge is seen (ZMP paper: a1 = 0 until
    # the edge is long enough to measure); forced by the operator's formation mode.
    transform_features(s, a1 if edge else 0, a2 if edge else 0, out=out)
    if not edge:  # alpha_z is defined only for an elongated contact: no error from it
        out[5] = s_des[5] if np.isfinite(s_des[5]) else 0.0
    return edge
