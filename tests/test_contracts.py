"""Contracts a non-path-tracing integrator (a G-buffer / deferred renderer)
relies on: material parameters read through the BSDF's attributes, lights
read through ``plugins.emitters.describe``.

The references are independent of the code under test: the values each
scene was built with, a numpy nearest-texel lookup of the bitmap at the uv
that the mesh's texture coordinates give in closed form, and for the
checkerboard what the BSDF itself shades with (Lambert's eval * pi / cos).
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

T = mi.ScalarTransform4f

#: float32 round-off of the values compared (texture lookups, transforms).
ATOL = 1e-5


def rgb(v):
    return {"type": "rgb", "value": list(v)}


def np3(c):
    """A Color3f / Point3f / Vector3f as an (N, 3) numpy array."""
    return np.stack([np.asarray(c[i], dtype=np.float64) for i in range(3)], axis=-1)


# ------------------------------------------------------------ A: materials --

#: plugin -> {parameter: (constant value given, kind)}; kind 3 = colour.
CONSTANTS = {
    "pbr": {"base_color": ((0.1, 0.2, 0.3), 3), "metallic": (0.7, 1), "roughness": (0.3, 1),
            "specular": (0.06, 1), "anisotropic": (0.2, 1), "ao": (0.6, 1),
            "emissive": ((2.0, 3.0, 4.5), 3)},
    "lambert": {"reflectance": ((0.3, 0.4, 0.5), 3)},
    "phong": {"diffuse_reflectance": ((0.3, 0.4, 0.5), 3),
              "specular_reflectance": ((0.05, 0.1, 0.15), 3), "exponent": (12.0, 1)},
    "blinn_phong": {"diffuse_reflectance": ((0.3, 0.4, 0.5), 3),
                    "specular_reflectance": ((0.05, 0.1, 0.15), 3), "exponent": (45.0, 1)},
}
CASES = [(plugin, name) for plugin, params in CONSTANTS.items() for name in params]


def bsdf_dict(plugin, **overrides):
    d = {"type": plugin}
    for name, (value, kind) in CONSTANTS[plugin].items():
        d[name] = rgb(value) if kind == 3 else value
    d.update(overrides)
    return d


def quad_mesh(bsdf):
    """The square [-1, 1]^2 at z = 0 as a two-triangle mi.Mesh with uv =
    ((x + 1)/2, (y + 1)/2) (and no vertex normals)."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh("quad", 4, 2, props, has_vertex_normals=False, has_vertex_texcoords=True)
    p = mi.traverse(mesh)
    p["vertex_positions"] = mi.Float([-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0])
    p["faces"] = mi.UInt32([0, 1, 2, 0, 2, 3])
    p["vertex_texcoords"] = mi.Float([0, 0, 1, 0, 1, 1, 0, 1])
    p.update()
    return mesh


def hits(scene, xy, z=3.0):
    """Surface interactions of rays cast straight down -z from (x, y, z)."""
    xy = np.asarray(xy, dtype=np.float32)
    ray = mi.Ray3f(mi.Point3f(mi.Float(xy[:, 0]), mi.Float(xy[:, 1]), z),
                   mi.Vector3f(0, 0, -1 if z > 0 else 1))
    si = scene.ray_intersect(ray)
    assert np.all(np.asarray(si.is_valid()))
    return si


def read(si, name, kind):
    """What an integrator reads: the colour as (N, 3), a scalar as (N,)."""
    bsdf = si.bsdf()
    if kind == 3:
        return np3(bsdf.eval_attribute_3(name, si))
    return np.asarray(bsdf.eval_attribute_1(name, si), dtype=np.float64)


XY = [(-0.7, -0.6), (0.1, 0.3), (0.8, -0.2), (0.4, 0.9)]


@pytest.mark.parametrize("plugin,name", CASES)
def test_constant_parameter_reads_back(plugin, name):
    value, kind = CONSTANTS[plugin][name]
    scene = mi.load_dict({"type": "scene", "quad": quad_mesh(bsdf_dict(plugin))})
    si = hits(scene, XY)
    assert np.all(np.asarray(si.bsdf().has_attribute(name)))
    want = np.broadcast_to(np.asarray(value, dtype=np.float64), (len(XY),) + (() if kind == 1 else (3,)))
    np.testing.assert_allclose(read(si, name, kind), want, atol=ATOL)
    # The other arity: a colour's channel mean, a scalar as grey.
    other = np.asarray(si.bsdf().eval_attribute_1(name, si)) if kind == 3 else \
        np3(si.bsdf().eval_attribute_3(name, si))
    np.testing.assert_allclose(other, want.mean(axis=-1) if kind == 3 else want[:, None]
                               * np.ones(3), atol=ATOL)


