"""Failure maps of the subsurface family (issue 14 part 5).

Pure measurement, like :mod:`shading.tools.bench.realtime_maps`: one
function returning plain numbers, :func:`all_figures` to draw them and
:func:`report_section` for the bench report.  Deterministic (fixed seeds),
sized by run mode 'tiny' | 'quick' | 'full'.

The map: a sphere of radius 1 made of the ``subsurface`` material (grey
albedo A, mfp = 1 / ratio, an index-matched boundary: ior 1, IOR) under
one directional light from the side (no environment: pre-integration
models punctual lights only), seen from the front.  Index-matched because
the material's ``albedo`` is defined for that boundary (the white-sky
albedo of a thick index-matched slab): there deferred's ``none`` is exact
for a thick flat slab and what the map shows is each method's subsurface
approximation, not the boundary.  One extra cell, DEFAULTS (labelled
"defaults" in the report), uses the material's defaults, ior 1.4 and
roughness 0.3: the mismatch a user of the defaults sees (the rough
dielectric boundary reflects light back inside, which no deferred method
models, so they are brighter than the walk).  Every method is measured
against path_ref's random walk (the truth of the same material) over
radius / mfp (columns, log-spaced) x albedo (rows):

- ``burley``: path_ref with method = burley (Christensen & Burley 2015,
  "Approximate Reflectance Profiles for Efficient Subsurface Scattering",
  sampled by probe rays, King et al. 2013);
- ``screen_space``: deferred's separable blur (Jimenez et al. 2015,
  "Separable Subsurface Scattering");
- ``preintegrated``: deferred's pre-integrated skin (Penner & Borshukov
  2011, "Pre-Integrated Skin Shading");
- ``none``: deferred's Lambert of the albedo.

Errors are measured on the image pooled into POOL x POOL pixel blocks
(pooling keeps the low-frequency light transport the methods model and
averages the walk's per-pixel noise; behind the index-matched boundary the
walk samples the light at its scattering vertices, and its noise is low).
``shape``: rel. L1, sum |s I - W| / sum W over the blocks, with I scaled by
s = sum W / sum I (how the light is distributed, the look); ``ratio``:
sum I / sum W (how much light: near 1 on a sphere of many mfp; on thin
spheres light leaves through the far side, which the deferred methods do
not model, so they are brighter).
``noise``: the walk's own shape noise, rel. L1 between its two
half-budget renders / 2 (the error of their mean; errors below it are not
resolved).
"""
from __future__ import annotations

import os
import time
from typing import Dict

import numpy as np

from .charts import DPI, figure_link, grid_axes, markdown_table

#: Columns: sphere radius / mfp (log-spaced); rows: albedo.
RATIOS = {"full": (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0), "quick": (0.5, 2.0, 8.0, 32.0),
          "tiny": (1.0, 16.0)}
ALBEDOS = {"full": (0.2, 0.5, 0.8, 0.95), "quick": (0.2, 0.6, 0.95), "tiny": (0.8,)}
#: Image side (pixels), walk samples per pixel (two halves), pooling block.
IMAGE = {"full": 32, "quick": 24, "tiny": 16}
WALK_SPP = {"full": 2048, "quick": 512, "tiny": 256}
POOL = {"full": 4, "quick": 3, "tiny": 4}
#: Camera rays per pixel of the deferred methods (as the bench's).
DEFERRED_SPP = 4
#: The boundary (as the bench scenes'): index-matched (the roughness is
#: unused at ior 1).  Measured walk noise: see tests/test_sss_maps.py.
IOR, ROUGHNESS = 1.0, 0.3
#: The extra cell at the material's defaults (the boundary mismatch): its
#: radius / mfp, albedo, boundary, and walk spp as a multiple of the map's
#: (next-event estimation through the roughness-0.3 boundary is spiky).
DEFAULTS = {"ratio": 8.0, "albedo": 0.8, "ior": 1.4, "roughness": 0.3, "spp_factor": 4}
LIGHT_DIR = (-1.0, -0.3, -0.6)
IRRADIANCE = 3.0
#: Reference depth (path vertices; scattering inside does not count).
MAX_DEPTH = 32
SEED = 0

METHODS = ("burley", "screen_space", "preintegrated", "none")
#: Colour range of the light-ratio panel, log2 units (1/8x .. 8x).
RATIO_LOG2_RANGE = 3.0


def _mi():
    import mitsuba as mi
    return mi


