"""The driveline model: frozen dataclasses, SI units, one class per element kind.

A driveline is a graph: bodies are nodes; shafts (continuous, solved by waves) and the
massless elements (springs, couplings, gear meshes, Cardan joints) are edges between two
named bodies. External torques act on bodies.

Every field is declared with :func:`param`, which records its unit, its allowed range and a
one-line hint. That one table drives validation (:mod:`solver.fileformat`), the CLI's
``--set`` and the explorer's input widgets, so the file format, the checks and the GUI can
never disagree.

The names follow the driveline file (``from``/``to`` are ``from_``/``to`` in Python because
``from`` is a keyword).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Iterator, Literal

from .errors import DrivelineError

STEEL_SHEAR_MODULUS = 81e9
"""Default shear modulus G [Pa] (steel)."""
STEEL_DENSITY = 7850.0
"""Default density rho [kg/m^3] (steel)."""


@dataclass(frozen=True)
class Spec:
    """What a field means and what values it allows."""

    unit: str
    hint: str
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    choices: tuple[str, ...] | None = None
    required: bool = True

    def allowed(self) -> str:
        """Human text for the allowed range, e.g. '> 0 [kg m^2]'."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        bits = []
        if self.min is not None:
            bits.append(f"{'>' if self.min_exclusive else '>='} {self.min:g}")
        if self.max is not None:
            bits.append(f"<= {self.max:g}")
        rng = " and ".join(bits) if bits else "any finite number"
        return f"{rng} [{self.unit}]" if self.unit else rng


def param(default: Any = dataclasses.MISSING, *, unit: str = "", hint: str, **spec: Any) -> Any:
    """A dataclass field carrying a :class:`Spec` in its metadata."""
    required = default is dataclasses.MISSING
    meta = {"spec": Spec(unit=unit, hint=hint, required=required, **spec)}
    if required:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def spec_of(cls_or_obj: Any, name: str) -> Spec:
    """The :class:`Spec` of field `name` of an element class."""
    for f in dataclasses.fields(cls_or_obj):
        if f.name == name:
            return f.metadata["spec"]
    raise KeyError(name)


# --------------------------------------------------------------------------------------
# bodies


@dataclass(frozen=True)
class Crank:
    """Slider-crank mechanism on a body: its inertia varies with the crank angle.

    The reciprocating mass m moves with the piston, x(phi) = r cos(phi) + L sqrt(1 - lambda^2
    sin^2 phi), phi = theta + phase, lambda = r / L. Its contribution to the body inertia is
    ``m (dx/dphi)^2``, exact (no harmonic truncation); the equation of motion gets the
    ``1/2 I'(theta) omega^2`` term of Lagrange's equation.
    """

    radius: float = param(unit="m", hint="crank radius r", min=0.0, min_exclusive=True)
    reciprocating_mass: float = param(unit="kg", hint="piston + small end mass", min=0.0)
    connecting_rod_ratio: float = param(
        unit="", hint="lambda = r / connecting-rod length", min=0.0, max=0.9
    )
    phase: float = param(0.0, unit="rad", hint="crank angle of this throw at theta = 0")


@dataclass(frozen=True)
class Body:
    """A rigid body (node of the driveline graph)."""

    KIND: ClassVar[str] = "bodies"
    name: str = param(hint="unique name")
    inertia: float = param(
        unit="kg m^2", hint="mass moment of inertia (constant part)", min=0.0, min_exclusive=True
    )
    damping: float = param(0.0, unit="N m s/rad", hint="viscous damping to ground", min=0.0)
    initial_speed: float = param(0.0, unit="rad/s", hint="speed at t = 0")
    initial_angle: float = param(0.0, unit="rad", hint="angle at t = 0")
    fixed: bool = param(False, unit="", hint="clamped to ground")
    crank: Crank | None = param(None, unit="", hint="slider-crank: angle-dependent inertia")
    radius: float | None = param(
        None, unit="m", hint="drawing radius (explorer only)", min=0.0, min_exclusive=True
    )


# --------------------------------------------------------------------------------------
# edges


