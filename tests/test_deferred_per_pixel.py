"""``deferred``'s per-pixel conditional (DeferredIntegrator._shade_branched):
primal frames whose shading reads nothing but each lane's own hit run it in
one symbolic conditional on the lanes with a surface, so that the LLVM
backend skips background SIMD packets.  This is a refactoring guard, not a
correctness test: the two forms of the same frame must agree (within float
rounding), and the configurations that read other lanes must keep the plain
form.  Whether either form is right is tested against path_ref elsewhere
(test_deferred.py, test_surfaces.py, test_deferred_shadows.py, ...).
"""
from __future__ import annotations

import numpy as np
import pytest

import mitsuba as mi

from plugins.integrators.deferred.integrator import DeferredIntegrator


def _bumpy(res=16, seed=0):
    rng = np.random.default_rng(seed)
    n = rng.normal(0, 0.3, (res, res, 3))
    n[..., 2] = 1.0
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return {"type": "bitmap", "data": mi.TensorXf(((n + 1) / 2).astype(np.float32)),
            "raw": True, "filter_type": "bilinear"}


def _scene(lights, env=True, res=24):
    """A normal-mapped pbr sphere (two-sided) on a Lambert floor, emissive
    patch, with ``lights`` and a constant environment; most of the frame is
    background."""
    pbr = {"type": "pbr", "base_color": {"type": "rgb", "value": [0.8, 0.5, 0.3]},
           "roughness": 0.35, "metallic": 0.4,
           "emissive": {"type": "rgb", "value": [0.3, 0.1, 0.0]}}
    d = {"type": "scene",
         "sensor": {"type": "perspective", "fov": 30,
                    "to_world": mi.ScalarTransform4f().look_at(origin=[0, 1.0, 4.0],
                                                               target=[0, 0.4, 0], up=[0, 1, 0]),
                    "sampler": {"type": "independent", "sample_count": 1},
                    "film": {"type": "hdrfilm", "width": res, "height": res,
                             "pixel_format": "rgb", "rfilter": {"type": "box"}}},
         "ball": {"type": "sphere", "center": [0, 0.5, 0], "radius": 0.4,
                  "bsdf": {"type": "twosided", "bsdf": {"type": "normalmap",
                                                        "normalmap": _bumpy(), "bsdf": pbr}}},
         "floor": {"type": "rectangle",
                   "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(0.8),
                   "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}}}
    if env:
        d["env"] = {"type": "constant", "radiance": {"type": "rgb", "value": [0.4, 0.5, 0.6]}}
    d.update(lights)
    return mi.load_dict(d)


POINT = {"light": {"type": "point", "position": [1.0, 2.0, 1.5],
                   "intensity": {"type": "rgb", "value": 5.0}}}
SPOT = {"spot": {"type": "spot", "to_world": mi.ScalarTransform4f().look_at(
    origin=[-1, 2, 1], target=[0, 0, 0], up=[0, 1, 0]), "intensity": {"type": "rgb", "value": 8.0}}}
AREA = {"panel": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 2, 0])
                  .rotate([1, 0, 0], 90).scale(0.3),
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 4.0}}}}

#: (label, lights, environment, deferred properties) that run per pixel.
PER_PIXEL = [
    ("env defaults", {}, True, {}),
    ("env irradiance_map", {}, True, {"ibl_diffuse": "irradiance_map"}),
    ("point raytraced", POINT, True, {}),
    ("point shadow_map", POINT, False, {"shadows": "shadow_map", "shadow_map_res": 64}),
    ("spot volume", SPOT, True, {"shadows": "volume"}),
    ("point pcss", POINT, True, {"shadows": "pcss", "shadow_map_res": 64}),
    ("gouraud", POINT, True, {"shading": "gouraud"}),
    ("material ao, ambient", POINT, True, {"ao": "material", "ambient": 0.1}),
    ("contact shadows", POINT, True, {"contact_shadows": True}),
    ("indirect mc", POINT, True, {"indirect_diffuse": "mc"}),
]

#: configurations whose lanes read other lanes: the plain form.
PLAIN = [
    ("area light", AREA, True, {}),
    ("env mc", {}, True, {"ibl_diffuse": "mc"}),
    ("ssao", POINT, True, {"ao": "ssao"}),
    ("raytraced ao", POINT, True, {"ao": "raytraced"}),
    ("ssr", POINT, True, {"indirect_specular": "ssr"}),
]


def _render(scene, props, per_pixel=None, seed=3):
    integ = mi.load_dict({"type": "deferred", **props})
    if per_pixel is not None:
        integ._per_pixel = lambda scene, state: per_pixel
    return np.array(mi.render(scene, integrator=integ, spp=2, seed=seed)), integ


@pytest.mark.parametrize("label, lights, env, props", PER_PIXEL, ids=[c[0] for c in PER_PIXEL])
def test_per_pixel_form_equals_the_plain_form(label, lights, env, props):
    scene = _scene(lights, env)
    integ = mi.load_dict({"type": "deferred", **props})
    integ.render(scene, spp=1)          # sets the render state _per_pixel reads
    assert isinstance(integ, DeferredIntegrator)
    state = integ._render_state(scene)
    assert integ._per_pixel(scene, state), label
    branched, _ = _render(scene, props)
    plain, _ = _render(scene, props, per_pixel=False)
    assert np.isfinite(branched).all()
    assert branched.mean() > 1e-3           # the frame shows something
    scale = max(float(np.abs(plain).max()), 1e-6)
    assert np.abs(branched - plain).max() <= 1e-5 * scale, label


@pytest.mark.parametrize("label, lights, env, props", PLAIN, ids=[c[0] for c in PLAIN])
def test_lanes_reading_other_lanes_keep_the_plain_form(label, lights, env, props):
    scene = _scene(lights, env)
    integ = mi.load_dict({"type": "deferred", **props})
    img = np.array(mi.render(scene, integrator=integ, spp=1))
    assert np.isfinite(img).all()
    assert not integ._per_pixel(scene, integ._render_state(scene)), label


def test_background_and_hidden_environment():
    """The background lanes show the environment (nothing when hidden) in
    both forms."""
    scene = _scene(POINT, True)
    for props in ({}, {"hide_emitters": True}):
        branched, _ = _render(scene, props)
        plain, _ = _render(scene, props, per_pixel=False)
        np.testing.assert_allclose(branched, plain, rtol=0, atol=1e-6)
        corner = branched[0, 0]
        expect = 0.0 if props else np.array([0.4, 0.5, 0.6])
        np.testing.assert_allclose(corner, expect, atol=1e-6)