def texel_grid(kind, seed):
    rng = np.random.default_rng(seed)
    shape = (4, 5, 3) if kind == 3 else (4, 5, 1)
    return rng.uniform(0.05, 0.95, shape).astype(np.float32)


@pytest.mark.parametrize("plugin,name", CASES)
def test_bitmap_parameter_reads_the_texel_at_the_hit(plugin, name):
    """Through scene.ray_intersect on a mesh with uv: the attribute equals
    the texel that the closed-form uv of each hit selects (numpy lookup)."""
    value, kind = CONSTANTS[plugin][name]
    texels = texel_grid(kind, seed=len(name))
    scale = 30.0 if name == "exponent" else 1.0   # exponent is not in [0, 1]
    tex = {"type": "bitmap", "bitmap": mi.Bitmap(texels * scale), "filter_type": "nearest",
           "raw": True}
    scene = mi.load_dict({"type": "scene", "quad": quad_mesh(bsdf_dict(plugin, **{name: tex}))})
    # Texel centres: u = (j + 0.5)/W, v = (i + 0.5)/H; x = 2u - 1, y = 2v - 1.
    h, w = texels.shape[:2]
    ii, jj = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    u, v = (jj.ravel() + 0.5) / w, (ii.ravel() + 0.5) / h
    si = hits(scene, np.stack([2 * u - 1, 2 * v - 1], axis=1))
    np.testing.assert_allclose(np.asarray(si.uv.x), u, atol=ATOL)
    # Mitsuba's bitmap: row = floor(v H), column = floor(u W) (no flip).
    want = texels[(v * h).astype(int), (u * w).astype(int)].astype(np.float64) * scale
    got = read(si, name, kind)
    if kind == 1 and want.shape[-1] == 1:
        want = want[:, 0]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=ATOL * scale)


@pytest.mark.parametrize("plugin,name", [c for c in CASES if c[1] != "exponent"])
def test_checkerboard_parameter_reads_what_the_bsdf_shades_with(plugin, name):
    """Mitsuba's checkerboard has no eval_3 (its default attribute lookup
    raises) and in 3.9.1 answers eval and eval_1 with the colours swapped:
    the attribute follows the method the BSDF evaluates the parameter with
    (eval for colours, eval_1 for scalars)."""
    _, kind = CONSTANTS[plugin][name]
    c0, c1 = ((0.1, 0.2, 0.3), (0.9, 0.8, 0.7)) if kind == 3 else (0.15, 0.85)
    cb = {"type": "checkerboard", "color0": rgb(c0) if kind == 3 else c0,
          "color1": rgb(c1) if kind == 3 else c1}
    scene = mi.load_dict({"type": "scene", "quad": quad_mesh(bsdf_dict(plugin, **{name: cb}))})
    si = hits(scene, [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)])
    tex = mi.load_dict(cb)
    want = np3(tex.eval(si)) if kind == 3 else np.asarray(tex.eval_1(si), dtype=np.float64)
    got = read(si, name, kind)
    np.testing.assert_allclose(got, want, atol=ATOL)
    assert np.ptp(got, axis=0).max() > 0.5        # both colours were hit
    # The other arity follows the same method (grey / channel mean).
    if kind == 1:
        np.testing.assert_allclose(np3(si.bsdf().eval_attribute_3(name, si)),
                                   want[:, None] * np.ones(3), atol=ATOL)
    else:
        np.testing.assert_allclose(np.asarray(si.bsdf().eval_attribute_1(name, si)),
                                   want.mean(axis=1), atol=ATOL)


def test_checkerboard_reflectance_equals_lambert_eval():
    """Independent of the texture methods: f = rho/pi, so eval(wo = n) * pi
    (cos = 1) is the reflectance the BSDF shades with."""
    cb = {"type": "checkerboard", "color0": rgb((0.1, 0.2, 0.3)), "color1": rgb((0.9, 0.8, 0.7))}
    scene = mi.load_dict({"type": "scene",
                          "quad": quad_mesh({"type": "lambert", "reflectance": cb})})
    si = hits(scene, [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)])
    f = si.bsdf().eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1))
    np.testing.assert_allclose(read(si, "reflectance", 3), np3(f) * math.pi, atol=ATOL)


