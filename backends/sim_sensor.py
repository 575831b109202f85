"""Simulated Weiss WTS-0614 tactile array (6 x 14 cells) on the MuJoCo plant.

Physics: the rubber cover is a row of 4 soft-contact box tiles ``wts_cover_*`` over the
pad's face (a line contact costs MuJoCo about 8 contacts instead of 2 per cell, which keeps
a 1 ms step cheap). Every frame ``cell_forces`` turns the cover's contacts into the true
cell forces (the image before the sensor's own effects):

  1. The contacts' load on the cover (``cover_wrench``): F = the force the objects press
     onto the cover along -{s}z (normal forces from the solver's ``efc_force``, decoded as
     ``mujoco.mj_contactForce`` does; friction is tangential and does not press the cells),
     the contact forces' centre of pressure c_f = sum f_k (x_k, y_k) / F over the contact
     points in {s}, and c_e, the same with each contact's elastic force e_k = p(depth_k)
     (the force law of step 3) instead of f_k. At rest c_e = c_f; while the pad moves the
     solver's forces also carry the constraint damping (reference acceleration -B v, which
     at the cover's small impedance is as large as the spring term at 1 mm/s), and c_f jumps
     by millimetres from one servo step to the next while c_e moves by tenths.
  2. The indentation field: on a grid of 2 x 2 samples per cell (the cover is exactly the
     active area, 47.6 x 20.4 mm), the depth of each sample point inside the touching geoms,
     from their signed distance functions (``sdf_union``: sphere, capsule, cylinder, box,
     ellipsoid, plane; union = min over geoms; ``sdf_lamina``: a plate of any polygon outline,
     for laminae built of several convex geoms, e.g. the volute: one field for the whole plate,
     so the seams between its pieces leave no trace).
  3. The cover's force law on that field (``cover_cells``): each sample presses with
     p(d) = imp(d)^2 d / (1 - imp(d)), the force MuJoCo's soft contact exerts at rest at a
     penetration d (f = K imp^2 d / ((1 - imp) A_ii): reference acceleration -K imp d,
     regulariser R = A_ii (1 - imp) / imp), imp(d) from the cover's solimp. With the cover's
     solimp this grows about as d^3.8 at the working depth (0.5-0.7 mm), so a tilted rod
     loads its deep end much more than a linear (Winkler) field would.
  4. The cover's point-spread function (same kernel): the elastic cover spreads each
     sample's load as a Gaussian of standard deviation ``psf_sigma_mm`` (the edge-CF paper
     reads the cover's diffusion of stress as a point-spread function), integrated over each
     cell; the part that falls beyond the active area is folded back (each sample's shares
     are renormalised), so the cells sum to the sample total.
  5. Scale: the cells are scaled to sum to F. Their moments are the field's own: no step reads
     the contacts' CoP into the image. Along the pad they are within 1-4 % of the contact
     forces' under a held tilt (tests/test_sensor_no_truth.py holds them within 10 %); the
     plant's tiles press a line at their ends, a quadrature whose seams are placed so that its
     second moment is the continuous rubber's (``backends/sim_model.py``; with even seams the
     contacts' CoP lay 8-11 % further out); across the pad (a line along {s}y tilted about
     {s}x) one tile holds the line at its two ends and the contacts' moment is three times
     the rubber's.
     Diagnostic, off by default (``match_moments=True``): tilt the cells by exp(a . (x, y)),
     the least change (in relative entropy) that puts the image's CoP on c_e, the contacts'
     elastic CoP read from the solver: an answer no real sensor has, kept only to compare.
  A touching geom of another type (mesh...) gives no field: its force goes to the sample
  under the contact forces' CoP and is spread from there.

Sensor effects (``apply_effects``, in this order, per cell, in newtons; docs/method.md §1
lists the device's: saturation near 2.9 N, less sensitive border cells, drift, hysteresis):
  1. hysteresis (``hysteresis`` = h): the reading is x (1 + h m), with a memory m in
     [-1, 1] that moves towards -1 while the load rises and towards +1 while it falls,
     m <- clip(m - (ln(x + x0) - ln(x_prev + x0)) / HYST_SPAN, -1, 1): rising loads read up
     to h low, falling loads up to h high; a reversal needs a relative load change of about
     2 HYST_SPAN to cross the loop, and a small reversal still moves the reading (slope
     1 + h m - h / HYST_SPAN >= 0.7 at the default: no dead band). Rate-independent.
     Default 0.05.
  2. sensitivity map: cells of the outer ring (rows 0 and 5, columns 0 and 13) have gain
     ``border_sensitivity``; all others 1.
  3. smooth saturation: identity up to knee = ``saturation_knee`` * S (S = saturation_n),
     then knee + (S - knee) * tanh((x - knee) / (S - knee)), which tends to S (C1 at the knee).
  4. drift: a per-cell random walk, an additive offset whose increment over dt is
     N(0, (drift_n_per_s**2) * dt); so ``drift_n_per_s`` is in N / sqrt(s).  Default 0.
  5. white noise N(0, noise_std_n**2) per cell and frame.
  6. quantisation: the device reports 12-bit counts, full scale ``adc_counts`` = 4095 at S
     (docs/method.md §8), so readings are multiples of S / 4095 = 0.71 mN (0 = off).
  7. threshold: readings below ``threshold_n`` read 0, like the WTS's own threshold
     (command 0x34); without it, clipped noise alone would sum to ~0.3 N over 84 cells.
  8. binary (``binary``, off by default): each cell reads ``binary_on_n`` if its reading is above
     ``binary_threshold_n``, else 0: the on/off sensor of the surface-following paper, whose
     image carries the contact's geometry and no force (task surface-follow).
  8. clip to [0, S]: the reading is never negative and never above full scale; NaN/inf
     (from a diverged simulation) read as 0 / S.

Timing: ``sample`` computes a new frame each time it is called (the caller schedules it at
``rate_hz``, ``period_s``) and returns the frame of ``latency_frames`` calls before (default
1: the WTS scans the matrix during one period and sends it during the next, so a frame
describes the contact one period before it arrives; zeros until the line has filled).
``t`` is the simulation time, used only for drift.

Random numbers come from one ``numpy.random.Generator`` seeded with ``SensorParams.seed``
(or the seed given to ``reset``): the same seed and the same calls give the same frames.

Row/column convention: array index [i, j], row i = 0..5 along {s}y, column j = 0..13 along
{s}x, cell centre (x, y) = ((j - 6.5) * 3.4 mm, (i - 2.5) * 3.4 mm) in {s}
(``console.model.robot.CELL_CENTERS_M``).

Compiled kernels: every per-frame step is one numba kernel (``@njit(cache=True)``, no
allocation, outputs into the caller's buffers), each with a numpy reference of the same
formula beside it (``*_ref``; tests/test_sim_sensor.py compares them); a frame runs them all in
one compiled call (``sim_wts_frame.wts_frame``, against ``SimTactileSensor.cell_forces_ref`` and
``sensor_effects_ref`` in tests/test_sim_wts_frame.py). ``warm_up`` loads them; the sensor's
constructor calls it.

This module is the model's entry: it describes it and re-exports the public names of the
modules that compute it, one job each:

    backends/sim_elastomer.py    the cover: its tiles, force law imp(d), load (step 1), cell loads (3)
    backends/sim_sdf.py          signed distances of the touching geoms (step 2)
    backends/sim_cells.py        the cell grid: sample points, point-spread transfer (steps 2, 4)
    backends/sim_moments.py      moment matching (step 5's diagnostic, off by default)
    backends/sim_wts_effects.py  the device's own effects (sensor effects 1-7)
    backends/sim_wts_frame.py    one frame in one compiled call: the steps in order, on one record
    backends/sim_wts.py          SensorParams, SimTactileSensor, warm_up
"""
from backends.sim_cells import CELL_X_FLAT_M, CELL_Y_FLAT_M, N_CELLS, SUB, band, psf_transfer, sample_grid
from backends.sim_elastomer import (cover_cells, cover_cells_ref, cover_geoms, cover_wrench, cover_wrench_ref,
                                    impedance, impedance_ref)
