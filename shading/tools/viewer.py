"""A self-contained HTML image comparator (issue 27): the kind of viewer
graphics papers ship as supplemental material, for the bench's
``REPORT.html``, ``recommend``'s ``recommendation.html`` and ``render
--compare``.

One page, no server, no network: the images travel inside it as linear
RGB (float16, zlib-compressed, base64; decoded in the browser with
``DecompressionStream``), so that the page can re-expose and tone-map
them exactly as the command line does (``shading.tools.imageio.tonemap``:
2^EV, the tone mapper ``none`` / ``neutral`` / ``aces``, the sRGB OETF;
the JavaScript is a transcription of those formulas, checked against them
pixel by pixel in tests/test_viewer.py).  Per comparison:

- two images side by side under one slider (drag the split, or hold
  the mouse over the image with "hover" to swap to B);
- the FLIP error map of B against the reference as a third layer;
- an exposure slider and the tone mapper;
- zoom (the wheel, around the cursor) and pan (drag with the right
  button or with shift), pixel-exact (nearest), and the linear value
  under the cursor.

An address ending in ``#view=K&b=2&split=0.4&layer=flip`` (any of a, b,
split, mode, layer, exposure, operator, zoom, cx, cy) opens view K so.
``window.shadingViewer`` drives it from a test: ``views[i].set({...})``,
``views[i].pixel(x, y)``, ``views[i].state()``; ``#selftest`` in the URL
runs a check of every view and writes its JSON into ``<pre
id="selftest">`` (what the headless-Chromium test reads).

API: :func:`comparison` (one scene's images), :func:`write_page` (the
page: a title, optional HTML or Markdown before and after, the
comparisons), :func:`markdown_to_html` (the subset our reports use).
"""
from __future__ import annotations

import base64
import html
import json
import os
import re
import zlib
from typing import List, Sequence

import numpy as np

#: Largest side an image is stored at (larger ones are box-downsampled by
#: an integer factor): the page stays a few MB.
MAX_SIDE = 512


def _downsample(img: np.ndarray, max_side: int) -> np.ndarray:
    h, w = img.shape[:2]
    k = max(1, -(-max(h, w) // max_side))
    if k == 1:
        return img
    h2, w2 = h // k, w // k
    return img[:h2 * k, :w2 * k].reshape(h2, k, w2, k, -1).mean(axis=(1, 3))


def _pack(a: np.ndarray) -> str:
    return base64.b64encode(zlib.compress(np.ascontiguousarray(a).tobytes(), 9)).decode("ascii")


def encode_image(img, max_side: int = MAX_SIDE) -> dict:
    """A linear RGB image (H, W, >= 3; numpy or Dr.Jit) as the page stores
    it: {'w', 'h', 'rgb': base64 of zlib'ed little-endian float16}.
    Non-finite values become 0, values past float16's range its largest."""
    a = np.asarray(img, dtype=np.float64)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] < 3:
        raise ValueError("viewer: an image must be H x W x 3 (RGB), got shape %s"
                         % (a.shape,))
    a = _downsample(np.nan_to_num(a[..., :3], nan=0.0, posinf=0.0, neginf=0.0), max_side)
    a = np.clip(a, -65504.0, 65504.0).astype("<f2")
    return {"w": int(a.shape[1]), "h": int(a.shape[0]), "rgb": _pack(a)}


def decode_image(entry: dict) -> np.ndarray:
    """The linear RGB image (H, W, 3 float32) of a comparison's image entry
    (an element of :func:`comparison`'s 'images', or of
    :func:`read_page_data`'s): the inverse of :func:`encode_image`."""
    im = entry["image"] if "image" in entry else entry
    a = np.frombuffer(zlib.decompress(base64.b64decode(im["rgb"])), "<f2")
    return a.reshape(im["h"], im["w"], 3).astype(np.float32)


def encode_flip(flip: np.ndarray, max_side: int = MAX_SIDE) -> dict:
    """A FLIP map (H, W) in [0, 1] colour-mapped (matplotlib's magma) as
    8-bit sRGB: {'w', 'h', 'srgb8': base64 of zlib'ed bytes}."""
    from matplotlib import colormaps
    f = _downsample(np.nan_to_num(np.asarray(flip, dtype=np.float64))[..., None], max_side)[..., 0]
    rgb = colormaps["magma"](np.clip(f, 0.0, 1.0))[..., :3]
    return {"w": int(f.shape[1]), "h": int(f.shape[0]),
            "srgb8": _pack(np.round(rgb * 255).astype(np.uint8))}


def comparison(title: str, reference, images: Sequence[tuple], note: str = "",
               reference_label: str = "reference", flip: bool = True,
               max_side: int = MAX_SIDE, exposure: float = 0.0, tonemap: str = "none") -> dict:
    """One comparison: the ``reference`` image and ``images``, a sequence
    of (label, image, stats) with stats a dict of figures shown beside
    the label (e.g. {'FLIP': 0.05, 'time': '12 ms'}); each image's FLIP
    map against the reference where ``flip`` and flip-evaluator are
    available.  ``exposure`` (EV) and ``tonemap`` (none, neutral, aces):
    how the view first shows them."""
    if tonemap not in ("none", "neutral", "aces"):
        raise ValueError("viewer: tonemap %r is not one of none, neutral, aces" % (tonemap,))
    from .bench import metrics
    ref = np.asarray(reference, dtype=np.float32)
    entries = [{"label": reference_label, "stats": {}, "image": encode_image(ref, max_side)}]
    with_flip = flip and metrics.flip_available()
    for label, img, stats in images:
        a = np.asarray(img, dtype=np.float32)
        e = {"label": str(label), "stats": {k: _fmt(v) for k, v in (stats or {}).items()},
             "image": encode_image(a, max_side)}
        if with_flip and a.shape[:2] == ref.shape[:2]:
            e["flip"] = encode_flip(metrics.flip_map(a[..., :3], ref[..., :3]), max_side)
        entries.append(e)
    return {"title": str(title), "note": str(note), "images": entries,
            "exposure": float(exposure), "operator": tonemap}


def _fmt(v) -> str:
    if isinstance(v, float):
        return "%.4g" % v
    return str(v)


# ------------------------------------------------------------ Markdown
def _inline(text: str) -> str:
    t = html.escape(text, quote=False)
    t = re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", r'<img alt="\1" src="\2">', t)
    t = re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r'<a href="\2">\1</a>', t)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", t)
    return t


