"""What the notebooks 03-06 compute, kept out of their cells (so that a
cell is a few lines a reader can change): load a scene, its reference,
one ``deferred`` configuration against it, the widgets that choose that
configuration, the failure maps' figures and the cells that can be
rendered again, the recorded code version.

Every function runs without a widget front end; :func:`deferred_widgets`
returns None where ``ipywidgets`` is missing (the notebook then runs top
to bottom on its defaults).  Sizes come from environment variables
(:func:`size`) so that the tests run the notebooks tiny and
``notebooks/regenerate.py`` at full size.
"""
from __future__ import annotations

import glob
import os
import time
from typing import Dict, List, Optional

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FIGURES = os.path.join(ROOT, "benchmarks", "figures")

#: Resolution of the notebooks' figures: they are committed with their
#: outputs, so a modest one.
FIGURE_DPI = 72


def _figures_modest():
    import matplotlib
    matplotlib.rcParams["figure.dpi"] = FIGURE_DPI


_figures_modest()


def size(name: str, default: int) -> int:
    """An integer size from ``SHADING_NB_<NAME>`` (the tests set tiny ones)."""
    return int(os.environ.get("SHADING_NB_" + name.upper(), str(default)))


def header(notebook: str) -> str:
    """The line a notebook prints first: its name, the variant and the code
    version its outputs were made with (tests/test_notebooks_current.py
    compares it with the repository's)."""
    import mitsuba as mi
    from shading.usercache import code_version
    line = "%s | variant %s | code version %s" % (notebook, mi.variant(), code_version())
    print(line)
    return line


# ------------------------------------------------------------ one scene
def load(spec, res: int, spp: int = 1):
    """A scene (a name, an XML or glTF file) at res pixels wide, its
    aspect kept, with a box filter (each sample its own pixel)."""
    from . import render
    scene = render.load_scene(spec, box_filter=True)
    w, h = (int(v) for v in scene.sensors()[0].film().crop_size())
    return render.load_scene(spec, resolution=(res, max(1, round(res * h / w))), spp=spp,
                             box_filter=True)


def render_image(scene, integrator: dict, spp: int, seed: int = 0) -> np.ndarray:
    import drjit as dr
    import mitsuba as mi
    img = mi.render(scene, integrator=mi.load_dict(dict(integrator)), spp=spp, seed=seed)
    dr.sync_thread()
    return np.array(img, dtype=np.float32)[..., :3]


def timed(scene, integrator: dict, spp: int, repeats: int = 3, seed: int = 1):
    """(warm median seconds, image) of one configuration."""
    import drjit as dr
    import mitsuba as mi
    integ = mi.load_dict(dict(integrator))
    mi.render(scene, integrator=integ, spp=spp, seed=seed)
    dr.sync_thread()
    times, img = [], None
    for r in range(max(1, repeats)):
        t0 = time.perf_counter()
        img = mi.render(scene, integrator=integ, spp=spp, seed=seed + 1 + r)
        dr.eval(img)
        dr.sync_thread()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), np.array(img, dtype=np.float32)[..., :3]


def max_depth_of(scene, default: int = 8) -> int:
    d = getattr(scene.integrator(), "max_depth", None)
    return int(d) if d is not None and 0 < int(d) < 1 << 20 else default


def reference(scene, spp: int) -> np.ndarray:
    """path_ref at the scene's own max_depth (8 where it has none)."""
    return render_image(scene, {"type": "path_ref", "max_depth": max_depth_of(scene)}, spp,
                        seed=7)


def errors(img: np.ndarray, ref: np.ndarray) -> Dict[str, float]:
    from .bench import metrics
    out = {"relmse": float(metrics.relmse(img, ref))}
    out["flip"] = float(metrics.flip(img, ref)) if metrics.flip_available() else float("nan")
    return out


def path_curve(scene, ref, spps=(1, 4, 16, 64)) -> List[dict]:
    """path_ref's error-against-time curve on this scene (warm times)."""
    out = []
    for s in spps:
        t, img = timed(scene, {"type": "path_ref", "max_depth": max_depth_of(scene)}, s, 2)
        out.append(dict(errors(img, ref), spp=s, time_s=t))
    return out


# ------------------------------------------------------------ deferred
def deferred_choices() -> Dict[str, tuple]:
    """deferred's options that take one of a few values, and those values
    (its settings table, plugins.integrators.deferred.settings.OPTIONS)."""
    from plugins.integrators.deferred.settings import OPTIONS
    return {o.name: tuple(o.choices) for o in OPTIONS if o.kind == "choice"}


