"""The render lane: every integrator and every method of each part of
``deferred`` on one scene, at a tiny size, in this process.

    python tests/lanes.py SCENE [--width 8] [--res 12]

prints one JSON line per configuration ({"config", "ok", "finite",
"error"}) and a last line {"done": n}.  tests/test_lanes.py runs it in one
subprocess per scene, so that a crash (a segmentation fault from an
out-of-bounds read) fails that scene's test and names it, instead of
killing the suite.  ``--width 8`` forces Dr.Jit's LLVM target to AVX2's 8
lanes before the first kernel (shading.boot.llvm.force_width), the width on
which a NaN float-to-index conversion reads at 2^31 (shading/bounds.py).

A scene is a name of scenes/ (its builder at the tiny size), a path to an
XML or glTF file, or ``hostile:NAME``, a builder of tests/hostile_scenes.py.
"""
import argparse
import json
import os
import sys
import warnings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _p in (ROOT, os.path.join(ROOT, "tests")):
    if _p not in sys.path:
        sys.path.insert(0, _p)

#: Knobs that keep every method cheap without leaving its code path.
SMALL = {"shadow_map_res": 32, "prefilter_res": 8, "prefilter_samples": 4,
         "irradiance_res": 4, "env_samples": 4, "area_samples": 2, "ao_samples": 2,
         "contact_steps": 4, "ltc_size": 8, "sss_lut_size": 4, "sss_taps": 5,
         "probe_spp": 1, "probe_quadrature": 2, "indirect_max_depth": 3,
         "refl_probe_res": 8, "refl_probe_spp": 1}

#: Each part of ``deferred`` and its methods, its default first.
DEFERRED_PARTS = {
    "ibl_diffuse": ("sh", "irradiance_map", "mc", "none"),
    "ibl_specular": ("split_sum", "mc", "none"),
    "area": ("ltc", "representative_point", "mc"),
    "shadows": ("raytraced", "none", "shadow_map", "pcf", "pcss", "volume"),
    "contact_shadows": (False, True),
    "ao": ("none", "material", "raytraced", "ssao", "gtao"),
    "shading": ("phong", "gouraud", "flat"),
    "sss": ("none", "screen_space", "preintegrated"),
    "indirect_diffuse": ("none", "probes", "mc"),
    "indirect_specular": ("none", "probes", "ssr", "mc"),
}


def configurations():
    """(label, integrator dict) of every configuration the lane renders:
    path_ref, ambient_occlusion's methods, deferred at its defaults and with
    each other method of each part (the rest at the defaults)."""
    out = [("path_ref", {"type": "path_ref", "max_depth": 4}),
           ("path_ref max_depth=2", {"type": "path_ref", "max_depth": 2}),
           ("path_ref light_sampler=bvh", {"type": "path_ref", "max_depth": 3,
                                            "light_sampler": "bvh"}),
           ("prb (Mitsuba's)", {"type": "prb", "max_depth": 4})]
    for method in ("raytraced", "ssao", "gtao"):
        out.append(("ambient_occlusion method=%s" % method,
                    {"type": "ambient_occlusion", "method": method}))
    out.append(("deferred defaults", dict(SMALL, type="deferred")))
    for part, methods in DEFERRED_PARTS.items():
        for method in methods[1:]:
            out.append(("deferred %s=%s" % (part, method),
                        dict(SMALL, type="deferred", **{part: method})))
    return out


def load_scene(scene, res):
    """The mi.Scene of a scene name of scenes/ (built at res x res, 1 spp) or
    of an XML / glTF file."""
    import inspect
    import mitsuba as mi
    import scenes
    if scene.endswith((".gltf", ".glb")):
        from shading.tools.gltf import load_gltf
        return mi.load_dict(load_gltf(scene, resolution=(res, res), spp=1))
    if scene.endswith(".xml"):
        return mi.load_file(scene)
    if scene.startswith("hostile:"):
        import hostile_scenes
        return mi.load_dict(hostile_scenes.BUILDERS[scene[len("hostile:"):]](res=res))
    params = inspect.signature(scenes.builder(scene)).parameters
    kwargs = {k: v for k, v in (("res", res), ("spp", 1)) if k in params}
    return mi.load_dict(scenes.build(scene, **kwargs))


def debug_flags():
    """Dr.Jit's bounds checks on, with packet scatters off.

    Why packet operations go off: in Dr.Jit 1.5.0 a packet scatter-add on
    the LLVM backend into a small target (an image block of at most
    ``llvm_expand_threshold`` entries: ReduceMode.Expand, one copy of the
    target per thread) is bounds-checked with the *expanded* index (thread
    t writes at t x size + i) against the *unexpanded* size, so every lane
    run by a second thread is reported ("out-of-bounds packet write to
    position 2 size - 4 in an array of size ...", common.py:399, film
    blocks of Mitsuba's own integrators as well as ours) and, the check
    masking what it reports, dropped: the image comes out black.  Measured
    here: with 1 thread, or with JitFlag.PacketOps off, the same renders
    report nothing and are right (equal to the render without checks).  A
    false positive of the check, not a write out of bounds; with packet
    operations off the check is exact, so it hides nothing of ours."""
    import drjit as dr
    dr.set_flag(dr.JitFlag.PacketOps, False)
    dr.set_flag(dr.JitFlag.Debug, True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--width", type=int, default=0, help="force the LLVM vector width (8)")
    ap.add_argument("--res", type=int, default=12)
    ap.add_argument("--only", default=None, help="only configurations whose label contains this")
    ap.add_argument("--debug", action="store_true",
                    help="Dr.Jit's bounds checks on (JitFlag.Debug, packet operations off: "
                         "see debug_flags)")
    args = ap.parse_args(argv)
    if args.width:
        os.environ["SHADING_VECTOR_WIDTH"] = str(args.width)
    import shading
    shading.set_variant("llvm_ad_rgb")
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    from shading.boot import llvm
    if args.debug:
        debug_flags()
    print(json.dumps({"target": llvm.target()}), flush=True)
    warnings.simplefilter("ignore")
    scene = load_scene(args.scene, args.res)
    n = 0
    for label, integ in configurations():
        if args.only and args.only not in label:
            continue
        rec = {"config": label, "ok": False, "finite": None, "error": None}
        print(json.dumps({"start": label}), flush=True)      # the last line before a crash
        try:
            img = np.array(mi.render(scene, integrator=mi.load_dict(integ), seed=1, spp=1))
            dr.sync_thread()
            rec["finite"] = bool(np.isfinite(img).all())
            rec["ok"] = True
        except Exception as e:      # reported, judged by the test
            rec["error"] = "%s: %s" % (type(e).__name__, str(e).splitlines()[0] if str(e) else "")
        print(json.dumps(rec), flush=True)
        n += 1
    print(json.dumps({"done": n}), flush=True)


if __name__ == "__main__":
    main()
