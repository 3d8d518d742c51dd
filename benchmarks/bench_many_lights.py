"""Many lights (issue 26): frame time against the number of windowed point
lights on ``scenes.light_hall`` (a script, not a test).

Per light count: ``deferred`` with clustered culling (the default), with
``light_culling = none`` (every light shaded everywhere: one light's code
per light in the kernel, so only up to ``--max-unculled`` lights), and
one ``path_ref`` max_depth-2 sample per pixel (its light chosen
uniformly, and by the light BVH: ``light_sampler = bvh``), each timed warm to ``dr.sync_thread()``, the median of
``--repeats``; the figure the issue's goal reads is the clustered frame
over the clustered 1-light frame.  Also: the mean number of lights a
cluster lists, and whether the culled image equals the unculled one.

Usage: python benchmarks/bench_many_lights.py [--res 128x96] [--lights 1,16,64,256,1024]
       [--repeats 5] [--max-unculled 256] [--shadows raytraced|none]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

import shading


def timed(fn, repeats):
    import drjit as dr
    fn()
    fn()                      # warm: kernels compiled or read from the cache
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        img = fn()
        dr.eval(img)
        dr.sync_thread()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", default="128x96")
    ap.add_argument("--lights", default="1,16,64,256,1024")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--max-unculled", type=int, default=256)
    ap.add_argument("--shadows", default="raytraced", choices=("raytraced", "none"))
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.res.lower().split("x"))
    shading.set_variant()
    import mitsuba as mi
    import scenes
    print("light_hall %dx%d, shadows %s, median of %d warm frames" % (w, h, args.shadows,
                                                                      args.repeats))
    print("%7s %12s %12s %12s %12s %10s %12s %10s" % ("lights", "clustered s", "unculled s",
                                                       "path_ref s", "p_ref bvh s", "x 1 light",
                                                       "mean list", "equal"))
    base = None
    for n in (int(x) for x in args.lights.split(",")):
        scene = mi.load_dict(scenes.light_hall(res=(w, h), lights=n))
        culled = mi.load_dict({"type": "deferred", "shadows": args.shadows})
        t_c = timed(lambda: mi.render(scene, integrator=culled, spp=1), args.repeats)
        img_c = np.array(mi.render(scene, integrator=culled, spp=1, seed=1))
        mean = culled.last_clusters.mean_count if culled.last_clusters is not None else n
        t_u, equal = float("nan"), "-"
        if n <= args.max_unculled:
            plain = mi.load_dict({"type": "deferred", "shadows": args.shadows,
                                  "light_culling": "none"})
            t_u = timed(lambda: mi.render(scene, integrator=plain, spp=1), args.repeats)
            img_u = np.array(mi.render(scene, integrator=plain, spp=1, seed=1))
            equal = "%.1e" % (np.abs(img_c - img_u).max() / max(float(img_u.max()), 1e-9))
        ref = mi.load_dict({"type": "path_ref", "max_depth": 2})
        t_p = timed(lambda: mi.render(scene, integrator=ref, spp=1), args.repeats)
        tree = mi.load_dict({"type": "path_ref", "max_depth": 2, "light_sampler": "bvh"})
        t_b = timed(lambda: mi.render(scene, integrator=tree, spp=1), args.repeats)
        base = t_c if base is None else base
        print("%7d %12.4f %12.4f %12.4f %12.4f %10.2f %12.1f %10s" % (
            n, t_c, t_u, t_p, t_b, t_c / base, mean, equal), flush=True)
    print("x 1 light: the clustered frame over the first row's; equal: max |culled - "
          "unculled| / max(unculled)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
