"""A task preset's settings for the loop's parts: the servo gains (docs/method.md §5), the
Cartesian impedance (eq. 1) and the Gaussian image (§7), each the default with the preset's
overrides, validated (a bad preset is refused with a message naming the key).
"""
from __future__ import annotations

from dataclasses import replace

from console.law.impedance import ImpedanceParams
from console.law.servo import ServoGains
from console.model.gaussian_image import GaussianImageParams
from console.model.jacobian import TWIST_NAMES
from console.tasks.presets import TaskPreset


def gaussian_params(preset: TaskPreset) -> GaussianImageParams:
    """The preset's Gaussian image settings (``"gaussian": {"pixel_mm", "k", "mu"}``, §7)."""
    spec = dict(preset.gaussian)
    bad = sorted(set(spec) - {"pixel_mm", "k", "mu", "sigma_floor"})
    if bad:
        raise ValueError(f"preset {preset.name}: gaussian.{bad[0]} unknown; valid: pixel_mm, k, mu, sigma_floor")
    prm = GaussianImageParams(pixel_mm=float(spec.get("pixel_mm", 2.5)), k=int(spec.get("k", 5)),
                              sigma_floor=float(spec.get("sigma_floor", 0.5)),
                              mu_mm_per_grey=float(spec.get("mu", 0.05)))
    prm.validate()
    return prm


def preset_gains(preset: TaskPreset) -> ServoGains:
    """The default servo gains with the preset's overrides (``"gains": {"kp": {"x": 0.02}, ...}``)."""
    g = ServoGains()
    spec = preset.gains
    for key in ("kp", "ki"):
        for axis, v in (spec.get(key) or {}).items():
            if axis not in TWIST_NAMES:
                raise ValueError(f"preset {preset.name}: gains.{key} names unknown axis {axis!r}")
            getattr(g, key)[TWIST_NAMES.index(axis)] = float(v)
    for key in ("max_step_mm", "max_step_rad", "max_offset_mm", "max_offset_rad"):
        if key in spec:
            setattr(g, key, float(spec[key]))
    g.validate()
    return g


def preset_impedance(preset: TaskPreset) -> ImpedanceParams:
    """The default impedance with the preset's overrides (``"impedance": {"k_trans": 1500}``)."""
    bad = [k for k in preset.impedance if k not in ImpedanceParams.LIMITS]
    if bad:
        raise ValueError(f"preset {preset.name}: impedance names unknown key(s) {bad}; "
                         f"valid: {', '.join(ImpedanceParams.LIMITS)}")
    p = replace(ImpedanceParams(), **preset.impedance)
    p.validate()
    return p
