"""Where denoising fails (issue 28): path_ref plus Open Image Denoise
against raw path_ref, on scenes built to break a denoiser.

OIDN's network has learned what noise and what detail look like; it
fails where detail looks like noise or noise like detail.  One small scene
per case, each lit by a small area light, every film box-filtered (the
denoiser needs each pixel's noise its own: shading.tools.denoise):

- ``fine texture``: a floor with a checkerboard of 3.3 cm checks (a few
  pixels each near the camera, below a pixel at the horizon), the albedo
  image carrying what the noisy colour cannot show;
- ``thin geometry``: 24 cylinders of radius 0.004 in front of a lit wall,
  thinner than a pixel at the 'quick' size;
- ``caustics``: a glass sphere focusing the light onto a floor, the path
  tracer's slowest converging light (found only by BSDF sampling);
- ``glossy reflections``: a roughness-0.08 metal floor mirroring three
  coloured spheres, the reflections' detail absent from the albedo and
  normal images of the floor.

Per scene and spp: the denoised frame's FLIP against a converged path_ref
reference (the scene's full depth), and what it is worth in raw samples:
the spp at which raw path_ref reaches the same FLIP, interpolated log-log
on the raw renders' curve (1 ... 256 spp).  A worth below the spp spent
means the denoiser made the frame *worse* than no denoiser; that is a
failure.  Both with the albedo and normal images (``aux``) and without.
Pure measurement: :func:`run_denoise_maps`, :func:`all_figures`,
:func:`report_section`; fixed seeds; sized by run mode; skipped with a
line where pyoidn is not installed.
"""
from __future__ import annotations

import math
import time
from typing import Dict

import numpy as np

from .charts import DPI, figure_link, grid_axes, markdown_table, single_figure

#: The cases, in the maps' row order (bottom to top).
CASES = ("fine texture", "thin geometry", "caustics", "glossy reflections")

#: Per mode: image side, reference spp, denoised spp, raw spp (the curve).
RES = {"full": 128, "quick": 96, "tiny": 24}
REF_SPP = {"full": 2048, "quick": 1024, "tiny": 64}
SPP = {"full": (1, 4, 16, 64), "quick": (1, 4, 16), "tiny": (1, 4)}
RAW_SPP = {"full": (1, 2, 4, 8, 16, 32, 64, 128, 256), "quick": (1, 2, 4, 8, 16, 32, 64, 128),
           "tiny": (1, 2, 4, 8, 16)}
MAX_DEPTH = 8


def _base(res: int, origin, target, fov=40.0) -> dict:
    import mitsuba as mi
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": {"type": "path_ref", "max_depth": MAX_DEPTH},
        "sensor": {"type": "perspective", "fov": fov,
                   "to_world": T().look_at(origin=origin, target=target, up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": 4},
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "pixel_format": "rgb", "rfilter": {"type": "box"}}},
        "light": {"type": "rectangle",
                  "to_world": T().translate([0.6, 2.4, 0.6]).rotate([1, 0, 0], 90).scale(0.25),
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 30.0}}},
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 0.05}},
    }


def _floor(bsdf: dict, size=4.0) -> dict:
    import mitsuba as mi
    T = mi.ScalarTransform4f
    return {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(size),
            "bsdf": bsdf}


