"""Which model fields the explorer lets the user change, and how they are shown.

The unit, the hint and the allowed range of every field come from the model's
:class:`solver.model.Spec` (``spec_of``), so the GUI and the file format agree. This module
adds only what the model cannot know: which fields are worth a slider, a display unit
(``mm`` for a backlash of a few tenths of a millimetre, ``rpm`` for speeds) and the upper
end of a slider when the spec has none (a multiple of the nominal value).

Pure: no server. :mod:`explorer.panels` turns :class:`Control` objects into widgets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from solver.model import Spec, spec_of


@dataclass(frozen=True)
class Field:
    """An editable field of one element kind.

    Attributes:
        name: dataclass field.
        unit: display unit ("" keeps the model unit).
        factor: display value = SI value * factor.
        fallback_max: slider maximum [SI] when the nominal value is 0 and the spec has no max.
        widget: "slider" or "number" (a typed number input, validated by the model).
    """

    name: str
    unit: str = ""
    factor: float = 1.0
    fallback_max: float = 1.0
    widget: Literal["slider", "number"] = "slider"


RPM = 60.0 / (2.0 * math.pi)
"""rad/s -> rpm."""

FIELDS: dict[str, tuple[Field, ...]] = {
    "Body": (Field("inertia", fallback_max=1.0),),
    "Shaft": (
        Field("diameter", "mm", 1e3, 0.2),
        Field("length", "m", 1.0, 2.0),
    ),
    "Spring": (
        Field("stiffness", "kN m/rad", 1e-3, 1e6),
        Field("damping", "N m s/rad", 1.0, 100.0),
    ),
    "Coupling": (
        Field("stiffness", "kN m/rad", 1e-3, 1e6),
        Field("damping", "N m s/rad", 1.0, 100.0),
    ),
    "Gear": (
        Field("backlash", "mm", 1e3, 1e-3),
        Field("mesh_stiffness", "N/µm", 1e-6, 1e9),
        Field("stiffness_variation", "", 1.0, 0.99),
        Field("mesh_damping", "kN s/m", 1e-3, 1e4),
    ),
    "Joint": (
        Field("bend_angle", "deg", 180.0 / math.pi, 0.5),
        Field("stiffness", "kN m/rad", 1e-3, 1e6),
    ),
    "MotorTorque": (
        Field("torque", "N m", 1.0, 1e3),
        Field("base_speed", "rpm", RPM, 300.0),
    ),
    "EngineTorque": (Field("mean_torque", "N m", 1.0, 100.0),),
    "Simulation": (Field("duration", "s", 1.0, 10.0, widget="number"),),
}
"""Editable fields per model class name."""

KIND_LABEL = {
    "Body": "body", "Shaft": "shaft", "Spring": "spring", "Coupling": "coupling",
    "Gear": "gear", "Joint": "joint", "MotorTorque": "motor", "EngineTorque": "engine",
    "Simulation": "run",
}

FOLDER_ORDER = ("MotorTorque", "EngineTorque", "Gear", "Coupling", "Spring", "Joint", "Shaft",
                "Body")
"""Folders appear in this order of kinds (then in file order)."""

SLIDER_SPAN = 3.0
"""A slider reaches this multiple of the nominal value (when the spec has no max)."""
SLIDER_STEPS = 300
"""About this many steps across a slider."""


@dataclass(frozen=True)
class Control:
    """One widget to build: everything needed, in display units.

    Attributes:
        path: ``"element.field"`` key for ``Driveline.with_changes``.
        label: widget label, with the display unit.
        hint: tooltip (model hint, SI unit and allowed range).
        widget: "slider" or "number".
        value, min, max, step: in display units (min/max None for a number input: the
            model validates typed values and explains what is allowed).
        factor: display value = SI value * factor.
    """

    path: str
    label: str
    hint: str
    widget: str
    value: float
    min: float | None
    max: float | None
    step: float
    factor: float

    def to_si(self, shown: float) -> float:
        """The SI value of a displayed value."""
        return float(shown) / self.factor


@dataclass(frozen=True)
class Group:
    """The controls of one element (a folder)."""

    title: str
    controls: tuple[Control, ...]
    expanded: bool = False


def nice_step(span: float, steps: int = SLIDER_STEPS) -> float:
    """A 1-2-5 step giving about `steps` steps over `span`."""
    if not span > 0:
        return 1.0
    raw = span / steps
    exp = math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10**exp >= raw:
            return m * 10**exp
    return 10.0 ** (exp + 1)


def nice_ceil(x: float) -> float:
    """Smallest 1-2-5 number >= x (x > 0)."""
    exp = math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10**exp >= x * (1 - 1e-12):
            return m * 10**exp
    return 10.0 ** (exp + 1)


def _round_sig(x: float, digits: int = 6) -> float:
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - math.floor(math.log10(abs(x))))


def make_control(path: str, spec: Spec, f: Field, nominal: float) -> Control:
    """The widget description for one field of one element."""
    unit = f.unit or spec.unit
    label = f.name.replace("_", " ")
    label = f"{label} [{unit}]" if unit else label
    hint = f"{spec.hint}; allowed {spec.allowed()}"
    shown = _round_sig(nominal * f.factor)
    if f.widget == "number":
        step = nice_step(abs(shown) or 1.0, 100)
        return Control(path, label, hint, "number", shown, None, None, step, f.factor)
    lo = 0.0 if spec.min is None else spec.min * f.factor
    if nominal < 0:
        lo = _round_sig(SLIDER_SPAN * nominal * f.factor)
    if spec.max is not None and (nominal == 0 or spec.max <= SLIDER_SPAN * abs(nominal) * 10):
        hi = spec.max * f.factor
    elif nominal > 0:
        hi = nice_ceil(SLIDER_SPAN * nominal * f.factor)
    elif nominal < 0:
        hi = -lo
    else:
        hi = nice_ceil(f.fallback_max * f.factor)
    step = nice_step(hi - lo)
    if spec.min_exclusive and lo <= (spec.min or 0.0) * f.factor:
        lo = lo + step
    shown = min(max(shown, lo), hi)
    return Control(path, label, hint, "slider", shown, lo, hi, step, f.factor)


def _element_path(element: Any) -> str:
    name = getattr(element, "name", "")
    if not name and hasattr(element, "body"):  # unnamed torque: the loader's default name
        name = f"{element.body}_{type(element).TYPE}"
    return name


def groups(driveline: Any) -> list[Group]:
    """Folders of controls for every editable element of `driveline`, in file order.

    Gear folders start expanded (backlash is the first thing to try); the others collapsed.
    """
    out: list[Group] = []
    sim = driveline.simulation
    out.append(Group("run", tuple(
        make_control(f"simulation.{f.name}", spec_of(sim, f.name), f, getattr(sim, f.name))
        for f in FIELDS["Simulation"]
    ), expanded=True))
    elements = [e for e in driveline.elements() if type(e).__name__ in FIELDS]
    elements.sort(key=lambda e: FOLDER_ORDER.index(type(e).__name__))
    for element in elements:
        kind = type(element).__name__
        if kind == "Body" and element.fixed:
            continue
        name = _element_path(element)
        controls = tuple(
            make_control(f"{name}.{f.name}", spec_of(element, f.name), f,
                         float(getattr(element, f.name)))
            for f in FIELDS[kind]
        )
        out.append(Group(f"{KIND_LABEL[kind]} {name}", controls, expanded=kind == "Gear"))
    return out