@dataclass(frozen=True)
class Shaft:
    """A continuous elastic shaft from body `from_` (x = 0) to body `to` (x = length).

    Solved exactly by d'Alembert waves. Torque is positive when the `from_` end drives the
    `to` end.
    """

    KIND: ClassVar[str] = "shafts"
    name: str = param(hint="unique name")
    from_: str = param(hint="body at x = 0")
    to: str = param(hint="body at x = length")
    length: float = param(unit="m", hint="length l", min=0.0, min_exclusive=True)
    diameter: float = param(unit="m", hint="outer diameter", min=0.0, min_exclusive=True)
    bore: float = param(0.0, unit="m", hint="inner diameter (hollow shaft)", min=0.0)
    shear_modulus: float = param(
        STEEL_SHEAR_MODULUS, unit="Pa", hint="G", min=0.0, min_exclusive=True
    )
    density: float = param(STEEL_DENSITY, unit="kg/m^3", hint="rho", min=0.0, min_exclusive=True)
    loss_factor: float = param(
        0.0, unit="s", hint="end damping eta = c l / (G J) (paper's c)", min=0.0
    )

    @property
    def polar_moment(self) -> float:
        """Polar second moment of area J [m^4]."""
        return math.pi * (self.diameter**4 - self.bore**4) / 32.0

    @property
    def wave_speed(self) -> float:
        """Torsional wave speed a = sqrt(G / rho) [m/s]."""
        return math.sqrt(self.shear_modulus / self.density)

    @property
    def stiffness(self) -> float:
        """Static torsional stiffness k = G J / l [N m/rad]."""
        return self.shear_modulus * self.polar_moment / self.length

    @property
    def transit_time(self) -> float:
        """Wave transit time tau = l / a [s]."""
        return self.length / self.wave_speed

    @property
    def impedance(self) -> float:
        """Torsional impedance Z = G J / a [N m s/rad]."""
        return self.shear_modulus * self.polar_moment / self.wave_speed

    @property
    def shaft_inertia(self) -> float:
        """Mass moment of inertia of the shaft itself, rho J l [kg m^2]."""
        return self.density * self.polar_moment * self.length


@dataclass(frozen=True)
class Spring:
    """Massless linear spring-damper between two bodies (tyre, simple coupling)."""

    KIND: ClassVar[str] = "springs"
    name: str = param(hint="unique name")
    from_: str = param(hint="first body")
    to: str = param(hint="second body")
    stiffness: float = param(unit="N m/rad", hint="k", min=0.0)
    damping: float = param(0.0, unit="N m s/rad", hint="c", min=0.0)


@dataclass(frozen=True)
class Coupling:
    """Massless elastic coupling with a linear, progressive or friction characteristic.

    * ``linear``: ``T = k d + c d'``
    * ``progressive``: ``T = k d (1 + (d / reference_twist)^2) + c d'``
    * ``friction``: spring-damper in parallel with dry friction,
      ``T = k d + c d' + friction_torque * tanh(d' / friction_speed)`` (regularised
      Coulomb friction; stick is a steep viscous branch of slope friction_torque /
      friction_speed).

    d = theta_from - theta_to.
    """

    KIND: ClassVar[str] = "couplings"
    name: str = param(hint="unique name")
    from_: str = param(hint="driving body")
    to: str = param(hint="driven body")
    stiffness: float = param(unit="N m/rad", hint="k", min=0.0)
    damping: float = param(0.0, unit="N m s/rad", hint="c", min=0.0)
    characteristic: Literal["linear", "progressive", "friction"] = param(
        "linear", unit="", hint="torque law", choices=("linear", "progressive", "friction")
    )
    reference_twist: float = param(
        0.03, unit="rad", hint="progressive: twist where stiffness doubles", min=0.0,
        min_exclusive=True,
    )
    friction_torque: float = param(0.0, unit="N m", hint="friction: dry friction torque", min=0.0)
    friction_speed: float = param(
        0.05, unit="rad/s", hint="friction: tanh regularisation speed", min=0.0,
        min_exclusive=True,
    )


@dataclass(frozen=True)
class Gear:
    """A gear mesh: driving body `from_`, driven body `to`, on parallel axes.

    delta = r_from theta_from - r_to theta_to on the line of action [m]. The mesh force
    is elastic with a dead zone of total width `backlash` and a stiffness varying
    harmonically at tooth-mesh frequency, k(theta_from) = mesh_stiffness (1 +
    stiffness_variation cos(teeth_from theta_from + mesh_phase)). Contact law after
    Modelica's ElastoBacklash: with penetration p > 0, F = k p + clip(c delta', -k p, k p),
    so the force never turns tensile and is continuous at impact. With backlash 0 both
    flanks stay in contact and the mesh is a linear spring-damper.

    The driven body turns the other way in reality; the model uses the usual
    equivalent-rotation convention (both positive), so `to` turns positive when `from_`
    drives it positive.
    """

    KIND: ClassVar[str] = "gears"
    name: str = param(hint="unique name")
    from_: str = param(hint="driving wheel (pinion)")
    to: str = param(hint="driven wheel")
    base_radius_from: float = param(
        unit="m", hint="base radius of the driving wheel", min=0.0, min_exclusive=True
    )
    base_radius_to: float = param(
        unit="m", hint="base radius of the driven wheel", min=0.0, min_exclusive=True
    )
    mesh_stiffness: float = param(unit="N/m", hint="mean mesh stiffness", min=0.0, min_exclusive=True)
    stiffness_variation: float = param(
        0.0, unit="", hint="relative amplitude of the mesh stiffness variation", min=0.0, max=0.99
    )
    teeth_from: int = param(
        1, unit="", hint="teeth of the driving wheel (tooth-mesh order)", min=1
    )
    teeth_to: int | None = param(
        None, unit="", hint="teeth of the driven wheel (drawing only)", min=1
    )
    backlash: float = param(0.0, unit="m", hint="total clearance on the line of action", min=0.0)
    mesh_damping: float = param(0.0, unit="N s/m", hint="mesh damping in contact", min=0.0)
    mesh_phase: float = param(0.0, unit="rad", hint="phase of the stiffness variation")

    @property
    def ratio(self) -> float:
        """Speed ratio omega_from / omega_to = r_to / r_from."""
        return self.base_radius_to / self.base_radius_from


