"""Scenes: each XML file and its Python builder describe the same scene
(same parameters, same defaults, same traversed values, the same image for
the same seed); every scene loads and renders finite; the baked sky holds
the sun's power.  A scene's tests skip, naming the plugin, only while one
of the project's plugins it uses is not registered."""
import inspect
import math
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import shading

ROOT = Path(__file__).resolve().parents[1]
import scenes  # noqa: E402

NAMES = scenes.names()
RES = (24, 16)
SPP = 4
#: Builder arguments that are not XML <default> parameters of the same name.
NOT_XML = {"res"}


def _need_plugins(name):
    registered = set(shading.register())
    missing = [p for p in scenes.PLUGINS_USED[name] if p not in registered]
    assert not missing, "plugins not registered: %s" % ", ".join(missing)


def _xml_defaults(name):
    root = ET.parse(scenes.path(name)).getroot()
    return {d.get("name"): d.get("value") for d in root.findall("default")}


def _normalised(params):
    """Traversed parameters keyed with Mitsuba's automatic ids
    (object_<address>, e.g. merged meshes) made stable."""
    out = {}
    for key in params.keys():
        value = params[key]
        out[re.sub(r"object_\d+", "object", key)] = value
    return out


def _as_array(value):
    try:
        return np.array(value, dtype=np.float64)
    except Exception:  # a transform, a bitmap, ... : compare as arrays below
        try:
            return np.array(value.matrix, dtype=np.float64)
        except Exception:
            return None


def test_registry():
    assert scenes.DEFAULT_SCENE in scenes.BUILDERS
    assert set(NAMES) == set(scenes.PLUGINS_USED) == {
        "cornell_pbr", "material_grid", "lights_showcase", "sky", "multiscatter",
        "ibl_grid", "grazing_floor", "area_lights", "subsurface"}
    for name in NAMES:
        assert os.path.isabs(scenes.path(name)) and os.path.isfile(scenes.path(name))
    with pytest.raises(FileNotFoundError):
        scenes.path("no_such_scene")
    with pytest.raises(KeyError):
        scenes.build("no_such_scene")


@pytest.mark.parametrize("name", NAMES)
def test_xml_is_version_3_and_uses_path_ref(name):
    root = ET.parse(scenes.path(name)).getroot()
    assert root.tag == "scene" and root.get("version") == "3.0.0"
    assert [i.get("type") for i in root.findall("integrator")] == ["path_ref"]
    assert {"spp", "resx", "resy", "max_depth"} <= set(_xml_defaults(name))
    # Every project plugin a scene uses is declared in PLUGINS_USED (so the
    # skip above is honest), and the XML uses them all.
    used = {e.get("type") for e in root.iter() if e.get("type")}
    ours = {"path_ref", "pbr", "lambert", "phong", "blinn_phong", "ggx_random_walk",
            "area_light", "point_light", "spot_light", "directional_light", "subsurface"}
    assert used & ours == set(scenes.PLUGINS_USED[name])


@pytest.mark.parametrize("name", NAMES)
def test_xml_defaults_match_builder_arguments(name):
    """Same parameter names, same default values."""
    sig = inspect.signature(scenes.BUILDERS[name])
    args = {k: p.default for k, p in sig.parameters.items() if k not in NOT_XML}
    xml = _xml_defaults(name)
    expected = set(args) | {"resx", "resy"}
    assert set(xml) == expected, (set(xml) ^ expected)
    w, h = scenes.resolution(sig.parameters["res"].default)
    assert (int(xml["resx"]), int(xml["resy"])) == (w, h)
    for key, default in args.items():
        if isinstance(default, bool):
            assert xml[key] == str(default).lower(), (key, xml[key], default)
            continue
        if isinstance(default, str):  # a name (a file: relative in the XML, absolute here)
            assert os.path.basename(default) == xml[key]
            continue
        want = np.atleast_1d(np.array(default, dtype=np.float64))
        got = np.array([float(v) for v in xml[key].split(",")])
        assert np.allclose(got, want), (key, got, want)


