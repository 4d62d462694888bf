"""Driveline files: every class of bad input gets ONE line naming file, element, field, the
value received and what is allowed; round trips; with_changes; the docs list every field."""

from __future__ import annotations

import dataclasses
import glob
import math
import os
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import solver
from solver import DrivelineError, model
from solver.fileformat import SECTIONS, apply_changes, dumps, load, loads, validate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ASSETS = sorted(glob.glob(os.path.join(ROOT, "assets", "*.toml")))
SRC = "test.toml"

# A small valid driveline touching every element kind. Tests break it one line at a time.
BASE = """\
name = "every_kind"
description = "one of each"

[simulation]
duration = 0.5
time_step = 1e-5
output_step = 1e-4

[[bodies]]
name = "a"
inertia = 1.0
crank = { radius = 0.04, reciprocating_mass = 0.5, connecting_rod_ratio = 0.3, phase = 0.0 }

[[bodies]]
name = "b"
inertia = 0.5

[[bodies]]
name = "c"
inertia = 0.4

[[bodies]]
name = "d"
inertia = 0.3

[[bodies]]
name = "e"
inertia = 0.2

[[bodies]]
name = "f"
inertia = 0.1

[[shafts]]
name = "s1"
from = "a"
to = "b"
length = 0.5
diameter = 0.05
bore = 0.01

[[springs]]
name = "k1"
from = "b"
to = "c"
stiffness = 1e4
damping = 1.0

[[couplings]]
name = "cp"
from = "c"
to = "d"
stiffness = 2e4
characteristic = "progressive"
reference_twist = 0.03

[[gears]]
name = "g1"
from = "d"
to = "e"
base_radius_from = 0.05
base_radius_to = 0.1
mesh_stiffness = 1e8
teeth_from = 23
backlash = 0.0001

[[joints]]
name = "j1"
from = "e"
to = "f"
bend_angle = 0.1
stiffness = 5e4

[[torques]]
body = "a"
kind = "engine"
mean_torque = 20.0
orders = [0.5, 1.0, 1.5]
amplitudes = [2.0, 2.2, 2.0]

[[torques]]
name = "load"
body = "f"
kind = "table"
points = [[0.0, 0.0], [1.0, -5.0]]

[[torques]]
body = "f"
kind = "drag"
constant = 1.0
"""


def error_of(text: str, source: str | None = SRC) -> str:
    """The message of the DrivelineError that loading `text` raises (it must raise one)."""
    with pytest.raises(DrivelineError) as info:
        loads(text, source=source)
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert "Traceback" not in msg
    if source:
        assert msg.startswith(source + ": "), msg
    return msg