@dataclass(frozen=True)
class Joint:
    """A Cardan (universal) joint with bend angle A, followed by a torsional flexibility.

    The kinematic output angle phi(theta_in) satisfies tan(phi) = tan(theta_in) / cos(A), so
    omega_out = cos A / (1 - sin^2 A cos^2 theta_in) omega_in. The flexibility acts between
    phi(theta_from) and theta_to: T = k (phi - theta_to) + c (phi' - omega_to).
    """

    KIND: ClassVar[str] = "joints"
    name: str = param(hint="unique name")
    from_: str = param(hint="input body")
    to: str = param(hint="output body")
    bend_angle: float = param(unit="rad", hint="joint bend angle A", min=0.0, max=1.2)
    stiffness: float = param(unit="N m/rad", hint="torsional stiffness behind the joint", min=0.0, min_exclusive=True)
    damping: float = param(0.0, unit="N m s/rad", hint="torsional damping", min=0.0)


# --------------------------------------------------------------------------------------
# external torques


@dataclass(frozen=True)
class ConstantTorque:
    """A constant torque, on from t = 0+."""

    KIND: ClassVar[str] = "torques"
    TYPE: ClassVar[str] = "constant"
    body: str = param(hint="body it acts on")
    torque: float = param(unit="N m", hint="torque")
    name: str = param("", hint="name (default '<body>_<kind>')")


@dataclass(frozen=True)
class TableTorque:
    """Torque from a time table: linear between points, constant outside."""

    KIND: ClassVar[str] = "torques"
    TYPE: ClassVar[str] = "table"
    body: str = param(hint="body it acts on")
    points: tuple[tuple[float, float], ...] = param(unit="s, N m", hint="[[t, torque], ...]")
    name: str = param("", hint="name (default '<body>_<kind>')")


@dataclass(frozen=True)
class DragTorque:
    """Resisting torque -(constant tanh(omega / regularization_speed) + quadratic omega |omega|)."""

    KIND: ClassVar[str] = "torques"
    TYPE: ClassVar[str] = "drag"
    body: str = param(hint="body it acts on")
    constant: float = param(0.0, unit="N m", hint="constant (rolling) part", min=0.0)
    quadratic: float = param(0.0, unit="N m s^2/rad^2", hint="quadratic (air) part", min=0.0)
    regularization_speed: float = param(
        0.05, unit="rad/s", hint="sign(omega) smoothed as tanh(omega / this)", min=0.0,
        min_exclusive=True,
    )
    name: str = param("", hint="name (default '<body>_<kind>')")


@dataclass(frozen=True)
class MotorTorque:
    """Electric motor: constant torque up to base speed, constant power above, with ripple.

    T(t, omega) = profile(t) * torque * min(1, base_speed / |omega|) *
    (1 + ripple sin(2 pi ripple_frequency t)). `profile` is a time table of factors
    (linear between points, constant outside; default 1).
    """

    KIND: ClassVar[str] = "torques"
    TYPE: ClassVar[str] = "motor"
    body: str = param(hint="body it acts on")
    torque: float = param(unit="N m", hint="torque below base speed")
    base_speed: float = param(
        unit="rad/s", hint="speed where constant power begins", min=0.0, min_exclusive=True
    )
    ripple: float = param(0.0, unit="", hint="relative torque ripple amplitude", min=0.0, max=1.0)
    ripple_frequency: float = param(0.0, unit="Hz", hint="torque ripple frequency", min=0.0)
    profile: tuple[tuple[float, float], ...] = param(
        (), unit="s, -", hint="[[t, factor], ...] scaling the torque"
    )
    name: str = param("", hint="name (default '<body>_<kind>')")


