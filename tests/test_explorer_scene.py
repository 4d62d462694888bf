"""The 3D scene's pure parts (explorer.scene), without a browser: mesh builders, shaft
segment counts, camera framing, label placement; and a DrivelineScene on a real viser
server (no page) for what it puts in the scene."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import solver
from explorer import geometry as G
from explorer import scene as S

ASSETS = sorted((Path(__file__).resolve().parent.parent / "assets").glob("*.toml"))


def project(points: np.ndarray, position: np.ndarray, look_at: np.ndarray, fov: float,
            aspect: float) -> np.ndarray:
    """Normalised device coordinates (x, y in [-1, 1] when in view) and depth."""
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - position
    depth = rel @ forward
    t = math.tan(fov / 2)
    return np.stack([(rel @ right) / depth / (t * aspect), (rel @ up) / depth / t, depth], 1)


def test_tube_is_open_and_outward() -> None:
    v, f = S.tube(12)
    assert v.shape == (24, 3) and f.shape == (24, 3)  # no caps: 2 triangles a side
    assert np.allclose(np.hypot(v[:, 1], v[:, 2]), 1.0)
    assert set(np.unique(v[:, 0])) == {0.0, 1.0}
    for tri in f:  # normals point away from the axis
        a, b, c = v[tri]
        n = np.cross(b - a, c - a)
        mid = (a + b + c) / 3
        assert np.dot(n[1:], mid[1:]) > 0


def test_stripe_faces_outward_and_is_small() -> None:
    v, f = S.stripe()
    assert len(f) == 2
    centre = np.array([0.5, 0.0, 1.0])
    for tri in f:
        a, b, c = v[tri]
        n = np.cross(b - a, c - a)
        assert np.dot(n, (a + b + c) / 3 - centre) > 0


def test_shaft_segments_follow_slenderness() -> None:
    car = G.layout(solver.load(Path(ASSETS[0]).parent / "car.toml"))
    n = {s: S.shaft_segments(g) for s, g in car.shafts.items()}
    assert all(S.MIN_SEGMENTS <= k <= S.SEGMENTS for k in n.values())
    assert n["journal1"] == S.MIN_SEGMENTS  # 95 mm long, 61 mm thick
    assert n["propeller_shaft"] == S.SEGMENTS  # 1.4 m
    assert sum(n.values()) < 12 * len(n) * 0.6


@pytest.mark.parametrize("path", ASSETS, ids=lambda p: p.stem)
@pytest.mark.parametrize("aspect", [0.41, 0.9, 1.6, 2.5])
def test_camera_frames_every_element(path: Path, aspect: float) -> None:
    lay = G.layout(solver.load(path))
    pts = S.frame_points(lay)
    position, look_at = S.camera_view(pts, aspect)
    ndc = project(pts, position, look_at, S.VIEW_FOV, aspect)
    assert np.all(ndc[:, 2] > 0)  # in front of the camera
    lim = S.FRAME_FILL + 1e-6
    assert np.all(np.abs(ndc[:, :2]) <= lim)  # everything in view, with the margin
    # as close as possible: the driveline touches the margin in x or y ...
    reach = np.abs(ndc[:, :2]).max(axis=0)
    assert max(reach) > S.FRAME_FILL - 1e-3
    # ... and is centred in both (equal room on either side)
    lo, hi = ndc[:, :2].min(axis=0), ndc[:, :2].max(axis=0)
    assert np.allclose(lo, -hi, atol=1e-3)


@pytest.mark.parametrize("path", ASSETS, ids=lambda p: p.stem)
def test_driveline_fills_tall_and_wide_canvases(path: Path) -> None:
    """A long driveline fills one axis of the view and at least 40 % of the other, on
    a tall canvas (the 3D view between the panels of a 1280 x 800 window) as on a wide
    one: the narrower the canvas, the more the camera looks along the driveline."""
    lay = G.layout(solver.load(path))
    pts = S.frame_points(lay)
    for aspect in (0.41, 0.9, 1.6, 2.5):
        position, look_at = S.camera_view(pts, aspect)
        ndc = project(pts, position, look_at, S.VIEW_FOV, aspect)
        half = np.ptp(ndc[:, :2], axis=0) / 2
        assert max(half) == pytest.approx(S.FRAME_FILL, abs=1e-3)
        assert min(half) > 0.4
    az_tall, el_tall = S.view_angles(0.4)
    az_wide, el_wide = S.view_angles(2.0)
    assert abs(math.cos(az_tall)) > abs(math.cos(az_wide))  # more along x when tall
    assert el_tall > el_wide


@pytest.mark.parametrize("path", ASSETS, ids=lambda p: p.stem)
def test_labels_of_edges_below_bodies_above(path: Path) -> None:
    lay = G.layout(solver.load(path))
    for name in lay.bodies:
        pos, anchor = lay.label(name)
        assert anchor == "bottom-center"
        assert pos[2] >= lay.bodies[name].position[2]
    for name, s in lay.shafts.items():
        pos, anchor = lay.label(name)
        assert anchor == "top-center"
        assert pos[2] < min(s.start[2], s.end[2])


class _FakeScene:
    """Records what DrivelineScene adds (a stand-in for viser's SceneApi)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, str, dict]] = []
        self.args: list[tuple] = []

    def __getattr__(self, method: str):
        if method.startswith("_"):
            raise AttributeError(method)

        def record(*args, **kwargs):
            name = args[0] if args and isinstance(args[0], str) else ""
            self.calls.append((method, name, kwargs))
            self.args.append(args)
            return _FakeHandle()
        return record


def triangles(fake: _FakeScene) -> dict[str, int]:
    """Triangles drawn per scene node (batched meshes: faces x instances)."""
    out = {}
    for (method, name, kw), args in zip(fake.calls, fake.args):
        if method == "add_mesh_simple":
            out[name] = len(args[2])
        elif method == "add_batched_meshes_simple":
            out[name] = len(args[2]) * len(kw["batched_wxyzs"])
        elif method == "add_icosphere":
            out[name] = 20 * 4 ** kw.get("subdivisions", 3)
        elif method == "add_line_segments":
            out[name] = 2 * len(args[1])
    return out


class _FakeHandle:
    def __setattr__(self, key, value) -> None:
        object.__setattr__(self, key, value)

    def on_click(self, cb) -> None:
        pass


def test_scene_lights_itself_without_the_environment_map() -> None:
    fake = _FakeScene()
    S.DrivelineScene(fake, server=None)
    methods = [m for m, _, _ in fake.calls]
    assert ("configure_environment_map" in methods
            and fake.calls[methods.index("configure_environment_map")][2] == {})
    assert "add_light_hemisphere" in methods
    lights = fake.calls[methods.index("configure_default_lights")][2]
    assert lights.get("cast_shadow") is False
    fake2 = _FakeScene()
    S.DrivelineScene(fake2, server=None, envmap=True)
    assert "configure_environment_map" not in [m for m, _, _ in fake2.calls]


def test_scene_draws_the_car_in_few_meshes() -> None:
    """What the page draws every frame: one draw call per mesh, so round bodies are
    instances of batched meshes; every body and shaft is still drawn and animated."""
    fake = _FakeScene()
    sc = S.DrivelineScene(fake, server=None)
    d = solver.load(Path(ASSETS[0]).parent / "car.toml")
    sc.show(d)
    meshes = [(m, n) for m, n, _ in fake.calls
              if m in ("add_mesh_simple", "add_batched_meshes_simple", "add_icosphere")]
    batched = {n for m, n in meshes if m == "add_batched_meshes_simple"}
    assert batched == {"/driveline/drums", "/driveline/marks", "/driveline/pins",
                       "/driveline/shafts", "/driveline/shaft_stripes", "/driveline/contacts"}
    wheels = [n for m, n in meshes if "/wheel_" in n]
    assert len(wheels) == 2 * len(d.gears)
    # in software WebGL every draw call costs ~2 ms of the page's frame: one mesh per
    # batched kind, per wheel and per connector, nothing per body, shaft or gear mesh
    assert len(meshes) == len(batched) + len(wheels) + len(d.couplings) + len(d.springs)
    for b in d.bodies:  # every body has a pose in the page
        node, index = sc.body_pose_ref(b.name)
        assert (index is None) == (node == f"/driveline/bodies/{b.name}")


def test_labels_default_on_small_off_large_drivelines() -> None:
    """Labels start on for the locomotive (19 elements) and off for the car (40: the names
    crowd over the crankshaft); a parameter change keeps the user's choice, another
    driveline gets its own default."""
    fake = _FakeScene()
    sc = S.DrivelineScene(fake, server=None)
    loco = solver.load(Path(ASSETS[0]).parent / "locomotive.toml")
    car = solver.load(Path(ASSETS[0]).parent / "car.toml")
    assert len(G.layout(loco).element_names()) <= S.LABELS_MAX < len(G.layout(car).element_names())

    def label_visibility() -> set[bool]:
        return {kw["visible"] for m, n, kw in fake.calls[start:] if m == "add_label"}

    start = len(fake.calls)
    sc.show(car)
    assert sc.labels_visible is False and label_visibility() == {False}
    sc.show_labels(True)
    start = len(fake.calls)
    sc.show(car.with_changes({"stage1.backlash": 0.0}))  # same elements: kept
    assert sc.labels_visible is True and label_visibility() == {True}
    start = len(fake.calls)
    sc.show(loco)
    assert sc.labels_visible is True and label_visibility() == {True}


def test_parameter_folder_of_a_picked_element() -> None:
    """A click in 3D opens the element's folder: its title from the parameter panel."""
    import viser

    from explorer.panels import ParameterPanel

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        panel = ParameterPanel(server.gui, lambda *a: None)
        panel.show(solver.load(Path(ASSETS[0]).parent / "locomotive.toml"))
        assert panel.folder_title("motor_rotor") == "body motor_rotor"
        assert panel.folder_title("mesh2") == "gear mesh2"
        assert panel.folder_title("motor_shaft") == "shaft motor_shaft"
        assert panel.folder_title("no_such_element") is None
    finally:
        server.stop()


def test_icosahedron_is_a_closed_outward_unit_ball() -> None:
    v, f = S.icosahedron()
    assert v.shape == (12, 3) and f.shape == (20, 3)
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    edges = {tuple(sorted(e)) for tri in f for e in ((tri[0], tri[1]), (tri[1], tri[2]),
                                                     (tri[2], tri[0]))}
    assert len(edges) == 30  # closed: every edge shared by two faces
    for tri in f:
        a, b, c = v[tri]
        assert np.dot(np.cross(b - a, c - a), a + b + c) > 0


def test_contact_colours_follow_the_gear_states() -> None:
    """The contact balls are instances of one mesh; a state change re-sends their colours
    (green drive flank, orange coast flank, red in the gap), nothing else does."""
    fake = _FakeScene()
    sc = S.DrivelineScene(fake, server=None)
    d = solver.load(Path(ASSETS[0]).parent / "locomotive.toml")
    sc.show(d)
    h = sc._contact_mesh
    n = len(d.bodies)
    sc._apply(np.zeros(n), {}, None, {"mesh1": 1.0, "mesh2": 1.0})
    assert not hasattr(h, "batched_colors")  # unchanged: nothing sent
    sc._apply(np.zeros(n), {}, None, {"mesh1": 0.0, "mesh2": -1.0})
    assert h.batched_colors.tolist() == S.linear_rgb(
        [S.CONTACT_COLORS[0], S.CONTACT_COLORS[-1]]).tolist()
