"""Ground truth as the tasks' metrics ask for it: through the run's loop's ``truth`` (the
backend's ``Truth``, console/runtime/truth.py, which a simulation offers; None on hardware).
Only metrics that are labelled as comparing with truth call it.
"""
from __future__ import annotations

from typing import Any


def ground_truth(loop: Any, what: str, **query: Any) -> Any:
    """``loop.truth.ground_truth(what, **query)``, or None where the loop has no truth (hardware)."""
    truth = loop.truth
    return None if truth is None else truth.ground_truth(what, **query)
