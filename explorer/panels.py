"""Parameter widgets: one folder per element, one slider or number input per field.

Built from :func:`explorer.parameters.groups` (units, ranges and hints from the model
Specs). A change calls ``on_change(path, si_value, client)``; the panel itself never
simulates and never validates: the app validates through ``Driveline.with_changes`` and
reports a refused value as a notification, leaving the typed value in the widget.
"""

from __future__ import annotations

from typing import Any, Callable

import viser

from .parameters import Control, Group, groups

OnChange = Callable[[str, float, Any], None]
"""``on_change(path, si_value, client_or_None)``."""


class ParameterPanel:
    """The "Parameters" folder; rebuilt whenever another driveline is loaded.

    Args:
        gui: ``server.gui`` (shared by every browser tab).
        on_change: called from viser's callback thread pool on every user change.
    """

    def __init__(self, gui: viser.GuiApi, on_change: OnChange) -> None:
        self._gui = gui
        self._on_change = on_change
        self._folder = gui.add_folder("Parameters", expand_by_default=True)
        self._subfolders: list[Any] = []
        self.handles: dict[str, Any] = {}
        """Widget handle by change path (``"mesh2.backlash"``)."""
        self.controls: dict[str, Control] = {}
        self._titles: dict[str, str] = {}

    def folder_title(self, element: str) -> str | None:
        """Title of the folder of element `element` ("body gear2"), None: it has none."""
        return self._titles.get(element)

    def show(self, driveline: Any) -> None:
        """Replace the widgets by those of `driveline` (initial values = its values)."""
        for folder in self._subfolders:
            folder.remove()
        self._subfolders.clear()
        self.handles.clear()
        self.controls.clear()
        self._titles.clear()
        with self._folder:
            for group in groups(driveline):
                self._subfolders.append(self._add_group(group))
                paths = {c.path.split(".")[0] for c in group.controls}
                if len(paths) == 1:  # one element's fields ("mesh2.backlash", ...)
                    self._titles[paths.pop()] = group.title

    def _add_group(self, group: Group) -> Any:
        gui = self._gui
        folder = gui.add_folder(group.title, expand_by_default=group.expanded)
        with folder:
            for c in group.controls:
                if c.widget == "slider":
                    h = gui.add_slider(c.label, min=c.min, max=c.max, step=c.step,
                                       initial_value=c.value, hint=c.hint)
                else:
                    h = gui.add_number(c.label, initial_value=c.value, step=c.step, hint=c.hint)
                h.on_update(self._callback(c))
                self.handles[c.path] = h
                self.controls[c.path] = c
        return folder

    def _callback(self, control: Control) -> Callable[[viser.GuiEvent], None]:
        def on_update(event: viser.GuiEvent) -> None:
            self._on_change(control.path, control.to_si(event.target.value), event.client)

        return on_update
