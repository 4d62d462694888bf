"""Editing a driveline: pure operations on a draft, with undo/redo (no viser here).

A :class:`Draft` is what the user is building: ``data``, a plain dict/list structure
mirroring the driveline file (the TOML, with file keys such as ``from``), plus the result
of validating it. Validation is exactly the CLI's: the draft is written as TOML text and
read back with :func:`solver.loads`, so a draft that validates is a file ``python -m solver
run`` accepts unchanged, and an invalid one gets the CLI's one-line message.

Every operation takes a draft and returns a new one (drafts are never changed in place):

* the edit was done and the driveline is valid: ``draft.driveline`` is the new
  :class:`~solver.model.Driveline`, ``draft.error`` is None;
* the edit was done but the model refuses the result (a value out of range, a body left
  unconnected, ...): ``draft.error`` is the :class:`~solver.errors.DrivelineError`,
  ``draft.driveline`` is None, and ``draft.last_valid`` is still the last valid driveline
  (the explorer keeps running it). Everything typed stays in ``draft.data``, so nothing is
  lost; fixing the value makes the draft valid again;
* the operation itself is impossible (no element of that name, a name already used, a
  branch that loops back): it raises one :class:`~solver.errors.DrivelineError` and the
  draft is unchanged.

Only the first problem of a draft is reported (the loader stops at the first one), with
the element and field it is about (:func:`error_location`), so the GUI can show it next
to that field.

Structure edits and what they do to the graph:

* :func:`append` adds a new body and the element joining it to an end body (the last body
  for ``end="end"``, the first for ``"start"``, or any ``body=``);
* :func:`insert` splits an existing edge a -> b into a -> new body -> b: the edge keeps
  its parameters and now ends at the new body, the new element joins the new body to b;
* :func:`connect` adds an edge between two existing bodies, :func:`add_body` a loose body
  (the draft is invalid until it is connected), :func:`add_torque` a torque on a body;
* :func:`remove` of a body between exactly two edges re-joins the chain: the body, its
  torques and the edge leaving it are removed and the edge entering it now ends at the
  far body (a -e1-> b -e2-> c becomes a -e1-> c). Removing an end body removes its edge
  too. Otherwise (an edge, or a body with three or more edges) the elements are removed
  and ``draft.note`` says which bodies were cut off; an unconnected body makes the draft
  invalid until it is connected or removed;
* :func:`rename` updates every ``from``/``to``/``body`` reference;
* :func:`duplicate_branch` copies an edge and everything beyond it (away from its
  ``from`` body) with new names, attached to the same body (two side shafts).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import re
import tomllib
import typing
from dataclasses import dataclass
from typing import Any, Iterable

import solver
from solver.errors import DrivelineError
from solver.fileformat import value_from_text
from solver.model import EDGE_TYPES, TORQUE_TYPES, Body, Crank, Driveline, Simulation, Spec

SECTIONS: tuple[str, ...] = ("bodies", "shafts", "springs", "couplings", "gears", "joints", "torques")
EDGE_SECTIONS: tuple[str, ...] = tuple(EDGE_TYPES)
HISTORY_LIMIT = 50
"""Undo steps kept."""

EDGE_KINDS: dict[str, str] = {
    "shaft": "shafts", "spring": "springs", "coupling": "couplings", "gear": "gears",
    "joint": "joints",
}
"""Palette word -> file section, for the edge kinds."""
SECTION_WORD = {v: k for k, v in EDGE_KINDS.items()} | {"bodies": "body", "torques": "torque"}

DEFAULTS: dict[str, dict[str, Any]] = {
    "bodies": {"inertia": 0.1},
    "shafts": {"length": 0.5, "diameter": 0.05},
    "springs": {"stiffness": 1.0e4},
    "couplings": {"stiffness": 1.0e4},
    "gears": {"base_radius_from": 0.05, "base_radius_to": 0.1, "mesh_stiffness": 1.0e8,
              "teeth_from": 20},
    "joints": {"bend_angle": 0.2, "stiffness": 1.0e4},
    "constant": {"torque": 10.0},
    "table": {"points": [[0.0, 0.0], [0.1, 10.0]]},
    "drag": {"quadratic": 0.01},
    "motor": {"torque": 100.0, "base_speed": 100.0},
    "engine": {"mean_torque": 10.0, "orders": [0.5, 1.0], "amplitudes": [0.5, 0.3]},
    "crank": {"radius": 0.05, "reciprocating_mass": 1.0, "connecting_rod_ratio": 0.3},
}
"""Values of the required fields of a new element (file keys), by section or torque kind."""


# --------------------------------------------------------------------------------------
# fields (from the model's Specs)


@dataclass(frozen=True)
class FieldInfo:
    """One field of an element class, as the editor shows it.

    Attributes:
        key: key in the file (``from``).
        attr: dataclass attribute (``from_``).
        kind: float | int | bool | str | choice | floats | pairs | crank | body (a
            reference to a body: ``from``, ``to``, ``body``).
        optional: None is allowed (absent = automatic / not used).
        required: the file must give it.
        spec: the model's :class:`~solver.model.Spec` (unit, hint, range, choices).
        default: the model default (None when required or absent).
    """

    key: str
    attr: str
    kind: str
    optional: bool
    required: bool
    spec: Spec
    default: Any

    @property
    def label(self) -> str:
        """Widget label with the SI unit, e.g. ``'mesh stiffness [N/m]'``."""
        text = self.key.replace("_", " ")
        return f"{text} [{self.spec.unit}]" if self.spec.unit and self.kind not in ("body", "crank") else text

    @property
    def hint(self) -> str:
        """One line: meaning and allowed values."""
        if self.kind in ("float", "int", "choice"):
            allowed = self.spec.allowed()
        elif self.kind == "body":
            allowed = "name of a body"
        elif self.kind == "pairs":
            allowed = f"[[t, value], ...] [{self.spec.unit}], t increasing"
        elif self.kind == "floats":
            allowed = "[a, b, ...]"
        elif self.kind == "bool":
            allowed = "on/off"
        else:
            allowed = ""
        extra = "; empty = automatic" if self.optional and self.kind in ("float", "int") else ""
        return f"{self.spec.hint}" + (f"; {allowed}" if allowed else "") + extra


def _kind_of(hint: Any) -> tuple[str, bool]:
    optional = False
    if typing.get_origin(hint) in (typing.Union, getattr(__import__("types"), "UnionType")):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        hint = args[0]
    origin = typing.get_origin(hint)
    simple = {float: "float", int: "int", bool: "bool", str: "str", Crank: "crank"}
    if hint in simple:
        return simple[hint], optional
    if origin is typing.Literal:
        return "choice", optional
    if origin is tuple:
        inner = typing.get_args(hint)[0]
        return ("pairs" if typing.get_origin(inner) is tuple else "floats"), optional
    raise TypeError(f"unsupported field type {hint!r}")  # pragma: no cover


def fields_of(cls: type) -> tuple[FieldInfo, ...]:
    """The editable fields of a model class, in declaration order."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("spec")
        if spec is None:
            continue
        kind, optional = _kind_of(hints[f.name])
        if f.name in ("from_", "to", "body"):
            kind = "body"
        required = f.default is dataclasses.MISSING
        out.append(FieldInfo("from" if f.name == "from_" else f.name, f.name, kind, optional,
                             required, spec, None if required else f.default))
    return tuple(out)


