"""Driveline files (TOML) <-> :class:`solver.model.Driveline`, with validation.

Reading: :func:`load` / :func:`loads` parse the TOML (stdlib :mod:`tomllib`), check every
value against the field's :class:`~solver.model.Spec` (type, required, min/max, choices,
finite), then the graph (unique names, ``from``/``to`` name existing and distinct bodies,
every body connected, ...). The first problem found is raised as ONE
:class:`~solver.errors.DrivelineError` whose one-line message names the file, the element,
the field, the value received and what is allowed::

    locomotive.toml: gears 'mesh2': field 'backlash': got -0.0001, must be >= 0 [m]

Writing: :func:`dumps` writes TOML that :func:`loads` reads back into an equal driveline
(fields at their default value are left out; floats are written with ``repr`` so they
round-trip exactly).

Changing: :func:`apply_changes` (behind :meth:`Driveline.with_changes`) edits fields by
``"element.field"`` names and re-validates everything. Values may be strings (the CLI's
``--set NAME.FIELD=VALUE``); they are converted by the type of the field.

The checks are driven by the field declarations in :mod:`solver.model`, so a field added
there is read, written, validated and documented without touching this module.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import numbers
import os
import re
import tomllib
import typing
from typing import Any, Iterable

from . import model
from .errors import DrivelineError
from .model import (
    EDGE_TYPES,
    TORQUE_TYPES,
    Crank,
    Driveline,
    Simulation,
    Spec,
)

__all__ = ["load", "loads", "dumps", "apply_changes", "validate", "field_table", "SECTIONS"]

SECTIONS: tuple[str, ...] = ("bodies", "shafts", "springs", "couplings", "gears", "joints", "torques")
"""Array-of-tables sections of a driveline file, in the order they are written."""

_TOP_KEYS = ("name", "description", "simulation", *SECTIONS)
_RESERVED_NAMES = ("simulation",)

# --------------------------------------------------------------------------------------
# field descriptions derived from the model


@dataclasses.dataclass(frozen=True)
class _Field:
    key: str  # key in the file ("from")
    attr: str  # attribute in Python ("from_")
    kind: str  # float | int | bool | str | choice | floats | pairs | crank
    optional: bool  # None allowed (absent -> default None)
    spec: Spec
    default: Any  # dataclasses.MISSING when required


def _key_of(attr: str) -> str:
    return "from" if attr == "from_" else attr


def _kind_of(hint: Any) -> tuple[str, bool]:
    optional = False
    origin = typing.get_origin(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        if len(args) != 1:  # pragma: no cover - the model has no such field
            raise TypeError(f"unsupported field type {hint!r}")
        hint = args[0]
        origin = typing.get_origin(hint)
    if hint is float:
        return "float", optional
    if hint is bool:
        return "bool", optional
    if hint is int:
        return "int", optional
    if hint is str:
        return "str", optional
    if hint is Crank:
        return "crank", optional
    if origin is typing.Literal:
        return "choice", optional
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            if args[0] is float:
                return "floats", optional
            if typing.get_origin(args[0]) is tuple:
                return "pairs", optional
    raise TypeError(f"unsupported field type {hint!r}")  # pragma: no cover


@functools.cache
def _fields(cls: type) -> tuple[_Field, ...]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if "spec" not in f.metadata:
            continue
        kind, optional = _kind_of(hints[f.name])
        out.append(_Field(_key_of(f.name), f.name, kind, optional, f.metadata["spec"], f.default))
    return tuple(out)


def _fields_by_key(cls: type) -> dict[str, _Field]:
    return {f.key: f for f in _fields(cls)}


def _expected(f: _Field) -> str:
    """What a field accepts, in words."""
    s = f.spec
    if f.kind == "float":
        return f"a number {s.allowed()}" if (s.min is not None or s.max is not None) else (
            f"a finite number [{s.unit}]" if s.unit else "a finite number"
        )
    if f.kind == "int":
        return f"an integer {s.allowed()}" if (s.min is not None or s.max is not None) else "an integer"
    if f.kind == "bool":
        return "true or false"
    if f.kind == "str":
        return "a non-empty string (no '.' or ',')" if f.attr == "name" else "a string"
    if f.kind == "choice":
        return s.allowed()
    if f.kind == "floats":
        return "an array of finite numbers, e.g. [0.5, 1.0]"
    if f.kind == "pairs":
        return (
            f"an array of [t, value] pairs [{s.unit}] with t increasing, "
            "e.g. [[0.0, 0.0], [1.0, 1.0]]"
        )
    if f.kind == "crank":
        return "an inline table { " + ", ".join(
            f"{g.key} = ..." for g in _fields(Crank)
        ) + " }"
    raise AssertionError(f.kind)  # pragma: no cover


# --------------------------------------------------------------------------------------
# showing values in messages


def _show(v: Any, limit: int = 60) -> str:
    try:
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, str):
            text = repr(v)
        elif isinstance(v, float):
            text = repr(v)
        elif isinstance(v, (list, tuple, dict)):
            text = _toml_value(v, lenient=True)
        else:
            text = repr(v)
    except Exception:  # pragma: no cover - defensive
        text = object.__repr__(v)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, numbers.Integral):
        return "an integer"
    if isinstance(v, numbers.Real):
        return "a float"
    if isinstance(v, (list, tuple)):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    return f"a {type(v).__name__}"


def _suggest(word: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(candidates), n=3, cutoff=0.6)
    if not close:
        return ""
    return "; did you mean " + " or ".join(repr(c) for c in close) + "?"


def _err(detail: str, element: str | None = None, field: str | None = None) -> DrivelineError:
    return DrivelineError(detail, element=element, field=field)


# --------------------------------------------------------------------------------------
# value conversion


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(v)
    except (TypeError, ValueError, OverflowError):
        return False


def _check_range(value: float, f: _Field, label: str | None, field: str) -> None:
    s = f.spec
    bad = False
    if s.min is not None:
        bad = value <= s.min if s.min_exclusive else value < s.min
    if s.max is not None and value > s.max:
        bad = True
    if bad:
        raise _err(f"got {_show(value)}, must be {s.allowed()}", label, field)


def _convert(value: Any, f: _Field, label: str | None, field: str) -> Any:
    """Check one present (not None) value against its field; return it in model form."""
    expected = _expected(f)

    def wrong() -> DrivelineError:
        return _err(f"got {_show(value)} ({_type_name(value)}), must be {expected}", label, field)

    if f.kind == "float":
        if not _is_number(value):
            raise wrong()
        if not _finite(value):
            raise _err(f"got {_show(value)}, must be a finite number", label, field)
        value = float(value)
        _check_range(value, f, label, field)
        return value
    if f.kind == "int":
        if _is_number(value) and not isinstance(value, numbers.Integral):
            if _finite(value) and float(value).is_integer():
                value = int(value)
            else:
                raise wrong()
        if not (isinstance(value, numbers.Integral) and not isinstance(value, bool)):
            raise wrong()
        value = int(value)
        _check_range(value, f, label, field)
        return value
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise wrong()
        return value
    if f.kind == "str":
        if not isinstance(value, str):
            raise wrong()
        if f.attr == "name" and (
            not value or "." in value or "," in value or value != value.strip()
            or any(ord(c) < 32 for c in value)
        ):
            raise wrong()
        return value
    if f.kind == "choice":
        if not isinstance(value, str):
            raise wrong()
        if value not in f.spec.choices:
            raise _err(
                f"got {_show(value)}, must be {expected}" + _suggest(value, f.spec.choices),
                label, field,
            )
        return value
    if f.kind == "floats":
        if not isinstance(value, (list, tuple)) or not all(_is_number(x) for x in value):
            raise wrong()
        if not all(_finite(x) for x in value):
            raise _err(f"got {_show(value)}, every entry must be a finite number", label, field)
        return tuple(float(x) for x in value)
    if f.kind == "pairs":
        if not isinstance(value, (list, tuple)):
            raise wrong()
        pts = []
        for i, p in enumerate(value):
            if not (isinstance(p, (list, tuple)) and len(p) == 2 and all(_is_number(x) for x in p)):
                raise _err(
                    f"got {_show(value)}: point {i + 1} is {_show(p)}, must be {expected}",
                    label, field,
                )
            if not all(_finite(x) for x in p):
                raise _err(
                    f"got {_show(value)}: point {i + 1} is {_show(p)}, must be finite numbers",
                    label, field,
                )
            pts.append((float(p[0]), float(p[1])))
        for i in range(1, len(pts)):
            if not pts[i][0] > pts[i - 1][0]:
                raise _err(
                    f"got {_show(value)}: times must increase strictly, but point {i + 1} "
                    f"has t = {pts[i][0]!r} after t = {pts[i - 1][0]!r}",
                    label, field,
                )
        return tuple(pts)
    if f.kind == "crank":
        if isinstance(value, Crank):
            value = _obj_to_dict(value, full=True)
        if not isinstance(value, dict):
            raise wrong()
        return Crank(**_convert_table(value, Crank, label, prefix=field + "."))
    raise AssertionError(f.kind)  # pragma: no cover


def _convert_table(
    table: dict, cls: type, label: str | None, prefix: str = "", extra_keys: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Check a table (dict of file keys) for an element class; return constructor kwargs."""
    fields = _fields_by_key(cls)
    allowed = (*extra_keys, *fields)
    for key in table:
        if key not in allowed:
            raise _err(
                "unknown key; allowed keys: " + ", ".join(allowed) + _suggest(str(key), allowed),
                label, prefix + str(key),
            )
    kwargs: dict[str, Any] = {}
    for f in fields.values():
        value = table.get(f.key)
        if value is None:
            if f.default is dataclasses.MISSING:
                raise _err(f"missing; required: {_expected(f)} ({f.spec.hint})", label, prefix + f.key)
            continue
        kwargs[f.attr] = _convert(value, f, label, prefix + f.key)
    return kwargs