def case_scene(case: str, res: int) -> dict:
    """The scene dict of ``case`` (module docstring) at res x res."""
    import mitsuba as mi
    T = mi.ScalarTransform4f
    if case == "fine texture":
        d = _base(res, [0, 1.6, 1.6], [0, 0, 0], fov=35)
        d["floor"] = _floor({"type": "diffuse", "reflectance": {
            "type": "checkerboard", "color0": {"type": "rgb", "value": [0.8, 0.8, 0.75]},
            "color1": {"type": "rgb", "value": [0.1, 0.15, 0.3]},
            "to_uv": T().scale([120, 120, 1])}})
        return d
    if case == "thin geometry":
        d = _base(res, [0, 1.0, 3.0], [0, 0.8, 0], fov=40)
        d["floor"] = _floor({"type": "diffuse"})
        d["wall"] = {"type": "rectangle", "to_world": T().translate([0, 1, -0.6]).scale(3),
                     "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb",
                                                                 "value": [0.7, 0.6, 0.5]}}}
        for i in range(24):
            x = -1.15 + 0.1 * i
            d["rod%d" % i] = {"type": "cylinder", "radius": 0.004,
                              "p0": [x, 0.0, 0.2], "p1": [x + 0.05, 1.8, 0.2],
                              "bsdf": {"type": "diffuse", "reflectance": {
                                  "type": "rgb", "value": [0.05, 0.05, 0.05]}}}
        return d
    if case == "caustics":
        d = _base(res, [0, 1.5, 2.2], [0, 0.2, 0], fov=35)
        d["light"]["to_world"] = T().translate([0, 2.4, 0]).rotate([1, 0, 0], 90).scale(0.1)
        d["light"]["emitter"]["radiance"]["value"] = 150.0
        d["floor"] = _floor({"type": "diffuse"})
        d["glass"] = {"type": "sphere", "center": [0, 0.45, 0], "radius": 0.4,
                      "bsdf": {"type": "dielectric", "int_ior": 1.5}}
        return d
    if case == "glossy reflections":
        d = _base(res, [0, 0.7, 2.4], [0, 0.3, 0], fov=40)
        d["floor"] = _floor({"type": "pbr", "base_color": {"type": "rgb",
                                                           "value": [0.9, 0.9, 0.9]},
                             "metallic": 1.0, "roughness": 0.08})
        for i, (x, c) in enumerate(((-0.7, [0.8, 0.1, 0.1]), (0.0, [0.1, 0.7, 0.1]),
                                    (0.7, [0.1, 0.2, 0.8]))):
            d["ball%d" % i] = {"type": "sphere", "center": [x, 0.3, -0.6], "radius": 0.3,
                               "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb",
                                                                           "value": c}}}
        return d
    raise KeyError("unknown case %r; known: %s" % (case, ", ".join(CASES)))


def samples_worth(flip: float, raw: Dict[int, float]) -> float:
    """The raw spp whose FLIP equals ``flip``, log-log interpolated on the
    raw curve (spp -> FLIP, falling); outside it, extrapolated from the
    nearest two points (the curve's slope), and at most 64 x its last spp."""
    s = np.array(sorted(raw), dtype=float)
    f = np.array([raw[int(k)] for k in s], dtype=float)
    f = np.minimum.accumulate(f)            # monotone: more samples, no more error
    x, y = np.log(s), np.log(np.maximum(f, 1e-9))
    t = math.log(max(flip, 1e-9))
    if t >= y[0]:
        i = 0
    elif t <= y[-1]:
        i = len(s) - 2
    else:
        i = int(np.searchsorted(-y, -t)) - 1
        i = min(max(i, 0), len(s) - 2)
    dy = y[i + 1] - y[i]
    if abs(dy) < 1e-12:
        return float(s[i + 1] if t < y[i] else s[i])
    xv = x[i] + (t - y[i]) * (x[i + 1] - x[i]) / dy
    return float(min(math.exp(xv), 64.0 * s[-1]))


def run_denoise_maps(mode: str = "quick", progress: bool = True) -> dict:
    """Every case at ``mode``: {'cases': {case: {'raw': {spp: flip},
    'denoised': {aux: {spp: {'flip', 'worth', 'time_s'}}}}}, ...}; with
    'skipped' (a line) where the denoiser is not installed."""
    import drjit as dr
    import mitsuba as mi
    from .. import denoise as D
    from . import metrics
    out = {"mode": mode, "res": RES[mode], "ref_spp": REF_SPP[mode], "spp": list(SPP[mode]),
           "raw_spp": list(RAW_SPP[mode]), "cases": {}, "seconds": 0.0}
    if not D.available():
        out["skipped"] = "pyoidn is not installed (%s)" % D.EXTRA
        return out
    t0 = time.perf_counter()
    pt = mi.load_dict({"type": "path_ref", "max_depth": MAX_DEPTH})
    for k, case in enumerate(CASES):
        if progress:
            print("denoising map: %s" % case, flush=True)
        scene = mi.load_dict(case_scene(case, RES[mode]))
        ref = np.array(mi.render(scene, integrator=pt, spp=REF_SPP[mode], seed=1000 + k))
        raw = {}
        for spp in RAW_SPP[mode]:
            raw[spp] = float(metrics.flip(np.array(
                mi.render(scene, integrator=pt, spp=spp, seed=2000 + 10 * k + spp)), ref))
        den = {}
        for aux in (False, True):
            den["aux" if aux else "colour"] = cells = {}
            for spp in SPP[mode]:
                ts = time.perf_counter()
                img = np.array(mi.render(scene, integrator=pt, spp=spp,
                                         seed=2000 + 10 * k + spp))
                albedo = normal = None
                if aux:
                    albedo, normal = D.features(scene, spp=spp, seed=5000 + spp)
                img = D.denoise(img, albedo, normal)
                dr.sync_thread()
                flip = float(metrics.flip(img, ref))
                cells[spp] = {"flip": flip, "worth": samples_worth(flip, raw),
                              "time_s": time.perf_counter() - ts}
        out["cases"][case] = {"raw": raw, "denoised": den}
    out["seconds"] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------ figures