def class_of(section: str, table: dict | None = None) -> type:
    """The model class of a table of `section` (torques: by its ``kind``)."""
    if section == "bodies":
        return Body
    if section == "simulation":
        return Simulation
    if section == "torques":
        kind = (table or {}).get("kind")
        if kind not in TORQUE_TYPES:
            raise DrivelineError(f"unknown torque kind {kind!r}")
        return TORQUE_TYPES[kind]
    return EDGE_TYPES[section]


# --------------------------------------------------------------------------------------
# text <-> values

_NONE_WORDS = ("", "none", "auto", "null")
_TRUE_WORDS = ("true", "yes", "on", "1")


def parse_value(text: Any, info: FieldInfo) -> Any:
    """A typed value in the field's form; text that cannot be converted is kept as it is
    (validation then explains what the field allows). None = the field's default."""
    if not isinstance(text, str):
        if isinstance(text, tuple):
            return [list(v) if isinstance(v, tuple) else v for v in text]
        return text
    s = text.strip()
    if info.kind in ("str", "choice", "body"):
        return text
    if s.lower() in _NONE_WORDS and (info.optional or not info.required or s == ""):
        return None
    return value_from_text(text, info.kind, optional=False)


def _short_float(x: float) -> str:
    if not math.isfinite(x):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    for digits in range(1, 18):
        text = f"{x:.{digits}g}"
        if float(text) == x:
            break
    else:  # pragma: no cover
        text = repr(x)
    return text