# --------------------------------------------------------------------------------------
# building a driveline from a dict (the parsed TOML)


def _label(section: str, table: Any, index: int) -> str:
    """How an element is named in messages: "gears 'mesh2'" or "gears #3"."""
    if isinstance(table, dict):
        name = table.get("name")
        if isinstance(name, str) and name:
            return f"{section} {name!r}"
        if section == "torques":
            body, kind = table.get("body"), table.get("kind")
            if isinstance(body, str) and body and isinstance(kind, str) and kind:
                return f"{section} {body + '_' + kind!r}"
    return f"{section} #{index + 1}"


def _build(data: dict[str, Any]) -> Driveline:
    for key in data:
        if key not in _TOP_KEYS:
            hint = _suggest(str(key), _TOP_KEYS)
            raise _err(
                f"unknown top-level key {str(key)!r}; allowed: " + ", ".join(_TOP_KEYS) + hint
            )
    name = data.get("name")
    if name is None:
        raise _err("missing; required: a string naming the driveline", field="name")
    if not isinstance(name, str) or not name.strip():
        raise _err(f"got {_show(name)} ({_type_name(name)}), must be a non-empty string", field="name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err(
            f"got {_show(description)} ({_type_name(description)}), must be a string",
            field="description",
        )

    sim = data.get("simulation", {})
    if not isinstance(sim, dict):
        raise _err(f"got {_show(sim)} ({_type_name(sim)}), must be a table [simulation]", field="simulation")
    simulation = Simulation(**_convert_table(sim, Simulation, "simulation"))
    if (
        simulation.time_step is not None
        and simulation.output_step is not None
        and simulation.output_step < simulation.time_step
    ):
        raise _err(
            f"got {simulation.output_step!r}, must be >= time_step {simulation.time_step!r} [s] "
            "(results are sampled at whole steps)",
            "simulation", "output_step",
        )

    elements: dict[str, list[Any]] = {s: [] for s in SECTIONS}
    for section in SECTIONS:
        items = data.get(section, [])
        if isinstance(items, dict):
            raise _err(
                f"'{section}' must be an array of tables written [[{section}]], got a single "
                f"table [{section}]"
            )
        if not isinstance(items, list):
            raise _err(
                f"'{section}' must be an array of tables [[{section}]], got {_show(items)} "
                f"({_type_name(items)})"
            )
        for i, table in enumerate(items):
            label = _label(section, table, i)
            if not isinstance(table, dict):
                raise _err(f"got {_show(table)} ({_type_name(table)}), must be a table [[{section}]]", label)
            if section == "torques":
                elements[section].append(_build_torque(table, label))
            else:
                cls = model.Body if section == "bodies" else EDGE_TYPES[section]
                obj = cls(**_convert_table(table, cls, label))
                _check_element(obj, label)
                elements[section].append(obj)

    d = Driveline(
        name=name,
        description=description,
        simulation=simulation,
        **{s: tuple(v) for s, v in elements.items()},
    )
    _check_graph(d)
    return d


