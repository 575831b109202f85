"""MuJoCo plant: the LWR 4+ with the WTS-0614 pad in a scene, under torque control.

The controller only sees what the real robot would give it (``Backend``): joint state every
1 ms and a tactile frame at the sensor rate. Physics runs in lockstep with the controller:
one ``step`` is one ``mj_step`` of ``dt`` = 1 ms, so a simulated result never depends on
wall-clock timing.

Model mismatch (``SimBackend(mismatch=...)``): by default the plant has exactly the
controller's inertial parameters (both models come from one table, static/build_models.py),
which no real arm does. A ``PlantMismatch`` (or the name of one in ``MISMATCH_PRESETS``)
changes the arm links' inertial parameters in the loaded MjModel (``body_mass``,
``body_inertia``, ``body_ipos`` of ``lwr_link_1..7``; then ``mj_setConst``), so that gravity
compensation, the Cartesian inertia behind the damping and the null-space term are computed
on a model that is not the plant's, as on hardware. The pad (weighed with the sensor), the
base and the scene keep theirs. The changes are deterministic: the per-link factors and
directions come from ``numpy.random.default_rng(seed)`` drawn in link order. A task names one
through its scene option ``plant.mismatch`` (a preset name, or ``"exact"`` for none), which the
constructor's ``mismatch`` argument overrides when given.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from backends import sim_biotac_phalanx, sim_scripts, sim_tactip, sim_truth
from backends.sim_biotac import BioTacParams, SimBioTacSensor
from backends.sim_biotac_phalanx import SimBioTacPhalanxSensor
from backends.sim_model import scene_xml
from backends.sim_scene import apply_scene_options, load_scene
from backends.sim_tactip import SimTacTipSensor, TacTipParams
from backends.sim_skin import SimSkinSensor, SkinParams
from backends.sim_tekscan import SimTekscanSensor, TekscanParams
from backends.sim_wts import SensorParams, SimTactileSensor, warm_up
from console.model.rig import DEFAULT_ROBOT, load_robot, load_sensor, sensor_names
from console.runtime.backend import Backend, BackendError, RobotState, TactileFrame
from console.runtime.timing import cost_us, paced_cost_us
from console.runtime.truth import SceneObject, Truth

SIM_SENSORS = ("wts", "tekscan", "biotac", "tactip", "skin", "biotac-phalanx")  # the simulated sensor models a sensor description's ``sim`` may name
# the sensors that replace the WTS pad on the flange (their own body, through MjSpec)
MOUNTS = {"tactip": sim_tactip.mount, "biotac-phalanx": sim_biotac_phalanx.mount}

__all__ = ["MISMATCH_BODIES", "SIM_SENSORS", "MISMATCH_PRESETS", "PlantMismatch", "SimBackend", "apply_scene_options",
           "mismatch_names", "resolve_mismatch"]

_KINDS = {
    mujoco.mjtGeom.mjGEOM_BOX: "box",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
    mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
    mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
    mujoco.mjtGeom.mjGEOM_PLANE: "plane",
}


MISMATCH_BODIES = tuple(f"lwr_link_{i}" for i in range(1, 8))


@dataclass(frozen=True)
class PlantMismatch:
    """Inertial parameters of the plant's arm links other than the controller's.

    Link i (in order 1..7) gets, from one ``numpy.random.default_rng(seed)``:
      mass      m_i * mass_scale * (1 + mass_spread * u_i), u_i ~ U(-1, 1)
      inertia   I_i * (its mass factor) * (1 + inertia_spread * v_i), v_i ~ U(-1, 1)
                (the principal moments scaled alike, so they stay a valid inertia)
      CoM       c_i + com_shift_m * n_i, n_i a uniform random unit vector (link frame)
    """

    mass_scale: float = 1.0
    mass_spread: float = 0.0
    inertia_spread: float = 0.0
    com_shift_m: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mass_scale", "mass_spread", "inertia_spread", "com_shift_m"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (self.mass_scale > 0 and self.mass_spread < 1 and self.inertia_spread < 1):
            raise ValueError("mass_scale must be > 0 and the spreads below 1")

    def apply(self, model: mujoco.MjModel, bodies: tuple[str, ...] = MISMATCH_BODIES) -> list[dict]:
        """Change ``model``'s arm links (``bodies``, in order) in place; returns per link the old
        and new values."""
        rng = np.random.default_rng(self.seed)
        table = []
        for name in bodies:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if b < 0:
                raise ValueError(f"model has no body {name}")
            u, v = rng.uniform(-1.0, 1.0, size=2)
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            k_mass = self.mass_scale * (1.0 + self.mass_spread * u)
            k_inertia = k_mass * (1.0 + self.inertia_spread * v)
            row = {"body": name, "mass": float(model.body_mass[b]), "com": model.body_ipos[b].tolist(),
                   "inertia": model.body_inertia[b].tolist()}
            model.body_mass[b] *= k_mass
            model.body_inertia[b] *= k_inertia
            model.body_ipos[b] += self.com_shift_m * n
            row.update(plant_mass=float(model.body_mass[b]), plant_com=model.body_ipos[b].tolist(),
                       plant_inertia=model.body_inertia[b].tolist())
            table.append(row)
        return table


MISMATCH_PRESETS: dict[str, PlantMismatch] = {
    # a CAD model against the real arm: every link's mass within +-10 %, its inertia within
    # a further +-25 %, its centre of mass 15 mm away (identified LWR models differ from the
    # CAD values by about this much)
    "cad": PlantMismatch(mass_spread=0.10, inertia_spread=0.25, com_shift_m=0.015, seed=0),
    # the same with the whole arm 10 % heavier / lighter than the controller believes
    "cad+10": PlantMismatch(mass_scale=1.10, mass_spread=0.10, inertia_spread=0.25, com_shift_m=0.015, seed=0),
    "cad-10": PlantMismatch(mass_scale=0.90, mass_spread=0.10, inertia_spread=0.25, com_shift_m=0.015, seed=0),
}


def mismatch_names() -> list[str]:
    return list(MISMATCH_PRESETS)


def resolve_mismatch(mismatch: "str | PlantMismatch | None") -> PlantMismatch | None:
    """None, a preset name, or a ``PlantMismatch`` -> ``PlantMismatch`` or None."""
    if mismatch is None or isinstance(mismatch, PlantMismatch):
        return mismatch
    if isinstance(mismatch, str) and mismatch in MISMATCH_PRESETS:
        return MISMATCH_PRESETS[mismatch]
    raise ValueError(f"unknown plant mismatch {mismatch!r}; valid: {', '.join(mismatch_names())} "
                     "(or a PlantMismatch, or None)")


class SimBackend(Backend, Truth):
    """The plant (``Backend``) and its ground truth (``Truth``, console/runtime/truth.py)."""

    name = "sim"
    is_simulation = True

    def __init__(self, scene: str = "rod_on_table", sensor: SensorParams | None = None,
                 q0: np.ndarray | None = None, seed: int | None = None,
                 scene_options: dict | None = None,
                 mismatch: "str | PlantMismatch | None" = None,
                 robot: str | None = None, sensor_name: str | None = None):
        self.scene = scene
        self.scene_options = dict(scene_options or {})
        # the arm: the one chosen (--robot), else a run's (scene option plant.robot, a results entry's rig)
        self.robot_description = load_robot(robot or str(self.scene_options.get("plant.robot", DEFAULT_ROBOT)))
        rd = self.robot_description
        # the sensor: the one chosen (--sensor), else the task's (scene option sensor.layout), else the
        # robot's own ([mount] sensor: the WTS-0614 unless its description names another)
        chosen = sensor_name or str(self.scene_options.get("sensor.layout", rd.default_sensor))
        sd = load_sensor(chosen) if chosen in sensor_names() else None
        if sd is None or sd.sim not in SIM_SENSORS:
            simulated = [n for n in sensor_names() if load_sensor(n).sim in SIM_SENSORS]
            what = "--sensor" if sensor_name else "scene option sensor.layout ="
            raise ValueError(f"{what} {chosen!r}: no simulated sensor; valid: {', '.join(simulated)}")
        self.sensor_description = sd
        if mismatch is None:  # a task's own: scene option plant.mismatch ("exact" = none)
            named = str(self.scene_options.get("plant.mismatch", "exact"))
            mismatch = None if named == "exact" else named
        self.mismatch = resolve_mismatch(mismatch)
        mount = MOUNTS.get(sd.sim)
        if rd.name == DEFAULT_ROBOT and mount is None:  # raises for unknown scenes
            self.model = load_scene(scene, self.scene_options)
        elif mount is None:  # the same scene with another arm (static/robots/<name>.toml's model file)
            self.model = mujoco.MjModel.from_xml_string(scene_xml(scene, rd))
            apply_scene_options(self.model, self.scene_options)
        else:  # the sensor's own body in place of the pad on the flange (the TacTip, the BioTac's phalanx)
            spec = mujoco.MjSpec.from_string(scene_xml(scene, rd))
            mount(spec, sd)
            self.model = spec.compile()
            apply_scene_options(self.model, self.scene_options)
        self._position = rd.interface == "position"  # position actuators: joint targets
        warm_up()
        self.data = mujoco.MjData(self.model)
        self.mismatch_table: list[dict] = []
        if self.mismatch is not None:  # the plant's inertial parameters, not the controller's
            self.mismatch_table = self.mismatch.apply(self.model, self.robot_description.links)
            mujoco.mj_setConst(self.model, self.data)
        self.dt = float(self.model.opt.timestep)
        self.sensor_params = sensor or SensorParams()
        sensor_opts = {k.partition(".")[2]: v for k, v in self.scene_options.items()
                       if k.startswith("sensor.") and k != "sensor.layout"}
        if sensor_opts:  # a scene's own sensor settings (e.g. sensor.match_moments = 0)
            valid = set(SensorParams.__dataclass_fields__)
            bad = sorted(set(sensor_opts) - valid)
            if bad:
                raise ValueError(f"scene option sensor.{bad[0]}: not a sensor parameter; valid: {', '.join(sorted(valid))}")
            self.sensor_params = replace(self.sensor_params, **{
                k: type(getattr(self.sensor_params, k))(v) for k, v in sensor_opts.items()})
        if sd.sim == "wts":
            self.sensor = SimTactileSensor(self.model, self.sensor_params)
        elif sd.sim == "tekscan":  # the second: a Tekscan film under the same cover
            self.sensor = SimTekscanSensor(self.model, TekscanParams(rate_hz=self.sensor_params.rate_hz,
                                                                     seed=self.sensor_params.seed))
        elif sd.sim == "skin":  # a curved fingertip skin (the 4-joint finger's, backends/sim_skin.py)
            sp = self.sensor_params
            self.sensor = SimSkinSensor(self.model, sd, SkinParams(
                rate_hz=sp.rate_hz, binary=sp.binary, binary_threshold_n=sp.binary_threshold_n,
                binary_on_n=sp.binary_on_n, seed=sp.seed))
        elif sd.sim == "biotac":  # the third: the BioTac's 19 electrodes under the same cover, raw counts
            self.sensor = SimBioTacSensor(self.model, BioTacParams(rate_hz=self.sensor_params.rate_hz,
                                                                   seed=self.sensor_params.seed))
        elif sd.sim == "biotac-phalanx":  # the same electrodes on the Shadow-like phalanx (its own body)
            self.sensor = SimBioTacPhalanxSensor(self.model, sd, BioTacParams(rate_hz=self.sensor_params.rate_hz,
                                                                              seed=self.sensor_params.seed))
        else:  # the TacTip's pins (backends/sim_tactip.py)
            self.sensor = SimTacTipSensor(self.model, sd, TacTipParams(rate_hz=self.sensor_params.rate_hz,
                                                                       seed=self.sensor_params.seed))
        self.layout = self.sensor_description.layout
        # the scene's own motion and per-frame truth (tray mass, ...)
        self.script = sim_scripts.for_scene(scene, self.model, {
            k.partition(".")[2]: v for k, v in self.scene_options.items() if k.startswith("script.")})
        self.tactile_rate_hz = float(self.sensor_params.rate_hz)
        self.q0 = np.array(rd.home_for(sd) if q0 is None else q0, dtype=float)  # {s} at the home pose
        m = self.model
        self._qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                               for n in rd.joints])
        self._dadr = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                               for n in rd.joints])
        self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                              for n in rd.actuators])
        # The arm's joints are contiguous in qpos/qvel/ctrl: the state is a view on MuJoCo's own
        # arrays (no copy per tick; valid until the next step, as on hardware).
        self._qsl = _as_slice(self._qadr)
        self.arm_dofs = _as_slice(self._dadr)  # the arm's 7 dofs in MuJoCo's qvel-sized arrays (a slice if contiguous)
        self._asl = _as_slice(self._act)
        n = rd.n_joints
        self._ctrl = self.data.ctrl[self._asl] if isinstance(self._asl, slice) else _Scatter(self.data.ctrl, self._act)
        self._state = RobotState(q=self.data.qpos[self._qsl], qd=self.data.qvel[self.arm_dofs], tau=np.zeros(n))
        self._views = np.shares_memory(self._state.q, self.data.qpos) and np.shares_memory(self._state.qd, self.data.qvel)
        if not self._views:
            self._state = RobotState(q=np.zeros(n), qd=np.zeros(n), tau=np.zeros(n))  # not contiguous: copy
        self._frame_period = 1.0 / self.tactile_rate_hz
        self._steps_per_frame = max(1, int(round(self._frame_period / self.dt)))
        self._steps = 0
        self._seq = 0
        self._pending: TactileFrame | None = None
        self.reset(seed)

    # -- Backend -------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = self.q0
        if self._position:  # the servo holds the start posture
            self.data.ctrl[self._act] = self.q0
        mujoco.mj_forward(self.model, self.data)
        self.sensor.reset(seed)
        if self.script is not None:
            self.script.reset()
        self._steps = 0
        self._seq = 0
        self._pending = None
        self._state.tau[:] = 0.0
        self._sample()

    def read_state(self) -> RobotState:
        s, d = self._state, self.data
        s.t = d.time
        if not self._views:
            s.q[:] = d.qpos[self._qsl]
            s.qd[:] = d.qvel[self.arm_dofs]
        return s

    def poll_tactile(self) -> TactileFrame | None:
        f, self._pending = self._pending, None
        return f

    def command_torque(self, tau: np.ndarray) -> None:
        if self._position:
            raise BackendError(f"the {self.robot_description.name} takes joint position targets, not torques")
        self._ctrl[...] = tau  # a view of the arm's actuators in MuJoCo's ctrl (fixed for this MjData)
        self._state.tau[:] = tau

    def command_position(self, q: np.ndarray) -> None:
        """The arm's servo target (a position-controlled robot: its description's interface)."""
        if not self._position:
            raise BackendError(f"the {self.robot_description.name} takes joint torques, not position targets")
        self.data.ctrl[self._asl] = q

    def step(self) -> None:
        if self.script is not None:
            self.script.before_step(self.data)
        mujoco.mj_step(self.model, self.data)
        if self._position:  # the servo's torques, as the robot reports them
            self._state.tau[:] = self.data.actuator_force[self._asl]
        self._steps += 1
        if self._steps % self._steps_per_frame == 0:
            self._sample()

    def _sample(self) -> None:
        p = self.sensor.sample(self.data, float(self.data.time))
        if self.script is not None:
            self.script.on_frame(self.data, self.sensor.last_force_n)
        self._seq += 1
        self._pending = TactileFrame(float(self.data.time), self._seq, p)

    # -- benchmark -------------------------------------------------------------------------
    def _step_on_a_copy(self):
        """``mj_step`` on a copy of the current state (the live plant does not move)."""
        d = mujoco.MjData(self.model)
        d.qpos[:], d.qvel[:], d.ctrl[:] = self.data.qpos, self.data.qvel, self.data.ctrl
        mujoco.mj_forward(self.model, d)
        live = self.data

        def mj_step() -> None:
            d.qpos[:] = live.qpos
            d.qvel[:] = live.qvel
            mujoco.mj_step(self.model, d)
        return mj_step

    def stage_costs(self, n: int = 3000) -> dict[str, float]:
        """Microseconds per call of the plant's own stages, back to back, on copies of the current
        state (``tactile-console bench``): one ``mj_step`` and one simulated tactile frame."""
        return {"mj_step (per tick)": cost_us(self._step_on_a_copy(), n),
                "sensor sample (per frame)": cost_us(lambda: self.sensor.sample(self.data, 1.0), n // 3)}

    def paced_stage_costs(self, n: int = 1000) -> dict[str, float]:
        """One ``mj_step`` once a 1 ms period, as the console's control process steps. Taken after
        the back-to-back figures: after a paced loop those read up to 1.7x high for a while
        (docs/performance.md, "A tick after a period's gap")."""
        return {"mj_step, paced at 1 kHz": paced_cost_us(self._step_on_a_copy(), n)}

    # -- Truth -----------------------------------------------------------------------------
    def ground_truth(self, what: str, **query):
        """``"body_pose"`` (body=name) -> (position, rotation matrix) now; ``"stiffness"``
        (points = (n, 3) contact points in {g}, force_n) -> N/mm under a rigid probe at each
        point (``backends/sim_truth.py``); ``"scene"`` -> the scene's plant parameters."""
        if what == "body_pose":
            b = self.model.body(query["body"]).id
            return self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy()
        if what == "stiffness":
            return sim_truth.probe_stiffness(self.scene, np.asarray(query["points"], float),
                                             float(query.get("force_n", 5.0)), self.scene_options)
        if what == "scene":
            return sim_truth.scene_facts(self.scene, self.scene_options)
        if what == "log":  # the scene script's per-frame truth (backends/sim_scripts.py)
            return None if self.script is None else self.script.log()
        return None

    def truth(self) -> dict[str, float]:
        """The force pressing the pad at the last tactile frame (before sensor effects) and
        its centre of pressure in {s} (the contact forces' and that of their elastic part)."""
        s = self.sensor
        return {"contact_force_n": s.last_force_n,
                "contact_cop_x_mm": 1e3 * float(s.last_cop_m[0]), "contact_cop_y_mm": 1e3 * float(s.last_cop_m[1]),
                "elastic_cop_x_mm": 1e3 * float(s.elastic_cop_m[0]), "elastic_cop_y_mm": 1e3 * float(s.elastic_cop_m[1])}

    def scene_objects(self) -> list[SceneObject]:
        """Geoms of the scene that are not part of the robot (table, rod, ...)."""
        m = self.model
        base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.robot_description.base_body)
        robot_bodies = {b for b in range(m.nbody) if _descends(m, b, base)}  # the arm and its sensor
        out = []
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            kind = _KINDS.get(int(m.geom_type[g]))
            if kind is None or b in robot_bodies or m.geom_rgba[g][3] == 0:
                continue
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
            size = tuple(float(v) for v in m.geom_size[g])
            if kind in ("capsule", "cylinder"):
                size = size[:2]
            elif kind == "sphere":
                size = size[:1]
            body = "world" if b == 0 else (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}")
            out.append(SceneObject(name, kind, size,
                                   tuple(float(v) for v in self.data.geom_xpos[g]),
                                   tuple(float(v) for v in _mat_to_quat(self.data.geom_xmat[g])),
                                   tuple(float(v) for v in m.geom_rgba[g]), body))
        return out


def _descends(m: mujoco.MjModel, b: int, root: int) -> bool:
    """Whether body ``b`` is ``root`` or hangs below it."""
    while b > 0:
        if b == root:
            return True
        b = int(m.body_parentid[b])
    return False


class _Scatter:
    """``a[idx] = v`` for indices that are not one slice (``SimBackend.command_torque``)."""

    def __init__(self, a: np.ndarray, idx: np.ndarray):
        self.a, self.idx = a, idx

    def __setitem__(self, key, value) -> None:
        self.a[self.idx] = value


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    if np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def _mat_to_quat(xmat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(xmat, dtype=float).reshape(9))
    return q