def show_value(value: Any) -> str:
    """The text a widget shows for a draft value (what :func:`parse_value` reads back)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return _short_float(value)
    if isinstance(value, (int, str)):
        return str(value)
    return _toml_value(value)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        text = _short_float(v)
        return text if any(c in text for c in ".enai") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return json.dumps(str(v))


def _toml_key(k: Any) -> str:
    k = str(k)
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def to_toml(data: dict) -> str:
    """The draft data as TOML text (whatever the values; validation is :func:`solver.loads`)."""
    lines = [f"name = {_toml_value(data.get('name', ''))}"]
    if data.get("description"):
        lines.append(f"description = {_toml_value(data['description'])}")
    lines += ["", "[simulation]"]
    lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in data.get("simulation", {}).items()
              if v is not None]
    for section in SECTIONS:
        for table in data.get(section, []):
            lines += ["", f"[[{section}]]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items() if v is not None]
    return "\n".join(lines) + "\n"


def data_of(d: Driveline) -> dict:
    """The plain structure of a driveline (what its file holds)."""
    data = tomllib.loads(solver.dumps(d))
    data.setdefault("description", "")
    data.setdefault("simulation", {})
    for section in SECTIONS:
        data.setdefault(section, [])
    return data


def validate_data(data: dict) -> Driveline:
    """The driveline of `data`, validated like a file given to the CLI."""
    return solver.loads(to_toml(data))


# --------------------------------------------------------------------------------------
# the draft


@dataclass(frozen=True, eq=False)
class Draft:
    """A driveline being edited.

    Attributes:
        data: the file structure (treat as read-only; operations copy it).
        driveline: the validated driveline, or None when the draft is invalid.
        error: why the draft is invalid, or None.
        last_valid: the newest valid driveline of this editing session (None before any).
        note: what the last operation did to the graph (one line, may be empty).
    """

    data: dict
    driveline: Driveline | None
    error: DrivelineError | None
    last_valid: Driveline | None
    note: str = ""

    @property
    def valid(self) -> bool:
        return self.driveline is not None

    @property
    def result(self) -> Driveline | DrivelineError:
        """The valid driveline or the one-line error."""
        return self.driveline if self.driveline is not None else self.error  # type: ignore[return-value]

    # -- reading ------------------------------------------------------------------------
    def names(self, section: str | None = None) -> list[str]:
        """Element names (of one section), in file order."""
        sections = SECTIONS if section is None else (section,)
        return [t.get("name") for s in sections for t in self.data.get(s, [])
                if isinstance(t.get("name"), str)]

    def bodies(self) -> list[str]:
        return self.names("bodies")

    def edges(self) -> list[tuple[str, str, dict]]:
        """(section, name, table) of every edge."""
        return [(s, t.get("name"), t) for s in EDGE_SECTIONS for t in self.data.get(s, [])]

    def find(self, name: str) -> tuple[str, dict]:
        """(section, table) of the element called `name`."""
        for section in SECTIONS:
            for table in self.data.get(section, []):
                if table.get("name") == name:
                    return section, table
        raise DrivelineError(f"no element named {name!r}" + _suggest(name, self.names()))

    def fields(self, element: str | None) -> tuple[FieldInfo, ...]:
        """The fields of `element` (None: the driveline's name and description;
        ``"simulation"``: the run settings)."""
        if element is None:
            return _TOP_FIELDS
        if element == "simulation":
            return fields_of(Simulation)
        section, table = self.find(element)
        infos = fields_of(class_of(section, table))
        if section == "torques":
            infos = (_KIND_FIELD,) + infos
        return infos

    def value(self, element: str | None, key: str) -> Any:
        """The draft value of a field (as typed, or the default when absent)."""
        table = self._table(element)
        if "." in key:
            head, sub = key.split(".", 1)
            crank = table.get(head)
            value = crank.get(sub) if isinstance(crank, dict) else None
            info = next((f for f in fields_of(Crank) if f.key == sub), None)
            return value if value is not None else (info.default if info else None)
        if key in table:
            return table[key]
        info = next((f for f in self.fields(element) if f.key == key), None)
        if info is None:
            return None
        default = info.default
        return [list(v) if isinstance(v, tuple) else v for v in default] if isinstance(default, tuple) else default

    def text(self, element: str | None, key: str) -> str:
        """The value of a field as a widget shows it."""
        return show_value(self.value(element, key))

    def _table(self, element: str | None) -> dict:
        if element is None:
            return self.data
        if element == "simulation":
            return self.data.setdefault("simulation", {})
        return self.find(element)[1]


_TOP_FIELDS = (
    FieldInfo("name", "name", "str", False, True, Spec("", "name of the driveline"), None),
    FieldInfo("description", "description", "str", False, False, Spec("", "free text"), ""),
)
_KIND_FIELD = FieldInfo("kind", "kind", "choice", False, True,
                        Spec("", "torque kind", choices=tuple(TORQUE_TYPES)), None)


def _suggest(word: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(candidates), n=3, cutoff=0.5)
    return ("; did you mean " + " or ".join(repr(c) for c in close) + "?") if close else ""


def make(data: dict, last_valid: Driveline | None = None, note: str = "") -> Draft:
    """Validate `data` into a draft (``last_valid`` carried over when it is invalid)."""
    try:
        d = validate_data(data)
    except DrivelineError as exc:
        return Draft(data, None, exc, last_valid, note)
    except Exception as exc:  # pragma: no cover - loads turns everything into DrivelineError
        return Draft(data, None, DrivelineError(f"{type(exc).__name__}: {exc}"), last_valid, note)
    return Draft(data, d, None, d, note)


def _edit(draft: Draft) -> dict:
    """A private copy of the draft's data to change."""
    return copy.deepcopy(draft.data)


def _done(draft: Draft, data: dict, note: str = "") -> Draft:
    return make(data, draft.last_valid, note)


# --------------------------------------------------------------------------------------
# starting points, load and save


def empty(name: str = "untitled", last_valid: Driveline | None = None) -> Draft:
    """A driveline with nothing in it (invalid until it has a body)."""
    data: dict = {"name": name, "description": "", "simulation": {"duration": 1.0}}
    for section in SECTIONS:
        data[section] = []
    return make(data, last_valid, "new empty driveline: add a body or append an element")