def _build_torque(table: dict, label: str) -> Any:
    kinds = tuple(TORQUE_TYPES)
    kind = table.get("kind")
    if kind is None:
        raise _err(f"missing; required: one of {', '.join(repr(k) for k in kinds)}", label, "kind")
    if not isinstance(kind, str) or kind not in TORQUE_TYPES:
        hint = _suggest(kind, kinds) if isinstance(kind, str) else ""
        raise _err(
            f"got {_show(kind)}, must be one of {', '.join(repr(k) for k in kinds)}" + hint,
            label, "kind",
        )
    cls = TORQUE_TYPES[kind]
    kwargs = _convert_table(table, cls, label, extra_keys=("kind",))
    if not kwargs.get("name"):
        kwargs["name"] = f"{kwargs['body']}_{kind}"
    obj = cls(**kwargs)
    _check_element(obj, label)
    return obj


def _check_element(obj: Any, label: str) -> None:
    """Checks that involve more than one field of one element."""
    if isinstance(obj, model.Shaft) and obj.bore >= obj.diameter:
        raise _err(
            f"got {obj.bore!r}, must be < diameter {obj.diameter!r} [m] (bore is the inner "
            "diameter of a hollow shaft)",
            label, "bore",
        )
    if isinstance(obj, model.TableTorque) and not obj.points:
        raise _err("got [], must have at least one [t, torque] point", label, "points")
    if isinstance(obj, model.EngineTorque) and len(obj.orders) != len(obj.amplitudes):
        raise _err(
            f"got {len(obj.amplitudes)} amplitudes {_show(list(obj.amplitudes))} for "
            f"{len(obj.orders)} orders {_show(list(obj.orders))}, must be one amplitude per order",
            label, "amplitudes",
        )


