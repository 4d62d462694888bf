"""The 3D driveline in the viser scene (issue 6: geometry, shaft twist, playback).

For now only the hook the app calls: :meth:`DrivelineScene.show` when a driveline is
loaded and :meth:`DrivelineScene.update` when a result is displayed. Issue 6 fills them
in (geometry builders as pure functions, animation by assigning ``wxyz`` inside
``server.atomic()``), without touching the rest of the explorer.
"""

from __future__ import annotations

from typing import Any

import viser


class DrivelineScene:
    """The driveline drawn in ``server.scene`` (shared by every browser tab).

    Args:
        scene: ``server.scene``.
    """

    def __init__(self, scene: viser.SceneApi) -> None:
        self._scene = scene
        self.driveline: Any = None

    def show(self, driveline: Any) -> None:
        """Draw `driveline` (replacing the previous one). Placeholder: a ground grid."""
        self.driveline = driveline
        self._scene.add_grid("/ground", width=4.0, height=4.0, cell_size=0.25,
                             position=(0.0, 0.0, -0.7))

    def update(self, result: Any) -> None:
        """A new result is on screen (issue 6: animate from it)."""