def from_driveline(d: Driveline) -> Draft:
    """A draft holding a valid driveline (a preset, the explorer's current driveline)."""
    return Draft(data_of(d), d, None, d)


def load_text(text: str, source: str | None = None) -> Draft:
    """A draft from a driveline file's text, validated like the CLI (:func:`solver.loads`).

    Raises:
        DrivelineError: the file's first problem, on one line.
    """
    return from_driveline(solver.loads(text, source=source))


def save_text(draft: Draft) -> str:
    """The driveline as TOML (:func:`solver.dumps`), which ``python -m solver run`` accepts.

    Raises:
        DrivelineError: the draft is invalid (its error).
    """
    if draft.driveline is None:
        raise draft.error or DrivelineError("the driveline is invalid")
    return solver.dumps(draft.driveline)


# --------------------------------------------------------------------------------------
# names

_NAME_RE = re.compile(r"^[^.,\x00-\x1f]+$")


def check_name(draft: Draft, name: Any, *, exclude: str | None = None) -> str:
    """`name` if it can name a new element, else a DrivelineError saying why."""
    if not isinstance(name, str) or not name or name != name.strip() or not _NAME_RE.match(name):
        raise DrivelineError(f"got {name!r}, a name must be a non-empty string without '.' or ',' "
                             "or surrounding spaces")
    if name == "simulation":
        raise DrivelineError("'simulation' is reserved (used for [simulation] settings)")
    if name != exclude and name in draft.names():
        raise DrivelineError(f"got {name!r}, already used; names must be unique")
    return name


def unique_name(data: dict, stem: str, taken: Iterable[str] = ()) -> str:
    """`stem1`, `stem2`, ...: the first name not used in `data` (nor in `taken`)."""
    used = {t.get("name") for s in SECTIONS for t in data.get(s, [])} | set(taken)
    used.add("simulation")
    i = 1
    while f"{stem}{i}" in used:
        i += 1
    return f"{stem}{i}"


def _new_name(draft: Draft, data: dict, name: str | None, stem: str, taken: Iterable[str] = ()) -> str:
    if name is None:
        return unique_name(data, stem, taken)
    check_name(draft, name)
    if name in taken:
        raise DrivelineError(f"got {name!r} twice; names must be unique")
    return name


def _fill(section: str, fields: dict[str, Any], kind: str | None = None) -> dict[str, Any]:
    """Defaults for the required fields, then the given fields (typed text is parsed)."""
    table = copy.deepcopy(DEFAULTS[kind or section])
    cls = TORQUE_TYPES[kind] if kind else class_of(section)
    infos = {f.key: f for f in fields_of(cls)} | {f.attr: f for f in fields_of(cls)}
    for key, value in fields.items():
        info = infos.get(key)
        if info is None:
            raise DrivelineError(f"{SECTION_WORD.get(section, section)} has no field {key!r}; fields are: "
                                 + ", ".join(f.key for f in fields_of(cls)) + _suggest(key, infos))
        table[info.key] = parse_value(value, info)
    return {k: v for k, v in table.items() if v is not None}


def _section_of_kind(kind: str) -> str:
    if kind in EDGE_KINDS:
        return EDGE_KINDS[kind]
    if kind in EDGE_KINDS.values():
        return kind
    raise DrivelineError(f"got {kind!r}, an element kind must be one of " + ", ".join(EDGE_KINDS)
                         + _suggest(kind, EDGE_KINDS))


# --------------------------------------------------------------------------------------
# adding


def add_body(draft: Draft, name: str | None = None, **fields: Any) -> Draft:
    """A new body, not connected yet (the first body of an empty driveline)."""
    data = _edit(draft)
    name = _new_name(draft, data, name, "body")
    data["bodies"].append({"name": name, **_fill("bodies", fields)})
    note = f"added body {name!r}" + ("" if len(data["bodies"]) == 1 else ": connect it to the driveline")
    return _done(draft, data, note)


def connect(draft: Draft, kind: str, from_: str, to: str, name: str | None = None,
            **fields: Any) -> Draft:
    """A new edge of `kind` (shaft, spring, coupling, gear, joint) between two existing bodies."""
    section = _section_of_kind(kind)
    for b in (from_, to):
        if b not in draft.bodies():
            raise DrivelineError(f"no body named {b!r}" + _suggest(b, draft.bodies()))
    if from_ == to:
        raise DrivelineError(f"an edge must join two different bodies, got {from_!r} twice")
    data = _edit(draft)
    name = _new_name(draft, data, name, SECTION_WORD[section])
    data[section].append({"name": name, "from": from_, "to": to, **_fill(section, fields)})
    return _done(draft, data, f"added {SECTION_WORD[section]} {name!r} from {from_!r} to {to!r}")