def _load_both(name, **params):
    import mitsuba as mi

    xml_params = {"resx": str(RES[0]), "resy": str(RES[1]), "spp": str(SPP)}
    for k, v in params.items():
        xml_params[k] = ", ".join(str(x) for x in np.atleast_1d(v))
    a = mi.load_file(scenes.path(name), **xml_params)
    b = mi.load_dict(scenes.build(name, res=RES, spp=SPP, **params))
    return a, b


#: One non-default parameter per scene, to check both forms take it.
OVERRIDES = {
    "cornell_pbr": {"metal_roughness": 0.6, "plastic_color": (0.2, 0.7, 0.1)},
    "material_grid": {"base_color": (0.3, 0.3, 0.9)},
    "lights_showcase": {"spot_outer_angle": 35.0, "point_radius": 5.0},
    "sky": {"sky_scale": 2.0},
    "multiscatter": {"mode": "single", "metal_color": (0.9, 0.9, 0.9)},
    "ibl_grid": {"metal_color": (0.9, 0.9, 0.9), "env_scale": 2.0},
    "grazing_floor": {"roughness": 0.6, "metallic": 0.0},
    "area_lights": {"floor_roughness": 0.6, "disk_radiance": (1.0, 2.0, 3.0)},
    "subsurface": {"method": "burley", "fill_radiance": (0.3, 0.3, 0.4)},
}


@pytest.mark.parametrize("name", NAMES)
def test_xml_and_builder_are_the_same_scene(name):
    import mitsuba as mi

    _need_plugins(name)
    for params in ({}, OVERRIDES[name]):
        a, b = _load_both(name, **params)
        pa, pb = _normalised(mi.traverse(a)), _normalised(mi.traverse(b))
        assert set(pa) == set(pb), sorted(set(pa) ^ set(pb))
        compared = 0
        for key in pa:
            va, vb = _as_array(pa[key]), _as_array(pb[key])
            if va is None or vb is None or va.shape != vb.shape:
                continue
            assert np.allclose(va, vb, rtol=1e-5, atol=1e-4), key
            compared += 1
        assert compared > 10
        # Same scene, same seed: the same image up to float round-off (the
        # order of objects is the same in both, so are the random streams).
        ia = np.array(mi.render(a, seed=3), dtype=np.float64)
        ib = np.array(mi.render(b, seed=3), dtype=np.float64)
        assert ia.shape == (RES[1], RES[0], 3)
        assert np.all(np.isfinite(ia)) and ia.mean() > 0
        assert np.allclose(ia, ib, rtol=1e-3, atol=1e-3), np.abs(ia - ib).max()


@pytest.mark.parametrize("name", NAMES)
def test_override_changes_the_scene(name):
    """Builder arguments reach the scene: the image changes (the test above
    could otherwise pass with both forms ignoring them; not every plugin
    parameter is traversable, so the image is what is compared)."""
    import mitsuba as mi

    _need_plugins(name)
    base = mi.load_dict(scenes.build(name, res=RES, spp=SPP))
    changed = mi.load_dict(scenes.build(name, res=RES, spp=SPP, **OVERRIDES[name]))
    ia = np.array(mi.render(base, seed=3), dtype=np.float64)
    ib = np.array(mi.render(changed, seed=3), dtype=np.float64)
    assert np.abs(ia - ib).max() > 1e-2


@pytest.mark.parametrize("name", NAMES)
def test_scene_renders_finite_at_its_own_resolution_shape(name):
    import mitsuba as mi

    _need_plugins(name)
    scene = mi.load_file(scenes.path(name), resx="12", resy="8", spp="2")
    img = np.array(mi.render(scene, seed=0))
    assert img.shape == (8, 12, 3) and np.all(np.isfinite(img)) and img.mean() > 0
    w, h = scenes.resolution(inspect.signature(scenes.BUILDERS[name]).parameters["res"].default)
    film = mi.load_file(scenes.path(name), spp="1").sensors()[0].film()
    assert tuple(film.size()) == (w, h)


