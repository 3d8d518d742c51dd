"""Frame time of the ``deferred`` integrator against ``path_ref`` (a script).

Issue 10's ratio: a whole deferred frame against one path-traced sample per
pixel.  Per configuration, on the same scene and resolution:

- deferred at 1 spp (one primary hit per pixel, the deterministic IBL
  methods need no more) with one IBL configuration: ``sh`` + ``split_sum``
  (the defaults), ``irradiance_map`` + ``split_sum``, ``mc`` + ``mc`` at
  ``env_samples`` 16; and the defaults on ``lights_showcase`` (punctual
  lights plus one area light, no environment); ``none`` + ``none`` (the
  G-buffer and the camera-visible emission alone) as the floor; the
  defaults with ``ao = material`` (a glTF asset's occlusion texture);
- against ``path_ref`` at max_depth 2 (direct lighting: deferred's truth)
  and 1 spp.

Both are loaded once and warmed (the first render compiles the kernels,
or reads Dr.Jit's disk cache, and builds deferred's environment
precomputation); then A B A B ... interleaved, each render timed to
``dr.sync_thread()`` (the LLVM backend is asynchronous; deferred's own
``timings()["frame"]`` is printed beside it), alternating which
goes first, and the figure is the median of the pair ratios
deferred / path_ref (the machine's speed drifts: shared/PLATFORM.md, and
``shading.tools.bench.run.paired_ratio``).  The precompute time (SH
projection, irradiance and prefiltered maps), which a real-time engine pays
once per environment, is printed apart, from ``deferred``'s ``timings()``
of the first render; warm frames hit its cache.

Usage: python benchmarks/bench_deferred.py [--res 256x112] [--pairs 7]
       [--quick] [--scene ibl_grid | ASSET.gltf] [--prefilter-res N] [--variant V]
       [--out results.json]
Writes nothing unless --out.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys

import shading

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_path_ref import timed  # noqa: E402  (a render timed to dr.sync_thread())

#: deferred configurations: (label, scene, integrator properties).
CONFIGS = (
    ("sh + split_sum (defaults)", "ibl_grid", {}),
    ("irradiance_map + split_sum", "ibl_grid", {"ibl_diffuse": "irradiance_map"}),
    ("mc + mc, env_samples 16", "ibl_grid", {"ibl_diffuse": "mc", "ibl_specular": "mc",
                                             "env_samples": 16}),
    ("none + none (G-buffer only)", "ibl_grid", {"ibl_diffuse": "none", "ibl_specular": "none"}),
    ("defaults, ao = material", "ibl_grid", {"ao": "material"}),
    ("lights_showcase (defaults)", "lights_showcase", {}),
)

#: path_ref's depth: direct lighting, deferred's ground truth.
REF_DEPTH = 2
#: spp of both: one deferred frame against one path-traced sample per pixel.
SPP = 1


def scene_dict(name, width, height):
    """Scene ``name`` of ``scenes`` (any builder taking res, spp, max_depth),
    or a glTF file (``.gltf`` / ``.glb``: its own lights, or the studio
    environment)."""
    from shading.tools.bench.scenes import is_gltf
    if is_gltf(name):
        import warnings
        from shading.tools import gltf
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", gltf.GltfWarning)
            return gltf.load_gltf(name, resolution=(width, height), spp=SPP, max_depth=REF_DEPTH)
    import scenes
    d = getattr(scenes, name)(res=(width, height), spp=SPP, max_depth=REF_DEPTH)
    d["sensor"]["film"].update(width=width, height=height)
    return d


def bench_config(label, name, props, width, height, pairs, prefilter_res=None):
    import mitsuba as mi
    scene = mi.load_dict(scene_dict(name, width, height))
    dprops = dict({"type": "deferred"}, **props)
    if prefilter_res:
        dprops["prefilter_res"] = prefilter_res
    deferred = mi.load_dict(dprops)
    ref = mi.load_dict({"type": "path_ref", "max_depth": REF_DEPTH})
    run = {
        "deferred": lambda seed: mi.render(scene, integrator=deferred, spp=SPP, seed=seed),
        "path_ref": lambda seed: mi.render(scene, integrator=ref, spp=SPP, seed=seed),
    }
    first = {k: timed(lambda: f(0)) for k, f in run.items()}
    t = deferred.timings()
    precompute = float(t["precompute"])
    times = {k: [] for k in run}
    ratios, own = [], []
    for i in range(pairs):
        order = ("deferred", "path_ref") if i % 2 == 0 else ("path_ref", "deferred")
        ti = {}
        for k in order:
            ti[k] = timed(lambda: run[k](i + 1))
            if k == "deferred":         # deferred's own frame time (no cache check)
                own.append(float(deferred.timings()["frame"]))
        for k in ti:
            times[k].append(ti[k])
        ratios.append(ti["deferred"] / ti["path_ref"])
    return {"config": label, "scene": name, "props": props, "width": width, "height": height,
            "spp": SPP, "pairs": pairs, "precompute_s": precompute,
            "first_s": first, "median_s": {k: statistics.median(v) for k, v in times.items()},
            "ratio": statistics.median(ratios), "ratios": ratios,
            "deferred_frame_s": statistics.median(own)}


def parse_res(s):
    w, h = s.lower().split("x")
    return int(w), int(h)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=parse_res, default=None,
                    help="WxH (default 256x112; --quick 128x56)")
    ap.add_argument("--pairs", type=int, default=None,
                    help="interleaved pairs per configuration (default 7; --quick 3)")
    ap.add_argument("--quick", action="store_true", help="a smaller, shorter run")
    ap.add_argument("--scene", default="ibl_grid",
                    help="scene of the IBL configurations (a scenes builder or a .gltf / "
                         ".glb file; default %(default)s under sky.exr); lights_showcase is "
                         "always run too")
    ap.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant (default %(default)s)")
    ap.add_argument("--prefilter-res", type=int, default=None,
                    help="deferred's prefilter_res (default: the integrator's own)")
    ap.add_argument("--out", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    width, height = args.res or ((128, 56) if args.quick else (256, 112))
    pairs = args.pairs or (3 if args.quick else 7)
    shading.set_variant(args.variant)
    import drjit as dr
    print("deferred (1 spp) vs path_ref (max_depth %d, %d spp), %dx%d, %d interleaved pairs, "
          "%d threads" % (REF_DEPTH, SPP, width, height, pairs, dr.thread_count()))
    print("%-28s %-16s %10s %10s %10s %12s %9s %9s" % (
        "configuration", "scene", "deferred s", "(own) s", "path_ref s", "precompute s",
        "ratio", "first s"))
    rows = []
    for label, name, props in CONFIGS:
        name = args.scene if name == "ibl_grid" else name
        r = bench_config(label, name, props, width, height, pairs, args.prefilter_res)
        rows.append(r)
        print("%-28s %-16s %10.4f %10.4f %10.4f %12.3f %9.3f %9.2f" % (
            label, name, r["median_s"]["deferred"], r["deferred_frame_s"],
            r["median_s"]["path_ref"],
            r["precompute_s"], r["ratio"], r["first_s"]["deferred"]), flush=True)
    print("ratio = deferred frame / path_ref 1-spp frame, median of the pair ratios; "
          "precompute (once per environment) not in the frame time")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)
    ok = all(math.isfinite(r["ratio"]) and r["ratio"] > 0 for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
