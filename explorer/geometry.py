"""Driveline -> 3D layout: pure functions, no viser (tested without a browser).

Every body turns about an axis parallel to x (the driveline axis); z is up. The layout is a
greedy tree placement from a root body (the driven one: the body of the first motor or
engine torque, else the first body):

* a **shaft** continues on the same axis line, its real length between the two bodies'
  faces; a **coupling / spring / joint** is a short connector on the same line;
* a **gear mesh** puts the other wheel on a PARALLEL axis at centre distance = sum of the
  pitch radii (pitch radius = base radius / cos 20 deg), in the same plane, so a two-stage
  gearbox is drawn offset as in a real bogie drive (the first free direction of down,
  up, sideways, then every 15 deg);
* when the straight continuation is taken or blocked (a branch), the edge goes the other
  way (-x), or slants off sideways (its drawn length is still the real length; only when
  no such placement is free is it stretched, flagged ``stretched``);
* every new body and edge is checked against everything already placed (axis-aligned
  bounding boxes; elements that meet at a body are allowed to touch there).

Body size: ``Body.radius`` if given, else a steel disc of width 0.25 r with the body's
inertia, I = 1/2 rho pi r^4 w; the vehicle (a body named ``*vehicle*``, its inertia the
reflected vehicle mass) at most 1.6 x the largest other body. Gear bodies are drawn as
their toothed wheels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

PRESSURE_ANGLE = math.radians(20.0)
"""Pitch radius = base radius / cos(pressure angle)."""
STEEL_DENSITY = 7850.0
DISC_ASPECT = 0.25
"""Width / radius of a body drawn from its inertia alone."""
MIN_RADIUS = 0.02
MAX_RADIUS = 1.2
VEHICLE_SCALE = 1.6
"""A vehicle body (named ``*vehicle*``) is drawn at most this times the radius of the
largest other body (unless the file gives its ``radius``)."""
DEFAULT_PINION_TEETH = 13
"""Teeth drawn on a wheel whose tooth count the file does not give."""

Vec = tuple[float, float, float]


# --------------------------------------------------------------------------------------
# the layout


@dataclass(frozen=True)
class BodyGeom:
    """One body.

    Attributes:
        name: body name.
        kind: ``disc`` (drawn from inertia), ``drum`` (Body.radius given), ``gear``
            (drawn as its toothed wheels), ``crank`` (disc with a crank pin), ``vehicle``
            (the vehicle inertia), ``fixed`` (clamped to ground).
        position: centre [m].
        axis: rotation axis (unit, always +x here).
        radius: outer radius [m] (tip radius for gears).
        width: axial width [m].
        sign: drawn sense of rotation (+1 or -1; each external gear mesh flips it, the
            model's equivalent-rotation convention has both wheels turning positive).
        crank_radius: crank throw radius [m] (crank bodies), else 0.
        crank_phase: crank angle of the throw at zero angle [rad].
    """

    name: str
    kind: str
    position: Vec
    axis: Vec
    radius: float
    width: float
    sign: int = 1
    crank_radius: float = 0.0
    crank_phase: float = 0.0

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(self.position)
        h = np.array([self.width / 2, self.radius, self.radius])
        return p - h, p + h


@dataclass(frozen=True)
class WheelGeom:
    """One toothed wheel of a gear mesh.

    Attributes:
        body: the body it belongs to.
        centre: wheel centre [m] (its plane is x = centre[0]).
        pitch_radius, tip_radius, root_radius: [m].
        teeth: number of teeth drawn.
        face_width: axial width [m].
        phase: angle of a tooth centre at zero body angle [rad], measured in the y-z plane
            from +y towards +z (right-handed about +x).
    """

    body: str
    centre: Vec
    pitch_radius: float
    tip_radius: float
    root_radius: float
    teeth: int
    face_width: float
    phase: float

    @property
    def module(self) -> float:
        return 2.0 * self.pitch_radius / self.teeth

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(self.centre)
        h = np.array([self.face_width / 2, self.tip_radius, self.tip_radius])
        return p - h, p + h


@dataclass(frozen=True)
class GearGeom:
    """A gear mesh: two wheels on parallel axes.

    Attributes:
        name, from_, to: the mesh and its bodies.
        wheel_from, wheel_to: the wheels.
        centre_distance: distance of the axes [m] = sum of the pitch radii.
        direction: unit vector from the `from_` wheel centre to the `to` wheel centre.
        pitch_point: where the pitch circles touch [m].
        teeth_estimated: the file gives no tooth counts (drawn counts are made up).
        backlash: total clearance on the line of action [m].
    """

    name: str
    from_: str
    to: str
    wheel_from: WheelGeom
    wheel_to: WheelGeom
    centre_distance: float
    direction: Vec
    pitch_point: Vec
    teeth_estimated: bool
    backlash: float


@dataclass(frozen=True)
class ShaftGeom:
    """A shaft: a cylinder from `start` (the `from_` body's face) to `end`.

    Attributes:
        length: the real length [m]; the drawn length |end - start| equals it unless
            ``stretched``.
    """

    name: str
    from_: str
    to: str
    start: Vec
    end: Vec
    radius: float
    length: float
    stretched: bool = False

    @property
    def drawn_length(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return _segment_bounds(self.start, self.end, self.radius)


@dataclass(frozen=True)
class ConnectorGeom:
    """A massless connection drawn as a short piece: coupling, spring (tyre) or joint."""

    name: str
    kind: str
    from_: str
    to: str
    start: Vec
    end: Vec
    radius: float

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return _segment_bounds(self.start, self.end, self.radius)


@dataclass(frozen=True)
class Box:
    """Axis-aligned bounding box of one drawn element, for overlap checks and picking."""

    name: str
    kind: str
    lo: np.ndarray
    hi: np.ndarray
    bodies: frozenset[str]
    """Bodies the element belongs to or ends at (elements sharing one may touch)."""
    mesh: str = ""
    """For a wheel: its gear mesh (the two wheels of a mesh interleave their teeth)."""

    def may_touch(self, other: "Box") -> bool:
        return bool(self.bodies & other.bodies) or bool(self.mesh and self.mesh == other.mesh)


@dataclass(frozen=True)
class Layout:
    """Everything drawn for one driveline."""

    name: str
    bodies: dict[str, BodyGeom]
    shafts: dict[str, ShaftGeom]
    connectors: dict[str, ConnectorGeom]
    gears: dict[str, GearGeom]
    root: str
    loops: tuple[str, ...] = ()
    """Edges that close a loop (drawn straight between already placed bodies)."""
    crowded: tuple[str, ...] = ()
    """Elements the placement found no free place for (a small body hemmed in by big
    neighbours): placed anyway, possibly overlapping. Empty for every preset."""

    def element_names(self) -> list[str]:
        """Every drawn element, each exactly once."""
        return [*self.bodies, *self.shafts, *self.connectors, *self.gears]

    def wheels(self, body: str) -> list[WheelGeom]:
        """The toothed wheels of `body` (empty unless it is in a gear mesh)."""
        out = []
        for g in self.gears.values():
            if g.from_ == body:
                out.append(g.wheel_from)
            if g.to == body:
                out.append(g.wheel_to)
        return out

    def boxes(self) -> list[Box]:
        """Bounding boxes: bodies (gear bodies as their wheels), shafts, connectors."""
        out: list[Box] = []
        for b in self.bodies.values():
            wheels = self.wheels(b.name)
            if wheels:
                for g in self.gears.values():
                    for w in (g.wheel_from, g.wheel_to):
                        if w.body == b.name:
                            lo, hi = w.bounds()
                            out.append(Box(b.name, "gear", lo, hi, frozenset({b.name}), g.name))
            else:
                lo, hi = b.bounds()
                out.append(Box(b.name, b.kind, lo, hi, frozenset({b.name})))
        for s in self.shafts.values():
            for lo, hi in _segment_boxes(s.start, s.end, s.radius):
                out.append(Box(s.name, "shaft", lo, hi, frozenset({s.from_, s.to})))
        for c in self.connectors.values():
            for lo, hi in _segment_boxes(c.start, c.end, c.radius):
                out.append(Box(c.name, c.kind, lo, hi, frozenset({c.from_, c.to})))
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        boxes = self.boxes()
        lo = np.min([b.lo for b in boxes], axis=0)
        hi = np.max([b.hi for b in boxes], axis=0)
        return lo, hi

    def anchor(self, name: str) -> Vec:
        """Where to put the label of element `name` (above it)."""
        if name in self.bodies:
            b = self.bodies[name]
            p = np.asarray(b.position)
            wheels = self.wheels(name)
            r = max([b.radius] + [w.tip_radius for w in wheels])
            if wheels:
                p = np.asarray(wheels[0].centre)
            return _vec(p + (0.0, 0.0, r + 0.02))
        if name in self.shafts:
            s = self.shafts[name]
            return _vec((np.asarray(s.start) + s.end) / 2 + (0.0, 0.0, s.radius + 0.02))
        if name in self.connectors:
            c = self.connectors[name]
            return _vec((np.asarray(c.start) + c.end) / 2 + (0.0, 0.0, c.radius + 0.02))
        g = self.gears[name]
        return _vec(np.asarray(g.pitch_point) + (0.0, 0.0, 0.01))

    def label(self, name: str) -> tuple[Vec, str]:
        """(position, text anchor) of the label of element `name`: bodies above them,
        shafts and connectors below (a row of bodies and the shafts between them do not
        write over each other), gear meshes beside their pitch point."""
        if name in self.shafts or name in self.connectors:
            e = self.shafts.get(name) or self.connectors[name]
            return _vec((np.asarray(e.start) + e.end) / 2 - (0.0, 0.0, e.radius + 0.01)), \
                "top-center"
        if name in self.gears:
            return _vec(np.asarray(self.gears[name].pitch_point) + (0.0, 0.0, 0.005)), \
                "center-left"
        return self.anchor(name), "bottom-center"


def _vec(a: Iterable[float]) -> Vec:
    x, y, z = (float(v) for v in a)
    return (x, y, z)


def _segment_bounds(a: Vec, b: Vec, r: float) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    n = np.linalg.norm(d)
    u = d / n if n > 0 else np.array([1.0, 0.0, 0.0])
    # extent of a disc of radius r perpendicular to u, per axis: r sqrt(1 - u_i^2)
    ext = r * np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0))
    return np.minimum(a, b) - ext, np.maximum(a, b) + ext


def _segment_boxes(a: Vec, b: Vec, r: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes covering a cylinder from a to b: one if it is along x, else a chain of short
    pieces (a slanted cylinder's single box would be far too big)."""
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    d = b_ - a_
    n = float(np.linalg.norm(d))
    if n == 0 or np.linalg.norm(d[1:]) <= 1e-12 * n:
        return [_segment_bounds(a, b, r)]
    pieces = int(min(64, max(1, math.ceil(n / max(r, 1e-3)))))
    return [_segment_bounds(_vec(a_ + d * i / pieces), _vec(a_ + d * (i + 1) / pieces), r)
            for i in range(pieces)]


def overlaps(a: Box, b: Box, tol: float = 1e-9) -> bool:
    """Do two boxes overlap by more than `tol` in every axis?"""
    return bool(np.all(np.minimum(a.hi, b.hi) - np.maximum(a.lo, b.lo) > tol))


def overlapping_pairs(layout: Layout) -> list[tuple[str, str]]:
    """Pairs of drawn elements whose boxes overlap, not counting elements that share a
    body (they meet there) nor the two wheels of a mesh (their teeth interleave)."""
    boxes = layout.boxes()
    out = []
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            if a.may_touch(b):
                continue
            if overlaps(a, b):
                out.append((a.name, b.name))
    return out


# --------------------------------------------------------------------------------------
# sizes


def pitch_radius(base_radius: float) -> float:
    """Pitch radius [m] of a wheel with this base radius (20 deg pressure angle)."""
    return base_radius / math.cos(PRESSURE_ANGLE)


def disc_radius(inertia: float, aspect: float = DISC_ASPECT, density: float = STEEL_DENSITY
                ) -> float:
    """Radius of a steel disc of width aspect * r with this inertia: I = 1/2 rho pi r^4 w."""
    r = (2.0 * inertia / (density * math.pi * aspect)) ** 0.2
    return min(max(r, MIN_RADIUS), MAX_RADIUS)


def disc_width(inertia: float, radius: float, density: float = STEEL_DENSITY) -> float:
    """Width of a steel disc of this radius and inertia, kept between 0.08 r and 0.8 r."""
    w = 2.0 * inertia / (density * math.pi * radius**4)
    return min(max(w, 0.08 * radius), 0.8 * radius)


def tooth_counts(gear: Any) -> tuple[int, int, bool]:
    """(teeth of the driving wheel, teeth of the driven wheel, estimated?).

    The file's ``teeth_from`` (default 1: unknown) and ``teeth_to`` (default: from the
    ratio) are used when they are plausible (>= 6); otherwise the pinion gets 13 teeth.
    """
    ratio = gear.base_radius_to / gear.base_radius_from
    zf = int(getattr(gear, "teeth_from", 1) or 1)
    zt = getattr(gear, "teeth_to", None)
    estimated = False
    if zf < 6:
        zf, zt, estimated = DEFAULT_PINION_TEETH if ratio >= 1 else max(
            6, round(DEFAULT_PINION_TEETH / ratio)), None, True
    if zt is None or int(zt) < 6:
        zt = max(6, int(round(zf * ratio)))
    return int(zf), int(zt), estimated


def _face_width(rp_from: float, rp_to: float, zf: int, zt: int) -> float:
    small, z = (rp_from, zf) if rp_from <= rp_to else (rp_to, zt)
    module = 2.0 * small / z
    return min(max(10.0 * module, 0.3 * small), 1.0 * small)


# --------------------------------------------------------------------------------------
# placement

_GEAR_DIRECTIONS = [-90.0, 90.0, 0.0, 180.0, -45.0, -135.0, 45.0, 135.0] + [
    float(a) for a in range(-180, 180, 15)]
"""Directions (deg, in the y-z plane from +y towards +z) tried for the driven wheel."""
_SIDE_DIRECTIONS = [90.0, -90.0, 0.0, 180.0, 45.0, 135.0, -45.0, -135.0]
_SLANTS = [25.0, 40.0, 55.0, 70.0]


def _unit(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([0.0, math.cos(a), math.sin(a)])


class _Placer:
    """Boxes placed so far, as arrays (the overlap test runs on all of them at once)."""

    def __init__(self) -> None:
        self.boxes: list[Box] = []
        self._lo = np.zeros((0, 3))
        self._hi = np.zeros((0, 3))

    def free(self, candidates: list[Box], tol: float = 1e-9) -> bool:
        if not self.boxes:
            return True
        for c in candidates:
            hit = np.all(np.minimum(self._hi, c.hi) - np.maximum(self._lo, c.lo) > tol, axis=1)
            for i in np.flatnonzero(hit):
                if not c.may_touch(self.boxes[i]):
                    return False
        return True

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box around everything placed so far."""
        return self._lo.min(axis=0), self._hi.max(axis=0)

    def add(self, boxes: list[Box]) -> None:
        self.boxes.extend(boxes)
        self._lo = np.vstack([self._lo] + [b.lo[None] for b in boxes])
        self._hi = np.vstack([self._hi] + [b.hi[None] for b in boxes])


def _root(d: Any) -> str:
    """The end body nearest the drive (so the driveline runs along +x from it).

    The driving body is the one of the first motor or engine torque (else the first body);
    the root is the body of degree <= 1 closest to it in the graph (file order on ties).
    """
    names = [b.name for b in d.bodies]
    drive = names[0]
    for t in getattr(d, "torques", ()):
        if type(t).__name__ in ("MotorTorque", "EngineTorque") and t.body in names:
            drive = t.body
            break
    adj: dict[str, list[str]] = {n: [] for n in names}
    for e in d.edges():
        if e.from_ in adj and e.to in adj:
            adj[e.from_].append(e.to)
            adj[e.to].append(e.from_)
    dist = {drive: 0}
    queue = [drive]
    while queue:
        here = queue.pop(0)
        for other in adj[here]:
            if other not in dist:
                dist[other] = dist[here] + 1
                queue.append(other)
    leaves = [n for n in names if n in dist and len(adj[n]) <= 1]
    if not leaves:
        return drive
    return min(leaves, key=lambda n: (dist[n], names.index(n)))


def _is_vehicle(d: Any, body: Any) -> bool:
    if "vehicle" in body.name.lower():
        return True
    return False


def layout(d: Any) -> Layout:
    """The 3D layout of driveline `d` (a ``solver.Driveline``)."""
    return _layout(d)


def _layout(d: Any) -> Layout:
    bodies = {b.name: b for b in d.bodies}
    adj: dict[str, list[Any]] = {n: [] for n in bodies}
    for e in d.edges():
        if e.from_ in adj and e.to in adj:
            adj[e.from_].append(e)
            adj[e.to].append(e)

    # drawn size of every body, and of every mesh's wheels
    meshes: dict[str, dict[str, Any]] = {}
    for g in d.gears:
        zf, zt, est = tooth_counts(g)
        rf, rt = pitch_radius(g.base_radius_from), pitch_radius(g.base_radius_to)
        meshes[g.name] = dict(zf=zf, zt=zt, est=est, rf=rf, rt=rt,
                              b=_face_width(rf, rt, zf, zt))
    wheel_list: dict[str, list[str]] = {n: [] for n in bodies}  # body -> its meshes
    for g in d.gears:
        if g.from_ in bodies and g.to in bodies:
            wheel_list[g.from_].append(g.name)
            wheel_list[g.to].append(g.name)

    size: dict[str, tuple[str, float, float]] = {}
    for b in d.bodies:
        if wheel_list[b.name]:
            widths = [meshes[m]["b"] for m in wheel_list[b.name]]
            gap = 0.3 * min(widths)
            tips = []
            for m in wheel_list[b.name]:
                g = d.element(m)
                info = meshes[m]
                rp, z = (info["rf"], info["zf"]) if g.from_ == b.name else (info["rt"], info["zt"])
                tips.append(rp + 2.0 * rp / z)
            size[b.name] = ("gear", max(tips), sum(widths) + gap * (len(widths) - 1))
            continue
        if b.fixed:
            r = b.radius or 0.1
            size[b.name] = ("fixed", r, 0.6 * r)
            continue
        if b.radius:
            r = float(b.radius)
            kind = "drum"
        else:
            r = disc_radius(b.inertia)
            kind = "disc"
        if getattr(b, "crank", None) is not None:
            kind = "crank"
        if _is_vehicle(d, b):
            kind = "vehicle"
        w = disc_width(b.inertia, r) if kind != "vehicle" else 0.5 * r
        if kind == "disc":
            w = DISC_ASPECT * r
        size[b.name] = (kind, r, w)
    # the vehicle's reflected inertia would make a steel disc dwarfing the driveline: drawn
    # at most VEHICLE_SCALE x the largest other body (unless the file gives its radius)
    others = [r for n, (k, r, _) in size.items() if k != "vehicle"]
    for b in d.bodies:
        kind, r, w = size[b.name]
        if kind == "vehicle" and not b.radius and others:
            r = min(r, VEHICLE_SCALE * max(others))
            size[b.name] = (kind, r, 0.5 * r)

    def wheel_offsets(body: str) -> dict[str, float]:
        """x offset of each wheel plane from the body centre (wheels side by side)."""
        names = wheel_list[body]
        widths = [meshes[m]["b"] for m in names]
        if not names:
            return {}
        gap = 0.3 * min(widths)
        total = sum(widths) + gap * (len(widths) - 1)
        x, out = -total / 2, {}
        for m, w in zip(names, widths):
            out[m] = x + w / 2
            x += w + gap
        return out

    placer = _Placer()
    pos: dict[str, np.ndarray] = {}
    sign: dict[str, int] = {}
    phase: dict[tuple[str, str], float] = {}  # (mesh, body) -> tooth phase
    out_bodies: dict[str, BodyGeom] = {}
    shafts: dict[str, ShaftGeom] = {}
    connectors: dict[str, ConnectorGeom] = {}
    gears: dict[str, GearGeom] = {}
    loops: list[str] = []
    crowded: list[str] = []
    straight_used: dict[str, set[int]] = {}  # body -> directions (+1/-1) taken on its line
    wheel_plane: dict[tuple[str, str], float] = {}  # (mesh, body) -> x of a wheel on a stub

    def body_boxes(name: str, p: np.ndarray) -> list[Box]:
        kind, r, w = size[name]
        if kind == "gear":
            out = []
            for m, dx in wheel_offsets(name).items():
                g = d.element(m)
                info = meshes[m]
                rp, z = (info["rf"], info["zf"]) if g.from_ == name else (info["rt"], info["zt"])
                tip = rp + 2.0 * rp / z
                c = p + (dx, 0.0, 0.0)
                h = np.array([info["b"] / 2, tip, tip])
                out.append(Box(name, "gear", c - h, c + h, frozenset({name}), m))
            return out
        h = np.array([w / 2, r, r])
        return [Box(name, kind, p - h, p + h, frozenset({name}))]

    def edge_boxes(e: Any, a: np.ndarray, b: np.ndarray, r: float) -> list[Box]:
        return [Box(e.name, "edge", lo, hi, frozenset({e.from_, e.to}))
                for lo, hi in _segment_boxes(_vec(a), _vec(b), r)]

    def edge_radius(e: Any) -> float:
        if type(e).__name__ == "Shaft":
            return e.diameter / 2
        ra, rb = size[e.from_][1], size[e.to][1]
        return max(0.35 * min(ra, rb), 0.004)

    def edge_length(e: Any) -> float:
        if type(e).__name__ == "Shaft":
            return float(e.length)
        ra, rb = size[e.from_][1], size[e.to][1]
        return min(max(0.3 * min(ra, rb), 0.02), 0.12)

    def place_body(name: str, p: np.ndarray, s: int) -> None:
        pos[name] = p
        sign[name] = s
        placer.add(body_boxes(name, p))
        straight_used.setdefault(name, set())

    def place_edge(parent: str, e: Any) -> None:
        child = e.to if e.from_ == parent else e.from_
        p0 = pos[parent]
        kind_c, rc, wc = size[child]
        kind_p, rp_, wp = size[parent]
        if type(e).__name__ == "Gear":
            info = meshes[e.name]
            r_parent = info["rf"] if e.from_ == parent else info["rt"]
            r_child = info["rt"] if e.from_ == parent else info["rf"]
            cdist = r_parent + r_child
            off_p = wheel_offsets(parent)[e.name]
            off_c = wheel_offsets(child)[e.name]
            plane = p0[0] + off_p
            chosen = None
            for deg in _GEAR_DIRECTIONS:
                u = _unit(deg)
                c = np.array([plane - off_c, p0[1], p0[2]]) + cdist * u
                if placer.free(body_boxes(child, c)):
                    chosen = (deg, c)
                    break
            if chosen is None:
                # crowded at the body's plane: put the pair on a stub beside the parent,
                # further and further out along the axis, until the driven wheel is free
                b_ = info["b"]
                for k in range(1, 80):
                    for dirn in (1, -1):
                        plane = p0[0] + dirn * (wp / 2 + k * 1.3 * b_)
                        for deg in _GEAR_DIRECTIONS[:8]:
                            c = np.array([plane - off_c, p0[1], p0[2]]) + cdist * _unit(deg)
                            stub = Box(parent, "gear", np.array([plane - b_ / 2, *(p0[1:] - r_parent)]),
                                       np.array([plane + b_ / 2, *(p0[1:] + r_parent)]),
                                       frozenset({parent}), e.name)
                            if placer.free(body_boxes(child, c) + [stub]):
                                chosen = (deg, c)
                                placer.add([stub])
                                wheel_plane[(e.name, parent)] = plane
                                break
                        if chosen:
                            break
                    if chosen:
                        break
            if chosen is None:  # no free place: the first direction, flagged as crowded
                crowded.extend([child, e.name])
                deg = _GEAR_DIRECTIONS[0]
                chosen = (deg, np.array([plane - off_c, p0[1], p0[2]]) + cdist * _unit(deg))
            deg, c = chosen
            place_body(child, c, -sign[parent])
            # tooth phases: a tooth of the parent wheel nearest the pitch point, a gap of the
            # child wheel on it
            z_p = info["zf"] if e.from_ == parent else info["zt"]
            z_c = info["zt"] if e.from_ == parent else info["zf"]
            phi_u = math.radians(deg)
            ph_p = phase.setdefault((e.name, parent), phi_u)
            pitch_p = 2 * math.pi / z_p
            delta = (ph_p - phi_u + pitch_p / 2) % pitch_p - pitch_p / 2
            arc = r_parent * delta
            phase[(e.name, child)] = (phi_u + math.pi) - arc / r_child + math.pi / z_c
            return
        length = edge_length(e)
        r_e = edge_radius(e)
        # straight along the line: +x first, then -x
        for dirn in (1, -1):
            if dirn in straight_used[parent]:
                continue
            a = p0 + (dirn * wp / 2, 0.0, 0.0)
            c = a + (dirn * (length + wc / 2), 0.0, 0.0)
            b = c - (dirn * wc / 2, 0.0, 0.0)
            eb = edge_boxes(e, a, b, r_e)
            if placer.free(body_boxes(child, c) + eb):
                straight_used[parent].add(dirn)
                place_body(child, c, sign[parent])
                straight_used[child].add(-dirn)
                placer.add(eb)
                _record_edge(e, parent, a, b, r_e, False)
                return
        # a branch: slanted off at the real length
        for dirn in (1, -1):
            for deg in _SIDE_DIRECTIONS:
                for slant in _SLANTS:
                    s_ = math.radians(slant)
                    u = np.array([dirn * math.cos(s_), 0.0, 0.0]) + math.sin(s_) * _unit(deg)
                    a = p0 + (dirn * wp / 2, 0.0, 0.0)
                    b = a + length * u
                    c = b + (dirn * wc / 2, 0.0, 0.0)
                    eb = edge_boxes(e, a, b, r_e)
                    if placer.free(body_boxes(child, c) + eb):
                        place_body(child, c, sign[parent])
                        straight_used[child].add(-dirn)
                        placer.add(eb)
                        _record_edge(e, parent, a, b, r_e, False)
                        return
        # a radial take-off from the rim (like a bevel or belt drive), at the real length
        def radial(reach: float) -> bool:
            for deg in _SIDE_DIRECTIONS:
                u = _unit(deg)
                a = p0 + rp_ * u
                b = a + reach * u
                c = b + rc * u
                eb = edge_boxes(e, a, b, r_e)
                if placer.free(body_boxes(child, c) + eb):
                    place_body(child, c, sign[parent])
                    placer.add(eb)
                    _record_edge(e, parent, a, b, r_e, abs(reach - length) > 1e-12)
                    return True
            return False

        if radial(length):
            return
        # stretched: radially further and further away until free (geometric steps). Once
        # the child is beyond everything placed so far a longer reach cannot clear the way
        # (what blocks it is then near the parent), so the steps stop there: before, they
        # went on to 1.5**60 (~1e10 m), where a body's position no longer resolves its own
        # radius in float64 and the drawing is useless anyway.
        step = max(2 * rc, 0.1)
        lo, hi = placer.bounds()
        beyond = float(np.linalg.norm(hi - lo)) + 4.0 * rc
        steps = [step * 1.5**k for k in range(60)]
        steps = steps[:next((i + 1 for i, s in enumerate(steps) if s > beyond), len(steps))]
        for s_ in steps:
            if radial(length + s_):
                return
        for s_ in steps:  # slanted from a face, further and further out
            for dirn in (1, -1):
                for deg in _SIDE_DIRECTIONS:
                    a = p0 + (dirn * wp / 2, 0.0, 0.0)
                    reach = length + s_
                    b = a + (dirn * reach, 0.0, 0.0) + reach * _unit(deg)
                    c = b + (dirn * wc / 2, 0.0, 0.0)
                    eb = edge_boxes(e, a, b, r_e)
                    if placer.free(body_boxes(child, c) + eb):
                        place_body(child, c, sign[parent])
                        straight_used[child].add(-dirn)
                        placer.add(eb)
                        _record_edge(e, parent, a, b, r_e, True)
                        return
        # nothing free (a body hemmed in on every side): sideways, just beyond everything
        # placed so far; the overlap this leaves near the parent is reported by
        # overlapping_pairs
        crowded.extend([child, e.name])
        u = _unit(_SIDE_DIRECTIONS[0])
        a = p0 + rp_ * u
        b = a + (length + steps[-1]) * u
        place_body(child, b + rc * u, sign[parent])
        placer.add(edge_boxes(e, a, b, r_e))
        _record_edge(e, parent, a, b, r_e, True)

    def _record_edge(e: Any, parent: str, a: np.ndarray, b: np.ndarray, r: float,
                     stretched: bool) -> None:
        start, end = (a, b) if e.from_ == parent else (b, a)
        if type(e).__name__ == "Shaft":
            shafts[e.name] = ShaftGeom(e.name, e.from_, e.to, _vec(start), _vec(end), r,
                                       float(e.length), stretched)
        else:
            kind = {"Spring": "spring", "Coupling": "coupling", "Joint": "joint"}.get(
                type(e).__name__, "connector")
            connectors[e.name] = ConnectorGeom(e.name, kind, e.from_, e.to, _vec(start),
                                               _vec(end), r)

    def _record_loop(e: Any, a: np.ndarray, b: np.ndarray) -> None:
        if type(e).__name__ == "Gear":
            return  # drawn as a GearGeom below, wherever its wheels are
        _record_edge(e, e.from_, a, b, edge_radius(e), True)

    # depth-first from the root, then every other component beside what is drawn
    order = [_root(d)] + [b.name for b in d.bodies]
    done_edges: set[str] = set()
    for start in order:
        if start in pos:
            continue
        if pos:
            lo = np.min([b.lo for b in placer.boxes], axis=0)
            hi = np.max([b.hi for b in placer.boxes], axis=0)
            r = size[start][1]
            place_body(start, np.array([lo[0] + size[start][2] / 2, hi[1] + 0.2 + r, 0.0]), 1)
        else:
            place_body(start, np.zeros(3), 1)
        stack = [start]
        while stack:
            here = stack.pop()
            children = []
            for e in adj[here]:
                if e.name in done_edges:
                    continue
                other = e.to if e.from_ == here else e.from_
                done_edges.add(e.name)
                if other in pos:  # closes a loop
                    loops.append(e.name)
                    a, b = pos[e.from_], pos[e.to]
                    _record_loop(e, a, b)
                    continue
                place_edge(here, e)
                children.append(other)
            stack.extend(reversed(children))

    for name, b in bodies.items():
        kind, r, w = size[name]
        crank = getattr(b, "crank", None)
        out_bodies[name] = BodyGeom(
            name, kind, _vec(pos[name]), (1.0, 0.0, 0.0), r, w, sign[name],
            crank_radius=float(crank.radius) if crank is not None else 0.0,
            crank_phase=float(crank.phase) if crank is not None else 0.0)

    for g in d.gears:
        if g.from_ not in pos or g.to not in pos:
            continue
        info = meshes[g.name]
        wheels = []
        for body, rp, z in ((g.from_, info["rf"], info["zf"]), (g.to, info["rt"], info["zt"])):
            off = wheel_offsets(body)[g.name]
            c = pos[body] + (off, 0.0, 0.0)
            if (g.name, body) in wheel_plane:
                c[0] = wheel_plane[(g.name, body)]
            m = 2.0 * rp / z
            wheels.append(WheelGeom(body, _vec(c), rp, rp + m, rp - 1.25 * m, z, info["b"],
                                    phase.get((g.name, body), 0.0)))
        wf, wt = wheels
        dvec = np.asarray(wt.centre) - wf.centre
        dist = float(np.linalg.norm(dvec))
        u = dvec / dist if dist > 0 else np.array([0.0, 0.0, -1.0])
        pp = np.asarray(wf.centre) + wf.pitch_radius * u
        gears[g.name] = GearGeom(g.name, g.from_, g.to, wf, wt, dist, _vec(u), _vec(pp),
                                 info["est"], float(g.backlash))

    return Layout(getattr(d, "name", ""), out_bodies, shafts, connectors, gears,
                  _root(d), tuple(loops), tuple(dict.fromkeys(crowded)))


# --------------------------------------------------------------------------------------
# picking


def pick(layout_: Layout, origin: Iterable[float], direction: Iterable[float]) -> str | None:
    """The element whose box a ray hits first (None: nothing), for clicks in the 3D view.

    Bodies win over the shafts that end in them when both are hit at the same distance.
    """
    o = np.asarray(tuple(origin), float)
    dv = np.asarray(tuple(direction), float)
    dv = np.where(np.abs(dv) < 1e-12, 1e-12, dv)
    best: tuple[float, int, str] | None = None
    for box in layout_.boxes():
        t1 = (box.lo - o) / dv
        t2 = (box.hi - o) / dv
        tmin = float(np.max(np.minimum(t1, t2)))
        tmax = float(np.min(np.maximum(t1, t2)))
        if tmax >= max(tmin, 0.0):
            rank = 0 if box.name in layout_.bodies else 1
            key = (max(tmin, 0.0), rank, box.name)
            if best is None or key < best:
                best = key
    return best[2] if best else None
