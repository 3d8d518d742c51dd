"""``python -m shading render [SCENE]``: render a scene to a linear EXR and
an sRGB PNG preview.

SCENE is a Mitsuba 3 XML file, a glTF 2.0 file (.gltf/.glb, read by
:mod:`shading.tools.gltf`) or the name of one of the project's scene
builders (``scenes.all_names()``); with none, the embedded default scene
(``scenes.DEFAULT_SCENE``, built from its Python builder, no file needed).

The image is rendered in passes, one ``mi.render`` per pass with its own
seed, and the passes are averaged weighted by their sample counts, so a
progress bar runs and Ctrl-C stops early keeping (and writing) what is done.
Loading and rendering are :mod:`shading.tools.render`; this module parses,
prints and turns errors into one line.
"""
from __future__ import annotations

import os
import re
import sys
import time

import numpy as np

from shading.cli import UserError
from shading.tools import render as R

HELP = ("render a scene (XML or glTF file, or scene name; default: the embedded Cornell box) "
        "to a linear EXR plus an sRGB PNG preview")

#: Default samples per pixel (64 spp = 8 passes of R.DEFAULT_PASS_SPP).
DEFAULT_SPP = 64


def add_arguments(parser):
    parser.add_argument("scene", nargs="?", default=None, metavar="SCENE",
                        help="XML or glTF (.gltf/.glb) scene file, or scene name (%s); default: the embedded "
                             "default scene" % ", ".join(R.scene_names()))
    parser.add_argument("--spp", type=int, default=DEFAULT_SPP,
                        help="samples per pixel (default %d)" % DEFAULT_SPP)
    parser.add_argument("--out", "-o", default=None, metavar="FILE.exr",
                        help="output EXR; the PNG preview goes beside it "
                             "(default: <scene name>.exr)")
    parser.add_argument("--seed", type=int, default=0,
                        help="base seed; pass i renders with a seed derived from (seed, i)")
    parser.add_argument("--resolution", "-r", default=None, metavar="WxH",
                        help="film size, WxH or N for NxN, applied to any scene "
                             "(default: the scene's)")
    parser.add_argument("--variant", default=None,
                        help="Mitsuba variant (default: cuda_ad_rgb if usable, else llvm_ad_rgb)")
    parser.add_argument("--aov", default=None, metavar="LIST",
                        help="extra EXR channels, comma-separated, from: %s "
                             "(a 'name:type' item names the channel)" % ", ".join(R.AOV_TYPES))
    parser.add_argument("--max-depth", type=int, default=None,
                        help="override the integrator's max_depth (scenes exposing it)")
    parser.add_argument("--passes", type=int, default=None,
                        help="number of passes (default: spp / %d, at least 1)"
                             % R.DEFAULT_PASS_SPP)
    parser.add_argument("--integrator", default=None, metavar="NAME",
                        help="render with this integrator plugin instead of the scene's "
                             "(path_ref, deferred, path, ...)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="an option of --integrator (repeatable), e.g. --set max_depth=2")
    parser.add_argument("--denoise", nargs="?", const="aux", default=None,
                        choices=("aux", "color"),
                        help="denoise the render with Open Image Denoise (the optional "
                             "package pyoidn): 'aux' (default) with the first non-delta hit's "
                             "albedo and normal, 'color' with the colour alone; renders with "
                             "a box pixel filter, which the denoiser needs")
    parser.add_argument("--compare", default=None, metavar="REF.exr",
                        help="compare the render with this reference image (EXR of the same "
                             "size): prints its relMSE and FLIP and writes an HTML image "
                             "comparator (slider, FLIP map, exposure, zoom) beside the output")
    add_display_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


# ---------------------------------------------------------------------------
# Arguments
# ---------------------------------------------------------------------------

def add_display_arguments(parser, what: str = "the PNG preview", tonemap: str = "neutral"):
    """``--environment FILE``, ``--exposure EV`` and ``--tonemap NAME``, the
    same on every command (render, fit, recommend, bench): the light of a
    glTF asset, and how an image is shown (``what``: the PNG preview, or the
    images FLIP judges)."""
    parser.add_argument("--environment", default=None, metavar="FILE",
                        help="EXR/HDR environment lighting a glTF asset (default: the neutral "
                             "studio, scenes/studio.exr, when the asset has no light)")
    parser.add_argument("--exposure", type=float, default=0.0, metavar="EV",
                        help="exposure of %s in stops: 2^EV x radiance (EXR files stay "
                             "linear; default 0)" % what)
    parser.add_argument("--tonemap", default=tonemap, metavar="NAME",
                        help="tone mapper of %s: neutral (Khronos PBR Neutral), aces "
                             "(Narkowicz 2015), none (a clip); default %s" % (what, tonemap))


def check_display(args):
    """The checked ``(exposure, tonemap)`` of :func:`add_display_arguments`'
    options (an environment file is checked with the scene it lights)."""
    from shading.tools import tonemap
    try:
        d = tonemap.Display(float(args.exposure), args.tonemap)
    except ValueError as e:
        raise UserError("--" + str(e)) from None
    return d.exposure, d.tonemap


def parse_resolution(text: str):
    """'WxH' or 'N' -> (W, H)."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX,]\s*(\d+)\s*)?", str(text))
    if not m:
        raise UserError("--resolution %r: expected WxH (e.g. 320x240) or N" % text)
    w = int(m.group(1))
    h = int(m.group(2)) if m.group(2) else w
    if w < 1 or h < 1:
        raise UserError("--resolution %r: width and height must be positive" % text)
    return w, h


def load_scene(spec=None, resolution=None, spp=None, max_depth=None, environment=None,
               box_filter=False):
    """:func:`shading.tools.render.load_scene` with its errors as
    :class:`UserError`; returns ``(scene, label)``."""
    try:
        return (R.load_scene(spec, resolution, spp, max_depth, environment, box_filter),
                R.scene_label(spec))
    except R.SceneError as e:
        raise UserError(str(e)) from None


def parse_aovs(text: str):
    """'albedo,depth' or 'a:albedo,...' -> [(name, type), ...]."""
    items = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        name, _, kind = item.partition(":")
        kind = kind or name
        if kind not in R.AOV_TYPES:
            raise UserError("--aov: unknown AOV %r; allowed: %s" % (kind, ", ".join(R.AOV_TYPES)))
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise UserError("--aov: bad channel name %r" % name)
        items.append((name, kind))
    if not items:
        raise UserError("--aov: no AOV named")
    return items


# ---------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------

def _set_variant(variant):
    import shading
    try:
        return shading.set_variant(variant)
    except (ValueError, RuntimeError) as e:
        raise UserError(str(e)) from None


def run(args) -> int:
    if args.spp < 1:
        raise UserError("--spp must be at least 1, got %d" % args.spp)
    if args.passes is not None and args.passes < 1:
        raise UserError("--passes must be at least 1, got %d" % args.passes)
    if args.max_depth is not None and args.max_depth < 1:
        raise UserError("--max-depth must be at least 1, got %d" % args.max_depth)
    resolution = parse_resolution(args.resolution) if args.resolution else None
    aovs = parse_aovs(args.aov) if args.aov else None
    if args.scene is not None and R.is_scene_file(args.scene) and not os.path.isfile(args.scene):
        raise UserError("scene file not found: %s" % args.scene)

    check_display(args)
    if args.set and not args.integrator:
        raise UserError("--set needs --integrator NAME (the options are that integrator's)")
    if args.compare is not None and not os.path.isfile(args.compare):
        raise UserError("--compare %r: reference image not found" % args.compare)
    if args.out is not None and not args.out.lower().endswith(".exr"):
        raise UserError("--out %r: the output must be an .exr file (the PNG preview is "
                        "written beside it)" % args.out)

    variant = _set_variant(args.variant)
    import drjit as dr
    from shading.tools import imageio
    reference = read_reference(args.compare) if args.compare is not None else None
    if args.denoise:
        from shading.tools import denoise as D
        if not D.available():
            raise UserError("--denoise needs the optional package pyoidn (Intel Open Image "
                            "Denoise): " + D.EXTRA)

    t0 = time.perf_counter()
    scene, label = load_scene(args.scene, resolution, args.spp, args.max_depth, args.environment,
                              box_filter=bool(args.denoise))
    load_time = time.perf_counter() - t0
    integrator = None
    if args.integrator:
        if aovs:
            raise UserError("--integrator and --aov together are not supported yet")
        try:
            integrator = R.make_integrator(args.integrator, args.set)
        except R.SceneError as e:
            raise UserError(str(e)) from None
    elif aovs:
        integrator = R.aov_integrator(scene, aovs)
    film = scene.sensors()[0].film()
    width, height = (int(v) for v in film.crop_size())
    if reference is not None and reference.shape[:2] != (height, width):
        raise UserError("--compare %r: the reference is %dx%d, the render %dx%d (give "
                        "--resolution %dx%d)" % (args.compare, reference.shape[1],
                                                reference.shape[0], width, height,
                                                reference.shape[1], reference.shape[0]))

    out = args.out or label + ".exr"
    png = os.path.splitext(out)[0] + ".png"

    from tqdm import tqdm
    bar = tqdm(total=args.spp, unit="spp", desc="render %s" % label, file=sys.stderr,
               disable=True if args.no_progress else None, leave=False)
    try:
        result = R.render_passes(scene, args.spp, args.passes, args.seed, integrator,
                               progress=bar.update)
    finally:
        bar.close()
    dr.sync_thread()

    image = result["image"]
    denoised = None
    if args.denoise:
        t_d = time.perf_counter()
        albedo = normal = None
        if args.denoise == "aux":
            albedo, normal = D.features(scene, spp=min(result["spp"], 64), seed=args.seed + 7919)
        t_f = time.perf_counter()
        image = np.array(image, dtype=np.float32, copy=True)
        image[:, :, :3] = D.denoise(image[:, :, :3], albedo, normal)
        denoised = (t_f - t_d, time.perf_counter() - t_f)
    names = R.channel_names(image.shape[2], integrator)
    header = {"comment": "python -m shading render %s: %d spp, seed %d, variant %s"
                         % (label, result["spp"], args.seed, variant)}
    try:
        imageio.write_exr(out, image, names=names, header=header)
        imageio.write_png(png, image[:, :, :3], args.exposure, args.tonemap)
    except OSError as e:
        raise UserError("cannot write %s: %s" % (out, e)) from None

    render_time = sum(result["times"])
    samples = width * height * result["spp"]
    rate = samples / max(render_time, 1e-9)
    print("%s: %dx%d, %d spp in %d pass%s, %.2f s (first pass %.2f s, includes kernel "
          "compilation; scene load %.2f s), %.3g M samples/s"
          % (label, width, height, result["spp"], result["passes"],
             "" if result["passes"] == 1 else "es", render_time, result["times"][0],
             load_time, rate / 1e6))
    timings = getattr(integrator if integrator is not None else scene.integrator(), "timings",
                      None)
    if callable(timings):               # deferred: its precompute, the probes' bake
        t = timings()
        if t.get("precompute") or t.get("probes"):
            print("  of which precompute (environment maps, shadow maps, probes) %.2f s%s"
                  % (t["precompute"], "; probes %s" % ({"disk": "read from the user cache",
                                                        "baked": "baked and cached",
                                                        "memory": "kept from the last pass"}
                                                       .get(t["probes"], t["probes"]))
                     if t.get("probes") else ""))
    if denoised is not None:
        print("  denoised by %s in %.2f s%s" % (
            "OptiX" if D.backend() == "optix" else "Open Image Denoise", denoised[1],
            " (albedo and normal of the first non-delta hit: %.2f s)" % denoised[0]
            if args.denoise == "aux" else ", colour alone"))
    print("wrote %s (channels %s) and %s" % (out, ", ".join(names), png))
    if reference is not None:
        compare(reference, args.compare, image[:, :, :3], out, label, result, args)
    if result["interrupted"]:
        print("interrupted: kept the %d of %d spp rendered before Ctrl-C"
              % (result["spp"], args.spp), file=sys.stderr)
        return 130
    return 0


def read_reference(path: str) -> np.ndarray:
    """``--compare``'s reference image, read before rendering (one line
    where it cannot be)."""
    from shading.tools import imageio
    try:
        return imageio.read_rgb(path)
    except Exception as e:             # an unreadable or non-image file
        raise UserError("--compare %r: cannot read it as an image: %s" % (path, e)) from None


def compare(ref: np.ndarray, ref_path: str, image: np.ndarray, out: str, label: str,
            result: dict, args) -> str:
    """``--compare``: the render's relMSE and FLIP against the reference
    ``ref`` (read from ``ref_path``), and the HTML comparator
    (shading.tools.viewer) beside ``out``."""
    from shading.tools import viewer
    from shading.tools.bench import metrics
    display = metrics.Display(args.exposure, args.tonemap)
    rel = float(metrics.relmse(image, ref))
    stats = {"relMSE": rel, "spp": result["spp"], "time": "%.2f s" % sum(result["times"])}
    if metrics.flip_available():
        stats["FLIP"] = float(metrics.flip(image, ref, display=display))
    page = os.path.splitext(out)[0] + ".html"
    comp = viewer.comparison(label, ref, [(label, image, stats)],
                             reference_label=os.path.basename(ref_path),
                             exposure=args.exposure, tonemap=args.tonemap)
    viewer.write_page(page, "%s against %s" % (label, os.path.basename(ref_path)), [comp])
    print("compared with %s: relMSE %.4g%s; wrote %s" % (
        ref_path, rel, ", FLIP %.4f" % stats["FLIP"] if "FLIP" in stats else "", page))
    return page
