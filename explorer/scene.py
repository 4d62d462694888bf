"""The 3D driveline in the viser scene (issue 6: geometry, shaft twist, playback).

:meth:`DrivelineScene.show` builds the scene once per driveline from the pure layout of
:mod:`explorer.geometry`; every frame after that only assigns rotations, inside
``server.atomic()``:

* every body is a node ``/driveline/bodies/<name>`` (a frame whose children are its drum,
  disc, crank or toothed wheels and a dark marker that shows its rotation); a frame is one
  ``wxyz`` per body;
* all shafts are ONE batched mesh of short segments (plus one for their stripe), twisted
  along their length and coloured by shear stress: one ``batched_wxyzs`` array per frame;
* gear wheels are drawn with their tooth counts, the tooth gap = the backlash times the
  amplification (so teeth part and hit in the animation exactly when the amplified angles
  say so); all wheels are two batched meshes (discs; teeth: one instance of a unit tooth
  per tooth, posed from its wheel's angle every frame); a small ball on the pitch point
  shows the contact state (green drive flank, orange coast flank, red in the gap);
* couplings, springs and joints are short static connectors (the cylinders of couplings and
  tyres, like the wheels' discs, are static instances of the drums mesh); a fixed body is a
  grey block.

Clicking an element calls ``on_pick(name, client)`` (bodies through their meshes, shafts
through a ray pick on the layout).
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any, Callable

import numpy as np
import viser

from . import geometry
from .playback import colormap

SEGMENTS = 12
"""Most segments per shaft (its twist is drawn as a staircase of pieces)."""
MIN_SEGMENTS = 4
SEGMENT_ASPECT = 1.2
"""A shaft gets one segment per SEGMENT_ASPECT diameters of length (MIN_SEGMENTS to
SEGMENTS): a short stubby journal hardly twists visibly, a long propeller shaft does."""
SHAFT_SIDES = 8
"""Sides of a shaft segment (an open tube: its ends are hidden in the next segment)."""
DRUM_SIDES = 24
"""Sides of a drawn disc, drum, gear wheel disc or connector cylinder (8 for crank pins)."""
COLOR_EVERY = 3
"""Shaft colours are re-sent every this many frames."""
KIND_COLORS = {
    "disc": (150, 160, 175), "drum": (120, 135, 160), "crank": (170, 150, 120),
    "vehicle": (225, 135, 40), "fixed": (90, 90, 90), "gear": (185, 170, 95),
}
CONNECTOR_COLORS = {"coupling": (60, 150, 80), "spring": (40, 40, 40), "joint": (140, 80, 160),
                    "connector": (100, 100, 100)}
MARK_COLOR = (30, 30, 30)
CONTACT_COLORS = {1: (40, 170, 60), -1: (240, 140, 20), 0: (220, 30, 30)}
SELECT_COLOR = (255, 40, 200)
LABELS_MAX = 24
"""Labels are on by default for a driveline of at most this many elements (the
locomotive: 19); a larger one (the car: 40) starts without them: its names crowd over
the crankshaft, and each label is a few more quads for software WebGL to draw every
frame. The "labels" checkbox turns them on."""
PIN_COLOR = (200, 60, 50)
GROUND = "lines"
"""The floor: "lines" (line segments), "grid" (viser's grid shader) or "" (none)."""
GROUND_CELL, GROUND_MAJOR, GROUND_MARGIN = 0.25, 1.0, 0.2
"""Floor lines every GROUND_CELL metres, darker every GROUND_MAJOR. Each line is a quad
of viser's fat-line shader that software WebGL rasterises along its whole length: the
car's floor at 0.1 m (52 lines) cost ~11 ms of a ~48 ms frame (synchronous renders timed
in the page), at 0.25 m it has 23."""
GROUND_COLOR, GROUND_MAJOR_COLOR = (215, 215, 215), (165, 165, 165)
FILL_SKY, FILL_GROUND, FILL_INTENSITY = (235, 240, 255), (120, 112, 100), 2.0
"""Hemisphere fill light (in place of the environment map's image-based lighting)."""

NO_EMPTY_BACKGROUND_JS = """
if (!window.__wavetrainNoEmptyBackground) {
  window.__wavetrainNoEmptyBackground = true;
  const apply = () => {
    const m = window.__viserMutable;
    const mat = m && m.backgroundMaterial;
    if (!m || !m.scene || !mat || !mat.uniforms || !mat.uniforms.enabled) return;
    m.scene.traverse(o => {
      if (o.material !== mat || o.__wavetrainBackground) return;
      o.__wavetrainBackground = true;
      Object.defineProperty(o, "visible", {configurable: true, set: () => {},
                                           get: () => !!mat.uniforms.enabled.value});
    });
  };
  apply();
  setInterval(apply, 1000);
}
"""
"""Page script: viser's background-image plane is drawn only while it shows an image.

viser (1.1.1) keeps a camera-filling plane in the scene for a background image and draws
it in every frame even without one (its fragment shader then discards every pixel). In
software WebGL each covered pixel costs: measured in headless Chromium on this 2-core
machine, ~7 ms of a 55 ms frame of the car at 332x800 px (synchronous renders timed in the
page), and the car's page frame rate went from 13.1 to 15.9 fps (medians of 3 alternating
runs). The plane's ``visible`` now follows the material's own ``enabled`` uniform, so a
background image (``scene.set_background_image``) still shows. Sent by the explorer
with :func:`explorer.app.run_in_pages`; it re-checks every second (a re-mounted canvas).
"""

RENDER_QUALITIES = ("auto", "full", "fast")
"""How the page draws the 3D view: "auto" (the default) draws "fast" when the browser
renders WebGL in software and "full" otherwise; "full" is viser's own drawing (the canvas
is multisampled: antialiased edges); "fast" draws the scene without multisampling and
without the environment map's image-based lighting (see :data:`FAST_RENDER_JS`)."""

FAST_RENDER_JS = """
if (!window.__wavetrainRender) {
  const st = window.__wavetrainRender = {quality: window.__wavetrainQuality || "auto",
      software: null, gpu: "", active: false, frames: 0, error: null, env: null,
      envOff: false};
  const FILL_INTENSITY = %(fill)r;
  const SOFTWARE = /swiftshader|llvmpipe|softpipe|software/i;  // as viser's own notice
  let R = null, render0 = null, rt = null, copy = null, failed = false;
  const wanted = () => {
    const q = window.__wavetrainQuality || st.quality;
    st.quality = q;
    return q === "fast" || (q === "auto" && st.software === true);
  };
  const classes = (m) => {
    // three.js's classes are not global in viser's bundle: take them from objects that
    // are there (viser's background plane: Mesh, ShaderMaterial, PlaneGeometry), and the
    // render target class from the shadow map of a copy of a directional light drawn
    // into an empty scene (three.js creates it on first use).
    let plane = null, light = null;
    m.scene.traverse(o => {
      if (!plane && o.isMesh && o.material === m.backgroundMaterial) plane = o;
      if (!light && o.isDirectionalLight) light = o;
    });
    if (!plane || !light || !plane.material.isShaderMaterial) return null;
    const probe = light.clone(); probe.castShadow = true;
    const sm = R.shadowMap, was = [sm.enabled, sm.autoUpdate, sm.needsUpdate];
    sm.enabled = true; sm.autoUpdate = true;
    try { sm.render([probe], new m.scene.constructor(), m.camera); }
    finally { [sm.enabled, sm.autoUpdate, sm.needsUpdate] = was; }
    const map = probe.shadow && probe.shadow.map;
    if (!map || !map.isRenderTarget) return null;
    const RenderTarget = map.constructor; map.dispose(); probe.shadow.map = null;
    const Geometry = Object.getPrototypeOf(plane.geometry.constructor);  // BufferGeometry
    const Attribute = plane.geometry.attributes.position.constructor;
    const geo = new Geometry();  // one triangle over the whole viewport
    geo.setAttribute("position", new Attribute(new Float32Array([-1, -1, 0, 3, -1, 0, -1, 3, 0]), 3));
    const mat = new plane.material.constructor({
      uniforms: {tDiffuse: {value: null}},
      vertexShader: "varying vec2 vUv; void main() { vUv = position.xy * 0.5 + 0.5;"
                    + " gl_Position = vec4(position.xy, 0.0, 1.0); }",
      // three.js adds the renderer's tone mapping and output colour space, as it does
      // to every material drawn on the canvas
      fragmentShader: "uniform sampler2D tDiffuse; varying vec2 vUv;"
                      + " void main() { gl_FragColor = texture2D(tDiffuse, vUv);\\n"
                      + "#include <tonemapping_fragment>\\n#include <colorspace_fragment>\\n}",
      depthTest: false, depthWrite: false, blending: 0 /* NoBlending */});
    const quad = new plane.constructor(geo, mat); quad.frustumCulled = false;
    const scene = new m.scene.constructor(); scene.add(quad);
    return {RenderTarget, mat, scene};
  };
  const lighting = (scene, fastNow) => {
    // fast: the environment map's image-based lighting (~0.6 us per covered pixel in
    // SwiftShader) replaced by the hemisphere fill light, which the explorer adds at
    // intensity 0 while the environment map lights the scene; full: both back
    if (fastNow && scene.environment) {
      st.env = scene.environment; scene.environment = null;
    } else if (!fastNow && st.env) {
      if (!scene.environment) scene.environment = st.env;
      st.env = null;
    } else if (!st.env) return;  // nothing taken out, nothing to put back
    // (every frame while it is out: a light the server sends again starts at 0)
    const fill = st.env ? FILL_INTENSITY : 0.0;
    scene.traverse(o => { if (o.isHemisphereLight) o.intensity = fill; });
    st.envOff = !!st.env;
  };
  const fast = function (scene, camera) {
    const m = window.__viserMutable;
    if (failed || !wanted() || !m || scene !== m.scene || this.getRenderTarget() !== null
        || (this.xr && this.xr.isPresenting)) {
      st.active = false;
      if (m && scene === m.scene && this.getRenderTarget() === null) lighting(scene, false);
      return render0.call(this, scene, camera);
    }
    lighting(scene, true);
    try {
      if (!copy) copy = classes(m);
      if (!copy) throw new Error("three.js classes not found");
      const w = this.domElement.width, h = this.domElement.height;
      if (!rt) rt = new copy.RenderTarget(w, h, {depthBuffer: true, samples: 0});
      else if (rt.width !== w || rt.height !== h) rt.setSize(w, h);
      this.setRenderTarget(rt);
      render0.call(this, scene, camera);  // the scene, once, without multisampling
    } catch (e) {
      failed = true; st.error = String(e); st.active = false;
      this.setRenderTarget(null);
      return render0.call(this, scene, camera);
    }
    this.setRenderTarget(null);
    const info = this.info.render;  // what the scene drew, not the copy
    const drawn = {calls: info.calls, triangles: info.triangles, points: info.points,
                   lines: info.lines, frame: info.frame};
    copy.mat.uniforms.tDiffuse.value = rt.texture;
    const clear = this.autoClear; this.autoClear = false;  // the copy covers every pixel
    try { render0.call(this, copy.scene, camera); } finally { this.autoClear = clear; }
    Object.assign(info, drawn);
    st.active = true; st.frames++;
  };
  const install = (renderer) => {
    if (R === renderer) return;
    R = renderer; render0 = R.render; rt = null; copy = null; failed = false;
    try {
      const gl = R.getContext();
      const ext = gl.getExtension("WEBGL_debug_renderer_info");
      st.gpu = ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : "";
      st.software = ext ? SOFTWARE.test(st.gpu) : null;
      const attrs = gl.getContextAttributes();
      if (attrs && !attrs.antialias) return;  // nothing to gain
    } catch (e) { st.error = String(e); return; }
    R.render = fast;
  };
  const hook = () => {  // three.js hands the renderer to the scene's onBeforeRender
    const m = window.__viserMutable;
    if (!m || !m.scene || m.scene.__wavetrainHooked) return;
    m.scene.__wavetrainHooked = true;
    const scene = m.scene, before = scene.onBeforeRender;
    scene.onBeforeRender = function (renderer, ...rest) {
      install(renderer);
      return before.call(this, renderer, ...rest);
    };
    if (m.requestRender) m.requestRender();
  };
  st.set = (quality) => {
    window.__wavetrainQuality = st.quality = quality;
    const m = window.__viserMutable;
    if (m && m.requestRender) m.requestRender();
  };
  hook();
  setInterval(hook, 1000);
}
""" % {"fill": float(FILL_INTENSITY)}
"""Page script: in software WebGL, the 3D view is drawn without multisampling (and without
the environment map's image-based lighting).

viser (1.1.1) asks for an antialiased (4x multisampled) canvas; in software WebGL
(SwiftShader, llvmpipe: detected as viser does, from ``WEBGL_debug_renderer_info``) every
covered pixel then costs four samples. With render quality "auto" (or "fast") this script
makes three.js draw the scene into a render target without multisampling, the size of the
canvas, and copy that onto the canvas in one pass (with the renderer's tone mapping and
colour space, as three.js applies them on the canvas): edges are not antialiased, the rest
of the picture is the same. If the explorer lights the scene with the environment map (the
default), "fast" also takes it out of the scene (its image-based lighting costs ~0.6 us per
covered pixel there) and turns up the hemisphere fill light that the explorer keeps at
intensity 0 for this (``st.envOff``); "full" puts both back (the car with the environment
map: "full" 13-20 fps, "auto" 26-34; more in docs/explorer.md, Frame rate). Renders into
other targets (viser's ``get_render``), other scenes and WebXR pass through unchanged; any
error falls back to viser's drawing.
``window.__wavetrainRender`` says what the page does (``software``, ``gpu``, ``active``,
``frames``); :func:`render_quality_js` sets the quality. Sent by the explorer with
:func:`explorer.app.run_in_pages`; it looks for a new scene every second (a re-mounted
canvas)."""


def render_quality_js(quality: str) -> str:
    """Page script setting the render quality ("auto", "full", "fast") of
    :data:`FAST_RENDER_JS` (also for pages that load it later)."""
    if quality not in RENDER_QUALITIES:
        raise ValueError(f"render quality {quality!r}: one of {', '.join(RENDER_QUALITIES)}")
    q = json.dumps(quality)
    return (f"window.__wavetrainQuality = {q};"
            f" if (window.__wavetrainRender) window.__wavetrainRender.set({q});")


SOFTWARE_NOTICE_SECONDS = 8.0
SOFTWARE_NOTICE_JS = """
if (!window.__wavetrainNotice) {
  window.__wavetrainNotice = true;
  const TITLE = "Software WebGL rendering detected", t0 = performance.now();
  let seen = null;
  const timer = setInterval(() => {
    const now = performance.now();
    const box = Array.from(document.querySelectorAll(".mantine-Notification-root"))
        .find(n => (n.textContent || "").includes(TITLE));
    if (box && seen === null) seen = now;
    if (box && now - seen > %d) {
      const close = box.querySelector(".mantine-Notification-closeButton");
      if (close) close.click();
    }
    if ((seen === null && now - t0 > 60000) || (seen !== null && !box)) clearInterval(timer);
  }, 500);
}
""" % int(1000 * SOFTWARE_NOTICE_SECONDS)
"""Page script: viser's "Software WebGL rendering detected" notice closes by itself after
SOFTWARE_NOTICE_SECONDS (its close button, as the user would). It stays open until then
(it says why the view may be slow); afterwards it would keep covering the top of the 3D
view, which is narrow between the plots and the controls."""


# --------------------------------------------------------------------------------------
# mesh builders (pure numpy)


def cylinder(radius: float, width: float, n: int = 32, x0: float | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along x, centred at 0 (or from x0 to x0 + width). The caps have
    their own vertices, so the side shades smoothly and the caps flat."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    lo = -width / 2 if x0 is None else x0
    hi = lo + width
    ring = np.stack([np.zeros(n), radius * np.cos(a), radius * np.sin(a)], axis=1)
    v = np.concatenate([ring + (lo, 0, 0), ring + (hi, 0, 0),      # side
                        ring + (lo, 0, 0), ring + (hi, 0, 0),      # caps
                        [[lo, 0, 0], [hi, 0, 0]]])
    f = []
    c0, c1 = 4 * n, 4 * n + 1
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j, n + j), (i, n + j, n + i), (c0, 2 * n + j, 2 * n + i),
              (c1, 3 * n + i, 3 * n + j)]
    return v.astype(np.float32), np.array(f, dtype=np.uint32)