from backends.sim_moments import MAX_TILT_PER_M, match_moments, match_moments_ref
from backends.sim_sdf import (LAMINA_NUMERIC_PREFIX, SDF_BOX, SDF_CAPSULE, SDF_CYLINDER, SDF_ELLIPSOID,
                              SDF_ELLIPTIC_CYLINDER, SDF_LAMINA, SDF_PLANE, SDF_SPHERE, USER_ELLIPTIC_CYLINDER,
                              USER_LAMINA, lamina_outlines, sdf_kind, sdf_lamina, sdf_lamina_ref, sdf_ref, sdf_union)
from backends.sim_wts import SensorParams, SimTactileSensor, warm_up
from backends.sim_wts_effects import HYST_SPAN, HYST_X0_N, sensor_effects, sensor_effects_ref
from backends.sim_wts_frame import frame_dtype, geom_table, wts_cells, wts_effects, wts_frame

__all__ = [
    # the sensor (sim_wts)
    "SensorParams", "SimTactileSensor", "warm_up",
    # the cover (sim_elastomer)
    "cover_geoms", "impedance", "impedance_ref", "cover_wrench", "cover_wrench_ref", "cover_cells",
    "cover_cells_ref",
    # signed distances (sim_sdf)
    "SDF_SPHERE", "SDF_CAPSULE", "SDF_CYLINDER", "SDF_BOX", "SDF_ELLIPSOID", "SDF_PLANE", "SDF_ELLIPTIC_CYLINDER",
    "SDF_LAMINA", "USER_ELLIPTIC_CYLINDER", "USER_LAMINA", "LAMINA_NUMERIC_PREFIX", "sdf_union", "sdf_ref",
    "sdf_lamina", "sdf_lamina_ref", "sdf_kind", "lamina_outlines",
    # the cell grid (sim_cells)
    "N_CELLS", "SUB", "CELL_X_FLAT_M", "CELL_Y_FLAT_M", "sample_grid", "psf_transfer", "band",
    # moment matching (sim_moments)
    "MAX_TILT_PER_M", "match_moments", "match_moments_ref",
    # the device's effects (sim_wts_effects)
    "HYST_SPAN", "HYST_X0_N", "sensor_effects", "sensor_effects_ref",
    # one frame in one call (sim_wts_frame)
    "frame_dtype", "geom_table", "wts_cells", "wts_effects", "wts_frame",
]
