"""The 3D driveline in the viser scene (issue 6: geometry, shaft twist, playback).

:meth:`DrivelineScene.show` builds the scene once per driveline from the pure layout of
:mod:`explorer.geometry`; every frame after that only assigns rotations, inside
``server.atomic()``:

* every body is a node ``/driveline/bodies/<name>`` (a frame whose children are its drum,
  disc, crank or toothed wheels and a dark marker that shows its rotation); a frame is one
  ``wxyz`` per body;
* all shafts are ONE batched mesh of short segments (plus one for their stripe), twisted
  along their length and coloured by shear stress: one ``batched_wxyzs`` array per frame;
* gear wheels are drawn with their tooth counts, the tooth gap = the backlash times the
  amplification (so teeth part and hit in the animation exactly when the amplified angles
  say so); a small ball on the pitch point shows the contact state (green drive flank,
  orange coast flank, red in the gap);
* couplings, springs and joints are short static connectors; a fixed body is a grey block.

Clicking an element calls ``on_pick(name, client)`` (bodies through their meshes, shafts
through a ray pick on the layout).
"""

from __future__ import annotations

import math
import threading
from typing import Any, Callable

import numpy as np
import viser

from . import geometry
from .playback import colormap

SEGMENTS = 12
"""Segments per shaft (its twist is drawn as a staircase of this many pieces)."""
COLOR_EVERY = 3
"""Shaft colours are re-sent every this many frames."""
KIND_COLORS = {
    "disc": (150, 160, 175), "drum": (120, 135, 160), "crank": (170, 150, 120),
    "vehicle": (225, 135, 40), "fixed": (90, 90, 90), "gear": (185, 170, 95),
}
CONNECTOR_COLORS = {"coupling": (60, 150, 80), "spring": (40, 40, 40), "joint": (140, 80, 160),
                    "connector": (100, 100, 100)}
MARK_COLOR = (30, 30, 30)
CONTACT_COLORS = {1: (40, 170, 60), -1: (240, 140, 20), 0: (220, 30, 30)}
SELECT_COLOR = (255, 40, 200)


# --------------------------------------------------------------------------------------
# mesh builders (pure numpy)


def cylinder(radius: float, width: float, n: int = 32, x0: float | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along x, centred at 0 (or from x0 to x0 + width). The caps have
    their own vertices, so the side shades smoothly and the caps flat."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    lo = -width / 2 if x0 is None else x0
    hi = lo + width
    ring = np.stack([np.zeros(n), radius * np.cos(a), radius * np.sin(a)], axis=1)
    v = np.concatenate([ring + (lo, 0, 0), ring + (hi, 0, 0),      # side
                        ring + (lo, 0, 0), ring + (hi, 0, 0),      # caps
                        [[lo, 0, 0], [hi, 0, 0]]])
    f = []
    c0, c1 = 4 * n, 4 * n + 1
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j, n + j), (i, n + j, n + i), (c0, 2 * n + j, 2 * n + i),
              (c1, 3 * n + i, 3 * n + j)]
    return v.astype(np.float32), np.array(f, dtype=np.uint32)


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]
        ) -> tuple[np.ndarray, np.ndarray]:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
                  (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)], dtype=np.float32)
    f = np.array([(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
                  (2, 3, 7), (2, 7, 6), (1, 2, 6), (1, 6, 5), (0, 4, 7), (0, 7, 3)],
                 dtype=np.uint32)
    return v, f


def merge(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32)


def gear_outline(wheel: geometry.WheelGeom, clearance: float = 0.0, per_tooth: int = 6
                 ) -> np.ndarray:
    """(y, z) outline of a toothed wheel: trapezoidal teeth (20 deg flanks), a tooth
    centred at ``wheel.phase``, each tooth thinned by clearance / 2 at the pitch circle."""
    z, rp, ra, rf = wheel.teeth, wheel.pitch_radius, wheel.tip_radius, wheel.root_radius
    pitch = 2 * math.pi / z
    t_pitch = max(math.pi * rp / z - clearance / 2, 0.15 * math.pi * rp / z)  # arc at rp
    tan = math.tan(geometry.PRESSURE_ANGLE)

    def half(r: float) -> float:  # half angular thickness at radius r
        return max((t_pitch / 2 - (r - rp) * tan) / r, 0.02 * pitch)

    pts = []
    for k in range(z):
        c = wheel.phase + k * pitch
        hr, ha = min(half(rf), 0.45 * pitch), half(ra)
        prof = [(rf, c - 0.5 * pitch + 1e-9), (rf, c - hr), (ra, c - ha), (ra, c + ha),
                (rf, c + hr)]
        for r, ang in prof:
            pts.append((r * math.cos(ang), r * math.sin(ang)))
    return np.array(pts)


def extrude(outline: np.ndarray, x0: float, x1: float) -> tuple[np.ndarray, np.ndarray]:
    """A prism from a star-shaped (about the origin) outline, between x0 and x1."""
    n = len(outline)
    v = np.concatenate([
        np.column_stack([np.full(n, x0), outline]), np.column_stack([np.full(n, x1), outline]),
        [[x0, 0.0, 0.0], [x1, 0.0, 0.0]]])
    f = []
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j, n + j), (i, n + j, n + i), (2 * n, j, i), (2 * n + 1, n + i, n + j)]
    return v.astype(np.float32), np.array(f, dtype=np.uint32)