def test_one_vectorised_call_over_mixed_bsdfs():
    """The G-buffer call: one eval_attribute_3 over lanes that hit pbr,
    lambert, phong and Mitsuba's diffuse; each lane gets its own BSDF's
    value and 0 where the BSDF lacks the parameter."""
    bsdfs = [bsdf_dict("pbr"), bsdf_dict("lambert"), bsdf_dict("phong"),
             {"type": "diffuse", "reflectance": rgb((0.25, 0.5, 0.75))}]
    scene = {"type": "scene"}
    for k, b in enumerate(bsdfs):
        scene["s%d" % k] = {"type": "rectangle", "bsdf": b,
                            "to_world": T().translate([3.0 * k, 0, 0])}
    scene = mi.load_dict(scene)
    si = hits(scene, [(3.0 * k + 0.2, 0.1) for k in range(4)])
    got = read(si, "base_color", 3)
    np.testing.assert_allclose(got[0], CONSTANTS["pbr"]["base_color"][0], atol=ATOL)
    np.testing.assert_allclose(got[1:], 0.0)
    refl = read(si, "reflectance", 3)
    np.testing.assert_allclose(refl[1], CONSTANTS["lambert"]["reflectance"][0], atol=ATOL)
    np.testing.assert_allclose(refl[3], (0.25, 0.5, 0.75), atol=ATOL)
    np.testing.assert_allclose(refl[[0, 2]], 0.0)
    has = np.asarray(si.bsdf().has_attribute("diffuse_reflectance"))
    assert has.tolist() == [False, False, True, False]


def test_twosided_reads_the_side_that_was_hit():
    """PLATFORM.md recorded zeros through ``twosided``; measured on 3.9.1,
    twosided forwards the call: the front side reads the front BSDF, the
    back side the back BSDF (the nested one on both sides if only one)."""
    front = bsdf_dict("pbr", base_color=rgb((0.1, 0.2, 0.3)), roughness=0.3)
    back = bsdf_dict("pbr", base_color=rgb((0.7, 0.8, 0.9)), roughness=0.8)
    for wrapper, want_back in [({"type": "twosided", "bsdf": front}, (0.1, 0.2, 0.3, 0.3)),
                               ({"type": "twosided", "front": front, "back": back},
                                (0.7, 0.8, 0.9, 0.8))]:
        scene = mi.load_dict({"type": "scene", "quad": quad_mesh(wrapper)})
        for z, want in [(3.0, (0.1, 0.2, 0.3, 0.3)), (-3.0, want_back)]:
            si = hits(scene, [(0.2, 0.1)], z=z)
            np.testing.assert_allclose(read(si, "base_color", 3)[0], want[:3], atol=ATOL)
            np.testing.assert_allclose(read(si, "roughness", 1)[0], want[3], atol=ATOL)


def test_missing_and_inactive_attributes_read_zero():
    """Mitsuba answers 0 (has_attribute false) for a name a BSDF lacks; pbr's
    emissive is held by every pbr but counts as present (the integrators'
    'something emits' flag) only when given or non-zero."""
    scene = mi.load_dict({"type": "scene",
                          "a": {"type": "rectangle", "bsdf": {"type": "pbr"}},
                          "b": {"type": "rectangle", "to_world": T().translate([3, 0, 0]),
                                "bsdf": {"type": "diffuse"}},
                          "c": {"type": "rectangle", "to_world": T().translate([6, 0, 0]),
                                "bsdf": {"type": "pbr", "emissive": 0.0}}})
    si = hits(scene, [(0, 0), (3, 0), (6, 0)])
    np.testing.assert_array_equal(read(si, "emissive", 3), 0.0)
    np.testing.assert_array_equal(read(si, "no_such_parameter", 1), 0.0)
    assert np.asarray(si.bsdf().has_attribute("emissive")).tolist() == [False, False, True]


def test_attributes_carry_gradients():
    """d eval_attribute_3('base_color')/d base_color = 1 per channel;
    d eval_attribute_1('roughness')/d roughness = 1 (forward mode)."""
    scene = mi.load_dict({"type": "scene", "quad": quad_mesh(bsdf_dict("pbr"))})
    params = mi.traverse(scene)
    for key, name, kind in [("quad.bsdf.base_color.value", "base_color", 3),
                            ("quad.bsdf.roughness.value", "roughness", 1)]:
        dr.enable_grad(params[key])
        params.update()
        si = hits(scene, XY)
        out = si.bsdf().eval_attribute_3(name, si) if kind == 3 else \
            si.bsdf().eval_attribute_1(name, si)
        dr.forward(params[key])
        g = np3(dr.grad(out)) if kind == 3 else np.asarray(dr.grad(out))
        np.testing.assert_allclose(g, 1.0, atol=ATOL)
        dr.disable_grad(params[key])


