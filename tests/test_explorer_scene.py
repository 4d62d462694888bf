"""The 3D scene's pure parts (explorer.scene), without a browser: mesh builders, shaft
segment counts, camera framing, label placement; and a DrivelineScene on a real viser
server (no page) for what it puts in the scene."""

from __future__ import annotations

import dataclasses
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

    def remove(self) -> None:
        object.__setattr__(self, "removed", True)


def test_scene_lights_itself_without_the_environment_map() -> None:
    fake = _FakeScene()
    S.DrivelineScene(fake, server=None)
    methods = [m for m, _, _ in fake.calls]
    assert ("configure_environment_map" in methods
            and fake.calls[methods.index("configure_environment_map")][2] == {})
    assert "add_light_hemisphere" in methods
    lights = fake.calls[methods.index("configure_default_lights")][2]
    assert lights.get("cast_shadow") is False
    assert fake.calls[methods.index("add_light_hemisphere")][2]["intensity"] == S.FILL_INTENSITY
    fake2 = _FakeScene()
    S.DrivelineScene(fake2, server=None, envmap=True)
    methods2 = [m for m, _, _ in fake2.calls]
    assert "configure_environment_map" not in methods2
    # with the environment map the fill light is there at 0, for pages that draw without
    # it (software WebGL: FAST_RENDER_JS turns it up to FILL_INTENSITY)
    assert fake2.calls[methods2.index("add_light_hemisphere")][2]["intensity"] == 0.0
    assert repr(float(S.FILL_INTENSITY)) in S.FAST_RENDER_JS and "%(fill)" not in S.FAST_RENDER_JS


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
                       "/driveline/shafts", "/driveline/shaft_stripes", "/driveline/contacts",
                       "/driveline/teeth"}
    # in software WebGL every draw call costs ~2 ms of the page's frame: one mesh per
    # batched kind (and per joint: none in the car), nothing per body, shaft, wheel,
    # gear mesh, coupling or tyre
    assert len(meshes) == len(batched)
    kw = {n: k for m, n, k in fake.calls}
    kinds = [c.kind for c in sc.layout.connectors.values()]
    assert len(kw["/driveline/drums"]["batched_wxyzs"]) == (  # bodies, wheel discs, cylinders
        len(sc._round) + 2 * len(d.gears) + 2 * kinds.count("coupling") + 3 * kinds.count("spring"))
    assert len(kw["/driveline/teeth"]["batched_wxyzs"]) == sum(
        w.teeth for g in sc.layout.gears.values() for w in (g.wheel_from, g.wheel_to))
    for b in d.bodies:  # every body has a pose in the page
        node, index = sc.body_pose_ref(b.name)
        assert (index is None) == (node == f"/driveline/bodies/{b.name}")


def test_labels_default_on_small_off_large_drivelines() -> None:
    """Labels start on for the locomotive (19 elements) and off for the car (40: the names
    crowd over the crankshaft); a parameter change keeps the user's choice, another
    driveline gets its own default. Labels that are off are not in the scene at all
    (hidden labels still cost software WebGL)."""
    fake = _FakeScene()
    sc = S.DrivelineScene(fake, server=None)
    loco = solver.load(Path(ASSETS[0]).parent / "locomotive.toml")
    car = solver.load(Path(ASSETS[0]).parent / "car.toml")
    assert len(G.layout(loco).element_names()) <= S.LABELS_MAX < len(G.layout(car).element_names())

    def labels_added() -> int:
        return sum(1 for m, n, kw in fake.calls[start:] if m == "add_label")

    n_car = len(G.layout(car).element_names())
    start = len(fake.calls)
    sc.show(car)
    assert sc.labels_visible is False and labels_added() == 0
    sc.show_labels(True)
    assert labels_added() == n_car and len(sc._labels) == n_car
    start = len(fake.calls)
    sc.show(car.with_changes({"stage1.backlash": 0.0}))  # same elements: kept
    assert sc.labels_visible is True and labels_added() == n_car
    handles = list(sc._labels)
    sc.show_labels(False)
    assert sc._labels == [] and all(getattr(h, "removed", False) for h in handles)
    sc.show_labels(True)
    start = len(fake.calls)
    sc.show(loco)
    assert sc.labels_visible is True and labels_added() == len(G.layout(loco).element_names())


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


def _tooth_vertices(teeth: dict, angles: np.ndarray) -> np.ndarray:
    """World vertices (teeth, 8, 3) of the tooth instances posed at `angles` (per wheel)."""
    v, _ = S.unit_tooth()
    q, pos = S.tooth_poses(teeth, angles)
    out = []
    for qi, p, sc in zip(q, pos, teeth["scale"]):
        w, x = qi[0], qi[1]
        c, s = w * w - x * x, 2 * w * x  # rotation by 2 atan2(x, w) about +x
        loc = v * sc
        out.append(p + np.stack([loc[:, 0], c * loc[:, 1] - s * loc[:, 2],
                                 s * loc[:, 1] + c * loc[:, 2]], 1))
    return np.array(out)


def test_unit_tooth_is_a_closed_outward_prism() -> None:
    v, f = S.unit_tooth()
    assert v.shape == (8, 3) and f.shape == (12, 3)
    edges = {tuple(sorted(e)) for tri in f for e in ((tri[0], tri[1]), (tri[1], tri[2]),
                                                     (tri[2], tri[0]))}
    assert len(edges) == 18  # closed: every edge of the hexahedron shared by two faces
    centre = v.mean(axis=0)
    for tri in f:  # convex: every face normal points away from the centre
        a, b, c = v[tri]
        assert np.dot(np.cross(b - a, c - a), (a + b + c) / 3 - centre) > 0