def markdown_to_html(text: str) -> str:
    """The Markdown subset of the project's reports as HTML: headings,
    paragraphs, bullet lists, pipe tables, images, links, code spans,
    bold, fenced code."""
    out: List[str] = []
    lines = text.splitlines()
    i = 0
    para: List[str] = []

    def flush():
        if para:
            out.append("<p>%s</p>" % _inline(" ".join(para)))
            para.clear()

    while i < len(lines):
        line = lines[i]
        s = line.strip()
        if s.startswith("```"):
            flush()
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith("```"):
                j += 1
            out.append("<pre>%s</pre>" % html.escape("\n".join(lines[i + 1:j])))
            i = j + 1
            continue
        m = re.match(r"^(#{1,6})\s+(.*)$", s)
        if m:
            flush()
            n = len(m.group(1))
            out.append("<h%d>%s</h%d>" % (n, _inline(m.group(2)), n))
        elif s.startswith("|") and i + 1 < len(lines) and re.match(r"^\|[-:| ]+\|$",
                                                                   lines[i + 1].strip()):
            flush()
            rows = [s]
            j = i + 2
            while j < len(lines) and lines[j].strip().startswith("|"):
                rows.append(lines[j].strip())
                j += 1
            cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
            body = "".join("<tr>%s</tr>" % "".join("<td>%s</td>" % _inline(c) for c in r)
                           for r in cells[1:])
            out.append("<table><thead><tr>%s</tr></thead><tbody>%s</tbody></table>"
                       % ("".join("<th>%s</th>" % _inline(c) for c in cells[0]), body))
            i = j
            continue
        elif re.match(r"^[-*]\s+", s):
            flush()
            items = []
            while i < len(lines) and re.match(r"^[-*]\s+", lines[i].strip()):
                item = [re.sub(r"^[-*]\s+", "", lines[i].strip())]
                i += 1
                while i < len(lines) and lines[i].startswith("  ") and lines[i].strip() \
                        and not re.match(r"^[-*]\s+", lines[i].strip()):
                    item.append(lines[i].strip())
                    i += 1
                items.append("<li>%s</li>" % _inline(" ".join(item)))
            out.append("<ul>%s</ul>" % "".join(items))
            continue
        elif not s:
            flush()
        else:
            para.append(s)
        i += 1
    flush()
    return "\n".join(out)