def edit(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, f"{old!r} is not unique in the base file"
    return text.replace(old, new)


def test_base_is_valid():
    d = loads(BASE, source=SRC)
    assert d.source == SRC
    assert [b.name for b in d.bodies] == ["a", "b", "c", "d", "e", "f"]
    assert d.shafts[0].from_ == "a" and d.shafts[0].to == "b"
    assert isinstance(d.torques[0], model.EngineTorque)
    assert d.torques[0].name == "a_engine"  # default name f"{body}_{kind}"
    assert d.torques[1].name == "load"
    assert d.torques[1].points == ((0.0, 0.0), (1.0, -5.0))
    assert isinstance(d.torques[1].points, tuple) and isinstance(d.torques[1].points[0], tuple)
    assert d.torques[2].name == "f_drag"
    assert d.bodies[0].crank == model.Crank(0.04, 0.5, 0.3, 0.0)
    assert d.simulation == model.Simulation(0.5, 1e-5, 1e-4)


# --------------------------------------------------------------------------------------
# one test per error class


def test_toml_syntax_error_names_the_line():
    text = edit("inertia = 0.5\n", "inertia = \n")
    line = text.splitlines().index("inertia = ") + 1
    msg = error_of(text)
    assert "TOML syntax error" in msg
    assert f"line {line}" in msg


def test_unknown_key_lists_allowed_and_suggests():
    msg = error_of(edit("inertia = 0.5\n", "inertai = 0.5\n"))
    assert "bodies 'b'" in msg
    assert "field 'inertai'" in msg
    assert "unknown key" in msg
    assert "allowed keys: name, inertia, damping" in msg
    assert "did you mean 'inertia'" in msg


def test_unknown_top_level_key_suggests_section():
    msg = error_of(BASE + "\n[[shaft]]\nname = 'x'\n")
    assert "unknown top-level key 'shaft'" in msg
    assert "did you mean 'shafts'" in msg


def test_unknown_key_in_crank():
    msg = error_of(edit("radius = 0.04,", "radiu = 0.04,"))
    assert "bodies 'a'" in msg and "field 'crank.radiu'" in msg and "'radius'" in msg


def test_wrong_type_string_for_number():
    msg = error_of(edit("inertia = 0.5\n", 'inertia = "heavy"\n'))
    assert msg == (
        "test.toml: bodies 'b': field 'inertia': got 'heavy' (a string), "
        "must be a number > 0 [kg m^2]"
    )


def test_bool_is_not_a_number():
    msg = error_of(edit("stiffness = 1e4\n", "stiffness = true\n"))
    assert "springs 'k1'" in msg and "field 'stiffness'" in msg
    assert "got true (a boolean)" in msg and "must be a number >= 0 [N m/rad]" in msg


def test_bool_field_refuses_number():
    msg = error_of(edit("inertia = 0.2\n", "inertia = 0.2\nfixed = 1\n"))
    assert "bodies 'e'" in msg and "field 'fixed'" in msg and "got 1" in msg
    assert "true or false" in msg


def test_int_accepted_for_float():
    d = loads(edit("inertia = 0.5\n", "inertia = 2\n"))
    assert d.bodies[1].inertia == 2.0 and isinstance(d.bodies[1].inertia, float)


def test_integer_field_refuses_fraction_and_range():
    msg = error_of(edit("teeth_from = 23", "teeth_from = 23.5"))
    assert "gears 'g1'" in msg and "field 'teeth_from'" in msg and "23.5" in msg
    assert "an integer >= 1" in msg
    msg = error_of(edit("teeth_from = 23", "teeth_from = 0"))
    assert "field 'teeth_from': got 0, must be >= 1" in msg


def test_missing_field():
    msg = error_of(edit("diameter = 0.05\n", ""))
    assert "shafts 's1'" in msg and "field 'diameter'" in msg
    assert "missing" in msg and "a number > 0 [m]" in msg


def test_missing_name_of_element_uses_index():
    msg = error_of(edit('name = "k1"\n', ""))
    assert "springs #1" in msg and "field 'name'" in msg and "missing" in msg


def test_missing_driveline_name():
    msg = error_of(edit('name = "every_kind"\n', ""))
    assert "field 'name'" in msg and "missing" in msg


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_nan_and_inf_refused(bad):
    msg = error_of(edit("length = 0.5\n", f"length = {bad}\n"))
    assert "shafts 's1'" in msg and "field 'length'" in msg
    assert f"got {float(bad)!r}" in msg and "finite" in msg


def test_nan_in_array_refused():
    msg = error_of(edit("orders = [0.5, 1.0, 1.5]", "orders = [0.5, nan, 1.5]"))
    assert "torques 'a_engine'" in msg and "field 'orders'" in msg and "nan" in msg
    assert "finite" in msg


def test_below_minimum_exact_message():
    msg = error_of(edit("backlash = 0.0001", "backlash = -0.0001"))
    assert msg == "test.toml: gears 'g1': field 'backlash': got -0.0001, must be >= 0 [m]"


def test_exclusive_minimum():
    msg = error_of(edit("length = 0.5\n", "length = 0.0\n"))
    assert msg == "test.toml: shafts 's1': field 'length': got 0.0, must be > 0 [m]"


def test_above_maximum():
    msg = error_of(edit("connecting_rod_ratio = 0.3", "connecting_rod_ratio = 0.95"))
    assert "bodies 'a'" in msg and "field 'crank.connecting_rod_ratio'" in msg
    assert "got 0.95" in msg and ">= 0 and <= 0.9" in msg


def test_duration_must_be_positive():
    msg = error_of(edit("duration = 0.5", "duration = -1"))
    assert msg == "test.toml: simulation: field 'duration': got -1.0, must be > 0 [s]"


def test_choice_refused_with_suggestion():
    msg = error_of(edit('characteristic = "progressive"', 'characteristic = "progresive"'))
    assert "couplings 'cp'" in msg and "field 'characteristic'" in msg
    assert "got 'progresive'" in msg
    assert "one of 'linear', 'progressive', 'friction'" in msg
    assert "did you mean 'progressive'" in msg


def test_torque_kind_unknown_and_missing():
    msg = error_of(edit('kind = "drag"', 'kind = "dragg"'))
    assert "torques" in msg and "field 'kind'" in msg and "got 'dragg'" in msg
    assert "'constant', 'table', 'drag', 'motor', 'engine'" in msg
    assert "did you mean 'drag'" in msg
    msg = error_of(edit('kind = "drag"\n', ""))
    assert "torques #3" in msg and "field 'kind'" in msg and "missing" in msg


def test_torque_field_of_another_kind_is_unknown():
    msg = error_of(edit("constant = 1.0", "torque = 1.0"))
    assert "torques 'f_drag'" in msg and "field 'torque'" in msg and "unknown key" in msg
    assert "kind, body, constant, quadratic" in msg


def test_duplicate_names_across_kinds():
    msg = error_of(edit('name = "k1"', 'name = "s1"'))
    assert "springs 's1'" in msg and "field 'name'" in msg
    assert "got 's1'" in msg and "already used by shafts 's1'" in msg
    msg = error_of(edit('name = "load"', 'name = "c"'))
    assert "torques 'c'" in msg and "already used by bodies 'c'" in msg


def test_duplicate_default_torque_names():
    text = BASE + '\n[[torques]]\nbody = "f"\nkind = "drag"\n'
    msg = error_of(text)
    assert "torques 'f_drag'" in msg and "already used by torques 'f_drag'" in msg


def test_from_names_unknown_body_lists_close_names():
    msg = error_of(edit('to = "c"', 'to = "cc"'))
    assert "springs 'k1'" in msg and "field 'to'" in msg
    assert "got 'cc'" in msg and "no body" in msg and "'c'" in msg


def test_unknown_body_without_close_match_lists_bodies():
    msg = error_of(edit('from = "a"', 'from = "zzzzzz"'))
    assert "shafts 's1'" in msg and "field 'from'" in msg
    assert "bodies are: 'a', 'b', 'c', 'd', 'e', 'f'" in msg


def test_same_body_twice():
    msg = error_of(edit('from = "e"', 'from = "f"'))
    assert "joints 'j1'" in msg and "field 'to'" in msg
    assert "got 'f'" in msg and "same body" in msg


def test_torque_on_unknown_body():
    msg = error_of(edit('name = "load"\nbody = "f"', 'name = "load"\nbody = "g"'))
    assert "torques 'load'" in msg and "field 'body'" in msg and "got 'g'" in msg
    assert "no body" in msg


def test_untouched_body():
    msg = error_of(BASE + '\n[[bodies]]\nname = "lonely"\ninertia = 1.0\n')
    assert "bodies 'lonely'" in msg and "not connected" in msg


def test_single_body_needs_no_edge():
    d = loads('name = "one"\n[[bodies]]\nname = "m"\ninertia = 1.0\n')
    assert len(d.bodies) == 1


def test_no_bodies():
    msg = error_of('name = "empty"\n')
    assert "no bodies" in msg


def test_bore_not_below_diameter():
    msg = error_of(edit("bore = 0.01", "bore = 0.05"))
    assert "shafts 's1'" in msg and "field 'bore'" in msg
    assert "got 0.05" in msg and "must be < diameter 0.05 [m]" in msg


def test_table_points_not_sorted():
    msg = error_of(edit("points = [[0.0, 0.0], [1.0, -5.0]]", "points = [[0.0, 0.0], [2.0, 1.0], [1.0, -5.0]]"))
    assert "torques 'load'" in msg and "field 'points'" in msg
    assert "increase" in msg and "t = 1.0 after t = 2.0" in msg


def test_table_points_malformed():
    msg = error_of(edit("points = [[0.0, 0.0], [1.0, -5.0]]", "points = [[0.0, 0.0], [1.0]]"))
    assert "torques 'load'" in msg and "field 'points'" in msg
    assert "point 2 is [1.0]" in msg and "[t, value] pairs" in msg
    msg = error_of(edit("points = [[0.0, 0.0], [1.0, -5.0]]", "points = 3.0"))
    assert "field 'points'" in msg and "got 3.0 (a float)" in msg


def test_table_points_empty():
    msg = error_of(edit("points = [[0.0, 0.0], [1.0, -5.0]]", "points = []"))
    assert "torques 'load'" in msg and "field 'points'" in msg and "at least one" in msg


def test_engine_orders_amplitudes_lengths():
    msg = error_of(edit("amplitudes = [2.0, 2.2, 2.0]", "amplitudes = [2.0, 2.2]"))
    assert "torques 'a_engine'" in msg and "field 'amplitudes'" in msg
    assert "2 amplitudes" in msg and "3 orders" in msg and "one amplitude per order" in msg


def test_output_step_below_time_step():
    msg = error_of(edit("output_step = 1e-4", "output_step = 1e-6"))
    assert "simulation: field 'output_step'" in msg
    assert "got 1e-06" in msg and ">= time_step 1e-05" in msg


def test_section_written_as_single_table():
    text = 'name = "x"\n[bodies]\nname = "a"\ninertia = 1.0\n'
    msg = error_of(text)
    assert "'bodies' must be an array of tables written [[bodies]]" in msg


def test_element_that_is_not_a_table():
    msg = error_of('name = "x"\nbodies = [1, 2]\n')
    assert "bodies #1" in msg and "must be a table" in msg


def test_name_with_a_dot_refused():
    msg = error_of(edit('name = "k1"', 'name = "k.1"'))
    assert "field 'name'" in msg and "got 'k.1'" in msg and "no '.'" in msg


def test_reserved_name():
    msg = error_of(edit('name = "load"', 'name = "simulation"'))
    assert "torques 'simulation'" in msg and "reserved" in msg


def test_no_source_no_prefix():
    msg = error_of(edit("backlash = 0.0001", "backlash = -1.0"), source=None)
    assert msg.startswith("gears 'g1': field 'backlash'")


def test_error_attributes():
    with pytest.raises(DrivelineError) as info:
        loads(edit("backlash = 0.0001", "backlash = -0.0001"), source=SRC)
    e = info.value
    assert (e.source, e.element, e.field) == (SRC, "gears 'g1'", "backlash")
    assert isinstance(e, ValueError)


def test_load_names_the_path(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text(edit("mesh_stiffness = 1e8", "mesh_stiffness = 0"))
    with pytest.raises(DrivelineError) as info:
        load(p)
    msg = str(info.value)
    assert msg.startswith(str(p) + ": gears 'g1': field 'mesh_stiffness': got 0.0, must be > 0 [N/m]")
    with pytest.raises(DrivelineError, match="cannot read the file"):
        load(tmp_path / "missing.toml")
    (tmp_path / "bin.toml").write_bytes(b"name = '\xff'\n")
    with pytest.raises(DrivelineError, match="UTF-8"):
        load(tmp_path / "bin.toml")


def test_validate_python_built_driveline():
    d = loads(BASE)
    validate(d)
    broken = dataclasses.replace(d, springs=(dataclasses.replace(d.springs[0], to="nope"),))
    with pytest.raises(DrivelineError, match=r"springs 'k1': field 'to': got 'nope'"):
        validate(broken)
    bad_value = dataclasses.replace(d, bodies=(dataclasses.replace(d.bodies[0], inertia=float("nan")),) + d.bodies[1:])
    with pytest.raises(DrivelineError, match=r"bodies 'a': field 'inertia': got nan"):
        validate(bad_value)


# --------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize("path", ASSETS, ids=os.path.basename)
def test_round_trip_assets(path):
    d = load(path)
    text = dumps(d)
    again = loads(text, source="again.toml")
    assert again == d
    assert dumps(again) == text
    assert d.to_toml() == text


def test_round_trip_base_and_defaults_left_out():
    d = loads(BASE)
    text = dumps(d)
    assert loads(text) == d
    assert "shear_modulus" not in text  # default steel
    assert 'from = "a"' in text and "from_" not in text
    assert 'kind = "engine"' in text


def test_assets_exist():
    names = {os.path.basename(p) for p in ASSETS}
    assert {"two_disk_shaft.toml", "two_disk_clamped.toml", "chain5.toml", "chain10.toml",
            "locomotive.toml", "car.toml"} <= names


def test_assets_leave_time_step_automatic():
    for path in ASSETS:
        assert load(path).simulation.time_step is None, path


def test_strings_with_quotes_round_trip():
    d = loads(BASE).with_changes({"description": 'a "quoted"\nline\twith \\ and \x7f and é'})
    assert loads(dumps(d)) == d


# --------------------------------------------------------------------------------------
# with_changes


def test_with_changes_values_and_strings():
    d = loads(BASE, source=SRC)
    d2 = d.with_changes({
        "g1.backlash": 0.0,
        "simulation.duration": "2.5",
        "a.crank.radius": "0.05",
        "s1.length": "7e-1",
        "e.fixed": "true",
        "load.points": "[[0, 1], [2, 3]]",
        "a_engine.orders": [1.0, 2.0, 3.0],
        "g1.teeth_from": "31",
        "cp.characteristic": "friction",
        "simulation.time_step": "auto",
    })
    assert d2.gears[0].backlash == 0.0
    assert d2.simulation.duration == 2.5
    assert d2.simulation.time_step is None
    assert d2.bodies[0].crank.radius == 0.05
    assert d2.shafts[0].length == 0.7
    assert d2.bodies[4].fixed is True
    assert d2.torques[1].points == ((0.0, 1.0), (2.0, 3.0))
    assert d2.torques[0].orders == (1.0, 2.0, 3.0)
    assert d2.gears[0].teeth_from == 31
    assert d2.couplings[0].characteristic == "friction"
    assert d2.source == SRC
    assert d.gears[0].backlash == 0.0001  # the original is untouched
    assert loads(dumps(d2)) == d2


def test_with_changes_from_and_crank_on_plain_body():
    d = loads(BASE)
    d2 = d.with_changes({"k1.from": "a"})
    assert d2.springs[0].from_ == "a"
    with pytest.raises(DrivelineError, match=r"bodies 'b': field 'crank.reciprocating_mass': missing"):
        d.with_changes({"b.crank.radius": 0.04})


def test_with_changes_revalidates():
    d = loads(BASE, source=SRC)
    with pytest.raises(DrivelineError) as info:
        d.with_changes({"g1.backlash": -1e-4})
    assert str(info.value) == "test.toml: gears 'g1': field 'backlash': got -0.0001, must be >= 0 [m]"
    with pytest.raises(DrivelineError, match=r"bodies 'b': field 'inertia': got 'abc' \(a string\)"):
        d.with_changes({"b.inertia": "abc"})
    with pytest.raises(DrivelineError, match=r"field 'bore': got 0.06, must be < diameter 0.05"):
        d.with_changes({"s1.bore": 0.06})
    with pytest.raises(DrivelineError, match=r"springs 'k1': field 'to': got 'zz'"):
        d.with_changes({"k1.to": "zz"})


def test_with_changes_unknown_element_and_field():
    d = loads(BASE, source=SRC)
    with pytest.raises(DrivelineError, match=r"no element named 'g2'.*did you mean 'g1'"):
        d.with_changes({"g2.backlash": 0.0})
    with pytest.raises(DrivelineError, match=r"gears 'g1': field 'backlsh': unknown field.*did you mean 'backlash'"):
        d.with_changes({"g1.backlsh": 0.0})
    with pytest.raises(DrivelineError, match=r"test.toml: simulation: field 'duraton'"):
        d.with_changes({"simulation.duraton": 1.0})
    with pytest.raises(DrivelineError, match="element.field"):
        d.with_changes({"backlash": 0.0})


def test_with_changes_none_resets_default():
    d = loads(BASE)
    assert d.with_changes({"s1.bore": None}).shafts[0].bore == 0.0
    assert d.with_changes({"a.crank": None}).bodies[0].crank is None


def _numeric_fields(d):
    """(change key, Spec, kind) of every float field of every element of `d`."""
    out = []
    for section in ("bodies", "shafts", "springs", "couplings", "gears", "joints", "torques"):
        for e in getattr(d, section):
            for f in dataclasses.fields(e):
                if f.type in ("float", "float | None"):
                    out.append((f"{e.name}.{f.name}", f.metadata["spec"]))
    for f in dataclasses.fields(model.Simulation):
        out.append((f"simulation.{f.name}", f.metadata["spec"]))
    return out


ASSET_DRIVELINES = [load(p) for p in ASSETS] + [loads(BASE)]


@st.composite
def numeric_edit(draw):
    d = draw(st.sampled_from(ASSET_DRIVELINES))
    key, spec = draw(st.sampled_from(_numeric_fields(d)))
    lo = spec.min if spec.min is not None else -1e6
    hi = spec.max if spec.max is not None else 1e6
    value = draw(st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False,
                           exclude_min=spec.min_exclusive))
    return d, key, value


# fields whose valid range also depends on another field
_COUPLED = ("bore", "diameter", "time_step", "output_step")  # bore < diameter couples the two


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(numeric_edit())
def test_valid_numeric_edits_round_trip(edit_):
    d, key, value = edit_
    try:
        d2 = d.with_changes({key: value})
    except DrivelineError:
        assert key.rsplit(".", 1)[1] in _COUPLED, key
        return
    assert loads(dumps(d2)) == d2
    # the same value given as text (the CLI's --set) gives the same driveline
    assert d.with_changes({key: repr(value)}) == d2


@settings(max_examples=200, deadline=None)
@given(
    key=st.sampled_from(["g1.backlash", "g1.teeth_from", "a.crank", "load.points", "a_engine.orders",
                         "cp.characteristic", "e.fixed", "s1.from", "simulation.duration", "k1.name"]),
    value=st.recursive(
        st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats() | st.text(max_size=8),
        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
        max_leaves=6,
    ),
)
def test_any_value_gives_driveline_or_one_line_error(key, value):
    d = loads(BASE, source=SRC)
    try:
        d.with_changes({key: value})
    except DrivelineError as e:
        assert "\n" not in str(e)


# --------------------------------------------------------------------------------------
# documentation


def test_docs_mention_every_field():
    with open(os.path.join(ROOT, "docs", "file-format.md"), encoding="utf-8") as fh:
        doc = fh.read()
    classes = [model.Simulation, model.Body, model.Crank, *model.EDGE_TYPES.values(),
               *model.TORQUE_TYPES.values()]
    missing = []
    for cls in classes:
        for f in dataclasses.fields(cls):
            key = "from" if f.name == "from_" else f.name
            if f"`{key}`" not in doc:
                missing.append(f"{cls.__name__}.{key}")
    for section in SECTIONS:
        if f"[[{section}]]" not in doc:
            missing.append(section)
    for kind in model.TORQUE_TYPES:
        if f'kind = "{kind}"' not in doc:
            missing.append(f"torque kind {kind}")
    assert not missing, f"docs/file-format.md does not mention: {missing}"


def test_docs_tables_are_current():
    """The per-kind tables in docs/file-format.md are the ones the Specs generate."""
    from solver.fileformat import field_table

    with open(os.path.join(ROOT, "docs", "file-format.md"), encoding="utf-8") as fh:
        doc = fh.read()
    classes = [model.Simulation, model.Body, model.Crank, *model.EDGE_TYPES.values(),
               *model.TORQUE_TYPES.values()]
    stale = [cls.__name__ for cls in classes if field_table(cls) not in doc]
    assert not stale, (
        f"tables out of date for {stale}; regenerate with "
        "`python -m solver.fileformat` (prints docs/file-format.md)"
    )
