"""Sensor layouts: where each tactile cell sits in the sensor frame {s}.

A layout maps a pressure image of shape ``(rows, cols)`` to cell centres in millimetres.
Row ``i`` runs along {s}y and column ``j`` along {s}x; the centre of cell ``(i, j)`` of a
regular grid is ``x = (j - (cols-1)/2) * pitch``, ``y = (i - (rows-1)/2) * pitch`` (docs/method.md §3).
For the WTS-0614 that is ``x = (j - 6.5) * 3.4 mm``, ``y = (i - 2.5) * 3.4 mm``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

LAYOUT_DIR = Path(__file__).resolve().parent.parent / "static" / "layouts"


@dataclass(frozen=True)
class SensorLayout:
    """A regular grid of square cells centred on the {s} origin."""

    name: str
    rows: int
    cols: int
    pitch_mm: float
    cell_saturation_n: float = float("inf")
    x_mm: np.ndarray = field(init=False, repr=False, compare=False)
    y_mm: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1 or not self.pitch_mm > 0:
            raise ValueError(f"layout {self.name!r}: rows, cols and pitch must be positive")
        j = np.arange(self.cols, dtype=float)
        i = np.arange(self.rows, dtype=float)
        xs = (j - (self.cols - 1) / 2.0) * self.pitch_mm
        ys = (i - (self.rows - 1) / 2.0) * self.pitch_mm
        x, y = np.meshgrid(xs, ys)  # (rows, cols): x varies along columns, y along rows
        x.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "x_mm", x)
        object.__setattr__(self, "y_mm", y)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def cell_area_mm2(self) -> float:
        return self.pitch_mm**2

    @classmethod
    def from_json(cls, path: str | Path) -> "SensorLayout":
        d = json.loads(Path(path).read_text())
        return cls(
            name=d["name"],
            rows=int(d["rows"]),
            cols=int(d["cols"]),
            pitch_mm=float(d["pitch_mm"]),
            cell_saturation_n=float(d.get("cell_saturation_n", float("inf"))),
        )


def load_layout(name: str) -> SensorLayout:
    """Load a layout shipped in ``static/layouts/<name>.json``."""
    path = LAYOUT_DIR / f"{name}.json"
    if not path.exists():
        known = sorted(p.stem for p in LAYOUT_DIR.glob("*.json"))
        raise ValueError(f"unknown sensor layout {name!r}; known layouts: {', '.join(known)}")
    return SensorLayout.from_json(path)


WTS0614 = load_layout("wts0614")  # the pad of this project: its one home is the JSON file
