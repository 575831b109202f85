"""Ground truth: what a simulated plant knows of itself that no real robot tells the controller.

A ``Backend`` (console/runtime/backend.py) gives only what a real robot gives: joint state,
tactile frames, timestamps. A simulation can also measure the plant independently of the
controller and its estimators, for metrics that compare with truth and for the 3D view; it
offers that through a second interface, ``Truth``, which hardware never implements (so it
needs no stubs). Callers ask ``truth_of(backend)`` (or ``isinstance(backend, Truth)``) and
treat None as "no truth here" (on hardware: metrics that compare with truth report None).

No feature, estimator or control law reads it: only metrics labelled as comparing with truth,
the loop's ``max_true_force`` statistic, the published ``true_force`` and the scene's drawing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable


@dataclass(frozen=True)
class SceneObject:
    """A primitive the 3D view can draw: kind is "box", "capsule", "cylinder", "sphere" or "plane"."""

    name: str
    kind: str
    size: tuple[float, ...]  # box: half extents; capsule/cylinder: (radius, half length); sphere: (radius,)
    pos: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    body: str = "world"  # moving objects are redrawn from body poses


@runtime_checkable
class Truth(Protocol):
    """The sim-only queries of a plant (``backends/sim.py``'s ``SimBackend`` implements them)."""

    def truth(self) -> dict[str, float]:
        """The plant's state at the last tactile frame, before any sensor effect: the force
        pressing the pad (``contact_force_n``) and its centre of pressure in {s} (mm)."""
        ...

    def ground_truth(self, what: str, **query: Any) -> Any:
        """Ground truth measured independently of the controller, for metrics: ``"body_pose"``
        (body=name) -> (position, rotation); ``"stiffness"`` (points, force_n) -> N/mm under a
        rigid probe; ``"scene"`` -> the scene's plant parameters (object sizes and places);
        ``"log"`` -> the scene script's per-frame truth. None for a query it cannot answer."""
        ...

    def scene_objects(self) -> list[SceneObject]:
        """Static and moving objects of the scene, for the 3D view."""
        ...


def truth_of(backend: object) -> Truth | None:
    """The backend's ``Truth`` if it offers one (a simulation), else None (hardware)."""
    return backend if isinstance(backend, Truth) else None