def test_material_grid_layout():
    """Rows are metallic, columns roughness, as documented."""
    d = scenes.material_grid(res=RES, spp=1)
    for j, m in enumerate(scenes.GRID_METALLIC):
        for i, r in enumerate(scenes.GRID_ROUGHNESS):
            bsdf = d["sphere_%d_%d" % (j, i)]["bsdf"]
            assert (bsdf["metallic"], bsdf["roughness"]) == (m, r)


# ---------------------------------------------------------------------------
# The baked sky
# ---------------------------------------------------------------------------

def _bake_module():
    from scenes import bake_sky
    return bake_sky


def test_sky_exr_is_small_finite_and_positive():
    from shading.tools import imageio

    assert os.path.getsize(scenes.SKY_EXR) < 1_000_000
    sky = imageio.read_rgb(scenes.SKY_EXR)
    assert sky.shape == (128, 256, 3)
    assert np.all(np.isfinite(sky)) and sky.min() >= 0
    upper, lower = sky[:64], sky[64:]
    assert upper.mean() > 0 and lower.max() == 0  # sunsky is black below the horizon


def test_sky_exr_holds_the_sun_power():
    """The texels around the sun hold the sun's power (radiance x solid angle,
    integrated finely over the sun disk from Mitsuba's sunsky), within 2 %;
    and its brightest texel is where bake_sky puts the sun."""
    import drjit as dr
    import mitsuba as mi
    from shading.tools import imageio

    bake = _bake_module()
    sky = imageio.read_rgb(scenes.SKY_EXR).astype(np.float64)
    h, w, _ = sky.shape
    theta = (np.arange(h) + 0.5) / h * np.pi
    texel_sr = (2 * np.pi / w) * (np.pi / h) * np.sin(theta)[:, None]
    sun_env = bake.sun_direction(bake.SUN_ELEVATION, bake.SUN_AZIMUTH)
    j, i = np.unravel_index(np.argmax(sky[..., 0]), sky.shape[:2])
    u, v = (i + 0.5) / w, (j + 0.5) / h
    d = np.array([math.sin(2 * np.pi * u) * math.sin(np.pi * v), math.cos(np.pi * v),
                  -math.cos(2 * np.pi * u) * math.sin(np.pi * v)])
    assert math.degrees(math.acos(np.clip(d @ sun_env, -1, 1))) < 1.5

    # Power in a 3 deg cap around the sun: from the map, and from sunsky.
    cap = math.radians(3.0)
    jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    uu, vv = (ii + 0.5) / w, (jj + 0.5) / h
    dirs = np.stack([np.sin(2 * np.pi * uu) * np.sin(np.pi * vv), np.cos(np.pi * vv),
                     -np.cos(2 * np.pi * uu) * np.sin(np.pi * vv)], -1)
    in_cap = dirs @ sun_env > math.cos(cap)
    power_map = (sky * texel_sr[..., None])[in_cap].sum(0)

    sun_sky = bake._to_sky_frame(sun_env)
    emitter = mi.load_dict({"type": "sunsky", "sun_direction": [float(c) for c in sun_sky],
                            "turbidity": bake.TURBIDITY, "albedo": bake.GROUND_ALBEDO})
    # Fine polar grid on the cap (solid angle element sin(a) da dphi).
    na, nphi = 600, 256
    a = (np.arange(na) + 0.5) / na * cap
    phi = (np.arange(nphi) + 0.5) / nphi * 2 * np.pi
    A, P = np.meshgrid(a, phi, indexing="ij")
    t = np.cross(sun_sky, [1.0, 0.0, 0.0]); t /= np.linalg.norm(t)
    b = np.cross(sun_sky, t)
    q = (np.cos(A)[..., None] * sun_sky + np.sin(A)[..., None]
         * (np.cos(P)[..., None] * t + np.sin(P)[..., None] * b)).reshape(-1, 3)
    si = dr.zeros(mi.SurfaceInteraction3f, q.shape[0])
    si.wi = -mi.Vector3f(*(q[:, k].astype(np.float32) for k in range(3)))
    radiance = np.array(emitter.eval(si), dtype=np.float64).T
    d_omega = (np.sin(A) * (cap / na) * (2 * np.pi / nphi)).reshape(-1, 1)
    power_ref = (radiance * d_omega).sum(0)
    assert np.allclose(power_map, power_ref, rtol=0.02), (power_map, power_ref)