def append(draft: Draft, kind: str, end: str = "end", *, body: str | None = None,
           name: str | None = None, body_name: str | None = None, **fields: Any) -> Draft:
    """A new body joined by a new element of `kind` to an end of the driveline.

    Args:
        end: ``"end"``: after the last body (edge last -> new body, the new body listed
            last); ``"start"``: before the first body (edge new body -> first, listed first).
        body: attach to this body instead of the last / first one.
        name, body_name: names of the new element and body (default: ``shaft1``, ``body3``).
        fields: values of the new element's fields.

    An empty driveline gets a first body too, so ``append(empty(), "shaft")`` is a shaft
    between two bodies.
    """
    if end not in ("end", "start"):
        raise DrivelineError(f"got end={end!r}, must be 'end' or 'start'")
    section = _section_of_kind(kind)
    data = _edit(draft)
    notes = []
    if not data["bodies"]:
        first = unique_name(data, "body", [body_name] if body_name else [])
        data["bodies"].append({"name": first, **copy.deepcopy(DEFAULTS["bodies"])})
        notes.append(f"added body {first!r}")
    bodies = [b["name"] for b in data["bodies"]]
    if body is None:
        body = bodies[-1] if end == "end" else bodies[0]
    elif body not in bodies:
        raise DrivelineError(f"no body named {body!r}" + _suggest(body, bodies))
    new_body = _new_name(draft, data, body_name, "body")
    edge_name = _new_name(draft, data, name, SECTION_WORD[section], [new_body])
    table = {"name": new_body, **copy.deepcopy(DEFAULTS["bodies"])}
    if end == "end":
        data["bodies"].append(table)
        edge = {"name": edge_name, "from": body, "to": new_body}
    else:
        data["bodies"].insert(0, table)
        edge = {"name": edge_name, "from": new_body, "to": body}
    data[section].append({**edge, **_fill(section, fields)})
    notes.append(f"added {SECTION_WORD[section]} {edge_name!r} from {edge['from']!r} to {edge['to']!r}")
    return _done(draft, data, "; ".join(notes))


def edge_between(draft: Draft, a: str, b: str) -> str:
    """The name of the (first) edge joining bodies `a` and `b`, either way round."""
    for _, name, t in draft.edges():
        if {t.get("from"), t.get("to")} == {a, b}:
            return name
    raise DrivelineError(f"no shaft, spring, coupling, gear or joint joins {a!r} and {b!r}")


def insert(draft: Draft, kind: str, edge: str, *, name: str | None = None,
           body_name: str | None = None, **fields: Any) -> Draft:
    """Split `edge` (a -> b) into a -> new body -> b with a new element of `kind`.

    The existing edge keeps its parameters and ends at the new body; the new element runs
    from the new body to b. The new body is listed just before b.
    """
    new_section = _section_of_kind(kind)
    section, _ = draft.find(edge)
    if section not in EDGE_SECTIONS:
        raise DrivelineError(f"{edge!r} is a {SECTION_WORD[section]}; insert needs an edge "
                             "(shaft, spring, coupling, gear or joint) to split")
    data = _edit(draft)
    table = next(t for t in data[section] if t.get("name") == edge)
    a, b = table.get("from"), table.get("to")
    new_body = _new_name(draft, data, body_name, "body")
    new_edge = _new_name(draft, data, name, SECTION_WORD[new_section], [new_body])
    bodies = [t.get("name") for t in data["bodies"]]
    at = bodies.index(b) if b in bodies else len(bodies)
    data["bodies"].insert(at, {"name": new_body, **copy.deepcopy(DEFAULTS["bodies"])})
    table["to"] = new_body
    data[new_section].append({"name": new_edge, "from": new_body, "to": b,
                              **_fill(new_section, fields)})
    return _done(draft, data, f"inserted body {new_body!r} and {SECTION_WORD[new_section]} "
                              f"{new_edge!r} between {a!r} and {b!r}")


def insert_between(draft: Draft, kind: str, a: str, b: str, **kwargs: Any) -> Draft:
    """:func:`insert` into the edge joining bodies `a` and `b`."""
    return insert(draft, kind, edge_between(draft, a, b), **kwargs)


def add_torque(draft: Draft, body: str, kind: str = "constant", name: str | None = None,
               **fields: Any) -> Draft:
    """A torque of `kind` (constant, table, drag, motor, engine) on `body`."""
    if kind not in TORQUE_TYPES:
        raise DrivelineError(f"got {kind!r}, a torque kind must be one of "
                             + ", ".join(TORQUE_TYPES) + _suggest(kind, TORQUE_TYPES))
    if body not in draft.bodies():
        raise DrivelineError(f"no body named {body!r}" + _suggest(body, draft.bodies()))
    data = _edit(draft)
    if name is None:
        name = f"{body}_{kind}"
        if name in draft.names() or name == "simulation":
            name = unique_name(data, f"{body}_{kind}")
    else:
        check_name(draft, name)
    data["torques"].append({"kind": kind, "body": body, "name": name,
                            **_fill("torques", fields, kind)})
    return _done(draft, data, f"added {kind} torque {name!r} on {body!r}")


# --------------------------------------------------------------------------------------
# removing


