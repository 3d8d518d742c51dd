"""The gradient path through deferred's environment approximations against
re-running their precompute (issue 25.5: "the gradient path must not be
slower than re-running it").

For each of sh, irradiance_map and split_sum at deferred's defaults: the
primal precompute of the environment (what a changed environment costs a
primal render) and one ``render_backward`` of a 64^2 sphere whose gradient
reaches the environment's texels, side by side in one process, warm (the
first round compiles and is not reported), median of the rounds.  Also
split into execution and compilation (Dr.Jit's kernel history), since the
backward's AD accumulation kernels can miss Dr.Jit's kernel cache from one
step to the next.  The "frame alone" row is a backward pass of the same
frame without image-based lighting (the environment seen as background
only); the last column is the gradient path itself, (backward - that) /
precompute.

    .venv/bin/python benchmarks/bench_env_gradients.py [--rounds 4] [--res 64]
        [--prefilter-res 128]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import shading  # noqa: E402  (before drjit: the LLVM check)

shading.set_variant()

import drjit as dr  # noqa: E402
import mitsuba as mi  # noqa: E402
import numpy as np  # noqa: E402

#: Environment texels (rows, columns) and its sun: a 2 x 2 texel patch 100x
#: the rest, so that the split sum's bright excess is exercised.
ENV_SHAPE = (32, 64)


def environment(seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    env = rng.uniform(0.2, 2.0, ENV_SHAPE + (3,)).astype(np.float32)
    env[10:12, 20:22] = 200.0
    return env


def scene(method: str, res: int, env: np.ndarray, prefilter_res: int = 128):
    diffuse, specular = {"sh": ("sh", "none"), "irradiance_map": ("irradiance_map", "none"),
                         "split_sum": ("none", "split_sum"), "none": ("none", "none")}[method]
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "deferred", "ibl_diffuse": diffuse, "ibl_specular": specular,
                       "prefilter_res": prefilter_res},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "ball": {"type": "sphere", "bsdf": {"type": "pbr", "roughness": 0.3, "metallic": 0.5}},
        "env": {"type": "envmap", "bitmap": mi.Bitmap(env)}})


def precompute(method: str, sc, prefilter_res: int = 128) -> None:
    """The primal precompute deferred runs for a new environment."""
    from plugins.integrators.deferred import environment_radiance
    from shading.realtime.ibl import cubemap, sh
    rad = environment_radiance(sc.emitters()[0])
    if method == "none":
        return
    if method == "sh":
        dr.eval(sh.sh_project(rad, 2, like=mi.Float))
    elif method == "irradiance_map":
        cubemap.irradiance_map(rad, 32, like=mi.Float)
    else:
        cubemap.prefilter_map(rad, res=prefilter_res, samples=64, like=mi.Float)
    dr.sync_thread()


def backward(sc, params, res: int, seed: int) -> None:
    x = mi.TensorXf(params["env.data"])
    dr.enable_grad(x)
    params["env.data"] = x
    params.update()
    sc.integrator().render_backward(sc, params, mi.TensorXf(np.ones((res, res, 3), np.float32)),
                                    seed=seed, spp=1)
    dr.eval(dr.grad(x))
    dr.sync_thread()
    dr.disable_grad(x)


def timed(f):
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    t = time.perf_counter()
    f()
    wall = time.perf_counter() - t
    hist = dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    compile_s = sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in hist) / 1e3
    return wall, compile_s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--prefilter-res", type=int, default=128, help="deferred's prefilter_res")
    args = ap.parse_args(argv)
    env = environment()
    print("%-15s %12s %12s %8s %16s %20s" % ("method", "precompute", "backward", "ratio",
                                             "backward compile", "(backward - frame's)"))
    frame = None
    for method in ("none", "sh", "irradiance_map", "split_sum"):
        sc = scene(method, args.res, env, args.prefilter_res)
        params = mi.traverse(sc)
        pre, bwd, comp = [], [], []
        for r in range(args.rounds + 1):
            p, _ = timed(lambda: precompute(method, sc, args.prefilter_res))
            b, c = timed(lambda: backward(sc, params, args.res, r))
            if r:                                   # round 0 compiles
                pre.append(p)
                bwd.append(b)
                comp.append(c)
        p, b = statistics.median(pre), statistics.median(bwd)
        if method == "none":            # the frame's own backward: no environment precompute
            frame = b
            print("%-15s %12s %10.3f s %8s %14.3f s" % ("frame alone", "-", b, "-",
                                                        statistics.median(comp)))
            continue
        print("%-15s %10.3f s %10.3f s %8.2f %14.3f s %13.2f" % (
            method, p, b, b / p, statistics.median(comp), (b - frame) / p))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