def deferred_defaults() -> Dict[str, object]:
    from plugins.integrators.deferred.settings import OPTIONS
    return {o.name: o.default for o in OPTIONS if o.kind == "choice"}


def compare_deferred(scene, ref, settings: Optional[dict] = None, spp: int = 1,
                     repeats: int = 3) -> dict:
    """One deferred configuration (``settings``: option -> value) against
    the reference: its image, the FLIP map, relMSE, FLIP, frame time."""
    from .bench import metrics
    integ = dict({"type": "deferred"}, **(settings or {}))
    t, img = timed(scene, integ, spp, repeats)
    out = dict(errors(img, ref), image=img, time_s=t, spp=spp, integrator=integ)
    out["flip_map"] = metrics.flip_map(img, ref) if metrics.flip_available() else None
    return out


def show_comparison(ref, result, path_curve_rows=None, title=""):
    """Reference | deferred | FLIP map, and the point on path_ref's
    error-against-time curve (the chart)."""
    import matplotlib.pyplot as plt
    from . import imageio
    n = 4 if path_curve_rows else 3
    fig, ax = plt.subplots(1, n, figsize=(3.2 * n, 3.2))
    ax[0].imshow(imageio.tonemap(ref))
    ax[0].set_title("path_ref (reference)", fontsize=8)
    ax[1].imshow(imageio.tonemap(result["image"]))
    ax[1].set_title("deferred, %d spp: %.1f ms\nFLIP %.3f, relMSE %.3g" % (
        result["spp"], 1e3 * result["time_s"], result["flip"], result["relmse"]), fontsize=8)
    if result.get("flip_map") is not None:
        ax[2].imshow(result["flip_map"], cmap="magma", vmin=0, vmax=1)
    ax[2].set_title("FLIP error map", fontsize=8)
    for a in ax[:3]:
        a.axis("off")
    if path_curve_rows:
        a = ax[3]
        metric = "flip" if np.isfinite(result["flip"]) else "relmse"
        a.loglog([r["time_s"] for r in path_curve_rows], [r[metric] for r in path_curve_rows],
                 "o-", label="path_ref (1, 4, 16, 64 spp)")
        for r in path_curve_rows:
            a.annotate(str(r["spp"]), (r["time_s"], r[metric]), fontsize=6)
        a.loglog([result["time_s"]], [result[metric]], "r*", ms=12, label="this deferred")
        a.set_xlabel("frame seconds", fontsize=8)
        a.set_ylabel(metric, fontsize=8)
        a.legend(fontsize=6)
        a.grid(True, which="both", alpha=0.3)
        a.set_title("error against time", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    plt.show()
    return fig


def deferred_widgets(scene, ref, spp: int = 1, curve=None):
    """Dropdowns for each of deferred's choice options and a button that
    renders the chosen configuration against ``ref``; None without
    ipywidgets."""
    try:
        import ipywidgets as W
        from IPython.display import clear_output
    except ImportError:
        return None
    defaults = deferred_defaults()
    boxes = {k: W.Dropdown(options=list(v), value=defaults[k], description=k,
                           style={"description_width": "initial"})
             for k, v in deferred_choices().items()}
    spp_w = W.IntSlider(value=spp, min=1, max=16, description="spp")
    out = W.Output()
    button = W.Button(description="render")

    def go(_=None):
        with out:
            clear_output(wait=True)
            settings = {k: b.value for k, b in boxes.items() if b.value != defaults[k]}
            try:
                r = compare_deferred(scene, ref, settings, spp_w.value)
            except Exception as e:                 # a combination a scene refuses
                print("deferred refused %s: %s" % (settings, e))
                return
            print("settings:", settings or "defaults")
            show_comparison(ref, r, curve)
    button.on_click(go)
    return W.VBox([W.HBox(list(boxes.values())[:4]), W.HBox(list(boxes.values())[4:8]),
                   W.HBox(list(boxes.values())[8:]), W.HBox([spp_w, button]), out],
                  layout=W.Layout(flex_flow="column"))


# ------------------------------------------------------------ failure maps
#: The failure-map figures of benchmarks/figures by family (file prefixes).
FAMILIES = {
    "image-based lighting": ("ibl_",),
    "area lights": ("area_",),
    "shadows, AO, shading frequency": ("realtime_",),
    "subsurface": ("sss_",),
    "indirect light (probes, SSR)": ("indirect_",),
    "fitting": ("fit",),
    "denoising": ("denoise",),
    "many lights": ("many_lights",),
}


def failure_figures() -> Dict[str, List[str]]:
    """family -> the committed PNGs of its failure maps."""
    files = sorted(glob.glob(os.path.join(FIGURES, "*.png")))
    out = {}
    for fam, prefixes in FAMILIES.items():
        got = [f for f in files if os.path.basename(f).startswith(prefixes)]
        if got:
            out[fam] = got
    return out


def map_cells() -> Dict[str, dict]:
    """The maps whose cells are scenes, each: {'axes': {axis: values},
    'render': fn(**cell, res) -> (truth, method, label)} (what the map
    compares at that cell)."""
    cells = {
        "screen-space reflections (shading.tools.bench.indirect_maps.ssr_map)": {
            "axes": {"tilt": (0.0, 5.0, 10.0, 20.0), "ssr_thickness": (0.005, 0.02, 0.1, 1.0)},
            "render": _ssr_cell},
        "many lights (shading.tools.bench.many_lights)": {
            "axes": {"lights": (16, 64, 256, 1024), "light_sampler": ("uniform", "bvh")},
            "render": _many_lights_cell},
    }
    from . import denoise
    if denoise.available():
        from .bench.denoise_maps import CASES
        cells["denoising (shading.tools.bench.denoise_maps)"] = {
            "axes": {"case": CASES, "spp": (1, 4, 16)}, "render": _denoise_cell}
    return cells


def _render_dict(d: dict, integrator: dict, spp: int, seed: int = 3) -> np.ndarray:
    import mitsuba as mi
    d = dict(d)
    d["integrator"] = dict(integrator)
    return np.array(mi.render(mi.load_dict(d), spp=spp, seed=seed), dtype=np.float32)[..., :3]


def _ssr_cell(tilt, ssr_thickness, res=64):
    import scenes
    d = scenes.reflecting_floor(res=(res, res * 3 // 4), tilt=float(tilt))
    truth = _render_dict(d, {"type": "deferred", "indirect_specular": "mc"}, 64)
    method = _render_dict(d, {"type": "deferred", "indirect_specular": "ssr",
                              "ssr_thickness": float(ssr_thickness), "ssr_fallback": "environment"},
                          4)
    return truth, method, "deferred ssr (thickness %g), tilt %g" % (ssr_thickness, tilt)


def _many_lights_cell(lights, light_sampler, res=64):
    import scenes
    d = scenes.light_hall(res=(res, res * 3 // 4), lights=int(lights))
    truth = _render_dict(d, {"type": "path_ref", "max_depth": 2, "light_sampler": "bvh"}, 1024)
    method = _render_dict(d, {"type": "path_ref", "max_depth": 2,
                              "light_sampler": light_sampler}, 16)
    return truth, method, "path_ref %s, 16 spp, %d lights" % (light_sampler, lights)


def _denoise_cell(case, spp, res=64):
    import mitsuba as mi
    from . import denoise as D
    from .bench.denoise_maps import MAX_DEPTH, case_scene
    scene = mi.load_dict(case_scene(case, res))
    pt = mi.load_dict({"type": "path_ref", "max_depth": MAX_DEPTH})
    truth = np.array(mi.render(scene, integrator=pt, spp=512, seed=1), dtype=np.float32)[..., :3]
    raw = np.array(mi.render(scene, integrator=pt, spp=int(spp), seed=2), dtype=np.float32)
    albedo, normal = D.features(scene, spp=int(spp), seed=5)
    method = D.denoise(raw[..., :3], albedo, normal)
    return truth, method, "path_ref %d spp + OIDN, %s" % (spp, case)


def show_cell(truth, method, label):
    """Truth | method | FLIP map of one map cell."""
    import matplotlib.pyplot as plt
    from . import imageio
    e = errors(method, truth)
    fig, ax = plt.subplots(1, 3, figsize=(9, 3))
    ax[0].imshow(imageio.tonemap(truth))
    ax[0].set_title("truth", fontsize=8)
    ax[1].imshow(imageio.tonemap(method))
    ax[1].set_title("%s\nFLIP %.3f, relMSE %.3g" % (label, e["flip"], e["relmse"]), fontsize=7)
    from .bench import metrics
    if metrics.flip_available():
        ax[2].imshow(metrics.flip_map(method, truth), cmap="magma", vmin=0, vmax=1)
    ax[2].set_title("FLIP error map", fontsize=8)
    for a in ax:
        a.axis("off")
    fig.tight_layout()
    plt.show()
    return e