def components(data: dict) -> list[list[str]]:
    """Connected groups of bodies (file order inside a group, groups by first body)."""
    bodies = [t.get("name") for t in data.get("bodies", [])]
    adj: dict[str, set[str]] = {b: set() for b in bodies}
    for s in EDGE_SECTIONS:
        for t in data.get(s, []):
            a, b = t.get("from"), t.get("to")
            if a in adj and b in adj:
                adj[a].add(b)
                adj[b].add(a)
    seen: set[str] = set()
    groups = []
    for b in bodies:
        if b in seen:
            continue
        stack, group = [b], set()
        while stack:
            x = stack.pop()
            if x in group:
                continue
            group.add(x)
            stack.extend(adj[x] - group)
        seen |= group
        groups.append([y for y in bodies if y in group])
    return groups


def _cut_off_note(before: dict, after: dict) -> str:
    """Which bodies a removal cut off from the rest (empty if the graph stayed whole)."""
    old = len(components(before))
    groups = components(after)
    if len(groups) <= max(old, 1):
        return ""
    main = max(groups, key=len)
    cut = [", ".join(repr(b) for b in g) for g in groups if g is not main]
    return "; now disconnected from the rest: " + " | ".join(cut) + " (connect or remove them)"


def remove(draft: Draft, name: str) -> Draft:
    """Remove an element (see the module docstring for how the graph is re-joined)."""
    section, _ = draft.find(name)
    data = _edit(draft)
    word = SECTION_WORD[section]
    if section == "torques":
        data["torques"] = [t for t in data["torques"] if t.get("name") != name]
        return _done(draft, data, f"removed torque {name!r}")
    if section in EDGE_SECTIONS:
        data[section] = [t for t in data[section] if t.get("name") != name]
        return _done(draft, data, f"removed {word} {name!r}" + _cut_off_note(draft.data, data))
    # a body
    touching = [(s, t) for s in EDGE_SECTIONS for t in data[s] if name in (t.get("from"), t.get("to"))]
    torques = [t.get("name") for t in data["torques"] if t.get("body") == name]
    data["bodies"] = [t for t in data["bodies"] if t.get("name") != name]
    data["torques"] = [t for t in data["torques"] if t.get("body") != name]
    removed = [f"body {name!r}"] + [f"torque {t!r}" for t in torques]
    note = ""
    if len(touching) == 2:
        entering = [st for st in touching if st[1].get("to") == name]
        keep = entering[0] if len(entering) == 1 else touching[0]
        drop = touching[1] if keep is touching[0] else touching[0]
        far_drop = drop[1]["to"] if drop[1].get("from") == name else drop[1].get("from")
        far_keep = keep[1]["to"] if keep[1].get("from") == name else keep[1].get("from")
        data[drop[0]] = [t for t in data[drop[0]] if t is not drop[1]]
        removed.append(f"{SECTION_WORD[drop[0]]} {drop[1].get('name')!r}")
        if far_drop == far_keep:  # two parallel edges: nothing to re-join
            data[keep[0]] = [t for t in data[keep[0]] if t is not keep[1]]
            removed.append(f"{SECTION_WORD[keep[0]]} {keep[1].get('name')!r}")
        else:
            keep[1]["to" if keep[1].get("to") == name else "from"] = far_drop
            note = (f"; {SECTION_WORD[keep[0]]} {keep[1].get('name')!r} now joins "
                    f"{keep[1]['from']!r} to {keep[1]['to']!r}")
    else:
        for s, t in touching:
            data[s] = [x for x in data[s] if x is not t]
            removed.append(f"{SECTION_WORD[s]} {t.get('name')!r}")
    return _done(draft, data, "removed " + ", ".join(removed) + note
                 + _cut_off_note(draft.data, data))


# --------------------------------------------------------------------------------------
# renaming, duplicating


def _rename_refs(data: dict, mapping: dict[str, str]) -> None:
    for section in SECTIONS:
        for t in data.get(section, []):
            if t.get("name") in mapping:
                t["name"] = mapping[t["name"]]
            for key in ("from", "to", "body"):
                if key in t and t[key] in mapping:
                    t[key] = mapping[t[key]]


def rename(draft: Draft, old: str, new: str) -> Draft:
    """Rename an element; every ``from``/``to``/``body`` naming it follows."""
    draft.find(old)
    if new == old:
        return draft
    check_name(draft, new)
    data = _edit(draft)
    _rename_refs(data, {old: new})
    return _done(draft, data, f"renamed {old!r} to {new!r}")