# ------------------------------------------------------------ the page
def write_page(path: str, title: str, comparisons: Sequence[dict], before: str = "",
               after: str = "", markdown: bool = False) -> str:
    """Write the page to ``path``: ``title``, then ``before`` (HTML, or
    Markdown where ``markdown``), the comparisons' viewers, then ``after``.
    Returns the path."""
    conv = markdown_to_html if markdown else (lambda t: t)
    views = "\n".join('<section class="view" id="view-%d"></section>' % i
                      for i in range(len(comparisons)))
    page = _TEMPLATE.replace("%TITLE%", html.escape(title)) \
        .replace("%BEFORE%", conv(before)).replace("%AFTER%", conv(after)) \
        .replace("%VIEWS%", views) \
        .replace("%DATA%", json.dumps(list(comparisons)).replace("</", "<\\/")) \
        .replace("%SCRIPT%", _SCRIPT)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write(page)
    return path


def read_page_data(path: str) -> List[dict]:
    """The comparisons a page written by :func:`write_page` carries (for
    tests and tools)."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    m = re.search(r'<script id="viewer-data" type="application/json">(.*?)</script>', text, re.S)
    if not m:
        raise ValueError("viewer: %s is not a viewer page" % path)
    return json.loads(m.group(1).replace("<\\/", "</"))


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>%TITLE%</title>
<style>
body { font: 14px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { margin-top: 1.6em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 12px; margin: .6em 0; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: left; }
img { max-width: 100%; }
code { background: #f3f3f3; padding: 0 3px; }
section.view { border: 1px solid #ccc; border-radius: 6px; padding: .6em; margin: 1em 0; }
.view h3 { margin: 0 0 .4em 0; }
.controls { display: flex; flex-wrap: wrap; gap: .4em 1em; align-items: center;
            margin-bottom: .4em; font-size: 13px; }
.controls label { white-space: nowrap; }
.stage { position: relative; overflow: hidden; background: #111; cursor: crosshair;
         user-select: none; display: inline-block; max-width: 100%; }
pre { overflow-x: auto; font-size: 12px; }
.stage canvas { display: block; image-rendering: pixelated; }
.readout { font: 12px monospace; color: #444; min-height: 1.3em; }
.stats { font-size: 12px; color: #555; }
</style></head><body>
<h1>%TITLE%</h1>
%BEFORE%
%VIEWS%
%AFTER%
<pre id="selftest" hidden></pre>
<script id="viewer-data" type="application/json">%DATA%</script>
<script>
%SCRIPT%
</script>
</body></html>
"""

