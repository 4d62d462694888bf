"""The "Edit driveline" folder: build and change drivelines in the browser, save and load them.

All the editing is done by the pure functions of :mod:`explorer.editing` on a
:class:`~explorer.editing.Draft`; this module only turns widgets into those calls and
shows the outcome:

* a valid draft is handed to the app (``app.set_driveline``), so the run, the plots,
  the sliders and the 3D scene follow every valid edit;
* an invalid draft keeps everything typed; its one-line error is shown under the field
  it is about (and at the top of the folder) and as a notification, while the app keeps
  running the last valid driveline;
* an impossible operation (a name already used, ...) is a notification; nothing changes.

The draft follows changes made elsewhere (a parameter slider, the preset dropdown): before
every editor action, and when a preset is picked, it is rebased on the app's current
driveline (:func:`explorer.editing.rebase`, which keeps values being typed).

Typed text is applied at once (the error line updates with every key), but the
notification and the new run wait until typing pauses (:data:`SETTLE_SECONDS`), and
the changes of one field until that pause are one undo step.

The panel is shared by every browser tab, like the rest of the explorer.
"""

from __future__ import annotations

import re
import threading
import time
from typing import Any, Callable

import viser

from . import editing as E
from solver.errors import DrivelineError
from solver.model import TORQUE_TYPES

SETTLE_SECONDS = 0.4
"""Typing pause after which a typed value is run (or its error notified)."""

TOP, SIMULATION = "driveline: name and description", "simulation: run settings"

PALETTE: tuple[str, ...] = ("shaft", "gear", "spring", "coupling", "joint", "body",
                            *(f"torque: {k}" for k in TORQUE_TYPES))
"""What the "add" dropdown offers."""


def where_options(draft: E.Draft, kind: str) -> dict[str, tuple]:
    """Where an element of `kind` can go in `draft`: label -> action.

    Actions: ``("append", end, body)``, ``("insert", edge)``, ``("body",)``,
    ``("torque", body)``.
    """
    bodies = draft.bodies()
    if kind == "body":
        return {"loose body (connect it next)" if bodies else "first body": ("body",)}
    if kind.startswith("torque"):
        return {f"on {b}": ("torque", b) for b in bodies}
    if not bodies:
        return {"first two bodies": ("append", "end", None)}
    out: dict[str, tuple] = {
        f"append at the end, after {bodies[-1]}": ("append", "end", None),
        f"append at the start, before {bodies[0]}": ("append", "start", None),
    }
    for _, name, t in draft.edges():
        out[f"insert into {name} ({t.get('from')} → {t.get('to')})"] = ("insert", name)
    for b in bodies[:-1]:
        out[f"branch off {b}"] = ("append", "end", b)
    return out


def element_options(draft: E.Draft) -> dict[str, str | None]:
    """Label -> element for the element dropdown."""
    out: dict[str, str | None] = {TOP: None, SIMULATION: "simulation"}
    for section in E.SECTIONS:
        for t in draft.data.get(section, []):
            name = t.get("name")
            if isinstance(name, str):
                word = f"{t.get('kind')} torque" if section == "torques" else E.SECTION_WORD[section]
                out[f"{name} ({word})"] = name
    return out


def status_markdown(draft: E.Draft) -> str:
    """The first line of the folder: valid (what it holds) or the error."""
    if draft.valid:
        d = draft.driveline
        counts = [(len(d.bodies), "body", "bodies"), (len(d.shafts), "shaft", "shafts"),
                  (len(d.springs), "spring", "springs"), (len(d.couplings), "coupling", "couplings"),
                  (len(d.gears), "gear", "gears"), (len(d.joints), "joint", "joints"),
                  (len(d.torques), "torque", "torques")]
        parts = [f"{n} {one if n == 1 else many}" for n, one, many in counts if n]
        return f"**{_md(d.name)}** is valid and running: " + ", ".join(parts)
    kept = " The last valid driveline keeps running." if draft.last_valid is not None else ""
    return f"**Not valid yet:** {_md(str(draft.error))}.{kept}"


def _md(text: str) -> str:
    """Text shown literally in markdown."""
    return re.sub(r"([\\`*_{}\[\]<>#|~])", r"\\\1", text)