def branch(draft: Draft, edge: str) -> tuple[list[str], list[tuple[str, str]], list[str]]:
    """What lies beyond `edge`, away from its ``from`` body: (bodies, [(section, edge
    name)] including `edge` itself, torque names).

    Raises:
        DrivelineError: `edge` is no edge, or the branch leads back to the ``from`` body.
    """
    section, table = draft.find(edge)
    if section not in EDGE_SECTIONS:
        raise DrivelineError(f"{edge!r} is a {SECTION_WORD[section]}; pick the shaft, spring, "
                             "coupling, gear or joint where the branch starts")
    root, start = table.get("from"), table.get("to")
    bodies, edges, stack = {start}, [(section, edge)], [start]
    while stack:
        b = stack.pop()
        for s, n, t in draft.edges():
            if n == edge or (s, n) in edges or b not in (t.get("from"), t.get("to")):
                continue
            other = t.get("to") if t.get("from") == b else t.get("from")
            if other == root:
                raise DrivelineError(f"the branch beyond {edge!r} leads back to {root!r} "
                                     f"(through {n!r}): it is a loop, not a branch")
            edges.append((s, n))
            if other not in bodies:
                bodies.add(other)
                stack.append(other)
    order = [b for b in draft.bodies() if b in bodies]
    torques = [t.get("name") for t in draft.data.get("torques", []) if t.get("body") in bodies]
    return order, edges, torques


def duplicate_branch(draft: Draft, edge: str, suffix: str | None = None) -> Draft:
    """Copy `edge` and everything beyond it (bodies, edges, torques), attached to the same
    ``from`` body: the copies are named ``<name><suffix>`` (default suffix ``_2``, ``_3``,
    ... the first that makes every new name unique)."""
    bodies, edges, torques = branch(draft, edge)
    names = bodies + [n for _, n in edges] + torques
    taken = set(draft.names()) | {"simulation"}
    if suffix is None:
        k = 2
        while any(f"{n}_{k}" in taken for n in names):
            k += 1
        suffix = f"_{k}"
    mapping = {n: f"{n}{suffix}" for n in names}
    for new in mapping.values():
        check_name(draft, new)
    data = _edit(draft)
    copies: dict[str, list[dict]] = {s: [] for s in SECTIONS}
    wanted = {("bodies", b) for b in bodies} | set(edges) | {("torques", t) for t in torques}
    for section in SECTIONS:
        for t in data[section]:
            if (section, t.get("name")) in wanted:
                copies[section].append(copy.deepcopy(t))
    tmp = {s: copies[s] for s in SECTIONS}
    _rename_refs(tmp, mapping)
    for section in SECTIONS:
        data[section].extend(tmp[section])
    root = draft.find(edge)[1].get("from")
    return _done(draft, data, f"duplicated the branch beyond {edge!r} ({len(bodies)} bodies, "
                              f"{len(edges)} edges, {len(torques)} torques) onto {root!r} "
                              f"with suffix {suffix!r}")


# --------------------------------------------------------------------------------------
# fields


def set_field(draft: Draft, element: str | None, key: str, value: Any) -> Draft:
    """Set one field to a value as typed (text is converted by the field's type).

    Args:
        element: an element name, ``"simulation"``, or None for the driveline's ``name``
            and ``description``.
        key: the field's file key (``from``, ``mesh_stiffness``; ``crank.radius`` for a
            field of a body's crank; ``crank`` = ``"off"``/None removes the crank,
            ``"on"`` adds one with default values; a torque's ``kind`` changes its kind).
        value: text or a value; None (or empty text for an optional field) = the default.

    A value the model refuses is kept in the draft (``draft.error`` says why). Setting an
    element's ``name`` renames it (:func:`rename`).
    """
    if element is not None and element != "simulation":
        section, table = draft.find(element)
        if key == "name":
            return rename(draft, element, value.strip() if isinstance(value, str) else value)
        if section == "torques" and key == "kind":
            return _set_torque_kind(draft, element, value)
    infos = {f.key: f for f in draft.fields(element)}
    head, _, sub = key.partition(".")
    info = infos.get(head) or next((f for f in draft.fields(element) if f.attr == head), None)
    if info is None:
        raise DrivelineError(f"{element or 'the driveline'} has no field {key!r}; fields are: "
                             + ", ".join(infos) + _suggest(key, infos))
    data = _edit(draft)
    table = data.setdefault("simulation", {}) if element == "simulation" else (
        data if element is None else Draft(data, None, None, None).find(element)[1])
    if info.kind == "crank":
        if sub:
            sub_info = {f.key: f for f in fields_of(Crank)}.get(sub)
            if sub_info is None:
                raise DrivelineError(f"a crank has no field {sub!r}; fields are: "
                                     + ", ".join(f.key for f in fields_of(Crank)))
            crank = table.get("crank")
            crank = dict(crank) if isinstance(crank, dict) else copy.deepcopy(DEFAULTS["crank"])
            parsed = parse_value(value, sub_info)
            if parsed is None:
                crank.pop(sub, None)
            else:
                crank[sub] = parsed
            table["crank"] = crank
        else:
            on = value if isinstance(value, (bool, dict)) or value is None else (
                str(value).strip().lower() in _TRUE_WORDS)
            if isinstance(on, dict):
                table["crank"] = copy.deepcopy(on)
            elif on:
                table.setdefault("crank", copy.deepcopy(DEFAULTS["crank"]))
            else:
                table.pop("crank", None)
        return _done(draft, data, f"set {element}.{key}")
    parsed = parse_value(value, info)
    if element is None:
        table[key] = "" if parsed is None and key == "description" else parsed
        if table[key] is None:
            table[key] = ""
    elif parsed is None:
        table.pop(info.key, None)
    else:
        table[info.key] = parsed
    return _done(draft, data, f"set {element + '.' if element else ''}{info.key}")


