"""The one error type a user of the solver sees for bad input."""

from __future__ import annotations


class DrivelineError(ValueError):
    """A driveline file or model is invalid, or a run cannot be done as asked.

    The message is one line that names (where they apply) the file, the element and the
    field, the value received and what is allowed, e.g.::

        locomotive.toml: gears 'mesh2': field 'backlash' = -0.1: must be >= 0 [m]

    Attributes:
        source: file name the model came from, or None.
        element: element name ("gears 'mesh2'"), or None.
        field: field name, or None.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        element: str | None = None,
        field: str | None = None,
    ) -> None:
        self.source = source
        self.element = element
        self.field = field
        self.detail = message
        super().__init__(self._compose())

    def _compose(self) -> str:
        parts = []
        if self.source:
            parts.append(self.source)
        if self.element:
            parts.append(self.element)
        if self.field:
            parts.append(f"field '{self.field}'")
        prefix = ": ".join(parts)
        return f"{prefix}: {self.detail}" if prefix else self.detail

    def with_source(self, source: str) -> "DrivelineError":
        """The same error, naming the file it came from."""
        return DrivelineError(self.detail, source=source, element=self.element, field=self.field)


class SimulationError(DrivelineError):
    """A run failed inside the time loop (diverged, Newton failed, non-finite state)."""


class Cancelled(Exception):
    """A run was cancelled by its caller (the explorer's worker) at a chunk boundary."""