@dataclass(frozen=True)
class EngineTorque:
    """Gas torque of one cylinder as a harmonic series in crank angle.

    T(theta) = profile(t) * mean_torque * (1 + sum_q amplitudes[q] sin(orders[q] (theta -
    firing_angle))). Orders are multiples of the crank speed (half orders for a four-stroke
    engine). The mass torques of the reciprocating parts follow from the body's `crank`.
    """

    KIND: ClassVar[str] = "torques"
    TYPE: ClassVar[str] = "engine"
    body: str = param(hint="crank body it acts on")
    mean_torque: float = param(unit="N m", hint="mean gas torque of this cylinder")
    orders: tuple[float, ...] = param((), unit="", hint="harmonic orders (e.g. 0.5, 1, ...)")
    amplitudes: tuple[float, ...] = param(
        (), unit="", hint="relative amplitude of each order (times mean torque)"
    )
    firing_angle: float = param(0.0, unit="rad", hint="crank angle of this cylinder's firing")
    profile: tuple[tuple[float, float], ...] = param(
        (), unit="s, -", hint="[[t, factor], ...] scaling the torque (throttle)"
    )
    name: str = param("", hint="name (default '<body>_<kind>')")


TORQUE_TYPES: dict[str, type] = {
    c.TYPE: c for c in (ConstantTorque, TableTorque, DragTorque, MotorTorque, EngineTorque)
}
Torque = ConstantTorque | TableTorque | DragTorque | MotorTorque | EngineTorque

EDGE_TYPES: dict[str, type] = {
    c.KIND: c for c in (Shaft, Spring, Coupling, Gear, Joint)
}
"""Section name in the file -> element class, for every edge kind."""

MASSLESS_TYPES: tuple[type, ...] = (Spring, Coupling, Gear, Joint)


@dataclass(frozen=True)
class Simulation:
    """How to run the driveline."""

    duration: float = param(1.0, unit="s", hint="simulated time", min=0.0, min_exclusive=True)
    time_step: float | None = param(
        None, unit="s", hint="integration step (automatic when absent)", min=0.0, min_exclusive=True
    )
    output_step: float | None = param(
        None, unit="s", hint="sampling of the results (automatic when absent)", min=0.0,
        min_exclusive=True,
    )


# --------------------------------------------------------------------------------------
# the driveline


@dataclass(frozen=True)
class Driveline:
    """A validated driveline. Build it with :func:`solver.load` or :func:`solver.loads`.

    Attributes:
        name: name of the driveline.
        description: free text.
        simulation: run settings.
        bodies, shafts, springs, couplings, gears, joints, torques: the elements.
        source: file it was read from (for messages), or None.
    """

    name: str
    description: str = ""
    simulation: Simulation = Simulation()
    bodies: tuple[Body, ...] = ()
    shafts: tuple[Shaft, ...] = ()
    springs: tuple[Spring, ...] = ()
    couplings: tuple[Coupling, ...] = ()
    gears: tuple[Gear, ...] = ()
    joints: tuple[Joint, ...] = ()
    torques: tuple[Torque, ...] = ()
    source: str | None = field(default=None, compare=False)

    # -- lookup -------------------------------------------------------------------------
    def edges(self) -> Iterator[Shaft | Spring | Coupling | Gear | Joint]:
        """Every edge element (shafts first, then the massless ones), in file order."""
        yield from self.shafts
        yield from self.springs
        yield from self.couplings
        yield from self.gears
        yield from self.joints

    def massless(self) -> Iterator[Spring | Coupling | Gear | Joint]:
        """Every massless connection, in file order."""
        yield from self.springs
        yield from self.couplings
        yield from self.gears
        yield from self.joints

    def elements(self) -> Iterator[Any]:
        """Every named element: bodies, edges, torques."""
        yield from self.bodies
        yield from self.edges()
        yield from self.torques

    def element(self, name: str) -> Any:
        """The element called `name` (body, edge or torque)."""
        for e in self.elements():
            if e.name == name:
                return e
        raise DrivelineError(
            f"no element named {name!r}; elements are: "
            + ", ".join(e.name for e in self.elements())
        )

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise DrivelineError(f"no body named {name!r}")

    def body_index(self, name: str) -> int:
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise DrivelineError(f"no body named {name!r}")

    # -- changes ------------------------------------------------------------------------
    def with_changes(self, changes: dict[str, Any]) -> "Driveline":
        """A new, re-validated driveline with fields changed.

        Args:
            changes: ``{"mesh1.backlash": 0.0, "simulation.duration": 2.0,
                "crank1.crank.radius": 0.05}``: element name, then field (a nested field
                of a body's crank with a second dot). Values are SI.

        Raises:
            DrivelineError: an unknown element or field, or a value the model refuses.
        """
        from .fileformat import apply_changes

        return apply_changes(self, changes)

    def to_toml(self) -> str:
        """The driveline as a driveline file (TOML) that :func:`solver.loads` accepts."""
        from .fileformat import dumps

        return dumps(self)