def linear_rgb(rgb: Any) -> np.ndarray:
    """sRGB colours (uint8, (..., 3)) as the linear values a batched mesh wants.

    viser gives per-instance colours to three.js as linear RGB (``Color.setRGB``), while
    a plain mesh's colour is taken as sRGB; without this a batched drum is drawn much
    paler than the same colour on a plain mesh."""
    c = np.asarray(rgb, float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.round(255.0 * lin).astype(np.uint8)


def tube(n: int = SHAFT_SIDES) -> tuple[np.ndarray, np.ndarray]:
    """An open unit tube along x from 0 to 1, radius 1, n sides (no caps): one shaft
    segment, scaled per instance. Smooth normals (each vertex on its ring)."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.zeros(n), np.cos(a), np.sin(a)], axis=1)
    v = np.concatenate([ring, ring + (1.0, 0.0, 0.0)])
    i = np.arange(n)
    j = (i + 1) % n
    f = np.concatenate([np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1)])
    return v.astype(np.float32), f.astype(np.uint32)


def stripe() -> tuple[np.ndarray, np.ndarray]:
    """The twist mark on a unit shaft segment (x 0..1, radius 1): a flat strip along its
    top, just above the surface (2 triangles)."""
    y, z = 0.25, 1.04
    v = np.array([(0, -y, z), (1, -y, z), (1, y, z), (0, y, z)], dtype=np.float32)
    return v, np.array([(0, 1, 2), (0, 2, 3)], dtype=np.uint32)


def mark() -> tuple[np.ndarray, np.ndarray]:
    """The rotation mark of a unit drum (x -0.5..0.5, radius 1): a dark bar from the
    axis to the rim on both faces, a flat quad just proud of each (4 triangles)."""
    y0, y1, z0, z1, x = -0.09, 0.09, -0.05, 0.97, 0.52
    v = np.array([(x, y0, z0), (x, y1, z0), (x, y1, z1), (x, y0, z1),
                  (-x, y0, z0), (-x, y1, z0), (-x, y1, z1), (-x, y0, z1)], dtype=np.float32)
    f = np.array([(0, 1, 2), (0, 2, 3), (4, 6, 5), (4, 7, 6)], dtype=np.uint32)
    return v, f


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """A unit icosahedron (12 vertices, 20 outward faces): a gear's contact ball."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
                  (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)],
                 float)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9),
                  (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2),
                  (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
                  (8, 6, 7), (9, 8, 1)])
    return v.astype(np.float32), f.astype(np.uint32)