def sphere_scene(integrator: dict, ratio: float, albedo: float, res: int, spp: int,
                 method: str = "random_walk", ior: float = IOR, roughness: float = ROUGHNESS):
    """The map's scene: radius 1, mfp 1 / ratio, grey albedo."""
    mi = _mi()
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 34.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0],
                                                            up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": int(spp)},
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}, "pixel_format": "rgb"}},
        "ball": {"type": "sphere", "radius": 1.0, "bsdf": {
            "type": "subsurface", "albedo": {"type": "rgb", "value": [albedo] * 3},
            "mfp": {"type": "rgb", "value": [1.0 / ratio] * 3}, "ior": float(ior),
            "roughness": float(roughness), "method": method}},
        "sun": {"type": "directional_light", "direction": list(LIGHT_DIR),
                "irradiance": IRRADIANCE}})


def _render(scene, seed):
    mi = _mi()
    return np.array(mi.render(scene, seed=seed), dtype=np.float64)


def pooled(img: np.ndarray, block: int) -> np.ndarray:
    """Sum over block x block pixel blocks (the image side a multiple of block)."""
    h, w = img.shape[:2]
    return img.reshape(h // block, block, w // block, block, -1).sum(axis=(1, 3))


def shape_error(img: np.ndarray, ref: np.ndarray) -> float:
    """rel. L1 of ``img`` scaled to ``ref``'s sum: sum |s img - ref| / sum ref."""
    s = ref.sum() / max(img.sum(), 1e-30)
    return float(np.abs(s * img - ref).sum() / max(ref.sum(), 1e-30))


def cell(ratio: float, albedo: float, mode: str, ior: float = IOR,
         roughness: float = ROUGHNESS, spp_factor: int = 1) -> dict:
    """Every method's images at one (radius / mfp, albedo), pooled (the
    walk at spp_factor x the mode's spp)."""
    res, spp, b = IMAGE[mode], WALK_SPP[mode] * int(spp_factor), POOL[mode]
    path = {"type": "path_ref", "max_depth": MAX_DEPTH}
    kw = {"ior": ior, "roughness": roughness}
    halves = [pooled(_render(sphere_scene(path, ratio, albedo, res, spp // 2, **kw), SEED + k),
                     b) for k in (1, 2)]
    walk = 0.5 * (halves[0] + halves[1])
    imgs = {"burley": _render(sphere_scene(path, ratio, albedo, res, WALK_SPP[mode] // 2,
                                           "burley", **kw), SEED + 3)}
    for s in ("screen_space", "preintegrated", "none"):
        imgs[s] = _render(sphere_scene({"type": "deferred", "sss": s}, ratio, albedo, res,
                                       DEFERRED_SPP, **kw), SEED)
    out = {"walk": walk, "noise": 0.5 * shape_error(halves[0], halves[1])}
    for k, v in imgs.items():
        p = pooled(v, b)
        out[k] = {"shape": shape_error(p, walk), "ratio": float(p.sum() / max(walk.sum(), 1e-30)),
                  "image": p}
    # the deferred methods against none (deterministic: the same camera rays)
    for s in ("screen_space", "preintegrated"):
        out[s]["vs_none"] = float(np.abs(imgs[s] - imgs["none"]).sum()
                                  / max(imgs["none"].sum(), 1e-30))
    return out


def sss_map(mode: str = "quick", ratios=None, albedos=None) -> dict:
    """The error grids (rows albedo, columns radius / mfp) of every method."""
    ratios = tuple(ratios or RATIOS[mode])
    albedos = tuple(albedos or ALBEDOS[mode])
    shape = (len(albedos), len(ratios))
    m = {"name": "subsurface: sphere radius / mfp x albedo", "kind": "sss",
         "ratios": list(ratios), "albedos": list(albedos), "image": IMAGE[mode],
         "walk_spp": WALK_SPP[mode], "pool": POOL[mode], "noise": np.zeros(shape)}
    for k in METHODS:
        m[k] = {"shape": np.zeros(shape), "ratio": np.zeros(shape)}
    for k in ("screen_space", "preintegrated"):
        m[k]["vs_none"] = np.zeros(shape)
    for i, a in enumerate(albedos):
        for j, r in enumerate(ratios):
            c = cell(r, a, mode)
            m["noise"][i, j] = c["noise"]
            for k in METHODS:
                for q in m[k]:
                    m[k][q][i, j] = c[k][q]
    c = cell(DEFAULTS["ratio"], DEFAULTS["albedo"], mode, DEFAULTS["ior"], DEFAULTS["roughness"],
             DEFAULTS["spp_factor"])
    m["defaults"] = dict(DEFAULTS, noise=c["noise"], **{
        k: {q: v for q, v in c[k].items() if q != "image"} for k in METHODS})
    return m


def run_sss_maps(mode: str = "quick", progress: bool = True) -> dict:
    """Every subsurface map at ``mode`` (one: the sphere)."""
    out = {"mode": mode, "seconds": {}}
    if progress:
        print("subsurface maps: sphere radius / mfp x albedo", flush=True)
    t0 = time.perf_counter()
    out["sphere"] = sss_map(mode)
    out["seconds"]["sphere"] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------ figures
def heatmap_sss(m: dict, method: str, path: str) -> str:
    """Two panels: shape error (log colour) and light ratio to the walk,
    rows albedo, columns radius / mfp (log-spaced)."""
    from .. import plots
    plt = plots.pyplot()
    R, A = len(m["ratios"]), len(m["albedos"])
    fig, axes = plt.subplots(1, 2, figsize=(2 * (0.55 * R + 2.2), 0.35 * A + 1.7), dpi=DPI)
    panels = (("shape", "shape: rel. L1 after scaling to the walk (log10 colour)"),
              ("ratio", "light: sum / walk's sum (log2 colour, white = 1)"))
    for ax, (key, title) in zip(axes, panels):
        g = np.asarray(m[method][key])
        shown = np.log10(np.maximum(g, 1e-3)) if key == "shape" else \
            np.log2(np.maximum(g, 1e-3))
        im = ax.imshow(shown, cmap="magma" if key == "shape" else "RdBu_r", aspect="auto",
                       origin="lower", **({} if key == "shape" else
                                          {"vmin": -RATIO_LOG2_RANGE, "vmax": RATIO_LOG2_RANGE}))
        for (i, j), v in np.ndenumerate(g):
            label = "%.3f" % v
            if key == "shape":
                label += "\nn %.3f" % m["noise"][i, j]
            ax.text(j, i, label, ha="center", va="center", fontsize=4.5, color="c")
        grid_axes(ax, fig, im, ["%g" % r for r in m["ratios"]], ["%g" % a for a in m["albedos"]],
                  "sphere radius / mfp (log-spaced)", "albedo", title, title_size=6)
    fig.suptitle("%s vs the random walk (%d px, %d spp, %d x %d pooling; n: walk noise)"
                 % (method, m["image"], m["walk_spp"], m["pool"], m["pool"]), fontsize=7)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def all_figures(maps: dict, fig_dir: str) -> Dict[str, str]:
    """PNG per method in ``fig_dir`` (sss_<method>.png); stored in maps['figures']."""
    os.makedirs(fig_dir, exist_ok=True)
    out = {}
    m = maps.get("sphere")
    if m:
        for k in METHODS:
            out["subsurface: %s" % k] = heatmap_sss(m, k, os.path.join(fig_dir, "sss_%s.png" % k))
    maps["figures"] = out
    return out


# ------------------------------------------------------------ report
def report_section(maps: dict, out_dir: str) -> str:
    figs = maps.get("figures", {})
    m = maps.get("sphere")
    L = ["## Subsurface failure maps\n",
         "Mode %s. Produced by `shading.tools.bench.sss_maps`: a unit sphere of the "
         "`subsurface` material (grey albedo, mfp = 1 / (radius / mfp), ior %g: an "
         "index-matched boundary, for which `albedo` is defined) under one directional light, "
         "each method against path_ref's random walk. Errors on the image pooled into blocks; "
         "shape = rel. L1 after scaling to the walk's sum, light = sum / walk's sum.\n"
         % (maps["mode"], IOR)]
    if not m:
        return "\n".join(L)
    L.append("%d x %d px, walk %d spp (two halves), %d x %d blocks; walk noise (shape) %.3f-%.3f."
             "\n" % (m["image"], m["image"], m["walk_spp"], m["pool"], m["pool"],
                     float(m["noise"].min()), float(m["noise"].max())))
    for k in METHODS:
        L.append("### %s\n" % k)
        L.append(figure_link(figs, "subsurface: %s" % k, out_dir))
        L += markdown_table("albedo \\ radius/mfp", ["%g" % r for r in m["ratios"]], [
            ("%g" % a, ["%.3f / %.2f" % (m[k]["shape"][i, j], m[k]["ratio"][i, j])
                        for j in range(len(m["ratios"]))])
            for i, a in enumerate(m["albedos"])])
        L.append("\nCells: shape error / light ratio.\n")
    dft = m.get("defaults")
    if dft:
        L.append("### defaults: the boundary mismatch (ior %g, roughness %g)\n"
                 % (dft["ior"], dft["roughness"]))
        L.append("The material's default boundary at radius %g mfp, albedo %g (walk %d spp, "
                 "noise %.3f): the rough dielectric reflects light back inside, which no "
                 "deferred method models; this is what a user of the defaults sees, not a "
                 "subsurface approximation's error.\n"
                 % (dft["ratio"], dft["albedo"], m["walk_spp"] * dft["spp_factor"],
                    dft["noise"]))
        L.append("| | " + " | ".join(METHODS) + " |")
        L.append("|---|" + "---|" * len(METHODS))
        L.append("| shape / light | " + " | ".join(
            "%.3f / %.2f" % (dft[k]["shape"], dft[k]["ratio"]) for k in METHODS) + " |\n")
    return "\n".join(L)