class EditorPanel:
    """The editor folder inside `folder` (built by the app), driving `app`.

    Args:
        app: the :class:`~explorer.app.Explorer` (uses ``server``, ``driveline``,
            ``notify``, ``set_driveline`` and ``preset_select``/``preset_name``).
        folder: the folder handle to build into.
    """

    def __init__(self, app: Any, folder: Any) -> None:
        self.app = app
        self._gui = app.server.gui
        self._folder = folder
        self._lock = threading.RLock()
        self._quiet = 0
        self._timer: threading.Timer | None = None
        self._pending_rename: tuple[str, Any] | None = None
        self._typing: tuple[str | None, str] | None = None
        """(element, key) of the field whose consecutive changes are one undo step."""
        self.history = E.History(E.from_driveline(app.driveline))
        self._sent: Any = app.driveline
        """The driveline the app runs as far as the editor knows (to notice changes made
        elsewhere)."""
        self.selected: str | None = None
        self.field_handles: dict[str, Any] = {}
        """Field widget by file key (``crank.radius`` for a crank field) of the selected element."""
        self.field_errors: dict[str, Any] = {}
        self._fields_folder: Any = None
        self._build()
        self._refresh(structure=True)
        app.preset_select.on_update(self._on_preset)

    @property
    def draft(self) -> E.Draft:
        return self.history.present

    # -- construction --------------------------------------------------------------------
    def _build(self) -> None:
        gui = self._gui
        with self._folder:
            self.status = gui.add_markdown("")
            self.note = gui.add_markdown("")
            self.new_button = gui.add_button("New empty driveline", icon=viser.Icon.FILE_PLUS,
                                             hint="start from nothing (the running driveline "
                                                  "stays until the new one is valid)")
            self.undo_button = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP,
                                              hint=f"undo the last edit (up to {E.HISTORY_LIMIT})")
            self.redo_button = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP)
            self.save_button = gui.add_button("Save driveline (TOML)", icon=viser.Icon.DOWNLOAD,
                                              hint="download a file `python -m solver run` accepts")
            self.load_button = gui.add_upload_button(
                "Load driveline (TOML)", icon=viser.Icon.UPLOAD, mime_type=".toml,text/plain,*/*",
                hint="read a driveline file (checked like the CLI)")
            with gui.add_folder("Add element", expand_by_default=True):
                self.kind = gui.add_dropdown("add", PALETTE, initial_value="shaft",
                                             hint="element kind")
                self.where = gui.add_dropdown("where", ("—",), hint="where the new element goes")
                self.new_name = gui.add_text("name", "", hint="name of the new element "
                                                               "(empty: automatic)")
                self.add_button = gui.add_button("Add", icon=viser.Icon.PLUS)
            with gui.add_folder("Element", expand_by_default=True) as element_folder:
                self.element = gui.add_dropdown("element", (TOP,), hint="element to edit")
                self.remove_button = gui.add_button(
                    "Remove element", icon=viser.Icon.TRASH, color="red",
                    hint="a body between two edges is cut out and the chain re-joined")
                self.duplicate_button = gui.add_button(
                    "Duplicate branch", icon=viser.Icon.COPY,
                    hint="copy this edge and everything beyond it (e.g. a second side shaft)")
                self.error_line = gui.add_markdown("")
            self._element_folder = element_folder
        self.new_button.on_click(lambda ev: self._act(self._new_empty))
        self.undo_button.on_click(lambda ev: self._act(lambda: self._move(-1)))
        self.redo_button.on_click(lambda ev: self._act(lambda: self._move(+1)))
        self.save_button.on_click(lambda ev: self._act(lambda: self._save(ev.client)))
        self.load_button.on_upload(lambda ev: self._act(lambda: self._load(ev.target.value)))
        self.kind.on_update(self._quietly(lambda ev: self._act(self._refresh_where, sync=False)))
        self.add_button.on_click(lambda ev: self._act(self._add))
        self.element.on_update(self._quietly(lambda ev: self._act(self._select, sync=False)))
        self.remove_button.on_click(lambda ev: self._act(self._remove))
        self.duplicate_button.on_click(lambda ev: self._act(self._duplicate))

    def _quietly(self, cb: Callable[[Any], None]) -> Callable[[Any], None]:
        """`cb` unless the value was set by the panel itself."""
        return lambda ev: None if self._quiet else cb(ev)

    # -- actions (viser callback threads) ----------------------------------------------------
    def _act(self, action: Callable[[], Any], *, sync: bool = True) -> None:
        with self._lock:
            if sync:
                self.sync()
            try:
                action()
            except DrivelineError as exc:
                self.note.content = f"**⚠ {_md(str(exc))}**"
                self.app.notify("Cannot do that", str(exc))

    def sync(self) -> bool:
        """Follow the app's driveline when it was changed elsewhere (a slider, a preset);
        True if it was."""
        with self._lock:
            current = self.app.driveline
            if current is None or current == self._sent:
                return False
            draft = E.rebase(self.draft, current, since=self._sent)
            self._sent = current
            self._typing = None  # a change from elsewhere is an undo step of its own
            self._push(draft, run=False)
            if self._timer is None and draft.valid and draft.driveline != current:
                self._run()
            return True

    def _on_preset(self, event: Any) -> None:
        """After a preset is picked: wait (briefly) for the app to load it, then follow it."""
        wanted = event.target.value
        deadline = time.monotonic() + 5.0
        while self.app.preset_name != wanted and time.monotonic() < deadline:
            time.sleep(0.02)
        self._act(lambda: None)

    def apply(self, draft: E.Draft, *, run: bool = True, merge: bool = False) -> E.Draft:
        """Make `draft` the present one (a new undo step unless `merge`), show it and, when
        valid and `run`, hand it to the app. Returns it."""
        with self._lock:
            self._push(draft, run=run, merge=merge)
            return draft

    def _push(self, draft: E.Draft, *, run: bool, merge: bool = False) -> None:
        old = self.draft
        if merge:
            self.history = E.History(draft, self.history.past, (), self.history.limit)
        else:
            self.history = self.history.push(draft)
        structure = _shape(old) != _shape(draft)
        self._refresh(structure=structure)
        if run:
            self._run()

    def _run(self) -> None:
        d = self.draft
        if d.valid:
            if d.driveline != self.app.driveline:
                self._hand_over(d.driveline)
        else:
            self._notify_error()

    def _hand_over(self, driveline: Any) -> None:
        self._sent = driveline
        self.app.set_driveline(driveline)

    def _notify_error(self) -> None:
        d = self.draft
        loc = E.error_location(d)
        title = "Invalid value" if loc and loc[1] else "Driveline not valid yet"
        self.app.notify(title, f"{d.error} (the last valid driveline keeps running)",
                        color="red" if loc and loc[1] else "yellow")

    def _new_empty(self) -> None:
        self._push(E.empty("untitled", last_valid=self.draft.last_valid), run=False)
        self._select_element(None)

    def _move(self, step: int) -> None:
        self._flush_timer(run=False)
        if step < 0:
            self.history = self.history.undo()
        else:
            self.history = self.history.redo()
        self._typing = None
        self._refresh(structure=True)
        d = self.draft
        self.note.content = ("undone" if step < 0 else "redone") + (f": {_md(d.note)}" if d.note else "")
        if d.valid and d.driveline != self.app.driveline:
            self._hand_over(d.driveline)

    def _add(self) -> None:
        kind = self.kind.value
        action = where_options(self.draft, kind).get(self.where.value)
        if action is None:
            raise DrivelineError(f"pick where the {kind} goes")
        name = self.new_name.value.strip() or None
        d = self.draft
        if action[0] == "body":
            new = E.add_body(d, name)
        elif action[0] == "torque":
            new = E.add_torque(d, action[1], kind.split(": ", 1)[1], name)
        elif action[0] == "insert":
            new = E.insert(d, kind, action[1], name=name)
        else:
            new = E.append(d, kind, action[1], body=action[2], name=name)
        self._typing = None
        self._push(new, run=True)
        added = _added(d, new)
        if added:
            self._select_element(added)
        self._quiet += 1
        try:
            self.new_name.value = ""
        finally:
            self._quiet -= 1

    def _remove(self) -> None:
        if self.selected is None or self.selected == "simulation":
            raise DrivelineError("pick an element to remove")
        self._typing = None
        self._push(E.remove(self.draft, self.selected), run=True)
        self._select_element(None)

    def _duplicate(self) -> None:
        if self.selected is None or self.selected == "simulation":
            raise DrivelineError("pick the edge where the branch starts")
        self._typing = None
        before = self.draft
        self._push(E.duplicate_branch(before, self.selected), run=True)

    def _select(self) -> None:
        self._select_element(element_options(self.draft).get(self.element.value))

    def _save(self, client: Any) -> None:
        d = self.draft
        driveline = d.driveline if d.valid else d.last_valid
        if driveline is None:
            raise DrivelineError(f"nothing valid to save yet: {d.error}")
        import solver

        text = solver.dumps(driveline)
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", driveline.name).strip("_") or "driveline"
        target = client if client is not None else self.app.server
        target.send_file_download(f"{stem}.toml", text.encode("utf-8"), save_immediately=True)
        if not d.valid:
            self.app.notify("Saved the last valid driveline",
                            f"the draft is not valid ({d.error})", color="yellow")
        self.note.content = f"saved {_md(stem)}.toml"

    def _load(self, upload: Any) -> None:
        name = getattr(upload, "name", "") or "upload.toml"
        try:
            text = bytes(upload.content).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DrivelineError(f"{name}: not a UTF-8 text file (byte {exc.start})") from None
        loaded = E.load_text(text, source=name)
        self._typing = None
        self._push(loaded, run=False)
        self.note.content = f"loaded {_md(name)}"
        self._hand_over(loaded.driveline)

    # -- fields ------------------------------------------------------------------------------
    def _on_field(self, element: str | None, key: str, value: Any) -> None:
        with self._lock:
            self.sync()
            if element is not None and element != "simulation" and element not in self.draft.names():
                return  # a widget of an element that is gone
            if key == "name" and element not in (None, "simulation"):
                # renaming rebuilds the element's widgets: wait until typing pauses
                self._pending_rename = (element, value)
                self._arm_timer()
                return
            try:
                new = E.set_field(self.draft, element, key, value)
            except DrivelineError as exc:
                self.note.content = f"**⚠ {_md(str(exc))}**"
                self.app.notify("Cannot do that", str(exc))
                return
            merge = self._typing == (element, key) and self.history.can_undo
            self._typing = (element, key)
            self._push(new, run=False, merge=merge)
            self._arm_timer()

    def _rename_now(self) -> None:
        pending, self._pending_rename = self._pending_rename, None
        if pending is None:
            return
        old, value = pending
        new_name = value.strip() if isinstance(value, str) else value
        if old not in self.draft.names() or new_name == old:
            return
        try:
            new = E.rename(self.draft, old, new_name)
        except DrivelineError as exc:
            self.note.content = f"**⚠ {_md(str(exc))}**"
            self.app.notify("Cannot rename", str(exc))
            return
        self._typing = None
        if self.selected == old:
            self.selected = new_name
        self._push(new, run=False)

    def _arm_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self._timer = threading.Timer(SETTLE_SECONDS, self._settled)
        self._timer.daemon = True
        self._timer.start()

    def _settled(self) -> None:
        with self._lock:
            self._timer = None
            self._typing = None  # the next key starts a new undo step
            self._rename_now()
            self._run()

    def _flush_timer(self, *, run: bool) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
            self._typing = None
            self._rename_now()
            if run:
                self._run()

    def settle(self) -> None:
        """Run a pending typed value now (tests)."""
        with self._lock:
            self._flush_timer(run=True)

    # -- showing ---------------------------------------------------------------------------
    def _refresh(self, *, structure: bool) -> None:
        d = self.draft
        self.status.content = status_markdown(d)
        if d.note:
            self.note.content = _md(d.note)
        self.undo_button.disabled = not self.history.can_undo
        self.redo_button.disabled = not self.history.can_redo
        if structure:
            self._refresh_where()
            options = element_options(d)
            if self.selected is not None and self.selected not in options.values():
                self.selected = None
            self._set_options(self.element, tuple(options), _label_of(options, self.selected))
            self._build_fields()
        else:
            self._show_errors()

    def _refresh_where(self) -> None:
        options = tuple(where_options(self.draft, self.kind.value)) or ("— add a body first —",)
        keep = self.where.value if self.where.value in options else options[0]
        self._set_options(self.where, options, keep)

    def _set_options(self, handle: Any, options: tuple[str, ...], value: str) -> None:
        self._quiet += 1
        try:
            if tuple(handle.options) != options:
                handle.options = options
            if handle.value != value:
                handle.value = value
        finally:
            self._quiet -= 1

    def _select_element(self, element: str | None) -> None:
        self.selected = element
        options = element_options(self.draft)
        self._set_options(self.element, tuple(options), _label_of(options, element))
        self._build_fields()

    def _build_fields(self) -> None:
        gui, d = self._gui, self.draft
        if self._fields_folder is not None:
            self._fields_folder.remove()
        self.field_handles, self.field_errors = {}, {}
        element = self.selected
        self.duplicate_button.disabled = element is None or element == "simulation" or (
            element in d.names() and d.find(element)[0] not in E.EDGE_SECTIONS)
        self.remove_button.disabled = element is None or element == "simulation"
        with self._element_folder:
            self._fields_folder = gui.add_folder(_title(d, element), expand_by_default=True)
            with self._fields_folder:
                for info in d.fields(element):
                    self._add_field(element, info)
                    if info.kind == "crank" and isinstance(d.value(element, "crank"), dict):
                        for sub in E.fields_of(E.Crank):
                            self._add_field(element, sub, prefix="crank.")
        self._show_errors()

    def _add_field(self, element: str | None, info: E.FieldInfo, prefix: str = "") -> None:
        gui, d = self._gui, self.draft
        key = prefix + info.key
        label = ("crank " if prefix else "") + info.label
        value = d.value(element, key)
        hint = info.hint
        if info.kind == "bool":
            h = gui.add_checkbox(label, bool(value) if isinstance(value, bool) else False, hint=hint)
        elif info.kind == "crank":
            h = gui.add_checkbox("crank (slider-crank)", isinstance(value, dict), hint=hint)
        elif info.kind == "choice":
            choices = tuple(info.spec.choices or ())
            shown = value if value in choices else (choices[0] if choices else "")
            h = gui.add_dropdown(label, choices, initial_value=shown, hint=hint)
        elif info.kind == "body":
            bodies = tuple(d.bodies()) or ("—",)
            shown = value if value in bodies else bodies[0]
            if value not in bodies and isinstance(value, str):
                bodies = (value, *bodies)
                shown = value
            h = gui.add_dropdown(label, bodies, initial_value=shown, hint=hint)
        else:
            h = gui.add_text(label, E.show_value(value), hint=hint)
        line = gui.add_markdown(f"<sub>{_md(hint)}</sub>" if info.kind not in ("crank",) else "")
        self.field_handles[key] = h
        self.field_errors[key] = (line, hint)

        def on_update(ev: Any, element=element, key=key, kind=info.kind) -> None:
            if self._quiet:
                return
            value = ev.target.value
            if kind == "crank":
                with self._lock:
                    self._typing = None
                    self._push(E.set_field(self.draft, element, "crank", bool(value)), run=True)
                return
            self._on_field(element, key, value)

        h.on_update(on_update)

    def _show_errors(self) -> None:
        d = self.draft
        loc = E.error_location(d)
        at_field = None
        if loc is not None and loc[0] == self.selected and loc[1] in self.field_errors:
            at_field = loc[1]
        for key, (line, hint) in self.field_errors.items():
            text = (f"**⚠ {_md(str(d.error.detail))}**" if key == at_field and d.error is not None
                    else (f"<sub>{_md(hint)}</sub>" if hint and key not in ("crank",) else ""))
            if line.content != text:
                line.content = text
        if d.error is None:
            self.error_line.content = ""
        elif at_field is None:
            self.error_line.content = f"**⚠ {_md(str(d.error))}**"
        else:
            self.error_line.content = ""


def _shape(d: E.Draft) -> tuple:
    """What the element list and the "where" options depend on."""
    return tuple((s, t.get("name"), t.get("from"), t.get("to"), t.get("body"), t.get("kind"),
                  "crank" in t) for s in E.SECTIONS for t in d.data.get(s, []))


def _added(old: E.Draft, new: E.Draft) -> str | None:
    """The element an add created (edge or torque rather than its new body)."""
    fresh = [n for n in new.names() if n not in set(old.names())]
    edges = [n for n in fresh if new.find(n)[0] != "bodies"]
    return (edges or fresh or [None])[-1]


def _label_of(options: dict[str, str | None], element: str | None) -> str:
    return next((label for label, e in options.items() if e == element), TOP)


def _title(d: E.Draft, element: str | None) -> str:
    if element is None:
        return "driveline"
    if element == "simulation":
        return "simulation"
    section, t = d.find(element)
    word = f"{t.get('kind')} torque" if section == "torques" else E.SECTION_WORD[section]
    return f"{word} {element}"
