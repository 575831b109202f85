"""3D view: the arm from the URDF at the live joint state, frames {g}, {s} and the contact
frame {o}, the scene objects, the contact force arrow, a fading trail of the contact point,
and camera presets.

The scene is shared by every browser (``server.scene``; all see the same live state); the
camera presets are per browser. {o} sits at the CoP on the pad's face, its x axis along the
edge (rotated by alpha_z about {s}z). The force arrow starts at the contact point and points
along -{s}z (the force the object exerts on the pad), 1 cm per newton.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from console import robot

TRAIL_LEN = 150
TRAIL_STEP_M = 0.001  # a new trail point only once the contact point moved 1 mm
TRAIL_EVERY = 2  # scene updates per trail re-send
# Changes below these are not re-sent (invisible at the overview camera's 1.5 m; the close-up
# camera at 0.3 m shows 1 mm as about 2 px of 950):
Q_TOL = 1e-3  # rad on any joint (0.6 mm at 0.6 m reach)
POSE_TOL, POSE_TOL_RAD = 6e-4, 3e-3  # m, rad for {s} (the arm's own pose is the URDF's: Q_TOL)
CONTACT_TOL, CONTACT_TOL_RAD = 1.5e-3, 0.02  # m, rad (1 deg) for {o} and the force arrow (0.15 N),
# which follow the measured CoP, edge angle and force, and would otherwise jitter with the sensor
# noise: every re-sent node costs the browser a quarter second of 3D drawing
ARROW_M_PER_N = 0.01


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    import viser.transforms as vtf

    return vtf.SO3.from_matrix(np.asarray(R, dtype=float)).wxyz


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Scene3D:
    def __init__(self, server, scene: list[dict]):
        from viser.extras import ViserUrdf

        self.server = server
        sc = server.scene
        sc.set_up_direction("+z")
        # Lean rendering (docs/performance.md): no shadow maps and no environment map. On a
        # software-WebGL browser they cost most of a frame; the default lights alone still shade
        # the arm's cylinders clearly.
        sc.configure_default_lights(enabled=True, cast_shadow=False)
        sc.configure_environment_map(None)
        sc.add_light_ambient("/lights/ambient", intensity=0.7)  # faces away from the lights stay readable
        sc.add_grid("/grid", width=1.6, height=1.6, cell_size=0.1, position=(0.4, 0.0, 0.0))
        self.urdf = ViserUrdf(server, __import__("pathlib").Path(robot.URDF_PATH), root_node_name="/arm")
        sc.add_frame("/g", axes_length=0.15, axes_radius=0.004)
        sc.add_label("/g/label", "{g}", position=(0.0, 0.0, 0.17))
        self.s = sc.add_frame("/s", axes_length=0.06, axes_radius=0.002)
        sc.add_label("/s/label", "{s}", position=(0.0, 0.0, -0.03))
        self.o = sc.add_frame("/o", axes_length=0.035, axes_radius=0.0015, visible=False)
        self.objects = []
        self.scene_names: list[str] = []
        self.scene_version = 0
        self.cloud_handle = None
        self.ellipse_handle = None
        self.set_scene(scene)
        self.arrow = None
        self.trail = deque(maxlen=TRAIL_LEN)
        self.trail_handle = None
        self._last_frames = -1
        self._trail_dirty = False
        self._sent: dict = {}  # what the browsers show: node -> last value sent
        self.updates = 0

    def scene_info(self) -> str:
        """What the 3D scene holds (shown in the Estimates panel; the browser test reads it)."""
        names = self.scene_names
        shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
        return f"3D scene v{self.scene_version}: {len(names)} objects: {shown}"

    def set_cloud(self, pts: np.ndarray) -> None:
        """The contact point cloud in {g} (m); empty hides it."""
        sc = self.server.scene
        if len(pts) == 0:
            if self.cloud_handle is not None:
                self.cloud_handle.remove()
                self.cloud_handle = None
            return
        pts = np.asarray(pts, np.float32)
        if self.cloud_handle is None:
            self.cloud_handle = sc.add_point_cloud("/estimates/cloud", points=pts, colors=(250, 140, 20),
                                                   point_size=0.002, point_shape="circle", precision="float32")
        else:
            self.cloud_handle.points = pts

    def set_ellipse(self, ell: dict | None) -> None:
        """The reconstructed section (full axes major x minor, mm) as a line loop about the roll
        axis, at the mean contact position, resting on the table; None hides it."""
        if self.ellipse_handle is not None:
            self.ellipse_handle.remove()
            self.ellipse_handle = None
        if not ell or ell.get("centre_g") is None:
            return
        a, b = 0.5e-3 * ell["ellipse_axes_mm"][0], 0.5e-3 * ell["ellipse_axes_mm"][1]
        c = np.asarray(ell["centre_g"], float)
        table = ell.get("table_top_z")
        cz = (float(table) + b) if table is not None else c[2] - b
        u = np.asarray(ell.get("roll_axis_g", [0.0, 1.0, 0.0]), float)
        u = u / (np.linalg.norm(u) or 1.0)
        th = np.linspace(0.0, 2 * np.pi, 65)
        ring = np.array([c[0], c[1], cz]) + np.outer(a * np.cos(th), u) + np.outer(b * np.sin(th), [0.0, 0.0, 1.0])
        seg = np.stack([ring[:-1], ring[1:]], axis=1).astype(np.float32)
        self.ellipse_handle = self.server.scene.add_line_segments("/estimates/ellipse", seg, (20, 180, 60),
                                                                  thickness=0.0015)

    def set_scene(self, scene: list[dict], version: int | None = None) -> None:
        sc = self.server.scene
        for h in self.objects:
            h.remove()
        self.objects = []
        self.scene_names = [o["name"] for o in scene]
        self.scene_version = self.scene_version + 1 if version is None else int(version)
        self.set_cloud(np.zeros((0, 3)))
        self.set_ellipse(None)
        for i, o in enumerate(scene):
            name = f"/objects/{o['name']}"
            rgba = o["rgba"]
            color = tuple(int(255 * c) for c in rgba[:3])
            kw = dict(wxyz=tuple(o["quat_wxyz"]), position=tuple(o["pos"]))
            kind, size = o["kind"], o["size"]
            if kind == "box":
                h = sc.add_box(name, color=color, dimensions=tuple(2 * v for v in size[:3]), **kw)
            elif kind in ("cylinder", "capsule"):
                h = sc.add_cylinder(name, radius=size[0], height=2 * size[1], color=color, **kw)
            elif kind == "sphere":
                h = sc.add_icosphere(name, radius=size[0], color=color, **kw)
            elif kind == "plane":
                h = sc.add_box(name, color=color, dimensions=(2 * (size[0] or 1.0), 2 * (size[1] or 1.0), 0.001), **kw)
            else:
                continue
            self.objects.append(h)

    def update(self, rec) -> None:
        """Send what changed visibly since the last update, in one atomic batch.

        Every scene message makes the browser render the 3D view for a while (viser renders on
        demand, then keeps rendering for a short settle window), which is the dominant cost of a
        software-WebGL browser; so nodes are re-sent only when they moved by more than a
        fraction of a millimetre / degree, and nothing is sent for a still arm."""
        sc = self.server.scene
        q = np.asarray(rec["q"], dtype=float)
        p, R = np.asarray(rec["p_s"], float), np.asarray(rec["R_s"], float)
        contact = bool(rec["contact"])
        if contact:
            cop = np.asarray(rec["cop"], float) * 1e-3
            po = p + R @ np.array([cop[0], cop[1], 0.0])
            Ro = R @ _rz(float(rec["alpha"]))
            tip = po - R[:, 2] * ARROW_M_PER_N * float(rec["force"])
            if int(rec["frames"]) != self._last_frames:
                self._last_frames = int(rec["frames"])
                if not self.trail or np.linalg.norm(po - self.trail[-1]) > TRAIL_STEP_M:
                    self.trail.append(po.copy())
                    self._trail_dirty = True
        sent = self._sent
        with self.server.atomic():
            if _moved(sent.get("q"), q, Q_TOL):
                self.urdf.update_cfg(q)
                sent["q"] = q.copy()
            pose = np.concatenate([p, R.ravel()])
            if _moved_pose(sent.get("s"), pose, POSE_TOL, POSE_TOL_RAD):
                self.s.position = p
                self.s.wxyz = _quat_wxyz(R)
                sent["s"] = pose
            if contact:
                opose = np.concatenate([po, Ro.ravel()])
                if _moved_pose(sent.get("o"), opose, CONTACT_TOL, CONTACT_TOL_RAD):
                    self.o.position = po
                    self.o.wxyz = _quat_wxyz(Ro)
                    sent["o"] = opose
                seg = np.concatenate([po, tip])
                if _moved(sent.get("arrow"), seg, CONTACT_TOL):
                    pts = np.stack([po, tip])[None].astype(np.float32)
                    if self.arrow is None:
                        self.arrow = sc.add_arrows("/force", pts, (230, 40, 40), shaft_radius=0.002,
                                                   head_radius=0.005, head_length=0.01)
                    else:
                        self.arrow.points = pts
                    sent["arrow"] = seg
            if sent.get("contact") != contact:
                self.o.visible = contact
                if self.arrow is not None:
                    self.arrow.visible = contact
                sent["contact"] = contact
            if self._trail_dirty and len(self.trail) >= 2 and self.updates % TRAIL_EVERY == 0:
                self._send_trail()
        self.updates += 1

    def _send_trail(self) -> None:
        pts = np.array(self.trail, dtype=np.float32)
        seg = np.stack([pts[:-1], pts[1:]], axis=1)
        fade = np.linspace(0.15, 1.0, len(seg))[:, None]
        col = (np.array([255, 255, 255]) * (1 - fade) + np.array([20, 120, 255]) * fade).astype(np.uint8)
        cols = np.repeat(col[:, None, :], 2, axis=1)
        if self.trail_handle is None:
            self.trail_handle = self.server.scene.add_line_segments("/trail", seg, cols, thickness=0.002)
        else:
            self.trail_handle.points = seg
            self.trail_handle.colors = cols
        self._trail_dirty = False


def _moved(old, new, tol: float) -> bool:
    return old is None or old.shape != new.shape or float(np.max(np.abs(new - old))) > tol


def _moved_pose(old, new, tol_m: float, tol_rad: float) -> bool:
    """[position, R.ravel()] moved by more than tol_m, or turned by about more than tol_rad
    (a rotation-matrix entry changes by at most the angle)."""
    return old is None or _moved(old[:3], new[:3], tol_m) or _moved(old[3:], new[3:], tol_rad)


CAMERAS = {
    "Overview": ((1.4, -1.1, 0.9), (0.45, 0.0, 0.3)),
    "Contact close-up": ((0.70, -0.22, 0.24), (0.55, 0.0, 0.11)),
    "Side": ((0.55, -1.3, 0.35), (0.45, 0.0, 0.3)),
    "Top": ((0.55, 0.001, 1.3), (0.55, 0.0, 0.1)),
}


class CameraPanel:
    """Camera presets for one browser."""

    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.buttons = gui.add_button_group("Camera", tuple(CAMERAS))
        self.buttons.on_click(lambda e: self.apply(e.target.value))
        self.apply("Overview")

    def apply(self, name: str) -> None:
        pos, look = CAMERAS[name]
        cam = self.ctx.client.camera
        cam.up_direction = (0.0, 0.0, 1.0)
        cam.position = pos
        cam.look_at = look

    def update(self, rec, now: float) -> None:
        """Camera presets have no live state to show."""
