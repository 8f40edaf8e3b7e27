"""An interactive 3D page of a packing: one self-contained HTML file that steps through an arrival order.

:func:`write_view` writes the container and each placed item (its own mesh at
its pose, as in :mod:`anyorder.scene`) into one HTML page with a small WebGL
renderer written here, so the page needs no network, no package and no
build step and opens in any browser: drag to turn the view, scroll to zoom,
the slider or the arrow keys (``<-`` / ``->``) step through the placements
(step k shows the first k items, the newest one highlighted).  A page opened
with ``#step=K`` starts at step K.  It is hand-written rather than three.js so
that a certificate's view stays one small file without a vendored library.

Examples
--------
>>> import numpy as np, tempfile, os
>>> from anyorder.model import Container, Item
>>> from anyorder.scene import placed_items
>>> pose = np.eye(4); pose[:3, 3] = [0.05, 0.05, 0.05]
>>> placed = placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": pose})
>>> out = write_view(os.path.join(tempfile.mkdtemp(), "view.html"), Container("c", 0.3, 0.2, 0.1), placed)
>>> "anyorder-view" in out.read_text()
True
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from anyorder.errors import InputError
from anyorder.model import Container
from anyorder.scene import PALETTE, Placed, container_mesh

MAX_FACES_PER_ITEM = 4000


def _triangles(mesh: trimesh.Trimesh, matrix: Any) -> dict[str, list[float]]:
    """Flat triangle soup (positions, face normals) of a mesh moved by ``matrix``, rounded to 0.1 mm."""
    if len(mesh.faces) > MAX_FACES_PER_ITEM:
        try:
            mesh = mesh.simplify_quadric_decimation(face_count=MAX_FACES_PER_ITEM)
        except (ImportError, ValueError):
            pass
    moved = mesh.copy()
    moved.apply_transform(np.asarray(matrix, dtype=float))
    tri = moved.vertices[moved.faces].reshape(-1, 3)
    normals = np.repeat(moved.face_normals, 3, axis=0)
    return {"p": np.round(tri, 5).ravel().tolist(), "n": np.round(normals, 3).ravel().tolist()}


def view_data(container: Container, placed: Sequence[Placed], title: str = "",
              labels: Sequence[str] | None = None) -> dict[str, Any]:
    """What the page draws: the container, each placed item in order, one label per step.

    Examples
    --------
    >>> from anyorder.model import Container
    >>> view_data(Container("c", 0.3, 0.2, 0.1), [])["container"]["size"]
    [0.3, 0.2, 0.1]
    """
    items = []
    for index, (v, mesh, matrix) in enumerate(placed):
        items.append({"id": v, "colour": [c / 255 for c in PALETTE[index % len(PALETTE)]], **_triangles(mesh, matrix)})
    labels = list(labels) if labels is not None else [f"place {v}" for v, _, _ in placed]
    box = _triangles(container_mesh(container), np.eye(4))
    return {"title": title or f"packing in {container.name}",
            "container": {"name": container.name, "size": [container.length, container.width, container.height], **box},
            "items": items, "labels": labels}


def write_view(path: str | os.PathLike[str], container: Container, placed: Sequence[Placed], title: str = "",
               labels: Sequence[str] | None = None) -> Path:
    """Write the interactive page to ``path`` (``.html``).

    Raises
    ------
    InputError
        If the file name does not end in ``.html``.
    """
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"a view file must end in .html, got {str(path)!r}")
    data = json.dumps(view_data(container, placed, title, labels), separators=(",", ":")).replace("</", "<\\/")
    page = _PAGE.replace("__TITLE__", _escape(title or f"packing in {container.name}")).replace("__DATA__", data)
    path.write_text(page, encoding="utf-8")
    return path


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


_PAGE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<meta name="generator" content="anyorder-view">
<style>
 body{margin:0;font:14px system-ui,sans-serif;background:#f4f4f6;color:#222}
 #bar{position:fixed;left:0;right:0;bottom:0;padding:8px 12px;background:#fffd;display:flex;gap:10px;align-items:center}
 #bar input[type=range]{flex:1} #status{min-width:18em} canvas{display:block;width:100vw;height:100vh}
 h1{position:fixed;top:6px;left:12px;margin:0;font-size:15px;font-weight:600}
 #legend{position:fixed;top:28px;left:12px;font-size:12px;line-height:1.5}
 #legend span{display:inline-block;width:10px;height:10px;margin-right:5px;border:1px solid #0004}
</style></head><body>
<h1 id="title"></h1><div id="legend"></div>
<canvas id="view"></canvas>
<div id="bar"><button id="prev">&#9664;</button><input id="slider" type="range" min="0" value="0" step="1">
<button id="next">&#9654;</button><span id="status" data-ready="0" data-step="0" data-webgl="0"></span></div>
<script>
"use strict";
const DATA = __DATA__;
const canvas = document.getElementById("view"), status = document.getElementById("status");
const slider = document.getElementById("slider");
document.getElementById("title").textContent = DATA.title;
const legend = document.getElementById("legend");
DATA.items.forEach((it, k) => {
  const row = document.createElement("div"); row.id = "legend-" + k;
  const sw = document.createElement("span");
  sw.style.background = "rgb(" + it.colour.map(c => Math.round(c * 255)).join(",") + ")";
  row.appendChild(sw); row.appendChild(document.createTextNode((k + 1) + ". " + it.id)); legend.appendChild(row);
});
const gl = canvas.getContext("webgl", {antialias: true, preserveDrawingBuffer: true});
const [L, W, H] = DATA.container.size;
const centre = [L / 2, W / 2, H / 3];
let yaw = -0.9, pitch = 0.75, dist = 2.2 * Math.max(L, W, H), step = DATA.items.length;
function shader(type, src) {
  const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
  return s;
}
let prog, loc, meshes = [], box;
function buffers(m) {
  const p = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, p); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(m.p), gl.STATIC_DRAW);
  const n = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, n); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(m.n), gl.STATIC_DRAW);
  return {p: p, n: n, count: m.p.length / 3};
}
function setup() {
  prog = gl.createProgram();
  gl.attachShader(prog, shader(gl.VERTEX_SHADER,
    "attribute vec3 pos; attribute vec3 nrm; uniform mat4 mvp; varying float shade;" +
    "void main(){ shade = 0.35 + 0.65 * abs(dot(normalize(nrm), normalize(vec3(0.35, 0.25, 0.9))));" +
    " gl_Position = mvp * vec4(pos, 1.0); }"));
  gl.attachShader(prog, shader(gl.FRAGMENT_SHADER,
    "precision mediump float; uniform vec4 colour; varying float shade;" +
    "void main(){ gl_FragColor = vec4(colour.rgb * shade, colour.a); }"));
  gl.linkProgram(prog);
  loc = {pos: gl.getAttribLocation(prog, "pos"), nrm: gl.getAttribLocation(prog, "nrm"),
         mvp: gl.getUniformLocation(prog, "mvp"), colour: gl.getUniformLocation(prog, "colour")};
  meshes = DATA.items.map(buffers); box = buffers(DATA.container);
}
function mul(a, b) { const o = new Array(16).fill(0);
  for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) for (let k = 0; k < 4; k++) o[j * 4 + i] += a[k * 4 + i] * b[j * 4 + k];
  return o; }
function camera() {
  const aspect = canvas.width / Math.max(1, canvas.height), f = 1 / Math.tan(0.4), near = dist / 50, far = dist * 10;
  const proj = [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1, 0, 0, 2 * far * near / (near - far), 0];
  const eye = [centre[0] + dist * Math.cos(pitch) * Math.cos(yaw), centre[1] + dist * Math.cos(pitch) * Math.sin(yaw),
               centre[2] + dist * Math.sin(pitch)];
  const z = norm(sub(eye, centre)), x = norm(cross([0, 0, 1], z)), y = cross(z, x);
  const view = [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1];
  return mul(proj, view);
}
function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
function draw(m, colour) {
  gl.bindBuffer(gl.ARRAY_BUFFER, m.p); gl.vertexAttribPointer(loc.pos, 3, gl.FLOAT, false, 0, 0); gl.enableVertexAttribArray(loc.pos);
  gl.bindBuffer(gl.ARRAY_BUFFER, m.n); gl.vertexAttribPointer(loc.nrm, 3, gl.FLOAT, false, 0, 0); gl.enableVertexAttribArray(loc.nrm);
  gl.uniform4fv(loc.colour, colour); gl.drawArrays(gl.TRIANGLES, 0, m.count);
}
function render() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  gl.viewport(0, 0, w, h); gl.clearColor(0.96, 0.96, 0.97, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  gl.enable(gl.DEPTH_TEST); gl.useProgram(prog); gl.uniformMatrix4fv(loc.mvp, false, camera());
  for (let k = 0; k < step; k++) {
    const c = DATA.items[k].colour, dim = k === step - 1 ? 1.0 : 0.8;
    draw(meshes[k], [c[0] * dim, c[1] * dim, c[2] * dim, 1]);
  }
  gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA); gl.depthMask(false);
  draw(box, [0.55, 0.55, 0.62, 0.28]); gl.depthMask(true); gl.disable(gl.BLEND);
}
function show(k) {
  step = Math.max(0, Math.min(DATA.items.length, k)); slider.value = step;
  const what = step === 0 ? "the empty container" : DATA.labels[step - 1];
  status.textContent = "step " + step + " of " + DATA.items.length + ": " + what;
  status.dataset.step = step;
  DATA.items.forEach((it, j) => { document.getElementById("legend-" + j).style.opacity = j < step ? 1 : 0.35; });
  if (gl) render();
}
slider.max = DATA.items.length;
slider.addEventListener("input", () => show(+slider.value));
document.getElementById("prev").onclick = () => show(step - 1);
document.getElementById("next").onclick = () => show(step + 1);
window.addEventListener("keydown", e => { if (e.key === "ArrowLeft") show(step - 1); if (e.key === "ArrowRight") show(step + 1); });
let drag = null;
canvas.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", e => { if (!drag) return;
  yaw -= (e.clientX - drag[0]) * 0.01; pitch = Math.max(-1.5, Math.min(1.5, pitch + (e.clientY - drag[1]) * 0.01));
  drag = [e.clientX, e.clientY]; render(); });
canvas.addEventListener("wheel", e => { e.preventDefault(); dist *= Math.exp(e.deltaY * 0.001); render(); }, {passive: false});
window.addEventListener("resize", () => { if (gl) render(); });
const start = /step=(\d+)/.exec(location.hash);
if (gl) { setup(); status.dataset.webgl = "1"; }
else { status.dataset.webgl = "0"; legend.insertAdjacentHTML("beforeend", "<p>This browser has no WebGL.</p>"); }
show(start ? +start[1] : DATA.items.length);
status.dataset.ready = "1";
window.anyorderView = {show: show, get step() { return step; }, items: DATA.items.map(it => it.id)};
</script></body></html>
"""