_SCRIPT = r"""
"use strict";
(function () {
const DATA = JSON.parse(document.getElementById("viewer-data").textContent);

function bytesOf(b64) {
  const s = atob(b64), a = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
  return a;
}
async function inflate(b64) {
  const stream = new Blob([bytesOf(b64)]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}
function halfToFloat(h) {
  const s = (h & 0x8000) ? -1 : 1, e = (h >> 10) & 0x1f, f = h & 0x3ff;
  if (e === 0) return s * Math.pow(2, -14) * (f / 1024);
  if (e === 31) return f ? NaN : s * Infinity;
  return s * Math.pow(2, e - 15) * (1 + f / 1024);
}
const HALF = new Float32Array(65536);
for (let i = 0; i < 65536; i++) HALF[i] = halfToFloat(i);

// --- the display transform: a transcription of shading.tools.imageio.tonemap
function srgbOetf(x) {
  x = Math.min(Math.max(x, 0), 1);
  return x <= 0.0031308 ? 12.92 * x : 1.055 * Math.pow(x, 1 / 2.4) - 0.055;
}
function neutral(r, g, b) {
  const x = Math.min(r, g, b);
  const off = x < 0.08 ? x - 6.25 * x * x : 0.04;
  r -= off; g -= off; b -= off;
  const peak = Math.max(r, g, b), start = 0.76, d = 1 - start;
  if (peak < start) return [r, g, b].map(v => Math.min(Math.max(v, 0), 1));
  const np = 1 - d * d / (peak + d - start), k = np / peak;
  const gg = 1 - 1 / (0.15 * (peak - np) + 1);
  return [r, g, b].map(v => Math.min(Math.max(v * k * (1 - gg) + np * gg, 0), 1));
}
function aces(v) {
  const x = Math.max(v, 0) * 0.6;
  return Math.min(Math.max(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0), 1);
}
function display(r, g, b, scale, op) {
  r *= scale; g *= scale; b *= scale;
  if (!isFinite(r) || !isFinite(g) || !isFinite(b)) return [0, 0, 0];
  let c;
  if (op === "neutral") c = neutral(r, g, b);
  else if (op === "aces") c = [aces(r), aces(g), aces(b)];
  else c = [r, g, b];
  return c.map(v => Math.round(255 * srgbOetf(v)));
}

class View {
  constructor(el, spec, index) {
    this.el = el; this.spec = spec; this.index = index;
    this.s = {a: 0, b: Math.min(1, spec.images.length - 1), split: 0.5, mode: "slider",
              layer: "images", exposure: spec.exposure || 0, operator: spec.operator || "none",
              zoom: 1, cx: 0.5, cy: 0.5, hover: false};
    this.ready = this.load();
  }
  async load() {
    this.linear = [];
    this.flip = [];
    for (const im of this.spec.images) {
      const raw = await inflate(im.image.rgb);
      const u16 = new Uint16Array(raw.buffer, raw.byteOffset, raw.byteLength / 2);
      const f = new Float32Array(u16.length);
      for (let i = 0; i < u16.length; i++) f[i] = HALF[u16[i]];
      this.linear.push({w: im.image.w, h: im.image.h, data: f});
      this.flip.push(im.flip ? {w: im.flip.w, h: im.flip.h, data: await inflate(im.flip.srgb8)}
                             : null);
    }
    this.build();
    this.draw();
  }
  build() {
    const sp = this.spec, opts = sp.images.map((im, i) =>
      '<option value="' + i + '">' + esc(im.label) + '</option>').join("");
    this.el.innerHTML =
      '<h3>' + esc(sp.title) + '</h3>' + (sp.note ? '<div class="stats">' + esc(sp.note) + '</div>' : '') +
      '<div class="controls">' +
      '<label>A (left) <select data-k="a">' + opts + '</select></label>' +
      '<label>B (right) <select data-k="b">' + opts + '</select></label>' +
      '<label>compare <select data-k="mode"><option value="slider">slider</option>' +
      '<option value="hover">hover shows B</option></select></label>' +
      '<label>layer <select data-k="layer"><option value="images">images</option>' +
      '<option value="flip">FLIP of B vs reference</option></select></label>' +
      '<label>exposure <input data-k="exposure" type="range" min="-8" max="8" step="0.25" value="0">' +
      ' <span data-o="exposure">0</span> EV</label>' +
      '<label>tone map <select data-k="operator"><option value="none">none (clip)</option>' +
      '<option value="neutral">neutral</option><option value="aces">aces</option></select></label>' +
      '<button data-k="reset">reset zoom</button></div>' +
      '<div class="stats" data-o="stats"></div>' +
      '<div class="stage"><canvas></canvas></div><div class="readout"></div>';
    this.canvas = this.el.querySelector("canvas");
    const im = this.linear[0];
    const scale = Math.max(1, Math.floor(Math.min(900 / im.w, 600 / im.h)));
    this.canvas.width = im.w * scale; this.canvas.height = im.h * scale;
    this.ctx = this.canvas.getContext("2d", {willReadFrequently: true});
    this.el.querySelector('[data-k="b"]').value = String(this.s.b);
    for (const c of this.el.querySelectorAll("[data-k]")) {
      const k = c.dataset.k;
      if (k === "reset") { c.addEventListener("click", () => this.set({zoom: 1, cx: 0.5, cy: 0.5})); continue; }
      c.addEventListener("input", () => this.set({[k]: c.type === "range" || k === "a" || k === "b"
                                                   ? Number(c.value) : c.value}));
    }
    let drag = null;
    this.canvas.addEventListener("mousemove", (ev) => {
      const r = this.canvas.getBoundingClientRect();
      const x = (ev.clientX - r.left) / r.width, y = (ev.clientY - r.top) / r.height;
      if (drag) {
        const z = this.s.zoom;
        this.set({cx: drag.cx - (x - drag.x) / z, cy: drag.cy - (y - drag.y) / z});
      } else if (ev.buttons === 1 && this.s.mode === "slider") {
        this.set({split: x});
      }
      this.readout(x, y);
    });
    this.canvas.addEventListener("mousedown", (ev) => {
      const r = this.canvas.getBoundingClientRect();
      const x = (ev.clientX - r.left) / r.width, y = (ev.clientY - r.top) / r.height;
      if (ev.button === 2 || ev.shiftKey) drag = {x, y, cx: this.s.cx, cy: this.s.cy};
      else if (this.s.mode === "slider") this.set({split: x});
    });
    window.addEventListener("mouseup", () => { drag = null; });
    this.canvas.addEventListener("contextmenu", (ev) => ev.preventDefault());
    this.canvas.addEventListener("mouseenter", () => this.set({hover: true}));
    this.canvas.addEventListener("mouseleave", () => this.set({hover: false}));
    this.canvas.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const r = this.canvas.getBoundingClientRect();
      const x = (ev.clientX - r.left) / r.width, y = (ev.clientY - r.top) / r.height;
      const z0 = this.s.zoom, z1 = Math.min(64, Math.max(1, z0 * (ev.deltaY < 0 ? 1.25 : 0.8)));
      // keep the image point under the cursor where it is
      const px = this.s.cx + (x - 0.5) / z0, py = this.s.cy + (y - 0.5) / z0;
      this.set({zoom: z1, cx: px - (x - 0.5) / z1, cy: py - (y - 0.5) / z1});
    }, {passive: false});
  }
  // canvas point (0..1) -> image pixel
  toImage(x, y) {
    const im = this.linear[0], z = this.s.zoom;
    const u = this.s.cx + (x - 0.5) / z, v = this.s.cy + (y - 0.5) / z;
    return [Math.floor(u * im.w), Math.floor(v * im.h)];
  }
  set(p) {
    Object.assign(this.s, p);
    const z = this.s.zoom, half = 0.5 / z;
    this.s.cx = Math.min(Math.max(this.s.cx, half), 1 - half);
    this.s.cy = Math.min(Math.max(this.s.cy, half), 1 - half);
    this.s.split = Math.min(Math.max(this.s.split, 0), 1);
    if (this.ctx) this.draw();
    return this.state();
  }
  state() { return Object.assign({}, this.s); }
  shown(x) {
    // which image a canvas column shows: B right of the split (slider), or
    // B everywhere while hovered (hover mode)
    if (this.s.mode === "hover") return this.s.hover ? this.s.b : this.s.a;
    return x < this.s.split ? this.s.a : this.s.b;
  }
  draw() {
    const W = this.canvas.width, H = this.canvas.height;
    const out = this.ctx.createImageData(W, H), o = out.data;
    const scale = Math.pow(2, this.s.exposure), op = this.s.operator;
    const base = this.linear[0];
    for (let y = 0; y < H; y++) {
      for (let x = 0; x < W; x++) {
        const k = this.shown((x + 0.5) / W);
        const [px, py] = this.toImage((x + 0.5) / W, (y + 0.5) / H);
        const q = 4 * (y * W + x);
        o[q + 3] = 255;
        if (px < 0 || py < 0 || px >= base.w || py >= base.h) continue;
        if (this.s.layer === "flip") {
          const f = this.flip[this.s.b];
          if (!f) continue;
          const j = 3 * (py * f.w + px);
          o[q] = f.data[j]; o[q + 1] = f.data[j + 1]; o[q + 2] = f.data[j + 2];
          continue;
        }
        const im = this.linear[k], j = 3 * (py * im.w + px);
        const c = display(im.data[j], im.data[j + 1], im.data[j + 2], scale, op);
        o[q] = c[0]; o[q + 1] = c[1]; o[q + 2] = c[2];
      }
    }
    this.ctx.putImageData(out, 0, 0);
    this.el.dataset.state = JSON.stringify({a: this.s.a, b: this.s.b, split: this.s.split,
                                            layer: this.s.layer, zoom: this.s.zoom});
    if (this.s.mode === "slider" && this.s.layer === "images") {
      this.ctx.fillStyle = "rgba(255,255,255,0.8)";
      this.ctx.fillRect(Math.round(this.s.split * W) - 1, 0, 1, H);
    }
    const ex = this.el.querySelector('[data-o="exposure"]');
    if (ex) ex.textContent = String(this.s.exposure);
    for (const k of ["a", "b", "mode", "layer", "operator"]) {
      const c = this.el.querySelector('[data-k="' + k + '"]');
      if (c && c.value !== String(this.s[k])) c.value = String(this.s[k]);
    }
    const e = this.el.querySelector('[data-k="exposure"]');
    if (e && Number(e.value) !== this.s.exposure) e.value = String(this.s.exposure);
    const st = this.el.querySelector('[data-o="stats"]');
    const line = (i) => esc(this.spec.images[i].label) + ": " + Object.entries(this.spec.images[i].stats)
      .map(([k, v]) => k + " " + esc(v)).join(", ");
    if (st) st.innerHTML = "A = " + line(this.s.a) + " &nbsp;|&nbsp; B = " + line(this.s.b);
  }
  pixel(x, y) {
    const d = this.ctx.getImageData(Math.floor(x), Math.floor(y), 1, 1).data;
    return [d[0], d[1], d[2], d[3]];
  }
  readout(x, y) {
    const [px, py] = this.toImage(x, y), k = this.shown(x), im = this.linear[k];
    const r = this.el.querySelector(".readout");
    if (px < 0 || py < 0 || px >= im.w || py >= im.h) { r.textContent = ""; return; }
    const j = 3 * (py * im.w + px);
    r.textContent = this.spec.images[k].label + " (" + px + ", " + py + "): " +
      [0, 1, 2].map(c => im.data[j + c].toPrecision(4)).join(" ");
  }
}
function esc(s) {
  return String(s).replace(/[&<>"]/g, c => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
}

const views = DATA.map((spec, i) => new View(document.getElementById("view-" + i), spec, i));
window.shadingViewer = {views, display, ready: Promise.all(views.map(v => v.ready))};

// #selftest: drive every view and report what it showed
async function selftest() {
  const out = {views: [], errors: []};
  try {
    await window.shadingViewer.ready;
    for (const v of views) {
      const W = v.canvas.width, H = v.canvas.height, n = v.spec.images.length;
      const probe = () => v.pixel(W * 0.75, H * 0.5).slice(0, 3);
      const r = {title: v.spec.title, images: n, width: W, height: H};
      v.set({a: 0, b: 0, split: 0.5, layer: "images", exposure: 0, zoom: 1, mode: "slider"});
      r.ref_right = probe();
      v.set({b: n - 1});
      r.b_right = probe();
      r.left_unchanged = String(v.pixel(W * 0.25, H * 0.5).slice(0, 3)) ===
        String((v.set({b: 0}), v.pixel(W * 0.25, H * 0.5).slice(0, 3)));
      v.set({b: n - 1, split: 1.0});
      r.split_right_shows_a = String(probe()) === String(r.ref_right);
      // hover mode: the whole image is B while the mouse is over it
      v.set({split: 0.5, mode: "hover", hover: true});
      r.hover_left_shows_b = String(v.pixel(W * 0.25, H * 0.5).slice(0, 3)) ===
        String((v.set({mode: "slider", split: 0.0}), v.pixel(W * 0.25, H * 0.5).slice(0, 3)));
      v.set({mode: "slider", hover: false, split: 0.5, layer: "flip"});
      r.flip_right = probe();
      v.set({layer: "images", exposure: 2});
      r.exposed_right = probe();
      v.set({exposure: 0, zoom: 4, cx: 0.5, cy: 0.5});
      r.zoomed = v.state().zoom;
      // the transcription against numbers the page is given (the test
      // checks them against shading.tools.imageio.tonemap)
      r.tonemap = ["none", "neutral", "aces"].map(op =>
        [[0.18, 0.18, 0.18], [0.9, 0.5, 0.1], [4.0, 2.0, 1.0], [0.02, 0.0, 0.05]].map(
          c => display(c[0], c[1], c[2], 1, op)));
      v.set({zoom: 1, exposure: 0, b: Math.min(1, n - 1), split: 0.5});
      out.views.push(r);
    }
  } catch (e) { out.errors.push(String(e && e.stack || e)); }
  const pre = document.getElementById("selftest");
  pre.textContent = JSON.stringify(out);
  pre.hidden = false;
}
// #view=K&b=2&split=0.4&layer=flip...: a view's state from the address
// (a link to one comparison as someone saw it)
async function fromHash() {
  const q = new URLSearchParams(location.hash.slice(1));
  if (!q.has("view")) return;
  const v = views[Number(q.get("view"))];
  if (!v) return;
  await v.ready;
  const p = {};
  for (const [k, val] of q.entries()) {
    if (k === "view" || k === "scroll") continue;
    p[k] = ["mode", "layer", "operator"].includes(k) ? val : Number(val);
  }
  v.set(p);
  if (q.get("scroll") !== "0") v.el.scrollIntoView();
}
if (location.hash === "#selftest") selftest(); else fromHash();
})();
"""