def wheel_mesh(wheel: geometry.WheelGeom, offset: np.ndarray, clearance: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """The toothed wheel in its body's frame (offset = wheel centre - body centre)."""
    v, f = extrude(gear_outline(wheel, clearance), -wheel.face_width / 2, wheel.face_width / 2)
    return (v + offset.astype(np.float32)), f


def qx(angles: np.ndarray | float) -> np.ndarray:
    """Quaternions (wxyz) of rotations by `angles` about +x."""
    a = np.asarray(angles, float) / 2
    return np.stack([np.cos(a), np.sin(a), np.zeros_like(a), np.zeros_like(a)], axis=-1)


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p q (wxyz, broadcasting)."""
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def q_from_x(direction: np.ndarray) -> np.ndarray:
    """Quaternion turning +x onto `direction`."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, d))
    if c > 1 - 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    if c < -1 + 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = np.cross(x, d)
    axis /= np.linalg.norm(axis)
    h = math.acos(c) / 2
    return np.array([math.cos(h), *(math.sin(h) * axis)])


# --------------------------------------------------------------------------------------
# the scene


class DrivelineScene:
    """The driveline drawn in ``server.scene`` (shared by every browser tab).

    Args:
        scene: ``server.scene``.
        server: the ``viser.ViserServer`` (for ``atomic()`` and the camera; default: the
            scene's owner).
    """

    def __init__(self, scene: viser.SceneApi, server: Any = None) -> None:
        self._scene = scene
        self._server = server if server is not None else getattr(scene, "_owner", None)
        self.driveline: Any = None
        self.layout: geometry.Layout | None = None
        self.on_pick: Callable[..., None] | None = None
        self.on_result: Callable[[Any, Any], None] | None = None
        """Called by :meth:`update` with (driveline, result) (the playback hooks in here)."""
        self.on_show: Callable[[Any], None] | None = None
        """Called by :meth:`show` with the new driveline."""
        self._lock = threading.RLock()
        self._bodies: dict[str, Any] = {}
        self._body_index: dict[str, int] = {}
        self._wheel_nodes: dict[str, list[Any]] = {}
        self._labels: list[Any] = []
        self._contacts: dict[str, Any] = {}
        self._contact_state: dict[str, int] = {}
        self._shaft_mesh: Any = None
        self._stripe_mesh: Any = None
        self._seg: dict[str, slice] = {}
        self._frames = 0
        self._drawn: dict[str, float] = {}
        self._clearance_amp = 1.0
        self._labels_visible = True
        self._selection: Any = None
        scene.set_up_direction("+z")
        # no shadow maps: with software WebGL a shadow pass per light per frame is what
        # costs the frame rate once things move
        scene.configure_default_lights(enabled=True, cast_shadow=False)

    # -- building ------------------------------------------------------------------------
    def show(self, driveline: Any) -> None:
        """Draw `driveline` (replacing the previous one)."""
        lay = geometry.layout(driveline)
        with self._lock:
            self.driveline, self.layout = driveline, lay
            sc = self._scene
            sc.remove_by_name("/driveline")
            self._bodies.clear()
            self._drawn.clear()
            self._wheel_nodes.clear()
            self._labels.clear()
            self._contacts.clear()
            self._contact_state.clear()
            self._selection = None
            self._body_index = {b.name: i for i, b in enumerate(driveline.bodies)}
            lo, hi = lay.bounds()
            sc.add_frame("/driveline", show_axes=False)
            sc.add_grid("/driveline/ground", width=float(hi[0] - lo[0]) + 0.6,
                        height=float(hi[1] - lo[1]) + 0.6, cell_size=0.1,
                        position=(float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2,
                                  float(lo[2]) - 0.05))
            for b in lay.bodies.values():
                self._add_body(b)
            self._add_shafts(lay)
            for c in lay.connectors.values():
                self._add_connector(c)
            for g in lay.gears.values():
                h = sc.add_icosphere(f"/driveline/contact/{g.name}",
                                     radius=max(0.6 * g.wheel_from.module, 0.004),
                                     color=CONTACT_COLORS[1], subdivisions=1,
                                     position=g.pitch_point)
                self._contacts[g.name] = h
                self._contact_state[g.name] = 1
            for name in lay.element_names():
                self._labels.append(sc.add_label(
                    f"/driveline/labels/{name}", name, position=lay.anchor(name),
                    anchor="bottom-center", font_screen_scale=0.7,
                    visible=self._labels_visible))
        self._set_camera(lo, hi)
        if self.on_show is not None:
            self.on_show(driveline)

    def _add_body(self, b: geometry.BodyGeom) -> None:
        sc = self._scene
        base = f"/driveline/bodies/{b.name}"
        node = sc.add_frame(base, show_axes=False, position=b.position)
        self._bodies[b.name] = node
        meshes = []
        color = KIND_COLORS.get(b.kind, (150, 150, 150))
        if b.kind == "gear":
            self._add_wheels(b)
            # a dark spoke on the front face shows the rotation
            r = min(w.root_radius for w in self.layout.wheels(b.name))
            w0 = self.layout.wheels(b.name)[0]
            x = w0.centre[0] - b.position[0] + w0.face_width / 2
            v, f = box((x, -0.12 * r, 0.0), (x + 0.004, 0.12 * r, 0.9 * r))
            meshes.append(self._mesh(f"{base}/mark", v, f, color=MARK_COLOR))
        elif b.kind == "fixed":
            v, f = box((-b.width / 2, -b.radius, -b.radius), (b.width / 2, b.radius, b.radius))
            meshes.append(self._mesh(f"{base}/block", v, f, color=color))
        else:
            v, f = cylinder(b.radius, b.width, 48)
            meshes.append(self._mesh(f"{base}/drum", v, f, color=color,
                                             opacity=0.9 if b.kind == "vehicle" else None))
            # marks: a dark bar across both faces, and (crank) the crank pin
            t = 0.01 * b.radius + 0.001
            v, f = merge(box((b.width / 2, -0.08 * b.radius, -0.05 * b.radius),
                             (b.width / 2 + t, 0.08 * b.radius, 0.97 * b.radius)),
                         box((-b.width / 2 - t, -0.08 * b.radius, -0.05 * b.radius),
                             (-b.width / 2, 0.08 * b.radius, 0.97 * b.radius)))
            if b.kind == "vehicle":
                v2, f2 = box((-b.width / 2 - t, -0.97 * b.radius, -0.06 * b.radius),
                             (b.width / 2 + t, 0.97 * b.radius, 0.06 * b.radius))
                v, f = merge((v, f), (v2, f2))
            meshes.append(self._mesh(f"{base}/mark", v, f, color=MARK_COLOR))
            if b.kind == "crank" and b.crank_radius > 0:
                rr = min(b.crank_radius, 0.85 * b.radius)
                pin_r = 0.22 * b.radius
                pv, pf = cylinder(pin_r, b.width * 1.6, 16)
                pv = pv + np.array([0.0, rr * math.cos(b.crank_phase),
                                    rr * math.sin(b.crank_phase)], dtype=np.float32)
                meshes.append(self._mesh(f"{base}/pin", pv, pf, color=(200, 60, 50)))
        for m in meshes:
            self._clickable(m, b.name)

    def _mesh(self, name: str, v: np.ndarray, f: np.ndarray, **kw: Any) -> Any:
        kw.setdefault("cast_shadow", False)
        kw.setdefault("receive_shadow", False)
        return self._scene.add_mesh_simple(name, v, f, **kw)

    def _add_wheels(self, b: geometry.BodyGeom) -> None:
        sc = self._scene
        nodes = []
        for g in self.layout.gears.values():
            for side, w in (("from", g.wheel_from), ("to", g.wheel_to)):
                if w.body != b.name:
                    continue
                clearance = self._clearance(g)
                v, f = wheel_mesh(w, np.asarray(w.centre) - b.position, clearance)
                h = self._mesh(f"/driveline/bodies/{b.name}/wheel_{g.name}", v, f,
                                       color=KIND_COLORS["gear"] if side == "to" else (200, 185, 110),
                                       flat_shading=True)
                self._clickable(h, b.name)
                nodes.append(h)
        self._wheel_nodes[b.name] = nodes

    def _clearance(self, g: geometry.GearGeom) -> float:
        """Tooth clearance drawn at the pitch circle: backlash x amplification (capped)."""
        c = self._clearance_amp * g.backlash / math.cos(geometry.PRESSURE_ANGLE)
        return min(c, 0.6 * math.pi * g.wheel_from.module / 2)

    def set_backlash_amplification(self, amplification: float) -> None:
        """Redraw the teeth with the gap = backlash x `amplification` (when it changed)."""
        with self._lock:
            if self.layout is None or not self.layout.gears:
                self._clearance_amp = amplification
                return
            old = self._clearance_amp
            self._clearance_amp = amplification
            if old > 0 and amplification > 0 and abs(math.log(amplification / old)) < 0.05:
                return
            for b in self.layout.bodies.values():
                if b.kind == "gear":
                    self._add_wheels(b)

    def _add_shafts(self, lay: geometry.Layout) -> None:
        sc = self._scene
        self._seg.clear()
        pos, base, scales, radii = [], [], [], []
        k = 0
        for s in lay.shafts.values():
            a, b = np.asarray(s.start), np.asarray(s.end)
            d = b - a
            q = q_from_x(d)
            for i in range(SEGMENTS):
                pos.append(a + d * i / SEGMENTS)
                base.append(q)
                scales.append((s.drawn_length / SEGMENTS, s.radius, s.radius))
            self._seg[s.name] = slice(k, k + SEGMENTS)
            k += SEGMENTS
        if not pos:
            self._shaft_mesh = self._stripe_mesh = None
            return
        self._seg_base = np.array(base)
        self._seg_pos = np.array(pos)
        self._seg_scale = np.array(scales)
        v, f = cylinder(1.0, 1.0, 20, x0=0.0)
        self._shaft_mesh = sc.add_batched_meshes_simple(
            "/driveline/shafts", v, f, batched_wxyzs=self._seg_base,
            batched_positions=self._seg_pos, batched_scales=self._seg_scale,
            batched_colors=np.tile(np.array(colormap(0.0), np.uint8), (k, 1)), lod="off",
            cast_shadow=False, receive_shadow=False)
        sv, sf = box((0.0, -0.3, 0.92), (1.0, 0.3, 1.1))
        self._stripe_mesh = sc.add_batched_meshes_simple(
            "/driveline/shaft_stripes", sv, sf, batched_wxyzs=self._seg_base,
            batched_positions=self._seg_pos, batched_scales=self._seg_scale,
            batched_colors=MARK_COLOR, lod="off", cast_shadow=False, receive_shadow=False)
        for h in (self._shaft_mesh, self._stripe_mesh):
            h.on_click(self._ray_pick)

    def _add_connector(self, c: geometry.ConnectorGeom) -> None:
        a, b = np.asarray(c.start), np.asarray(c.end)
        d = b - a
        length = float(np.linalg.norm(d))
        if c.kind == "spring":  # tyre: a dark ring pair
            v, f = merge(cylinder(c.radius, 0.35 * length, 24, x0=0.0),
                         cylinder(0.7 * c.radius, length, 24, x0=0.0),
                         cylinder(c.radius, 0.35 * length, 24, x0=0.65 * length))
        elif c.kind == "joint":  # a cross between two forks
            r = c.radius
            v, f = merge(box((0.3 * length, -r, -0.2 * r), (0.7 * length, r, 0.2 * r)),
                         box((0.3 * length, -0.2 * r, -r), (0.7 * length, 0.2 * r, r)),
                         cylinder(0.4 * r, length, 12, x0=0.0))
        else:  # coupling: elastic element between two flanges
            v, f = merge(cylinder(c.radius, length, 24, x0=0.0),
                         cylinder(1.25 * c.radius, 0.2 * length, 24, x0=0.4 * length))
        h = self._mesh(
            f"/driveline/connectors/{c.name}", v, f, color=CONNECTOR_COLORS.get(c.kind),
            position=c.start, wxyz=tuple(q_from_x(d)))
        self._clickable(h, c.name)

    def _clickable(self, handle: Any, name: str) -> None:
        handle.on_click(lambda ev, name=name: self._picked(name, getattr(ev, "client", None)))

    def _ray_pick(self, ev: Any) -> None:
        if self.layout is None:
            return
        name = geometry.pick(self.layout, ev.ray_origin, ev.ray_direction)
        if name is not None:
            self._picked(name, ev.client)

    def _picked(self, name: str, client: Any) -> None:
        if self.on_pick is not None:
            self.on_pick(name, client)

    def highlight(self, name: str) -> None:
        """Draw a magenta wire box around element `name`."""
        if self.layout is None:
            return
        boxes = [b for b in self.layout.boxes() if b.name == name]
        if not boxes:
            return
        lo = np.min([b.lo for b in boxes], axis=0) - 0.01
        hi = np.max([b.hi for b in boxes], axis=0) + 0.01
        v, f = box(tuple(lo), tuple(hi))
        self._selection = self._mesh("/driveline/selection", v, f,
                                                      color=SELECT_COLOR, wireframe=True)

    def show_labels(self, visible: bool) -> None:
        self._labels_visible = visible
        with self._lock:
            for h in self._labels:
                h.visible = visible

    def _set_camera(self, lo: np.ndarray, hi: np.ndarray) -> None:
        centre = (lo + hi) / 2
        span = float(max(hi[0] - lo[0], hi[2] - lo[2], 0.5))
        position = centre + np.array([-0.12 * span, -0.85 * span, 0.32 * span])
        server = self._server
        if server is None:
            return
        try:
            server.initial_camera.position = tuple(position)
            server.initial_camera.look_at = tuple(centre)
            for client in server.get_clients().values():
                client.camera.position = tuple(position)
                client.camera.look_at = tuple(centre)
        except Exception:
            pass
        self.camera = (tuple(position), tuple(centre))

    # -- animation ------------------------------------------------------------------------
    def _atomic(self) -> Any:
        if self._server is not None and hasattr(self._server, "atomic"):
            return self._server.atomic()
        import contextlib

        return contextlib.nullcontext()

    def _apply(self, body_angles: np.ndarray, shaft_angles: dict[str, np.ndarray],
               shaft_values: dict[str, np.ndarray] | None, contacts: dict[str, float] | None
               ) -> None:
        """Pose: drawn body angles (per driveline body), angles at SEGMENTS + 1 points of
        each shaft, colour values in [0, 1] per shaft segment, gear contact states."""
        lay = self.layout
        with self._lock, self._atomic():
            for name, node in self._bodies.items():
                if lay.bodies[name].kind == "fixed":
                    continue
                a = lay.bodies[name].sign * float(body_angles[self._body_index[name]])
                if abs(a - self._drawn.get(name, math.inf)) > 2e-4:  # else nothing to send
                    self._drawn[name] = a
                    node.wxyz = (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
            if self._shaft_mesh is not None and shaft_angles:
                seg = np.zeros(len(self._seg_base))
                for name, sl in self._seg.items():
                    ang = shaft_angles.get(name)
                    if ang is None:
                        continue
                    sign = lay.bodies[lay.shafts[name].from_].sign
                    seg[sl] = sign * 0.5 * (ang[:-1] + ang[1:])
                q = qmul(self._seg_base, qx(seg))
                self._shaft_mesh.batched_wxyzs = q
                self._stripe_mesh.batched_wxyzs = q
                self._frames += 1
                if shaft_values is not None:
                    vals = np.zeros(len(self._seg_base))
                    for name, sl in self._seg.items():
                        if name in shaft_values:
                            v = shaft_values[name]
                            vals[sl] = 0.5 * (v[:-1] + v[1:])
                    self._shaft_mesh.batched_colors = colormap(vals)
            if contacts:
                for g, c in contacts.items():
                    state = int(np.sign(round(c)))
                    if self._contact_state.get(g) != state and g in self._contacts:
                        self._contact_state[g] = state
                        self._contacts[g].color = CONTACT_COLORS[state]

    def pose(self, motion: Any, t: float, amplification: float, *,
             oscillation_only: bool = False) -> np.ndarray:
        """Pose the scene at time t of a :class:`~explorer.playback.Motion`; returns the
        drawn body angles [rad] (driveline body order, before the drawn sense of rotation)."""
        if self.layout is None or motion.driveline.name != getattr(self.driveline, "name", None):
            return np.zeros(0)
        body = amplification * motion.bodies(t, oscillation_only)
        shafts, values = {}, None
        scale = motion.torque_scale
        colour = (self._frames + 1) % COLOR_EVERY == 1 or COLOR_EVERY == 1
        if colour:
            values = {}
        for name in self._seg:
            shafts[name] = amplification * motion.shaft(name, t, SEGMENTS + 1,
                                                        oscillation_only=oscillation_only)
            if colour:
                values[name] = np.abs(motion.stress(name, t, SEGMENTS + 1)) / scale
        contacts = {g: motion.contact(g, t) for g in motion.gears}
        self._apply(body, shafts, values, contacts)
        return body

    def pose_mode(self, mode: Any, wall: float) -> np.ndarray:
        """Pose a :class:`~explorer.playback.ModeMotion` at wall-clock time `wall`."""
        if self.layout is None:
            return np.zeros(0)
        body = mode.bodies(wall)
        shafts, values = {}, {}
        strains = {name: mode.strain(name, SEGMENTS + 1) for name in self._seg}
        peak = max([float(np.max(v)) for v in strains.values()] + [1e-300])
        for name in self._seg:
            shafts[name] = mode.shaft(name, wall, SEGMENTS + 1)
            values[name] = strains[name] / peak
        self._apply(body, shafts, values, None)
        return body

    def update(self, result: Any) -> None:
        """A new complete result is on screen: hand it to the playback (if any)."""
        if result is None:
            return
        d = getattr(result, "driveline", None) or self.driveline
        if d is not None and d != self.driveline:  # parameters changed: redraw (sizes)
            self.show(d)
        if self.on_result is not None:
            self.on_result(d, result)

    def node_name(self, body: str) -> str:
        """Scene node name of `body` (its pose is ``wxyz`` of this node)."""
        return f"/driveline/bodies/{body}"