@pytest.mark.parametrize("turn", [0.0, 0.7])
def test_tooth_instances_reproduce_the_gear_outline(turn: float) -> None:
    """Each wheel of the car and the locomotive gets exactly its tooth count, and the
    instance transforms put every tooth where :func:`gear_outline` drew it (tip and root
    corners, before and after turning the wheel by `turn`)."""
    for preset in ("car.toml", "locomotive.toml"):
        lay = G.layout(solver.load(Path(ASSETS[0]).parent / preset))
        wheels = [(w, 0.3 * g.wheel_from.module if k else 0.0)
                  for k, g in enumerate(lay.gears.values()) for w in (g.wheel_from, g.wheel_to)]
        teeth = S.tooth_instances(wheels)
        assert np.bincount(teeth["wheel"]).tolist() == [w.teeth for w, _ in wheels]
        angles = np.array([turn * (i + 1) for i in range(len(wheels))])
        verts = _tooth_vertices(teeth, angles)
        for i, (w, clearance) in enumerate(wheels):
            mine = verts[teeth["wheel"] == i]
            turned = dataclasses.replace(w, phase=w.phase + angles[i])
            old = S.gear_outline(turned, clearance).reshape(w.teeth, 4, 2)
            m = w.module
            rel = mine[:, :, 1:] - np.asarray(w.centre)[1:]
            tip = rel[:, [2, 3]]  # vertices 2, 3: the tip at x = -0.5 (z -, z +)
            # gear_outline puts the tip corners on the tip circle (polar), the unit tooth
            # on a straight tip at the tip radius: they differ by r (1 - cos(half angle)),
            # below 2 % of a module for these wheels (half angles < 0.2 rad). A thinned
            # tooth is the unit tooth scaled tangentially by s: exact at the pitch circle
            # (test below), its tip wider by (1 - s) tan(20 deg) m a side than the old
            # one's (whose flanks stayed at 20 deg); that is allowed for, not more.
            thin = S.tooth_thinning(w, clearance)
            tol = 0.02 * m + (1 - thin) * math.tan(G.PRESSURE_ANGLE) * m
            assert np.max(np.abs(tip - old[:, [1, 2]])) < tol
            ax = mine[:, :, 0] - w.centre[0]
            assert np.allclose(np.abs(ax), w.face_width / 2, rtol=1e-6)
            # every tooth centred where gear_outline centred it (the tooth's own axis)
            centre_ang = np.arctan2(old[:, 1:3, 1].mean(1), old[:, 1:3, 0].mean(1))
            mine_ang = np.arctan2(rel[:, :, 1].mean(1), rel[:, :, 0].mean(1))
            assert np.allclose(np.angle(np.exp(1j * (mine_ang - centre_ang))), 0.0, atol=1e-6)


def test_tooth_thinning_by_the_drawn_clearance() -> None:
    """The tangential scale thins a tooth's pitch thickness by clearance / 2 (as
    gear_outline), at most to 15 %; the set_backlash_amplification re-sends the scales."""
    lay = G.layout(solver.load(Path(ASSETS[0]).parent / "locomotive.toml"))
    w = next(iter(lay.gears.values())).wheel_from
    m, nominal = w.module, math.pi * w.module / 2
    assert S.tooth_thinning(w, 0.0) == 1.0
    for c in (0.1 * m, 0.5 * m):
        s = S.tooth_thinning(w, c)
        assert math.isclose(s * nominal, nominal - c / 2, rel_tol=1e-12)
        teeth = S.tooth_instances([(w, c)])
        v = _tooth_vertices(teeth, np.zeros(1))[0]
        # the width at the pitch circle: halfway along the flank from base to tip
        y0, y1 = -1.25 - S.TOOTH_DEPTH, 1.0
        f = (0.0 - y0) / (y1 - y0)
        width = np.linalg.norm((1 - f) * (v[1] - v[0]) + f * (v[3] - v[2]))
        assert math.isclose(width, nominal - c / 2, rel_tol=1e-6)
    assert S.tooth_thinning(w, 10 * m) == pytest.approx(0.15, rel=1e-12)
    fake = _FakeScene()
    sc = S.DrivelineScene(fake, server=None)
    sc.show(solver.load(Path(ASSETS[0]).parent / "locomotive.toml"))
    before = sc._teeth["scale"].copy()
    sc.set_backlash_amplification(50.0)
    after = sc._tooth_mesh.batched_scales
    assert np.all(after[:, 2] < before[:, 2]) and np.array_equal(after[:, :2], before[:, :2])
    n = len(sc.driveline.bodies)
    sc._apply(np.full(n, 0.3), {}, None, None)  # the teeth turn with their bodies
    q = sc._tooth_mesh.batched_wxyzs
    signs = [sc.layout.bodies[b].sign for b in sc._wheel_body]
    want = S.qx(sc._teeth["angle"] + 0.3 * np.array(signs)[sc._teeth["wheel"]])
    assert np.allclose(q, want, atol=1e-12)


def test_render_quality_page_scripts() -> None:
    """The render-quality dropdown's values become a page script for FAST_RENDER_JS; the
    software-WebGL path and the notice script are self-guarded (sent once per page)."""
    from explorer import scene

    assert scene.RENDER_QUALITIES[0] == "auto"
    for q in scene.RENDER_QUALITIES:
        src = scene.render_quality_js(q)
        assert f'window.__wavetrainQuality = "{q}"' in src
    with pytest.raises(ValueError):
        scene.render_quality_js("ultra")
    assert scene.FAST_RENDER_JS.lstrip().startswith("if (!window.__wavetrainRender)")
    assert scene.SOFTWARE_NOTICE_JS.lstrip().startswith("if (!window.__wavetrainNotice)")
    assert "Software WebGL rendering detected" in scene.SOFTWARE_NOTICE_JS