def test_bake_is_deterministic():
    bake = _bake_module()
    a = bake.bake(16, 8, supersample=2)
    b = bake.bake(16, 8, supersample=2)
    assert a.shape == (8, 16, 3) and np.array_equal(a, b)


@pytest.mark.slow
def test_committed_sky_equals_a_fresh_bake():
    """scenes/sky.exr is what bake_sky.py makes with this Mitsuba (about 6 s)."""
    from shading.tools import imageio

    fresh = _bake_module().bake(256, 128)
    committed = imageio.read_rgb(scenes.SKY_EXR)
    assert np.allclose(fresh, committed, rtol=1e-4, atol=1e-6)


# ---------------------------------------------------------------------------
# The high-contrast sun environment
# ---------------------------------------------------------------------------

def test_sun_env_is_committed_small_and_regenerates():
    from scenes import make_sun_env
    from shading.tools import imageio

    assert os.path.getsize(scenes.SUN_EXR) < 100_000
    committed = imageio.read_rgb(scenes.SUN_EXR)
    assert committed.shape == (64, 128, 3) and np.all(np.isfinite(committed))
    assert np.array_equal(make_sun_env.make(), committed)


def test_sun_env_holds_the_sun_through_mitsubas_envmap():
    """Read through Mitsuba's envmap (its own orientation and padding), the
    sun sits where make_sun_env puts it and gives its documented
    irradiance: E = ∫ L max(n.w, 0) dw at n = the sun direction, by a fine
    quadrature of emitter.eval, minus the dim sky's share, is
    SUN_IRRADIANCE within 1 % (measured -0.2 %; a sun put at the wrong
    azimuth gives 0.001; the disc's edge texels hold partial
    coverage; bilinear lookups blur it by a texel, which conserves power to
    first order)."""
    import drjit as dr
    import mitsuba as mi
    from scenes import make_sun_env as m

    env = mi.load_dict({"type": "envmap", "filename": scenes.SUN_EXR})
    n = m.sun_direction()
    t = np.cross(n, [1.0, 0.0, 0.0]); t /= np.linalg.norm(t)
    b = np.cross(n, t)

    def irradiance(cap_deg, na=400, nphi=256):
        cap = math.radians(cap_deg)
        a = (np.arange(na) + 0.5) / na * cap
        phi = (np.arange(nphi) + 0.5) / nphi * 2 * np.pi
        A, P = np.meshgrid(a, phi, indexing="ij")
        q = (np.cos(A)[..., None] * n + np.sin(A)[..., None]
             * (np.cos(P)[..., None] * t + np.sin(P)[..., None] * b)).reshape(-1, 3)
        si = dr.zeros(mi.SurfaceInteraction3f, q.shape[0])
        si.wi = -mi.Vector3f(*(q[:, k].astype(np.float32) for k in range(3)))
        L = np.array(env.eval(si), dtype=np.float64).T
        w = (np.sin(A) * np.cos(A) * (cap / na) * (2 * np.pi / nphi)).reshape(-1, 1)
        return (L * w).sum(0)

    near = irradiance(12.0)                      # the disc and its blurred edge
    zenith = m.radiance(np.array([[0.0, 1.0, 0.0]]))[0]  # the sky's brightest blue
    sky_share = zenith * math.pi * math.sin(math.radians(12.0)) ** 2  # at most 0.4 %
    sun = near - sky_share
    assert np.all(np.abs(sun / m.SUN_IRRADIANCE - 1) < 0.01), (sun, sky_share)
