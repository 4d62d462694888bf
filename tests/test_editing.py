"""The driveline editor's pure operations (explorer/editing.py), without a browser."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import solver
from explorer import editing as E
from solver.errors import DrivelineError

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "assets"
PRESETS = sorted(ASSETS.glob("*.toml"))


def one_line(err: BaseException) -> str:
    text = str(err)
    assert isinstance(err, DrivelineError), repr(err)
    assert text and "\n" not in text and "Traceback" not in text, text
    return text


def check(draft: E.Draft) -> None:
    """A draft is either a valid driveline or a one-line error, never both nor neither."""
    if draft.valid:
        assert draft.error is None
        assert isinstance(draft.driveline, solver.Driveline)
        assert draft.last_valid is draft.driveline
        text = E.save_text(draft)
        assert solver.loads(text) == draft.driveline
        assert E.validate_data(draft.data) == draft.driveline
    else:
        assert draft.driveline is None
        one_line(draft.error)
        assert draft.result is draft.error
        with pytest.raises(DrivelineError):
            E.save_text(draft)


def chain() -> E.Draft:
    """motor -shaft1- body1 =gear1= body2 -shaft2- body3, constant torque on motor."""
    d = E.add_body(E.empty("chain"), "motor")
    d = E.append(d, "shaft")
    d = E.append(d, "gear")
    d = E.append(d, "shaft")
    d = E.add_torque(d, "motor")
    check(d)
    return d


# -- starting points ------------------------------------------------------------------------

def test_empty_driveline_is_a_clear_error_until_it_has_a_body():
    d = E.empty("new")
    check(d)
    assert not d.valid and "no bodies" in str(d.error)
    d = E.add_body(d)
    check(d)
    assert d.valid and d.driveline.bodies[0].name == "body1"


def test_empty_keeps_the_last_valid_driveline():
    base = solver.load(ASSETS / "two_disk_shaft.toml")
    d = E.empty(last_valid=base)
    assert not d.valid and d.last_valid is base


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.stem)
def test_round_trip_load_save_load(path):
    text = path.read_text()
    d1 = E.load_text(text, source=path.name)
    check(d1)
    saved = E.save_text(d1)
    d2 = E.load_text(saved)
    assert d2.driveline == d1.driveline == solver.loads(text)
    assert E.save_text(d2) == saved
    assert E.validate_data(E.data_of(d1.driveline)) == d1.driveline


def test_load_uses_the_cli_validation():
    with pytest.raises(DrivelineError) as exc:
        E.load_text("name = 'x'\n[[bodies]]\nname = 'a'\ninertia = -1\n", source="up.toml")
    assert one_line(exc.value).startswith("up.toml: bodies 'a': field 'inertia'")
    with pytest.raises(DrivelineError, match="TOML syntax error"):
        E.load_text("name = ")


def test_saved_chain_runs_with_the_cli(tmp_path):
    d = E.set_field(chain(), "simulation", "duration", "0.02")
    path = tmp_path / "chain.toml"
    path.write_text(E.save_text(d))
    out = subprocess.run([sys.executable, "-m", "solver", "run", str(path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "gear1" in out.stdout


# -- adding ------------------------------------------------------------------------------------

def test_append_builds_a_chain_from_nothing():
    d = chain()
    dl = d.driveline
    assert [b.name for b in dl.bodies] == ["motor", "body1", "body2", "body3"]
    assert [(s.from_, s.to) for s in dl.shafts] == [("motor", "body1"), ("body2", "body3")]
    assert [(g.from_, g.to) for g in dl.gears] == [("body1", "body2")]
    assert dl.torques[0].name == "motor_constant" and dl.torques[0].body == "motor"


def test_append_to_an_empty_driveline_makes_both_bodies():
    d = E.append(E.empty(), "spring")
    check(d)
    assert [b.name for b in d.driveline.bodies] == ["body1", "body2"]
    assert d.driveline.springs[0].from_ == "body1"


def test_append_at_the_start_and_at_a_chosen_body():
    d = E.append(chain(), "coupling", "start", name="clutch", body_name="engine")
    check(d)
    assert d.driveline.bodies[0].name == "engine"
    c = d.driveline.element("clutch")
    assert (c.from_, c.to) == ("engine", "motor")
    d = E.append(d, "joint", body="body1", name="cardan", body_name="side")
    check(d)
    j = d.driveline.element("cardan")
    assert (j.from_, j.to) == ("body1", "side")


def test_insert_between_two_bodies_splits_the_edge():
    d = E.insert_between(chain(), "coupling", "body2", "body1", name="c", body_name="hub")
    check(d)
    g, c = d.driveline.element("gear1"), d.driveline.element("c")
    assert (g.from_, g.to) == ("body1", "hub") and (c.from_, c.to) == ("hub", "body2")
    names = [b.name for b in d.driveline.bodies]
    assert names.index("hub") == names.index("body2") - 1
    with pytest.raises(DrivelineError, match="joins 'motor' and 'body3'"):
        E.insert_between(d, "shaft", "motor", "body3")
    with pytest.raises(DrivelineError, match="is a body"):
        E.insert(d, "shaft", "motor")


def test_connect_and_loose_body():
    d = E.add_body(chain(), "loose", inertia="0.5")
    check(d)
    assert not d.valid and "'loose'" in str(d.error) and "not connected" in str(d.error)
    assert d.last_valid == chain().driveline
    d = E.connect(d, "spring", "body3", "loose", stiffness="2e4")
    check(d)
    assert d.driveline.element("loose").inertia == 0.5
    assert d.driveline.element("spring1").stiffness == 2e4
    with pytest.raises(DrivelineError, match="no body named 'nobody'"):
        E.connect(d, "spring", "nobody", "loose")
    with pytest.raises(DrivelineError, match="two different bodies"):
        E.connect(d, "spring", "loose", "loose")
    with pytest.raises(DrivelineError, match="element kind must be one of"):
        E.connect(d, "sprung", "body3", "loose")


@pytest.mark.parametrize("kind", ["constant", "table", "drag", "motor", "engine"])
def test_every_torque_kind_and_every_edge_kind_is_valid_with_defaults(kind):
    d = E.add_torque(chain(), "body3", kind)
    check(d)
    assert d.valid and d.driveline.element(f"body3_{kind}").TYPE == kind
    for edge in E.EDGE_KINDS:
        e = E.append(d, edge)
        check(e)
        assert e.valid, e.error


def test_add_torque_twice_gets_a_new_name():
    d = E.add_torque(chain(), "motor")
    check(d)
    assert [t.name for t in d.driveline.torques] == ["motor_constant", "motor_constant1"]
    with pytest.raises(DrivelineError, match="torque kind"):
        E.add_torque(d, "motor", "turbo")


# -- removing ----------------------------------------------------------------------------------

def test_remove_a_middle_body_rejoins_the_chain():
    d = E.remove(chain(), "body1")
    check(d)
    assert d.valid
    assert [b.name for b in d.driveline.bodies] == ["motor", "body2", "body3"]
    s = d.driveline.element("shaft1")
    assert (s.from_, s.to) == ("motor", "body2")
    assert not d.driveline.gears
    assert "gear 'gear1'" in d.note and "shaft 'shaft1' now joins 'motor' to 'body2'" in d.note


def test_remove_an_end_body_removes_its_edge_and_torques():
    d = E.remove(chain(), "motor")
    check(d)
    assert d.valid and not d.driveline.torques
    assert [s.name for s in d.driveline.shafts] == ["shaft2"]
    assert "torque 'motor_constant'" in d.note


def test_remove_an_edge_says_what_became_disconnected():
    d = E.remove(chain(), "gear1")
    check(d)
    assert "now disconnected" in d.note and "'body2', 'body3'" in d.note
    d = E.remove(chain(), "shaft2")
    assert not d.valid and "'body3'" in str(d.error) and "not connected" in str(d.error)
    assert "now disconnected" in d.note
    assert E.error_location(d) == ("body3", None)


def test_remove_a_hub_body_removes_all_its_edges():
    d = E.append(chain(), "shaft", body="body1", body_name="side")
    d = E.remove(d, "body1")
    check(d)
    assert not d.valid  # motor and side are left alone
    assert "now disconnected" in d.note


def test_remove_torque_and_unknown():
    d = E.remove(chain(), "motor_constant")
    check(d)
    assert not d.driveline.torques
    with pytest.raises(DrivelineError, match="no element named 'gear9'; did you mean 'gear1'"):
        E.remove(d, "gear9")


# -- rename, duplicate ---------------------------------------------------------------------------

def test_rename_updates_every_reference():
    d = E.rename(chain(), "body1", "pinion")
    check(d)
    assert d.driveline.element("shaft1").to == "pinion"
    assert d.driveline.element("gear1").from_ == "pinion"
    d = E.set_field(d, "motor", "name", "rotor")  # the name field renames too
    check(d)
    assert d.driveline.element("motor_constant").body == "rotor"
    with pytest.raises(DrivelineError, match="already used"):
        E.rename(d, "rotor", "pinion")
    with pytest.raises(DrivelineError, match="without '.'"):
        E.rename(d, "rotor", "a.b")
    with pytest.raises(DrivelineError, match="reserved"):
        E.rename(d, "rotor", "simulation")


def test_duplicate_branch_copies_the_subtree_with_new_names():
    d = E.add_torque(chain(), "body3", "drag")
    d = E.duplicate_branch(d, "shaft2")
    check(d)
    dl = d.driveline
    s = dl.element("shaft2_2")
    assert (s.from_, s.to) == ("body2", "body3_2")
    assert dl.element("body3_drag_2").body == "body3_2"
    assert dl.element("shaft2_2").length == dl.element("shaft2").length
    d2 = E.duplicate_branch(d, "shaft2")  # again: the next free suffix
    check(d2)
    assert d2.driveline.element("shaft2_3").to == "body3_3"
    d3 = E.duplicate_branch(chain(), "gear1", suffix="_R")
    check(d3)
    assert {b.name for b in d3.driveline.bodies} >= {"body2_R", "body3_R"}
    assert d3.driveline.element("gear1_R").from_ == "body1"


def test_duplicate_branch_refuses_a_loop():
    d = E.connect(chain(), "spring", "body3", "motor")
    with pytest.raises(DrivelineError, match="loop"):
        E.duplicate_branch(d, "shaft1")
    with pytest.raises(DrivelineError, match="is a body"):
        E.duplicate_branch(d, "motor")


# -- fields ------------------------------------------------------------------------------------

def test_refused_value_is_kept_with_its_error_and_the_last_valid_stays():
    good = chain()
    d = E.set_field(good, "gear1", "backlash", "-0.001")
    check(d)
    assert not d.valid
    assert str(d.error) == "gears 'gear1': field 'backlash': got -0.001, must be >= 0 [m]"
    assert E.error_location(d) == ("gear1", "backlash")
    assert d.text("gear1", "backlash") == "-0.001"  # what was typed is still there
    assert d.last_valid == good.driveline
    d = E.set_field(d, "shaft1", "length", "2")  # other edits go on on top of it
    assert not d.valid and d.text("shaft1", "length") == "2"
    d = E.set_field(d, "gear1", "backlash", "1e-4")
    check(d)
    assert d.valid and d.driveline.element("gear1").backlash == 1e-4
    assert d.driveline.element("shaft1").length == 2.0


def test_text_that_is_no_number_is_kept_and_explained():
    d = E.set_field(chain(), "shaft1", "diameter", "fifty")
    assert not d.valid and d.text("shaft1", "diameter") == "fifty"
    assert "got 'fifty' (a string), must be a number > 0 [m]" in str(d.error)


def test_fields_of_every_kind():
    d = chain()
    d = E.set_field(d, "gear1", "teeth_from", "23")
    d = E.set_field(d, "motor", "fixed", "false")
    d = E.set_field(d, "simulation", "time_step", "1e-5")
    d = E.set_field(d, None, "description", "built in the editor")
    d = E.set_field(d, None, "name", "my chain")
    d = E.set_field(d, "motor_constant", "kind", "table")
    d = E.set_field(d, "motor_constant", "points", "[[0, 0], [0.5, 20]]")
    check(d)
    dl = d.driveline
    assert dl.name == "my chain" and dl.description == "built in the editor"
    assert dl.simulation.time_step == 1e-5 and dl.element("gear1").teeth_from == 23
    assert dl.element("motor_constant").points == ((0.0, 0.0), (0.5, 20.0))
    d = E.set_field(d, "simulation", "time_step", "auto")  # optional: back to automatic
    assert d.valid and d.driveline.simulation.time_step is None
    d = E.add_body(d, "c")
    d = E.connect(d, "coupling", "body3", "c")
    d = E.set_field(d, "coupling1", "characteristic", "progresive")
    assert "did you mean 'progressive'" in str(d.error)
    d = E.set_field(d, "coupling1", "characteristic", "progressive")
    assert d.valid
    with pytest.raises(DrivelineError, match="no field 'stifness'.*did you mean 'stiffness'"):
        E.set_field(d, "coupling1", "stifness", "1")


def test_crank_on_off_and_nested_fields():
    d = E.set_field(chain(), "motor", "crank", "on")
    check(d)
    assert d.driveline.element("motor").crank.radius == E.DEFAULTS["crank"]["radius"]
    d = E.set_field(d, "motor", "crank.radius", "0.07")
    assert d.driveline.element("motor").crank.radius == 0.07
    assert d.text("motor", "crank.radius") == "0.07"
    d = E.set_field(d, "motor", "crank.connecting_rod_ratio", "2")
    assert not d.valid and E.error_location(d) == ("motor", "crank.connecting_rod_ratio")
    d = E.set_field(d, "motor", "crank", "off")
    assert d.valid and d.driveline.element("motor").crank is None


def test_field_infos_come_from_the_specs():
    infos = {f.key: f for f in chain().fields("gear1")}
    f = infos["mesh_stiffness"]
    assert f.label == "mesh stiffness [N/m]" and f.kind == "float" and f.required
    assert f.hint == "mean mesh stiffness; > 0 [N/m]"
    assert infos["from"].kind == "body" and infos["teeth_to"].optional
    assert [f.key for f in chain().fields("motor_constant")][:2] == ["kind", "body"]
    assert "empty = automatic" in {f.key: f for f in chain().fields("simulation")}["time_step"].hint


def test_rebase_keeps_what_is_being_typed():
    d = E.set_field(chain(), "gear1", "backlash", "-1")  # invalid draft
    moved = d.last_valid.with_changes({"shaft1.diameter": 0.06})  # a slider elsewhere
    r = E.rebase(d, moved)
    assert not r.valid and r.text("gear1", "backlash") == "-1"
    assert r.text("shaft1", "diameter") == "0.06" and r.last_valid == moved
    other = solver.load(ASSETS / "two_disk_shaft.toml")  # another preset replaces it
    r = E.rebase(d, other)
    assert r.valid and r.driveline == other


# -- undo / redo --------------------------------------------------------------------------------

def test_undo_redo_25_steps():
    h = E.History(E.empty("u"))
    h = h.push(E.add_body(h.present, "b0"))
    states = [h.present]
    for i in range(25):
        h = h.push(E.append(h.present, "shaft", name=f"s{i}", body_name=f"b{i + 1}"))
        states.append(h.present)
    assert len(h.present.driveline.shafts) == 25
    for i in range(25):
        h = h.undo()
        assert h.present is states[-2 - i]
    assert len(h.present.driveline.bodies) == 1
    for i in range(25):
        h = h.redo()
        assert h.present is states[i + 1]
    assert not h.can_redo
    with pytest.raises(DrivelineError, match="nothing to redo"):
        h.redo()
    h = h.undo().undo().push(E.remove(h.present, "s3"))
    assert not h.can_redo  # a new edit drops the redo list


def test_history_is_bounded():
    h = E.History(E.empty(), limit=30)
    for _ in range(40):
        h = h.push(E.add_body(h.present))
    assert len(h.past) == 30
    for _ in range(30):
        h = h.undo()
    with pytest.raises(DrivelineError, match="nothing to undo"):
        h.undo()


# -- random edit sequences -----------------------------------------------------------------------

TEXTS = st.one_of(
    st.sampled_from(["", "0", "1", "-1", "0.5", "1e-3", "2e9", "abc", "nan", "inf", "-inf", "1e400",
                     "true", "off", "auto", "[1, 2]", "[[0, 1], [1, 2]]", "[[1, 0], [0, 1]]",
                     "{ radius = 0.1 }", "body1", "motor", "progressive", "[", "3.7", "99"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-5, 100).map(str),
    st.text(max_size=6),
)
NAMES = st.one_of(st.sampled_from(["x", "y", "body1", "a.b", "", " s", "simulation", "shaft1"]),
                  st.text(max_size=5))
KINDS = st.sampled_from([*E.EDGE_KINDS, "blob"])


def _step(data, d: E.Draft) -> E.Draft:
    names = d.names() or ["none"]
    bodies = d.bodies() or ["none"]
    elem = st.sampled_from(names + ["ghost"])
    op = data.draw(st.sampled_from(["add_body", "append", "append_start", "insert", "connect",
                                    "torque", "remove", "rename", "duplicate", "set", "set_sim",
                                    "set_top", "empty"]))
    if op == "add_body":
        return E.add_body(d, data.draw(st.none() | NAMES))
    if op in ("append", "append_start"):
        return E.append(d, data.draw(KINDS), "end" if op == "append" else "start",
                        body=data.draw(st.none() | st.sampled_from(bodies)),
                        name=data.draw(st.none() | NAMES))
    if op == "insert":
        return E.insert(d, data.draw(KINDS), data.draw(elem))
    if op == "connect":
        return E.connect(d, data.draw(KINDS), data.draw(st.sampled_from(bodies)),
                         data.draw(st.sampled_from(bodies)))
    if op == "torque":
        return E.add_torque(d, data.draw(st.sampled_from(bodies)),
                            data.draw(st.sampled_from(["constant", "table", "drag", "motor",
                                                       "engine", "nope"])))
    if op == "remove":
        return E.remove(d, data.draw(elem))
    if op == "rename":
        return E.rename(d, data.draw(elem), data.draw(NAMES))
    if op == "duplicate":
        return E.duplicate_branch(d, data.draw(elem))
    if op == "empty":
        return E.empty(last_valid=d.last_valid)
    if op == "set_sim":
        key = data.draw(st.sampled_from(["duration", "time_step", "output_step", "bogus"]))
        return E.set_field(d, "simulation", key, data.draw(TEXTS))
    if op == "set_top":
        return E.set_field(d, None, data.draw(st.sampled_from(["name", "description", "x"])),
                           data.draw(TEXTS))
    element = data.draw(elem)
    try:
        keys = [f.key for f in d.fields(element)]
    except DrivelineError:
        keys = []
    key = data.draw(st.sampled_from(keys + ["crank.radius", "crank", "kind", "bogus"]))
    return E.set_field(d, element, key, data.draw(TEXTS))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_edit_sequences_leave_a_valid_model_or_a_clear_error(data):
    start = data.draw(st.sampled_from(["empty", "chain", "locomotive", "car", "two_disk_shaft"]))
    if start == "empty":
        d = E.empty()
    elif start == "chain":
        d = chain()
    else:
        d = E.from_driveline(solver.load(ASSETS / f"{start}.toml"))
    h = E.History(d)
    for _ in range(data.draw(st.integers(1, 10))):
        if h.can_undo and data.draw(st.integers(0, 9)) == 0:
            h = h.undo()
            check(h.present)
            continue
        try:
            new = _step(data, h.present)
        except DrivelineError as exc:  # refused operation: nothing changed
            one_line(exc)
            continue
        check(new)
        if not new.valid:  # the last valid driveline stays available
            assert new.last_valid is h.present.last_valid
        h = h.push(new)


# -- the panel on a real server, without a browser ------------------------------------------------

def _click(handle) -> None:
    event = type("Event", (), {"client": None, "client_id": None, "target": handle})()
    for cb in list(handle._impl.update_cb):
        cb(event)


def test_panel_drives_the_app_and_follows_sliders_and_presets():
    from explorer.cli import start

    app = start(ASSETS / "two_disk_shaft.toml", port=0, envmap=False, wait=120)
    try:
        ed = app.editor
        _click(ed.new_button)
        assert not ed.draft.valid and app.driveline.name == "two_disk_shaft"
        ed.kind.value = "body"
        _click(ed.add_button)
        ed.kind.value = "shaft"
        _click(ed.add_button)
        assert app.driveline == ed.draft.driveline and len(app.driveline.shafts) == 1
        ed.element.value = "shaft1 (shaft)"
        ed.field_handles["length"].value = "-1"  # refused: kept, shown under the field
        assert r"got -1.0, must be \> 0 \[m\]" in ed.field_errors["length"][0].content
        assert app.driveline.element("shaft1").length == 0.5
        app.set_parameter("shaft1.diameter", 0.06)  # a slider moves meanwhile
        ed.field_handles["length"].value = "0.8"
        ed.settle()
        assert app.driveline.element("shaft1").length == 0.8
        assert app.driveline.element("shaft1").diameter == 0.06  # the slider's change kept
        ed.field_handles["length"].value = "0.9"  # keys typed into one field...
        ed.field_handles["length"].value = "0.75"
        ed.settle()
        assert app.driveline.element("shaft1").length == 0.75
        _click(ed.undo_button)  # ... are one undo step
        assert ed.draft.text("shaft1", "length") == "0.8"
        assert app.driveline.element("shaft1").length == 0.8
        app.preset_select.value = "chain5"
        assert ed.draft.driveline == app.driveline and app.driveline.name == "chain5"
    finally:
        app.stop()
        app.server.stop()