# --------------------------------------------------------------- B: lights --

def describe_all(scene_dict):
    from plugins.emitters import describe
    scene = mi.load_dict(dict({"type": "scene"}, **scene_dict))
    return {(e.get_shape().id() if e.get_shape() is not None else e.id()): describe(e)
            for e in scene.emitters()}, scene


def vec(x):
    return np3(x)[0]


def test_point_light_description():
    d, _ = describe_all({"p": {"type": "point_light", "position": [0.5, 1.0, -2.0],
                               "intensity": rgb((1.0, 2.0, 3.0)), "radius": 4.0,
                               "epsilon": 0.01, "sampling_weight": 2.5}})
    p = d["p"]
    assert p["type"] == "point" and p["constant"] is True
    np.testing.assert_allclose(vec(p["position"]), [0.5, 1.0, -2.0])
    np.testing.assert_allclose(vec(p["intensity"]), [1.0, 2.0, 3.0])
    assert (p["radius"], p["epsilon"], p["sampling_weight"]) == (4.0, 0.01, 2.5)


def test_spot_light_description_from_position_target_and_to_world():
    pos, target = np.array([1.0, 2.0, 0.5]), np.array([0.0, -1.0, 0.0])
    axis = (target - pos) / np.linalg.norm(target - pos)
    d, _ = describe_all({
        "a": {"type": "spot_light", "position": pos.tolist(), "target": target.tolist(),
              "inner_angle": 12.0, "outer_angle": 35.0, "intensity": 4.0},
        "b": {"type": "spot_light", "inner_angle": 12.0, "outer_angle": 35.0,
              "to_world": T().look_at(origin=pos.tolist(), target=target.tolist(),
                                      up=[0, 0, 1])}})
    for key in "ab":
        s = d[key]
        assert s["type"] == "spot"
        np.testing.assert_allclose(vec(s["position"]), pos, atol=ATOL)
        np.testing.assert_allclose(vec(s["direction"]), axis, atol=ATOL)
        np.testing.assert_allclose(float(s["inner_angle"][0]), 12.0 * np.pi / 180, rtol=1e-6)
        np.testing.assert_allclose(float(s["outer_angle"][0]), 35.0 * np.pi / 180, rtol=1e-6)
        assert np.isinf(s["radius"]) and s["epsilon"] == 0.0
    np.testing.assert_allclose(vec(d["a"]["intensity"]), 4.0)


def test_directional_light_description():
    d, _ = describe_all({"d": {"type": "directional_light", "direction": [1.0, -2.0, 0.0],
                               "irradiance": rgb((3.0, 2.0, 1.0))}})
    np.testing.assert_allclose(vec(d["d"]["direction"]), np.array([1, -2, 0]) / np.sqrt(5),
                               atol=ATOL)
    np.testing.assert_allclose(vec(d["d"]["irradiance"]), [3.0, 2.0, 1.0])
    assert d["d"]["type"] == "directional"