def _check_graph(d: Driveline) -> None:
    labels: dict[str, str] = {}
    for section in SECTIONS:
        for obj in getattr(d, section):
            label = f"{section} {obj.name!r}"
            if obj.name in _RESERVED_NAMES:
                raise _err(
                    f"got {obj.name!r}, which is reserved (used for [simulation] settings); "
                    "choose another name",
                    label, "name",
                )
            if obj.name in labels:
                raise _err(
                    f"got {obj.name!r}, already used by {labels[obj.name]}; names must be unique "
                    "across all bodies, edges and torques",
                    label, "name",
                )
            labels[obj.name] = label

    if not d.bodies:
        raise _err("no bodies: a driveline needs at least one [[bodies]] table", field="bodies")
    bodies = [b.name for b in d.bodies]
    body_set = set(bodies)

    def unknown_body(name: str, label: str, field: str) -> DrivelineError:
        close = difflib.get_close_matches(name, bodies, n=3, cutoff=0.5)
        if close:
            tail = "closest bodies: " + ", ".join(repr(c) for c in close)
        else:
            shown = bodies[:12]
            tail = "bodies are: " + ", ".join(repr(b) for b in shown) + (
                ", ..." if len(bodies) > len(shown) else ""
            )
        return _err(f"got {name!r}, but there is no body of that name; {tail}", label, field)

    touched: set[str] = set()
    for section in EDGE_TYPES:
        for e in getattr(d, section):
            label = f"{section} {e.name!r}"
            for field, name in (("from", e.from_), ("to", e.to)):
                if name not in body_set:
                    raise unknown_body(name, label, field)
            if e.from_ == e.to:
                raise _err(
                    f"got {e.to!r}, the same body as 'from'; an edge must join two different bodies",
                    label, "to",
                )
            touched.update((e.from_, e.to))
    for t in d.torques:
        if t.body not in body_set:
            raise unknown_body(t.body, f"torques {t.name!r}", "body")
    if len(d.bodies) > 1:
        for b in d.bodies:
            if b.name not in touched:
                raise _err(
                    "is not connected: no shaft, spring, coupling, gear or joint has it as "
                    "'from' or 'to' (connect it or remove it)",
                    f"bodies {b.name!r}",
                )


def _guard(source: str | None, build: Any, *args: Any) -> Driveline:
    """Run `build`, turning every failure into one DrivelineError that names `source`."""
    try:
        return build(*args)
    except DrivelineError as e:
        raise (e.with_source(source) if source else e) from None
    except RecursionError:
        raise DrivelineError("the file is nested too deeply", source=source) from None
    except Exception as e:  # a bug here must still give the user one line, not a traceback
        raise DrivelineError(
            f"could not read the driveline ({type(e).__name__}: {' '.join(str(e).split())})",
            source=source,
        ) from None


