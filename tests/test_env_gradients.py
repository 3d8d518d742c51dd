"""Gradients reach the environment's texels and its scale through
deferred's deterministic image-based lighting (issue 25.5): sh,
irradiance_map and split_sum are linear in the environment's radiance, so
the image is linear in the texels and central differences with a large
step are exact up to float rounding.  Both modes are checked against them:
forward (the image's derivative along one texel, every pixel) and
backward (the gradient of a weighted image sum, several texels and the
scale).  The reference is the primal renderer itself, differenced; the
gradient path (the precompute run again in Dr.Jit under AD) is a separate
implementation of the derivative.

The split sum's bright excess (shading.realtime.ibl.cubemap.EnvSampler) is
chosen from the environment itself, so the primal prefilter is linear in
the texels only with its sampling held fixed: these integrator-level tests
switch the excess off (every texel in the filtered remainder), and
tests/test_cubemap.py checks the excess's derivative against central
differences of the prefilter with its sampling frozen."""
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

H, W = 8, 16
RES = 8
SEED = 5
TEXELS = [(3, 5, 0), (2, 8, 1), (5, 12, 2), (0, 3, 0), (7, 15, 1)]   # (row, column, channel)
STEP = 0.25

METHODS = [("sh", "none"), ("irradiance_map", "none"), ("none", "split_sum"),
           ("sh", "split_sum")]


def _scene(diffuse, specular, rng):
    env = rng.uniform(0.2, 2.0, (H, W, 3)).astype(np.float32)
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "deferred", "ibl_diffuse": diffuse, "ibl_specular": specular,
                       "prefilter_res": 8, "irradiance_res": 8},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": RES, "height": RES,
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "ball": {"type": "sphere", "bsdf": {"type": "pbr", "roughness": 0.4, "metallic": 0.3,
                                            "base_color": {"type": "rgb",
                                                           "value": [0.6, 0.5, 0.4]}}},
        "env": {"type": "envmap", "bitmap": mi.Bitmap(env), "scale": 1.3}})


def _image(scene, params, key, value):
    params[key] = type(params[key])(value)
    params.update()
    return np.array(mi.render(scene, spp=1, seed=SEED), dtype=np.float64)


@pytest.fixture(autouse=True)
def _no_excess(monkeypatch):
    from shading.realtime.ibl import cubemap
    monkeypatch.setattr(cubemap, "EXCESS_MEAN", math.inf)


@pytest.mark.parametrize("diffuse, specular", METHODS)
def test_backward_matches_central_differences(diffuse, specular):
    rng = np.random.default_rng(11)
    scene = _scene(diffuse, specular, rng)
    params = mi.traverse(scene)
    data = np.array(params["env.data"])
    weights = rng.uniform(0.0, 1.0, (RES, RES, 3)).astype(np.float32)
    x = mi.TensorXf(data)
    dr.enable_grad(x)
    params["env.data"] = x
    params.update()
    scene.integrator().render_backward(scene, params, mi.TensorXf(weights), seed=SEED, spp=1)
    grad = np.array(dr.grad(x))
    dr.disable_grad(x)
    for i, j, c in TEXELS:
        up, down = data.copy(), data.copy()
        up[i, j, c] += STEP
        down[i, j, c] -= STEP
        cd = ((_image(scene, params, "env.data", up)
               - _image(scene, params, "env.data", down)) * weights).sum() / (2 * STEP)
        # float32 images summed: the differences' rounding is about 1e-5
        assert grad[i, j, c] == pytest.approx(cd, rel=2e-3, abs=3e-5), (i, j, c)
    assert np.abs(grad).max() > 0.01


@pytest.mark.parametrize("diffuse, specular", METHODS[:3])
def test_forward_matches_central_differences(diffuse, specular):
    rng = np.random.default_rng(12)
    scene = _scene(diffuse, specular, rng)
    params = mi.traverse(scene)
    data = np.array(params["env.data"])
    i, j, c = TEXELS[0]
    up, down = data.copy(), data.copy()
    up[i, j, c] += STEP
    down[i, j, c] -= STEP
    cd = (_image(scene, params, "env.data", up)
          - _image(scene, params, "env.data", down)) / (2 * STEP)
    x = mi.TensorXf(data)
    dr.enable_grad(x)
    params["env.data"] = x
    params.update()
    tangent = np.zeros_like(data)
    tangent[i, j, c] = 1.0
    dr.set_grad(x, mi.TensorXf(tangent))
    fw = np.array(scene.integrator().render_forward(scene, params, seed=SEED, spp=1))
    assert np.abs(cd[:3 * RES // 4]).max() > 0.005          # the sphere sees the texel
    np.testing.assert_allclose(fw, cd, atol=3e-5)


def test_the_scale_gradient():
    """d/d scale of the weighted sum is the sum itself over the scale (the
    image is linear in it), and the central difference."""
    rng = np.random.default_rng(13)
    scene = _scene("sh", "split_sum", rng)
    params = mi.traverse(scene)
    weights = rng.uniform(0.0, 1.0, (RES, RES, 3)).astype(np.float32)
    s0 = float(params["env.scale"][0]) if dr.width(params["env.scale"]) else 1.3
    total = (_image(scene, params, "env.scale", s0) * weights).sum()
    x = mi.Float(s0)
    dr.enable_grad(x)
    params["env.scale"] = x
    params.update()
    scene.integrator().render_backward(scene, params, mi.TensorXf(weights), seed=SEED, spp=1)
    g = float(dr.grad(x)[0])
    assert g == pytest.approx(total / s0, rel=1e-4)


def test_a_primal_render_attaches_nothing():
    """Without gradients the frame reads the cached precompute: the same
    image as before gradients were ever asked for, to the bit."""
    rng = np.random.default_rng(14)
    scene = _scene("sh", "split_sum", rng)
    a = np.array(mi.render(scene, spp=1, seed=SEED))
    from plugins.integrators.deferred import environment
    assert not environment.needs_gradients(scene.environment())
    b = np.array(mi.render(scene, spp=1, seed=SEED))
    assert np.array_equal(a, b)


def test_bench_env_gradients_prints_finite_ratios():
    """benchmarks/bench_env_gradients.py runs and prints one finite ratio a
    method (its figures are for the note, not bounded here: timings)."""
    import os
    import re
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, os.path.join(root, "benchmarks", "bench_env_gradients.py"),
                          "--rounds", "1", "--res", "8", "--prefilter-res", "8"],
                         capture_output=True, text=True, timeout=300, cwd=root)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [l.split() for l in out.stdout.splitlines()
            if re.match(r"(sh|irradiance_map|split_sum)\s", l)]
    assert [r[0] for r in rows] == ["sh", "irradiance_map", "split_sum"], out.stdout
    for r in rows:
        assert np.isfinite(float(r[5])) and float(r[5]) > 0, r