def shaft_segments(shaft: geometry.ShaftGeom) -> int:
    """Segments drawn for a shaft (see SEGMENT_ASPECT)."""
    n = shaft.drawn_length / (SEGMENT_ASPECT * 2.0 * shaft.radius)
    return int(min(max(round(n), MIN_SEGMENTS), SEGMENTS))


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]
        ) -> tuple[np.ndarray, np.ndarray]:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
                  (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)], dtype=np.float32)
    f = np.array([(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
                  (2, 3, 7), (2, 7, 6), (1, 2, 6), (1, 6, 5), (0, 4, 7), (0, 7, 3)],
                 dtype=np.uint32)
    return v, f


def merge(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32)


def gear_outline(wheel: geometry.WheelGeom, clearance: float = 0.0) -> np.ndarray:
    """(y, z) outline of a toothed wheel: trapezoidal teeth (20 deg flanks), a tooth
    centred at ``wheel.phase``, each tooth thinned by clearance / 2 at the pitch circle.
    Four points a tooth (the root between two teeth is a straight chord). The reference
    the tooth instances (:func:`tooth_instances`) are tested against."""
    z, rp, ra, rf = wheel.teeth, wheel.pitch_radius, wheel.tip_radius, wheel.root_radius
    pitch = 2 * math.pi / z
    t_pitch = max(math.pi * rp / z - clearance / 2, 0.15 * math.pi * rp / z)  # arc at rp
    tan = math.tan(geometry.PRESSURE_ANGLE)

    def half(r: float) -> float:  # half angular thickness at radius r
        return max((t_pitch / 2 - (r - rp) * tan) / r, 0.02 * pitch)

    hr, ha = min(half(rf), 0.45 * pitch), half(ra)
    pts = []
    for k in range(z):
        c = wheel.phase + k * pitch
        for r, ang in ((rf, c - hr), (ra, c - ha), (ra, c + ha), (rf, c + hr)):
            pts.append((r * math.cos(ang), r * math.sin(ang)))
    return np.array(pts)


TOOTH_DEPTH = 1.0
"""How far [modules] the unit tooth reaches below the root circle, into its wheel's disc
(so no gap shows between a tooth and the disc's polygon: a DRUM_SIDES-gon lies up to
r (1 - cos(pi / DRUM_SIDES)) inside its circle, 0.5 modules for 116 teeth)."""
DRIVING_GEAR_COLOR = (200, 185, 110)
"""The driving ("from") wheel of a mesh, lighter than the driven one (KIND_COLORS)."""


def unit_tooth(depth: float = TOOTH_DEPTH) -> tuple[np.ndarray, np.ndarray]:
    """One tooth in units of the module, scaled per instance: x axial (-0.5..0.5: x the
    face width), y radial from the pitch circle (-1.25 - depth .. 1: the root circle at
    -1.25, the tip at +1, as :func:`geometry` sizes a wheel), z tangential; half
    thickness pi / 4 - y tan(20 deg) (the pitch thickness pi m / 2 and the 20 deg flanks
    of :func:`gear_outline`); z scaled by the thinning factor (see :func:`tooth_instances`).
    A closed trapezoid prism (8 vertices, 12 triangles), outward faces."""
    tan = math.tan(geometry.PRESSURE_ANGLE)
    y0, y1 = -1.25 - depth, 1.0
    h0, h1 = math.pi / 4 - y0 * tan, math.pi / 4 - y1 * tan
    v = np.array([(x, y, s * h) for x in (-0.5, 0.5) for y, h in ((y0, h0), (y1, h1))
                  for s in (-1.0, 1.0)], dtype=np.float32)
    # vertex index = 4 * (x > 0) + 2 * (tip) + (z > 0)
    f = np.array([(0, 3, 2), (0, 1, 3),      # x = -0.5 face
                  (4, 7, 5), (4, 6, 7),      # x = +0.5
                  (2, 7, 6), (2, 3, 7),      # tip
                  (0, 5, 1), (0, 4, 5),      # base (hidden in the disc)
                  (0, 6, 4), (0, 2, 6),      # flank z < 0
                  (1, 7, 3), (1, 5, 7)],     # flank z > 0
                 dtype=np.uint32)
    return v, f


def tooth_thinning(wheel: geometry.WheelGeom, clearance: float) -> float:
    """Tangential scale of a wheel's teeth: the drawn pitch thickness (thinned by
    clearance / 2, at least 15 %, as in :func:`gear_outline`) over the nominal pi m / 2."""
    nominal = math.pi * wheel.pitch_radius / wheel.teeth
    return max(nominal - clearance / 2, 0.15 * nominal) / nominal


def tooth_instances(wheels: list[tuple[geometry.WheelGeom, float]]) -> dict[str, np.ndarray]:
    """Every tooth of the wheels [(wheel, clearance)] as an instance of :func:`unit_tooth`:
    arrays over the teeth of ``wheel`` (index into `wheels`), ``angle`` (of the tooth
    centre at zero body angle: the wheel's phase + k 2 pi / z), ``centre`` and ``radius``
    (its wheel's centre and pitch radius) and ``scale`` (face width, module, module x
    :func:`tooth_thinning`). Pose them with :func:`tooth_poses`."""
    idx, ang, centre, radius, scale = [], [], [], [], []
    for i, (w, clearance) in enumerate(wheels):
        z = w.teeth
        m = w.module
        idx.append(np.full(z, i))
        ang.append(w.phase + 2 * math.pi * np.arange(z) / z)
        centre.append(np.tile(np.asarray(w.centre, float), (z, 1)))
        radius.append(np.full(z, w.pitch_radius))
        scale.append(np.tile((w.face_width, m, m * tooth_thinning(w, clearance)), (z, 1)))
    if not idx:
        e = np.zeros((0, 3))
        return {"wheel": np.zeros(0, int), "angle": np.zeros(0), "centre": e,
                "radius": np.zeros(0), "scale": e}
    return {"wheel": np.concatenate(idx), "angle": np.concatenate(ang),
            "centre": np.concatenate(centre), "radius": np.concatenate(radius),
            "scale": np.concatenate(scale)}


def tooth_poses(teeth: dict[str, np.ndarray], wheel_angles: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(wxyz (N, 4), positions (N, 3)) of the tooth instances with wheel i turned by
    ``wheel_angles[i]`` [rad] about +x: each tooth sits on its pitch point, its local y
    radial."""
    a = teeth["angle"] + np.asarray(wheel_angles, float)[teeth["wheel"]]
    r = teeth["radius"]
    pos = teeth["centre"] + np.stack([np.zeros_like(a), r * np.cos(a), r * np.sin(a)], 1)
    return qx(a), pos


def qx(angles: np.ndarray | float) -> np.ndarray:
    """Quaternions (wxyz) of rotations by `angles` about +x."""
    a = np.asarray(angles, float) / 2
    return np.stack([np.cos(a), np.sin(a), np.zeros_like(a), np.zeros_like(a)], axis=-1)


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p q (wxyz, broadcasting)."""
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def q_from_x(direction: np.ndarray) -> np.ndarray:
    """Quaternion turning +x onto `direction`."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, d))
    if c > 1 - 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    if c < -1 + 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = np.cross(x, d)
    axis /= np.linalg.norm(axis)
    h = math.acos(c) / 2
    return np.array([math.cos(h), *(math.sin(h) * axis)])


# --------------------------------------------------------------------------------------
# camera framing (pure)

VIEW_FOV = math.radians(40.0)
"""Vertical field of view of the 3D view (viser's default 75 deg distorts a long driveline)."""
FRAME_GRACE = 1.5
"""Seconds after a framing during which a tab's camera reports are not taken as a user
move (see DrivelineScene._on_camera)."""
FRAME_FILL = 0.9
"""Fraction of the canvas half-width / half-height the framed driveline may fill."""


def view_angles(aspect: float) -> tuple[float, float]:
    """(azimuth, elevation) [rad] of the camera seen from the driveline: from the front
    (-y), the driven end (-x) and above. The driveline runs along +x; the narrower the
    canvas, the more it is seen along its length and from above, so that it runs up the
    screen diagonally and fills a tall canvas instead of a thin band across it."""
    a = min(max((aspect - 0.45) / (2.0 - 0.45), 0.0), 1.0)  # 0: tall canvas, 1: wide
    azimuth = math.radians(-162.0 + 47.0 * a)
    elevation = math.radians(40.0 - 16.0 * a)
    return azimuth, elevation


def frame_points(lay: geometry.Layout) -> np.ndarray:
    """Points that must be in view: the corners of every element's box and every label
    anchor (with a little room above it for the text)."""
    pts = []
    for b in lay.boxes():
        lo, hi = b.lo, b.hi
        for ix in (0, 1):
            for iy in (0, 1):
                for iz in (0, 1):
                    pts.append((lo[0] if ix == 0 else hi[0], lo[1] if iy == 0 else hi[1],
                                lo[2] if iz == 0 else hi[2]))
    for name in lay.element_names():
        position, anchor = lay.label(name)
        room = 0.03 if anchor.startswith("bottom") else -0.03  # the text above / below
        pts.append(np.asarray(position) + (0.0, 0.0, room))
    return np.asarray(pts, float)


def camera_view(points: np.ndarray, aspect: float, fov: float = VIEW_FOV,
                azimuth: float | None = None, elevation: float | None = None,
                fill: float = FRAME_FILL) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at point) that shows every point in a perspective view of
    vertical field of view `fov` on a canvas of width / height `aspect`, from the
    direction (`azimuth`, `elevation`) (default: :func:`view_angles`), as close as
    possible: the points fill `fill` of the half-width or the half-height, centred.

    Solved exactly: with the camera at distance D behind the look-at point and shifted
    by s sideways, a point at (x, y, depth z) in the camera frame is inside when
    |x - s_x| <= (D + z) tan_h and |y - s_y| <= (D + z) tan_v; the least D over s is
    a convex 1-D problem per screen axis.
    """
    pts = np.asarray(points, float)
    if azimuth is None or elevation is None:
        azimuth, elevation = view_angles(aspect)
    back = np.array([math.cos(elevation) * math.cos(azimuth),
                     math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    forward = -back
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    rel = pts - centre
    x, y, z = rel @ right, rel @ up, rel @ forward
    tan_v = math.tan(fov / 2) * fill
    tan_h = tan_v * aspect

    def need(coord: np.ndarray, tan: float, shift: float) -> float:
        return float(np.max(np.abs(coord - shift) / tan - z))

    def best_shift(coord: np.ndarray, tan: float) -> float:
        lo, hi = float(coord.min()), float(coord.max())
        for _ in range(80):  # ternary search: need() is convex in the shift
            m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            if need(coord, tan, m1) <= need(coord, tan, m2):
                hi = m2
            else:
                lo = m1
        return (lo + hi) / 2

    sx, sy = best_shift(x, tan_h), best_shift(y, tan_v)
    dist = max(need(x, tan_h, sx), need(y, tan_v, sy), 1e-3)
    dist = max(dist, float(np.max(-z)) + 0.05)  # the camera stays outside the points

    depth = dist + z

    def centred(coord: np.ndarray) -> float:
        # the shift that puts the points' screen extremes symmetric about the centre
        # (the sum of the extremes decreases monotonically with the shift: bisection)
        lo, hi = float(coord.min()), float(coord.max())
        for _ in range(60):
            mid = (lo + hi) / 2
            ndc = (coord - mid) / depth
            if ndc.max() + ndc.min() > 0:
                lo = mid
            else:
                hi = mid
        return (lo + hi) / 2

    sx, sy = centred(x), centred(y)
    look_at = centre + sx * right + sy * up
    return look_at - dist * forward, look_at


# --------------------------------------------------------------------------------------
# the scene


class DrivelineScene:
    """The driveline drawn in ``server.scene`` (shared by every browser tab).

    Args:
        scene: ``server.scene``.
        server: the ``viser.ViserServer`` (for ``atomic()`` and the camera; default: the
            scene's owner).
        envmap: light the scene with viser's environment map (image-based lighting; slow
            in software WebGL) instead of a hemisphere light. Off by default: the scene
            turns the environment map off.
    """

    def __init__(self, scene: viser.SceneApi, server: Any = None, *, envmap: bool = False
                 ) -> None:
        self._scene = scene
        self._server = server if server is not None else getattr(scene, "_owner", None)
        self.driveline: Any = None
        self.layout: geometry.Layout | None = None
        self.on_pick: Callable[..., None] | None = None
        self.on_result: Callable[[Any, Any], None] | None = None
        """Called by :meth:`update` with (driveline, result) (the playback hooks in here)."""
        self.on_show: Callable[[Any], None] | None = None
        """Called by :meth:`show` with the new driveline."""
        self._lock = threading.RLock()
        self._bodies: dict[str, Any] = {}
        """Gear body name -> its node (round bodies are instances of batched meshes)."""
        self._round: list[str] = []
        self._geared: list[str] = []
        self._cranks: list[str] = []
        self._drums: Any = None
        self._marks: Any = None
        self._pins: Any = None
        self._drawn_marks: np.ndarray | None = None
        self._body_index: dict[str, int] = {}
        self._drum_parts: list[tuple[Any, Any, Any, Any]] = []
        """(position, wxyz, scale, colour) of each instance of the drums mesh."""
        self._drum_static_q = np.zeros((0, 4))
        self._tooth_mesh: Any = None
        self._teeth: dict[str, np.ndarray] = {}
        self._wheel_body: list[str] = []
        """Body of each toothed wheel (the order of the wheel and tooth instances)."""
        self._wheel_drawn: np.ndarray | None = None
        self._labels: list[Any] = []
        self._contact_mesh: Any = None
        self._contact_state: dict[str, int] = {}
        """Gear mesh -> contact state drawn (1 drive flank, -1 coast flank, 0 gap), in
        the order of the contact mesh's instances."""
        self._shaft_mesh: Any = None
        self._stripe_mesh: Any = None
        self._seg: dict[str, slice] = {}
        self._frames = 0
        self._drawn: dict[str, float] = {}
        self._clearance_amp = 1.0
        self._labels_visible = True
        self._selection: Any = None
        self._aspect = 1.0
        self._framed: dict[int, tuple[np.ndarray, np.ndarray, float, float]] = {}
        """Client id -> (position, look-at, aspect, time) of the framing it was given, while
        the user has not moved the camera."""
        self.camera: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        """(position, look_at) of the initial camera."""
        scene.set_up_direction("+z")
        self._light(envmap)
        if self._server is not None and hasattr(self._server, "on_client_connect"):
            self._server.on_client_connect(self._on_connect)

    def _light(self, envmap: bool) -> None:
        """Two directional lights (viser's defaults) without shadow maps, and a hemisphere
        fill light instead of the environment map: unless `envmap`, at FILL_INTENSITY;
        with it, at 0 (the pages that draw without the environment map, FAST_RENDER_JS,
        turn it up).

        Measured in headless Chromium on SwiftShader (software WebGL, 2 cores): image-based
        lighting from the environment map costs about 0.6 us per covered pixel (a
        canvas-filling standard-material plane: 94 ms per frame with it, 27 ms without), the
        hemisphere light nothing measurable; a shadow pass per light per frame is what
        costs the frame rate once things move.
        """
        sc = self._scene
        sc.configure_default_lights(enabled=True, cast_shadow=False)
        if not envmap:
            sc.configure_environment_map(None)
        # with the environment map at intensity 0: FAST_RENDER_JS turns it up in the pages
        # that draw without the environment map (software WebGL)
        sc.add_light_hemisphere("/lights/fill", sky_color=FILL_SKY, ground_color=FILL_GROUND,
                                intensity=0.0 if envmap else FILL_INTENSITY,
                                position=(0.0, 0.0, 1.0))

    # -- building ------------------------------------------------------------------------
    def show(self, driveline: Any) -> None:
        """Draw `driveline` (replacing the previous one)."""
        lay = geometry.layout(driveline)
        with self._lock:
            old = self.layout
            reframe = old is None or sorted(old.element_names()) != sorted(lay.element_names())
            self.driveline, self.layout = driveline, lay
            if reframe:  # another driveline: its default (a parameter change keeps it)
                self._labels_visible = len(lay.element_names()) <= LABELS_MAX
            sc = self._scene
            sc.remove_by_name("/driveline")
            self._bodies.clear()
            self._drawn.clear()
            self._drums = self._marks = self._pins = None
            self._drawn_marks = None
            self._tooth_mesh = None
            self._drum_parts = []
            self._wheel_drawn = None
            self._labels.clear()
            self._contact_state.clear()
            self._selection = None
            self._body_index = {b.name: i for i, b in enumerate(driveline.bodies)}
            lo, hi = lay.bounds()
            sc.add_frame("/driveline", show_axes=False)
            self._add_ground(lo, hi)
            self._add_bodies(lay)
            self._add_shafts(lay)
            for c in lay.connectors.values():
                self._add_connector(c)
            self._add_drums()
            self._add_contacts(lay)
            if self._labels_visible:
                self._add_labels(lay)
        self._set_camera(reframe)
        if self.on_show is not None:
            self.on_show(driveline)

    def _add_contacts(self, lay: geometry.Layout) -> None:
        """The contact balls on the pitch points: instances of one batched mesh, one draw
        call. In software WebGL a draw call costs ~2 ms of the page's GPU process a frame
        whatever it draws (hiding the car's three separate balls, a few hundred pixels,
        saved 5-8 ms a frame in 3 of 3 A/B pairs; its six wheel meshes, 12 ms)."""
        self._contact_mesh = None
        gears = list(lay.gears.values())
        for g in gears:
            self._contact_state[g.name] = 1
        if not gears:
            return
        v, f = icosahedron()
        r = [max(0.6 * g.wheel_from.module, 0.004) for g in gears]
        self._contact_mesh = self._scene.add_batched_meshes_simple(
            "/driveline/contacts", v, f,
            batched_wxyzs=np.tile((1.0, 0.0, 0.0, 0.0), (len(gears), 1)),
            batched_positions=np.array([g.pitch_point for g in gears]),
            batched_scales=np.array([(x, x, x) for x in r]),
            batched_colors=linear_rgb([CONTACT_COLORS[1]] * len(gears)), lod="off",
            flat_shading=True, cast_shadow=False, receive_shadow=False)
        self._contact_mesh.on_click(self._ray_pick)

    def _add_ground(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """A floor under the driveline: lines every GROUND_CELL metres.

        Drawn as line segments, not viser's grid: the grid is a shader on a plane that
        covers most of the canvas seen from above, and every covered pixel costs in
        software WebGL; lines cost only the pixels they draw."""
        margin = GROUND_MARGIN
        x0, x1 = float(lo[0]) - margin, float(hi[0]) + margin
        y0, y1 = float(lo[1]) - margin, float(hi[1]) + margin
        z = float(lo[2]) - 0.05
        if GROUND == "grid":
            self._scene.add_grid("/driveline/ground", width=x1 - x0, height=y1 - y0,
                                 cell_size=GROUND_CELL, shadow_opacity=0.0,
                                 position=((x0 + x1) / 2, (y0 + y1) / 2, z))
            return
        if GROUND != "lines":
            return
        xs = np.arange(math.floor(x0 / GROUND_CELL), math.ceil(x1 / GROUND_CELL) + 1) * GROUND_CELL
        ys = np.arange(math.floor(y0 / GROUND_CELL), math.ceil(y1 / GROUND_CELL) + 1) * GROUND_CELL
        segs = [((x, ys[0], z), (x, ys[-1], z)) for x in xs]
        segs += [((xs[0], y, z), (xs[-1], y, z)) for y in ys]
        major = [abs(v / GROUND_MAJOR - round(v / GROUND_MAJOR)) < 1e-6 for v in (*xs, *ys)]
        colors = np.array([[GROUND_MAJOR_COLOR] * 2 if m else [GROUND_COLOR] * 2 for m in major],
                          np.uint8)
        self._scene.add_line_segments("/driveline/ground", np.array(segs, np.float32), colors,
                                      thickness=1.0, thickness_units="screen")

    def _add_bodies(self, lay: geometry.Layout) -> None:
        """Round bodies (discs, drums, cranks, the vehicle) as instances of three batched
        meshes (drums, their rotation marks, crank pins): three draw calls and three
        arrays per frame however many bodies. Gear bodies are nodes (their toothed
        wheels differ); their marks are instances of the mark mesh. Fixed bodies are
        static blocks."""
        sc = self._scene
        self._round = [b.name for b in lay.bodies.values()
                       if b.kind not in ("gear", "fixed")]
        self._geared = [b.name for b in lay.bodies.values() if b.kind == "gear"]
        self._cranks = [n for n in self._round
                        if lay.bodies[n].kind == "crank" and lay.bodies[n].crank_radius > 0]
        for b in lay.bodies.values():
            if b.kind == "fixed":
                v, f = box((-b.width / 2, -b.radius, -b.radius), (b.width / 2, b.radius, b.radius))
                h = self._mesh(f"/driveline/fixed/{b.name}", v, f, color=KIND_COLORS["fixed"],
                               position=b.position)
                self._clickable(h, b.name)
            elif b.kind == "gear":  # a node (its pose is read by the tests), no mesh
                self._bodies[b.name] = sc.add_frame(f"/driveline/bodies/{b.name}",
                                                    show_axes=False, position=b.position)
        self._drum_parts = [(b.position, (1.0, 0.0, 0.0, 0.0), (b.width, b.radius, b.radius),
                             KIND_COLORS.get(b.kind, (150, 150, 150)))
                            for b in (lay.bodies[n] for n in self._round)]
        self._add_wheels(lay)
        # marks: round bodies (scaled like their drum), and the first wheel of gear bodies
        marks = [(lay.bodies[n].position, (lay.bodies[n].width, lay.bodies[n].radius,
                                           lay.bodies[n].radius)) for n in self._round]
        for n in self._geared:
            w = lay.wheels(n)[0]
            r = min(x.root_radius for x in lay.wheels(n))
            marks.append((w.centre, (w.face_width, r, r)))
        if marks:
            v, f = mark()
            self._marks = sc.add_batched_meshes_simple(
                "/driveline/marks", v, f, batched_wxyzs=np.tile((1.0, 0, 0, 0), (len(marks), 1)),
                batched_positions=np.array([m[0] for m in marks]),
                batched_scales=np.array([m[1] for m in marks]),
                batched_colors=linear_rgb(MARK_COLOR),
                lod="off", cast_shadow=False, receive_shadow=False)
            self._marks.on_click(self._ray_pick)
        if self._cranks:
            bs = [lay.bodies[n] for n in self._cranks]
            self._pin_centre = np.array([b.position for b in bs])
            rr = np.array([min(b.crank_radius, 0.85 * b.radius) for b in bs])
            ph = np.array([b.crank_phase for b in bs])
            self._pin_offset = np.stack([np.zeros(len(bs)), rr * np.cos(ph), rr * np.sin(ph)], 1)
            v, f = cylinder(1.0, 1.0, 8)
            self._pins = sc.add_batched_meshes_simple(
                "/driveline/pins", v, f, batched_wxyzs=np.tile((1.0, 0, 0, 0), (len(bs), 1)),
                batched_positions=self._pin_centre + self._pin_offset,
                batched_scales=np.array([(1.6 * b.width, 0.22 * b.radius, 0.22 * b.radius)
                                         for b in bs]),
                batched_colors=linear_rgb(PIN_COLOR), lod="off", cast_shadow=False,
                receive_shadow=False)
            self._pins.on_click(self._ray_pick)

    def _add_drums(self) -> None:
        """Every cylinder of the scene in one draw call: instances of one unit cylinder -
        the round bodies first (instance i = self._round[i], turned every frame), then the
        static ones: the gear wheels' discs, the couplings' and tyres' cylinders."""
        parts = self._drum_parts
        if not parts:
            return
        self._drum_static_q = np.array([p[1] for p in parts[len(self._round):]]).reshape(-1, 4)
        v, f = cylinder(1.0, 1.0, DRUM_SIDES)
        self._drums = self._scene.add_batched_meshes_simple(
            "/driveline/drums", v, f, batched_wxyzs=np.array([p[1] for p in parts]),
            batched_positions=np.array([p[0] for p in parts]),
            batched_scales=np.array([p[2] for p in parts]),
            batched_colors=linear_rgb([p[3] for p in parts]),
            lod="off", cast_shadow=False, receive_shadow=False)
        self._drums.on_click(self._ray_pick)

    def _mesh(self, name: str, v: np.ndarray, f: np.ndarray, **kw: Any) -> Any:
        kw.setdefault("cast_shadow", False)
        kw.setdefault("receive_shadow", False)
        return self._scene.add_mesh_simple(name, v, f, **kw)

    def _wheels(self) -> list[tuple[geometry.WheelGeom, float, bool]]:
        """Every toothed wheel: (wheel, drawn clearance, driving), in gear-mesh order."""
        return [(w, self._clearance(g), side == "from") for g in self.layout.gears.values()
                for side, w in (("from", g.wheel_from), ("to", g.wheel_to))]

    def _add_wheels(self, lay: geometry.Layout) -> None:
        """All toothed wheels in two draw calls: their discs (root circle, face width) as
        instances of the drums' unit cylinder, all their teeth as instances of one unit tooth
        (:func:`tooth_instances`). In software WebGL a draw call costs ~2 ms of the
        page's frame whatever it draws: one mesh per wheel cost the car ~12 ms."""
        self._tooth_mesh = None
        self._wheel_drawn = None
        wheels = self._wheels()
        if not wheels:
            return
        self._wheel_body = [w.body for w, _, _ in wheels]
        colors = [DRIVING_GEAR_COLOR if driving else KIND_COLORS["gear"]
                  for _, _, driving in wheels]
        for (w, _, _), color in zip(wheels, colors):  # the discs: instances of the drums
            self._drum_parts.append((w.centre, (1.0, 0.0, 0.0, 0.0),
                                     (w.face_width, w.root_radius, w.root_radius), color))
        self._teeth = tooth_instances([(w, c) for w, c, _ in wheels])
        q, pos = tooth_poses(self._teeth, np.zeros(len(wheels)))
        tv, tf = unit_tooth()
        self._tooth_mesh = self._scene.add_batched_meshes_simple(
            "/driveline/teeth", tv, tf, batched_wxyzs=q, batched_positions=pos,
            batched_scales=self._teeth["scale"],
            batched_colors=linear_rgb(colors)[self._teeth["wheel"]], lod="off",
            flat_shading=True, cast_shadow=False, receive_shadow=False)
        self._tooth_mesh.on_click(self._ray_pick)

    def _clearance(self, g: geometry.GearGeom) -> float:
        """Tooth clearance drawn at the pitch circle: backlash x amplification (capped)."""
        c = self._clearance_amp * g.backlash / math.cos(geometry.PRESSURE_ANGLE)
        return min(c, 0.6 * math.pi * g.wheel_from.module / 2)

    def set_backlash_amplification(self, amplification: float) -> None:
        """Redraw the teeth with the gap = backlash x `amplification` (when it changed)."""
        with self._lock:
            if self.layout is None or not self.layout.gears:
                self._clearance_amp = amplification
                return
            old = self._clearance_amp
            self._clearance_amp = amplification
            if old > 0 and amplification > 0 and abs(math.log(amplification / old)) < 0.05:
                return
            if self._tooth_mesh is not None:  # the teeth's thinning only
                self._teeth = tooth_instances([(w, c) for w, c, _ in self._wheels()])
                self._tooth_mesh.batched_scales = self._teeth["scale"]

    def _add_shafts(self, lay: geometry.Layout) -> None:
        sc = self._scene
        self._seg.clear()
        pos, base, scales = [], [], []
        k = 0
        for s in lay.shafts.values():
            a, b = np.asarray(s.start), np.asarray(s.end)
            d = b - a
            q = q_from_x(d)
            n = shaft_segments(s)
            for i in range(n):
                pos.append(a + d * i / n)
                base.append(q)
                scales.append((s.drawn_length / n, s.radius, s.radius))
            self._seg[s.name] = slice(k, k + n)
            k += n
        if not pos:
            self._shaft_mesh = self._stripe_mesh = None
            return
        self._seg_base = np.array(base)
        self._seg_pos = np.array(pos)
        self._seg_scale = np.array(scales)
        v, f = tube()
        self._shaft_mesh = sc.add_batched_meshes_simple(
            "/driveline/shafts", v, f, batched_wxyzs=self._seg_base,
            batched_positions=self._seg_pos, batched_scales=self._seg_scale,
            batched_colors=np.tile(linear_rgb(colormap(0.0)), (k, 1)), lod="off",
            cast_shadow=False, receive_shadow=False)
        sv, sf = stripe()
        self._stripe_mesh = sc.add_batched_meshes_simple(
            "/driveline/shaft_stripes", sv, sf, batched_wxyzs=self._seg_base,
            batched_positions=self._seg_pos, batched_scales=self._seg_scale,
            batched_colors=linear_rgb(MARK_COLOR), lod="off", cast_shadow=False,
            receive_shadow=False)
        for h in (self._shaft_mesh, self._stripe_mesh):
            h.on_click(self._ray_pick)

    def segments(self, shaft: str) -> int:
        """Segments drawn for `shaft` (the pose needs its angle at segments + 1 points)."""
        sl = self._seg[shaft]
        return sl.stop - sl.start

    def _add_connector(self, c: geometry.ConnectorGeom) -> None:
        """A coupling (an elastic element between two flanges) or a tyre (a dark ring pair)
        as cylinders, instances of the drums mesh; a joint (a cross between two forks) as
        a mesh of its own."""
        a, b = np.asarray(c.start), np.asarray(c.end)
        d = b - a
        length = float(np.linalg.norm(d))
        q = tuple(q_from_x(d))
        color = CONNECTOR_COLORS.get(c.kind)
        if c.kind in ("spring", "coupling"):
            if c.kind == "spring":  # (radius, x0, width) as fractions of radius, length
                parts = ((1.0, 0.0, 0.35), (0.7, 0.0, 1.0), (1.0, 0.65, 0.35))
            else:
                parts = ((1.0, 0.0, 1.0), (1.25, 0.4, 0.2))
            u = d / length if length > 0 else np.array([1.0, 0.0, 0.0])
            for r, x0, w in parts:
                self._drum_parts.append((a + u * length * (x0 + w / 2), q,
                                         (w * length, r * c.radius, r * c.radius), color))
            return
        r = c.radius
        v, f = merge(box((0.3 * length, -r, -0.2 * r), (0.7 * length, r, 0.2 * r)),
                     box((0.3 * length, -0.2 * r, -r), (0.7 * length, 0.2 * r, r)),
                     cylinder(0.4 * r, length, 8, x0=0.0))
        h = self._mesh(f"/driveline/connectors/{c.name}", v, f, color=color,
                       position=c.start, wxyz=q)
        self._clickable(h, c.name)

    def _clickable(self, handle: Any, name: str) -> None:
        handle.on_click(lambda ev, name=name: self._picked(name, getattr(ev, "client", None)))

    def _ray_pick(self, ev: Any) -> None:
        if self.layout is None:
            return
        name = geometry.pick(self.layout, ev.ray_origin, ev.ray_direction)
        if name is not None:
            self._picked(name, ev.client)

    def _picked(self, name: str, client: Any) -> None:
        if self.on_pick is not None:
            self.on_pick(name, client)

    def highlight(self, name: str) -> None:
        """Draw a magenta wire box around element `name`."""
        if self.layout is None:
            return
        boxes = [b for b in self.layout.boxes() if b.name == name]
        if not boxes:
            return
        lo = np.min([b.lo for b in boxes], axis=0) - 0.01
        hi = np.max([b.hi for b in boxes], axis=0) + 0.01
        v, f = box(tuple(lo), tuple(hi))
        self._selection = self._mesh("/driveline/selection", v, f,
                                                      color=SELECT_COLOR, wireframe=True)

    @property
    def labels_visible(self) -> bool:
        return self._labels_visible

    def clear_selection(self) -> None:
        """Remove the box around the selected element (if any)."""
        with self._lock:
            if self._selection is not None:
                self._selection.remove()
                self._selection = None

    def _add_labels(self, lay: geometry.Layout) -> None:
        for name in lay.element_names():
            position, anchor = lay.label(name)
            self._labels.append(self._scene.add_label(
                f"/driveline/labels/{name}", name, position=position,
                anchor=anchor, font_screen_scale=0.7))

    def show_labels(self, visible: bool) -> None:
        """Element names on or off. Off removes the label nodes instead of hiding them:
        viser draws all labels of a scene as instanced quads, and hidden ones still cost
        software WebGL (the car's 40 hidden labels, 275 glyph quads: ~7 ms of a ~55 ms
        frame, synchronous renders timed in the page)."""
        self._labels_visible = visible
        with self._lock:
            if visible and not self._labels and self.layout is not None:
                self._add_labels(self.layout)
            elif not visible:
                for h in self._labels:
                    try:
                        h.remove()
                    except Exception:
                        pass
                self._labels.clear()

    def frame(self, client: Any = None) -> None:
        """Point the camera of `client` (default: every open tab) at the whole driveline,
        as a new page gets it (and keep it framed while its canvas changes size)."""
        with self._lock:
            if client is not None:
                clients = [client]
            else:
                try:
                    clients = list(self._server.get_clients().values())
                except Exception:
                    clients = []
            for c in clients:
                self._frame(c)

    def _frame(self, client: Any) -> None:
        """Point `client`'s camera at the whole driveline (for its canvas aspect)."""
        lay = self.layout
        if lay is None:
            return
        try:
            aspect = float(client.camera.aspect)
        except Exception:
            return
        position, look_at = camera_view(frame_points(lay), aspect)
        client.camera.fov = VIEW_FOV
        client.camera.position = tuple(position)  # moves look_at along; then set it
        client.camera.look_at = tuple(look_at)
        self._framed[client.client_id] = (position, look_at, aspect, time.monotonic())

    def _on_connect(self, client: Any) -> None:
        with self._lock:
            self._aspect = float(getattr(client.camera, "aspect", self._aspect))
            self._frame(client)
            self._set_initial_camera()
        client.camera.on_update(self._on_camera)

    def _on_camera(self, camera: Any) -> None:
        """A tab's camera moved or its canvas changed size: while the camera is still where
        :meth:`_frame` put it, frame again for the new aspect (the first camera message
        of a page comes before its panels are laid out, with the window's aspect)."""
        client = camera.client
        with self._lock:
            framed = self._framed.get(client.client_id)
            if framed is None:
                return
            position, look_at, aspect, when = framed
            scale = float(np.linalg.norm(position - look_at))
            # Reports sent before the page applied the framing (and, while the position
            # and look-at messages are applied one after the other, one in between) can
            # arrive after it: a camera elsewhere counts as moved by the user only once
            # the framing is FRAME_GRACE seconds old.
            if np.linalg.norm(camera.position - position) > 1e-3 * scale:
                if time.monotonic() - when > FRAME_GRACE:
                    del self._framed[client.client_id]  # the user moved it: leave it alone
                return
            if abs(camera.aspect / aspect - 1.0) > 0.01:
                self._aspect = float(camera.aspect)
                self._frame(client)
                self._set_initial_camera()

    def _set_initial_camera(self) -> None:
        """The camera of new tabs and of viser's "reset view": framed for the last seen
        canvas aspect."""
        if self.layout is None:
            return
        position, look_at = camera_view(frame_points(self.layout), self._aspect)
        self.camera = (tuple(position), tuple(look_at))
        server = self._server
        if server is None:
            return
        try:
            server.initial_camera.fov = VIEW_FOV
            server.initial_camera.position = tuple(position)
            server.initial_camera.look_at = tuple(look_at)
        except Exception:
            pass

    def _set_camera(self, reframe: bool) -> None:
        """Initial camera for the current layout; with `reframe`, also move every open
        tab's camera (a new driveline; a parameter change keeps the user's view)."""
        self._set_initial_camera()
        if not reframe or self._server is None:
            return
        try:
            clients = list(self._server.get_clients().values())
        except Exception:
            return
        for client in clients:
            try:
                self._frame(client)
            except Exception:
                pass

    # -- animation ------------------------------------------------------------------------
    def _atomic(self) -> Any:
        if self._server is not None and hasattr(self._server, "atomic"):
            return self._server.atomic()
        import contextlib

        return contextlib.nullcontext()

    def _apply(self, body_angles: np.ndarray, shaft_angles: dict[str, np.ndarray],
               shaft_values: dict[str, np.ndarray] | None, contacts: dict[str, float] | None
               ) -> None:
        """Pose: drawn body angles (per driveline body), angles at segments + 1 points of
        each shaft, colour values in [0, 1] at the same points, gear contact states."""
        lay = self.layout
        with self._lock, self._atomic():
            drawn = {n: lay.bodies[n].sign * float(body_angles[self._body_index[n]])
                     for n in (*self._round, *self._geared)}
            for name in self._geared:  # gear bodies: one node each
                a = drawn[name]
                if abs(a - self._drawn.get(name, math.inf)) > 2e-4:  # else nothing to send
                    self._drawn[name] = a
                    self._bodies[name].wxyz = (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
            if self._tooth_mesh is not None:
                wa = np.array([drawn[n] for n in self._wheel_body])
                if self._wheel_drawn is None or np.max(np.abs(wa - self._wheel_drawn)) > 2e-4:
                    self._wheel_drawn = wa
                    q, pos = tooth_poses(self._teeth, wa)
                    self._tooth_mesh.batched_wxyzs = q
                    self._tooth_mesh.batched_positions = pos
            marks = [drawn[n] for n in (*self._round, *self._geared)]
            if marks and (self._drawn_marks is None
                          or np.max(np.abs(np.subtract(marks, self._drawn_marks))) > 2e-4):
                self._drawn_marks = np.asarray(marks)
                q = qx(self._drawn_marks)
                self._marks.batched_wxyzs = q
                if self._drums is not None:
                    self._drums.batched_wxyzs = np.concatenate(
                        [q[:len(self._round)], self._drum_static_q])
                if self._pins is not None:
                    ang = np.array([drawn[n] for n in self._cranks])
                    c, s_ = np.cos(ang), np.sin(ang)
                    off = self._pin_offset
                    rotated = np.stack([off[:, 0], c * off[:, 1] - s_ * off[:, 2],
                                        s_ * off[:, 1] + c * off[:, 2]], 1)
                    self._pins.batched_wxyzs = qx(ang)
                    self._pins.batched_positions = self._pin_centre + rotated
            if self._shaft_mesh is not None and shaft_angles:
                seg = np.zeros(len(self._seg_base))
                for name, sl in self._seg.items():
                    ang = shaft_angles.get(name)
                    if ang is None:
                        continue
                    sign = lay.bodies[lay.shafts[name].from_].sign
                    seg[sl] = sign * 0.5 * (ang[:-1] + ang[1:])
                q = qmul(self._seg_base, qx(seg))
                self._shaft_mesh.batched_wxyzs = q
                self._stripe_mesh.batched_wxyzs = q
                self._frames += 1
                if shaft_values is not None:
                    vals = np.zeros(len(self._seg_base))
                    for name, sl in self._seg.items():
                        if name in shaft_values:
                            v = shaft_values[name]
                            vals[sl] = 0.5 * (v[:-1] + v[1:])
                    self._shaft_mesh.batched_colors = linear_rgb(colormap(vals))
            if contacts and self._contact_mesh is not None:
                changed = False
                for g, c in contacts.items():
                    state = int(np.sign(round(c)))
                    if g in self._contact_state and self._contact_state[g] != state:
                        self._contact_state[g] = state
                        changed = True
                if changed:
                    self._contact_mesh.batched_colors = linear_rgb(
                        [CONTACT_COLORS[st] for st in self._contact_state.values()])

    def pose(self, motion: Any, t: float, amplification: float, *,
             oscillation_only: bool = False) -> np.ndarray:
        """Pose the scene at time t of a :class:`~explorer.playback.Motion`; returns the
        drawn body angles [rad] (driveline body order, before the drawn sense of rotation)."""
        if self.layout is None or motion.driveline.name != getattr(self.driveline, "name", None):
            return np.zeros(0)
        body = amplification * motion.bodies(t, oscillation_only)
        colour = (self._frames + 1) % COLOR_EVERY == 1 or COLOR_EVERY == 1
        counts = {name: self.segments(name) + 1 for name in self._seg}
        angles, tau = motion.along_shafts(t, counts, oscillation_only=oscillation_only,
                                          stress=colour)
        shafts = {name: amplification * a for name, a in angles.items()}
        values = ({name: np.abs(v) / motion.torque_scale for name, v in tau.items()}
                  if colour else None)
        contacts = {g: motion.contact(g, t) for g in motion.gears}
        self._apply(body, shafts, values, contacts)
        return body

    def pose_mode(self, mode: Any, wall: float) -> np.ndarray:
        """Pose a :class:`~explorer.playback.ModeMotion` at wall-clock time `wall`."""
        if self.layout is None:
            return np.zeros(0)
        body = mode.bodies(wall)
        shafts, values = {}, {}
        strains = {name: mode.strain(name, self.segments(name) + 1) for name in self._seg}
        peak = max([float(np.max(v)) for v in strains.values()] + [1e-300])
        for name in self._seg:
            shafts[name] = mode.shaft(name, wall, self.segments(name) + 1)
            values[name] = strains[name] / peak
        self._apply(body, shafts, values, None)
        return body

    def update(self, result: Any) -> None:
        """A new complete result is on screen: hand it to the playback (if any)."""
        if result is None:
            return
        d = getattr(result, "driveline", None) or self.driveline
        if d is not None and d != self.driveline:  # parameters changed: redraw (sizes)
            self.show(d)
        if self.on_result is not None:
            self.on_result(d, result)

    def body_pose_ref(self, body: str) -> tuple[str, int | None]:
        """Where the page holds the drawn rotation of `body`: (scene node, instance index)
        - a gear body is a node (index None: the node's ``wxyz``), a round body is
        instance `index` of the batched drum mesh ``/driveline/drums``."""
        if body in self._bodies:
            return f"/driveline/bodies/{body}", None
        return "/driveline/drums", self._round.index(body)