# --------------------------------------------------------------------------------------
# public reading API


def loads(text: str, source: str | None = None) -> Driveline:
    """Parse and validate a driveline file's text.

    Args:
        text: TOML text.
        source: file name used in messages and kept as ``Driveline.source``.

    Raises:
        DrivelineError: the first problem found, on one line.
    """
    if not isinstance(text, str):
        raise DrivelineError(f"expected the file's text as a string, got {_type_name(text)}", source=source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise DrivelineError(f"TOML syntax error: {' '.join(str(e).split())}", source=source) from None
    d = _guard(source, _build, data)
    return dataclasses.replace(d, source=source)


def load(path: str | os.PathLike[str]) -> Driveline:
    """Read and validate a driveline file. The path as given names the file in messages."""
    source = os.fspath(path)
    try:
        with open(source, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise DrivelineError(f"cannot read the file: {e.strerror or e}", source=source) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise DrivelineError(f"not a UTF-8 text file (byte {e.start})", source=source) from None
    return loads(text, source=source)


def validate(d: Driveline) -> None:
    """Check a driveline built in Python as if it had been read from a file.

    Raises:
        DrivelineError: the first problem found (field values, then the graph).
    """
    _guard(getattr(d, "source", None), lambda: _build(_to_dict(d, full=True)))


# --------------------------------------------------------------------------------------
# driveline -> dict -> TOML


def _obj_to_dict(obj: Any, full: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in _fields(type(obj)):
        value = getattr(obj, f.attr)
        if value is None:
            continue
        if not full and f.default is not dataclasses.MISSING and f.attr != "name" and value == f.default:
            continue
        if isinstance(value, Crank):
            value = _obj_to_dict(value, full)
        elif isinstance(value, tuple):
            value = [list(v) if isinstance(v, tuple) else v for v in value]
        out[f.key] = value
    return out


def _to_dict(d: Driveline, full: bool) -> dict[str, Any]:
    data: dict[str, Any] = {"name": d.name}
    if full or d.description:
        data["description"] = d.description
    data["simulation"] = _obj_to_dict(d.simulation, full)
    if "duration" not in data["simulation"]:
        data["simulation"]["duration"] = d.simulation.duration
    for section in SECTIONS:
        items = []
        for obj in getattr(d, section):
            table = _obj_to_dict(obj, full)
            if section == "torques":
                table = {"kind": obj.TYPE, **table}
            items.append(table)
        if items or full:
            data[section] = items
    return data


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else _toml_str(k)


def _short_float(x: float) -> str:
    """The shortest text that reads back as exactly `x`, always with '.' or 'e' (a TOML float)."""
    text = repr(x)
    for digits in range(1, 18):
        candidate = f"{x:.{digits}g}"
        if float(candidate) == x:
            if len(candidate) < len(text):
                text = candidate
            break
    if not any(c in text for c in ".eEn"):
        text += ".0"
    return text


def _toml_value(v: Any, lenient: bool = False) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return _short_float(x)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, lenient) for x in v) + "]"
    if isinstance(v, dict):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{_toml_key(str(k))} = {_toml_value(x, lenient)}" for k, x in v.items()) + " }"
    if lenient:
        return repr(v)
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(d: Driveline) -> str:
    """The driveline as TOML text; ``loads(dumps(d)) == d``.

    Fields at their default value are left out (required fields and names always appear).
    """
    data = _to_dict(d, full=False)
    lines = [f"name = {_toml_value(data['name'])}"]
    if "description" in data:
        lines.append(f"description = {_toml_value(data['description'])}")
    lines += ["", "[simulation]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in data["simulation"].items()]
    for section in SECTIONS:
        for table in data.get(section, []):
            lines += ["", f"[[{section}]]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# changes


_NONE_WORDS = ("none", "auto", "null", "")
_TRUE_WORDS = ("true", "yes", "on", "1")
_FALSE_WORDS = ("false", "no", "off", "0")


def _from_text(text: str, f: _Field) -> Any:
    return value_from_text(text, f.kind, f.optional)


def value_from_text(text: str, kind: str, optional: bool) -> Any:
    """Convert typed text (CLI ``--set``, the explorer's editor) to a field's type: `kind` is
    "float", "int", "bool", "str", "choice" or another (TOML syntax: arrays, inline tables);
    ``none``/``auto`` gives None when the field is `optional`. Text that cannot be converted
    is returned unchanged, so that validation reports it with the field's allowed values."""
    s = text.strip()
    if kind in ("str", "choice"):
        return text
    if optional and s.lower() in _NONE_WORDS:
        return None
    if kind == "float":
        try:
            return float(s)
        except ValueError:
            return text
    if kind == "int":
        try:
            return int(s)
        except ValueError:
            try:
                return float(s)
            except ValueError:
                return text
    if kind == "bool":
        if s.lower() in _TRUE_WORDS:
            return True
        if s.lower() in _FALSE_WORDS:
            return False
        return text
    try:  # arrays and inline tables: TOML syntax
        return tomllib.loads(f"v = {s}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _plain(value: Any) -> Any:
    """Model objects and tuples -> the dict/list form of the file."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _obj_to_dict(value, full=True)
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _set(table: dict, cls: type, key: str, value: Any, label: str, shown: str, extra: tuple[str, ...] = ()) -> None:
    fields = _fields_by_key(cls)
    attr_to_key = {f.attr: f.key for f in fields.values()}
    key = attr_to_key.get(key, key)  # accept "from_" as well as "from"
    if key in extra:
        table[key] = value
        return
    if key not in fields:
        allowed = (*extra, *fields)
        raise _err(
            "unknown field; fields are: " + ", ".join(allowed) + _suggest(key, allowed), label, shown
        )
    f = fields[key]
    if isinstance(value, str):
        value = _from_text(value, f)
    value = _plain(value)
    if value is None:
        table.pop(key, None)
    else:
        table[key] = value


def _apply(d: Driveline, changes: dict[str, Any]) -> Driveline:
    data = _to_dict(d, full=True)
    if not isinstance(changes, dict):
        raise _err(f"changes must be a dict {{'element.field': value}}, got {_type_name(changes)}")
    for path, value in changes.items():
        if not isinstance(path, str):
            raise _err(f"got change key {_show(path)}, must be a string 'element.field'")
        parts = path.split(".")
        if len(parts) == 1:
            if path not in ("name", "description"):
                raise _err(
                    f"got {path!r}, must be 'element.field' (e.g. 'mesh1.backlash'), "
                    "'simulation.duration', 'name' or 'description'"
                )
            data[path] = value if value is not None else ("" if path == "description" else None)
            continue
        head, key, rest = parts[0], parts[1], parts[2:]
        if head == "simulation":
            if rest:
                raise _err(f"got {path!r}: [simulation] has no nested fields", "simulation", ".".join(parts[1:]))
            _set(data["simulation"], Simulation, key, value, "simulation", key)
            continue
        found = None
        for section in SECTIONS:
            for table in data[section]:
                if table.get("name") == head:
                    found = (section, table)
                    break
            if found:
                break
        if found is None:
            names = [t.get("name") for s in SECTIONS for t in data[s]]
            names = [n for n in names if isinstance(n, str)] + ["simulation"]
            close = difflib.get_close_matches(head, names, n=3, cutoff=0.5)
            if close:
                hint = "; did you mean " + " or ".join(repr(c) for c in close) + "?"
            else:
                hint = "; elements are: " + ", ".join(names[:20]) + (", ..." if len(names) > 20 else "")
            raise _err(f"no element named {head!r} (in change {path!r}){hint}")
        section, table = found
        label = f"{section} {head!r}"
        if section == "torques":
            kind = table.get("kind")
            cls = TORQUE_TYPES.get(kind) if isinstance(kind, str) else None
            if cls is None:  # pragma: no cover - tables come from a valid driveline
                raise _err(f"unknown torque kind {kind!r}", label, "kind")
            if key == "kind" and not rest:
                new = _plain(value)
                if not isinstance(new, str) or new not in TORQUE_TYPES:
                    raise _err(
                        f"got {_show(new)}, must be one of " + ", ".join(repr(k) for k in TORQUE_TYPES),
                        label, "kind",
                    )
                table["kind"] = new
                continue
        else:
            cls = model.Body if section == "bodies" else EDGE_TYPES[section]
        if rest:
            fields = _fields_by_key(cls)
            f = fields.get(key)
            if f is None or f.kind != "crank" or len(rest) != 1:
                raise _err(
                    f"got {path!r}: only a body's crank has nested fields (e.g. "
                    "'crank1.crank.radius')",
                    label, ".".join(parts[1:]),
                )
            sub = table.get(key)
            if not isinstance(sub, dict):
                sub = {}
            sub = dict(sub)
            _set(sub, Crank, rest[0], value, label, f"{key}.{rest[0]}")
            table[key] = sub
            continue
        _set(table, cls, key, value, label, key, extra=("kind",) if section == "torques" else ())
    return _build(data)


def apply_changes(d: Driveline, changes: dict[str, Any]) -> Driveline:
    """A new driveline with fields changed, re-validated as a whole.

    Args:
        d: the driveline.
        changes: ``{"mesh1.backlash": 0.0, "simulation.duration": 2.0,
            "crank1.crank.radius": 0.05, "name": "..."}``. Values are SI; strings are
            converted by the field's type (``"1e-4"``, ``"true"``, ``"[[0, 0], [1, 1]]"``,
            ``"auto"`` for an optional field). ``None`` resets a field to its default.

    Raises:
        DrivelineError: unknown element or field, or a value the model refuses.
    """
    new = _guard(d.source, _apply, d, changes)
    return dataclasses.replace(new, source=d.source)


# --------------------------------------------------------------------------------------
# reference tables (docs/file-format.md)


def field_table(cls: type) -> str:
    """A Markdown table of the keys of one element class: key, unit, default, allowed, meaning."""
    rows = ["| key | unit | default | allowed | meaning |", "|---|---|---|---|---|"]
    if cls in TORQUE_TYPES.values():
        rows.append(f"| `kind` |  | required | `\"{cls.TYPE}\"` | torque kind |")
    for f in _fields(cls):
        if f.default is dataclasses.MISSING:
            default = "required"
        elif f.default is None:
            default = "absent"
        elif f.attr == "name" and f.default == "":
            default = "`<body>_<kind>`"
        else:
            default = f"`{_toml_value(_plain(f.default))}`"
        if f.kind in ("float", "int") and (f.spec.min is not None or f.spec.max is not None):
            allowed = f.spec.allowed().split(" [")[0]
        elif f.kind == "choice":
            allowed = ", ".join(f"`\"{c}\"`" for c in f.spec.choices)
        elif f.kind == "crank":
            allowed = "inline table, see crank"
        elif f.attr == "name":
            allowed = "unique string without `.` or `,`"
        elif f.attr in ("from_", "to", "body"):
            allowed = "name of a body"
        else:
            allowed = {
                "float": "finite", "int": "integer", "bool": "`true`, `false`",
                "str": "string", "floats": "array of numbers", "pairs": "array of `[t, value]`, t increasing",
            }[f.kind]
        rows.append(
            f"| `{f.key}` | {f.spec.unit} | {default} | {allowed} | {f.spec.hint} |"
        )
    return "\n".join(rows)


REFERENCE_TABLES: dict[str, type] = {
    "Simulation": Simulation,
    "Body": model.Body,
    "Crank": Crank,
    **{cls.__name__: cls for cls in EDGE_TYPES.values()},
    **{cls.__name__: cls for cls in TORQUE_TYPES.values()},
}
"""Tables of docs/file-format.md, by the marker name ``<!-- fields:NAME -->``."""

_MARKER = re.compile(r"(<!-- fields:(\w+) -->\n)(.*?)(\n<!-- /fields -->)", re.S)


def update_reference(text: str) -> str:
    """`text` with every ``<!-- fields:NAME --> ... <!-- /fields -->`` block regenerated."""

    def table(m: re.Match[str]) -> str:
        cls = REFERENCE_TABLES[m.group(2)]
        return m.group(1) + field_table(cls) + m.group(4)

    return _MARKER.sub(table, text)


if __name__ == "__main__":  # python -m solver.fileformat docs/file-format.md
    import sys

    for doc in sys.argv[1:]:
        with open(doc, encoding="utf-8") as fh:
            old = fh.read()
        new = update_reference(old)
        if new != old:
            with open(doc, "w", encoding="utf-8") as fh:
                fh.write(new)
        print(f"{doc}: {'updated' if new != old else 'up to date'}")