def chart(maps: dict, path: str) -> str:
    """Per variant (colour alone, with albedo and normal): the samples a
    denoised frame is worth over the samples spent, log2 (blue: a gain,
    red: worse than no denoiser), each cell labelled."""
    from .. import plots
    plt = plots.pyplot()
    spp = maps["spp"]
    cases = [c for c in CASES if c in maps["cases"]]
    fig, axes = plt.subplots(1, 2, figsize=(2 * (0.7 * len(spp) + 2.6), 0.45 * len(cases) + 1.8),
                             dpi=DPI)
    for ax, key, title in zip(axes, ("colour", "aux"), ("colour alone",
                                                        "with albedo and normal")):
        g = np.array([[maps["cases"][c]["denoised"][key][s]["worth"] / s for s in spp]
                      for c in cases])
        im = ax.imshow(np.log2(np.maximum(g, 1e-3)), cmap="RdBu", aspect="auto",
                       origin="lower", vmin=-4, vmax=4)
        for (i, j), v in np.ndenumerate(g):
            ax.text(j, i, "x%.2g" % v, ha="center", va="center", fontsize=6)
        grid_axes(ax, fig, im, [str(s) for s in spp], cases, "spp denoised", "",
                  "OIDN, %s: raw samples worth / spent" % title, title_size=6,
                  cbar="log2 (worth / spent)")
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def all_figures(maps: dict, fig_dir: str) -> Dict[str, str]:
    """denoise_worth.png in ``fig_dir``; stored in maps['figures']."""
    return single_figure(maps, fig_dir, "denoising", "denoise_worth.png", chart, bool(maps.get("cases")))


# ------------------------------------------------------------ report
def report_section(maps: dict, out_dir: str) -> str:
    L = ["## Where denoising fails\n"]
    if maps.get("skipped"):
        L.append("Not measured: %s.\n" % maps["skipped"])
        return "\n".join(L)
    L.append("Mode %s. Produced by `shading.tools.bench.denoise_maps`: `path_ref` (max_depth "
             "%d) at a few spp, then Intel Open Image Denoise (`RT` filter, quality high, "
             "HDR), on four %d px scenes built to break a denoiser (fine texture, thin "
             "geometry, caustics, glossy reflections), box-filtered. Per cell: the denoised "
             "frame's FLIP against path_ref at %d spp, and the raw samples it is worth (the spp "
             "at which raw path_ref reaches that FLIP, log-log interpolated on raw renders at "
             "%s spp) over the samples spent: below x1 the denoiser made the frame worse than "
             "none.\n" % (maps["mode"], MAX_DEPTH, maps["res"], maps["ref_spp"],
                           ", ".join(str(s) for s in maps["raw_spp"])))
    L.append(figure_link(maps.get("figures", {}), "denoising", out_dir))
    spp = maps["spp"]
    for key, title in (("colour", "colour alone"), ("aux", "with albedo and normal")):
        L.append("**%s** (FLIP denoised / raw at the same spp; x worth)\n" % title)
        rows = []
        for case, c in maps["cases"].items():
            rows.append((case, ["%.3f / %.3f (x%.2g)" % (
                c["denoised"][key][s]["flip"], c["raw"][s],
                c["denoised"][key][s]["worth"] / s) for s in spp]))
        L += markdown_table("case", ["%d spp" % s for s in spp], rows)
        L.append("")
    return "\n".join(L)