def test_area_light_descriptions_recognise_the_shape():
    """The shape kind and world-space frame against the to_world the scene
    was built with (rectangle transformed by translate * rotate * scale)."""
    tw = T().translate([1.0, 2.0, 3.0]).rotate([1, 1, 0], 40.0).scale([2.0, 0.5, 1.0])
    m = np.asarray(tw.matrix, dtype=np.float64)
    d, _ = describe_all({
        "rect": {"type": "rectangle", "to_world": tw,
                 "emitter": {"type": "area_light", "radiance": rgb((1.0, 2.0, 3.0)),
                             "two_sided": True, "sampling_weight": 0.5}},
        "disk": {"type": "disk", "to_world": T().translate([0, 0, 5]).scale(1.5),
                 "emitter": {"type": "area_light", "radiance": 2.0}},
        "ball": {"type": "sphere", "center": [-1.0, 0.5, 2.0], "radius": 0.75,
                 "emitter": {"type": "area_light", "radiance": 3.0}},
        "tube": {"type": "cylinder", "emitter": {"type": "area_light", "radiance": 5.0}},
        "quad": {"type": "obj", "filename": _quad_obj(),
                 "emitter": {"type": "area_light", "radiance": 6.0}},
    })
    r = d["rect"]
    assert (r["type"], r["shape"], r["two_sided"], r["sampling_weight"]) == \
        ("area", "rectangle", True, 0.5)
    np.testing.assert_allclose(vec(r["radiance"]), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(r["center"], m[:3, 3], atol=ATOL)
    np.testing.assert_allclose(r["axes"][0], m[:3, 0], atol=ATOL)
    np.testing.assert_allclose(r["axes"][1], m[:3, 1], atol=ATOL)
    n = np.cross(m[:3, 0], m[:3, 1])
    np.testing.assert_allclose(r["normal"], n / np.linalg.norm(n), atol=ATOL)
    np.testing.assert_allclose(r["area"], 4 * np.linalg.norm(n), rtol=1e-5)
    assert d["disk"]["shape"] == "disk" and d["disk"]["two_sided"] is False
    np.testing.assert_allclose(d["disk"]["center"], [0, 0, 5], atol=ATOL)
    np.testing.assert_allclose(d["disk"]["radius"], 1.5, rtol=1e-6)
    np.testing.assert_allclose(d["disk"]["normal"], [0, 0, 1], atol=ATOL)
    assert d["ball"]["shape"] == "sphere"
    np.testing.assert_allclose(d["ball"]["center"], [-1.0, 0.5, 2.0], atol=ATOL)
    np.testing.assert_allclose(d["ball"]["radius"], 0.75, rtol=1e-6)
    assert d["tube"]["shape"] == "other"
    assert d["quad"]["shape"] == "mesh" and d["quad"]["to_world"] is None
    np.testing.assert_allclose(d["quad"]["area"], 4.0, rtol=1e-6)


def _quad_obj(path=[]):
    """A square [-1, 1]^2 at z = 0 as an OBJ file (a mesh that is not a
    Mitsuba rectangle)."""
    if not path:
        import tempfile
        f = tempfile.NamedTemporaryFile("w", suffix=".obj", delete=False)
        f.write("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n")
        f.close()
        path.append(f.name)
    return path[0]


def test_textured_emission_is_flagged_and_handed_over():
    bmp = {"type": "bitmap", "bitmap": mi.Bitmap(np.full((2, 2, 3), 2.0, np.float32)),
           "raw": True}
    d, _ = describe_all({"r": {"type": "rectangle",
                               "emitter": {"type": "area_light", "radiance": bmp}}})
    r = d["r"]
    assert r["constant"] is False and r["radiance"] is None
    si = dr.zeros(mi.SurfaceInteraction3f)
    np.testing.assert_allclose(vec(r["texture"].eval(si)), 2.0)


def test_environment_recognised_and_unknown_emitter_is_a_clear_error():
    from plugins.emitters import describe
    d, scene = describe_all({
        "env": {"type": "envmap", "bitmap": mi.Bitmap(np.ones((4, 8, 3), np.float32))}})
    assert d["env"]["type"] == "environment"
    d, _ = describe_all({"c": {"type": "constant", "sampling_weight": 3.0}})
    assert d["c"] == {"type": "environment", "emitter": d["c"]["emitter"],
                      "sampling_weight": 3.0}
    bmp = {"type": "bitmap", "bitmap": mi.Bitmap(np.ones((2, 2, 3), np.float32))}
    scene = mi.load_dict({"type": "scene", "projector": {"type": "projector", "irradiance": bmp}})
    with pytest.raises(TypeError, match=r"emitter 'projector' has no description; "
                                        r"allowed: point_light"):
        describe(scene.emitters()[0])


def test_every_plugin_module_is_listed_and_every_listed_one_declares_plugins():
    """plugins.MODULES is the one list of plugin modules: a module (or
    package) under plugins/<kind>/ that declares PLUGINS is in it, and each
    listed one does."""
    import ast
    import importlib
    import os

    import plugins
    root = os.path.dirname(plugins.__file__)
    for kind, listed in plugins.MODULES.items():
        found = set()
        for name in os.listdir(os.path.join(root, kind)):
            path = os.path.join(root, kind, name)
            if os.path.isdir(path):
                path = os.path.join(path, "__init__.py")
                if not os.path.isfile(path):
                    continue
            elif not name.endswith(".py") or name == "__init__.py":
                continue
            tree = ast.parse(open(path).read())
            if any(isinstance(n, ast.Assign) and any(getattr(t, "id", None) == "PLUGINS"
                                                     for t in n.targets) for n in tree.body):
                found.add(name[:-3] if name.endswith(".py") else name)
        assert found == set(listed), (kind, sorted(found ^ set(listed)))
        for name in listed:
            assert importlib.import_module("plugins.%s.%s" % (kind, name)).PLUGINS