def _set_torque_kind(draft: Draft, element: str, kind: Any) -> Draft:
    kind = kind.strip() if isinstance(kind, str) else kind
    if kind not in TORQUE_TYPES:
        raise DrivelineError(f"got {kind!r}, a torque kind must be one of " + ", ".join(TORQUE_TYPES)
                             + (_suggest(kind, TORQUE_TYPES) if isinstance(kind, str) else ""))
    data = _edit(draft)
    table = next(t for t in data["torques"] if t.get("name") == element)
    keys = {f.key for f in fields_of(TORQUE_TYPES[kind])}
    new = {"kind": kind, **{k: v for k, v in table.items() if k in keys}}
    for k, v in DEFAULTS[kind].items():
        new.setdefault(k, copy.deepcopy(v))
    table.clear()
    table.update(new)
    return _done(draft, data, f"{element!r} is now a {kind} torque")


def rebase(draft: Draft, d: Driveline, since: Driveline | None = None) -> Draft:
    """The draft following a driveline changed elsewhere (a slider, a preset).

    Args:
        draft: the draft.
        d: the driveline as it is now elsewhere.
        since: what it was before that change (default: the draft's last valid driveline).

    When `d` has the same elements as `since`, only the fields that differ between the two
    are written into the draft, so values being typed (even invalid ones) survive;
    otherwise the draft becomes `d`.
    """
    old = since if since is not None else draft.last_valid
    if old is None:
        return from_driveline(d)
    same = [(type(a), a.name) for a in old.elements()] == [(type(b), b.name) for b in d.elements()]
    if not same:
        return from_driveline(d)
    old_data, new_data = data_of(old), data_of(d)
    data = _edit(draft)
    for key in ("name", "description"):
        if old_data.get(key) != new_data.get(key):
            data[key] = new_data.get(key)
    _merge(old_data["simulation"], new_data["simulation"], data.setdefault("simulation", {}))
    for section in SECTIONS:
        for o, n in zip(old_data[section], new_data[section]):
            target = next((t for t in data.get(section, []) if t.get("name") == o.get("name")), None)
            if target is not None:
                _merge(o, n, target)
    return make(data, d)


def _merge(old: dict, new: dict, target: dict) -> None:
    for k in set(old) | set(new):
        if old.get(k) != new.get(k):
            if k in new:
                target[k] = copy.deepcopy(new[k])
            else:
                target.pop(k, None)


# --------------------------------------------------------------------------------------
# where the error is


def error_location(draft: Draft) -> tuple[str | None, str | None] | None:
    """(element, field) of the draft's error as :class:`Draft` addresses them: element
    name, ``"simulation"`` or None (the driveline itself); field file key or None.
    None when the draft is valid."""
    err = draft.error
    if err is None:
        return None
    element: str | None = None
    label = err.element or ""
    m = re.fullmatch(r"(\w+) '(.*)'", label)
    if m:
        element = m.group(2)
    elif label == "simulation":
        element = "simulation"
    else:
        m = re.fullmatch(r"(\w+) #(\d+)", label)
        if m and m.group(1) in draft.data:
            items = draft.data[m.group(1)]
            i = int(m.group(2)) - 1
            if 0 <= i < len(items) and isinstance(items[i].get("name"), str):
                element = items[i]["name"]
    if element is not None and element != "simulation" and element not in draft.names():
        torque = next((t for t in draft.data.get("torques", [])
                       if f"{t.get('body')}_{t.get('kind')}" == element), None)
        element = torque.get("name") if torque else None
    field = err.field
    if element is None and field in ("bodies",):
        field = None
    return element, field


# --------------------------------------------------------------------------------------
# undo / redo


@dataclass(frozen=True)
class History:
    """Drafts for undo/redo (immutable: every method returns a new history).

    Attributes:
        past: older drafts, oldest first (at most `limit`).
        present: the current draft.
        future: drafts undone, next redo first.
    """

    present: Draft
    past: tuple[Draft, ...] = ()
    future: tuple[Draft, ...] = ()
    limit: int = HISTORY_LIMIT

    def push(self, draft: Draft) -> "History":
        """`draft` becomes the present; the redo list is dropped."""
        past = (self.past + (self.present,))[-self.limit:]
        return History(draft, past, (), self.limit)

    @property
    def can_undo(self) -> bool:
        return bool(self.past)

    @property
    def can_redo(self) -> bool:
        return bool(self.future)

    def undo(self) -> "History":
        if not self.past:
            raise DrivelineError("nothing to undo")
        return History(self.past[-1], self.past[:-1], (self.present,) + self.future, self.limit)

    def redo(self) -> "History":
        if not self.future:
            raise DrivelineError("nothing to redo")
        return History(self.future[0], self.past + (self.present,), self.future[1:], self.limit)
