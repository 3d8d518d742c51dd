"""``plugins.emitters.describe`` of Mitsuba's built-in ``point``, ``spot``,
``directional`` and ``area`` emitters, and ``deferred``'s shadow techniques
and analytic area lights on them.

Independent references: the emitters' own ``sample_direction`` (Mitsuba's
C++), this project's equivalent lights, and ``deferred``'s ray-traced
shadows, which cast rays toward the emitter's own sample and read no
description.  Tolerances are those of test_deferred_shadows.py and
test_deferred_area.py, measured there on the same scenes.
"""
from __future__ import annotations

import math
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import scenes
from plugins.emitters import describe
from render_checks import rel_l1, render_dict
from test_deferred import LIGHTS, punctual_scene

T = mi.ScalarTransform4f

#: Mitsuba's built-ins at the geometry and emission of test_deferred.LIGHTS
#: (the spot's profile differs: linear in angle between beam_width and
#: cutoff_angle, spot_light's is smoothstep in the cosine).
BUILTINS = {
    "point": {"type": "point", "position": [1.5, 3.0, 1.5], "intensity": 12.0},
    "spot": {"type": "spot", "to_world": T().look_at(origin=[-1.0, 3.5, 1.0], target=[0, 0, 0],
                                                     up=[0, 1, 0]),
             "intensity": 20.0, "beam_width": 25.0, "cutoff_angle": 40.0},
    "directional": {"type": "directional", "direction": [-0.4, -1.0, -0.3], "irradiance": 2.0},
}

#: test_deferred_shadows.MAP_TOL (rel. L1 against ray-traced, 64 x 48,
#: 1024^2 maps: measured shadow_map <= 0.0010, pcf <= 0.0029) and its PCSS
#: bound against path_ref, which equals ray-traced here (measured
#: 0.0006-0.0013); no shadows are 0.064-0.095 off.
MAP_TOL = {"shadow_map": 0.003, "pcf": 0.006, "pcss": 0.006}
#: Images of a built-in and our equivalent light under the same technique:
#: equal up to float32 rounding of the two plugins' arithmetic.
SAME_TOL = 1e-5


def _scene(light, integrator, res=(64, 48), ours=False):
    """test_deferred's punctual scene under Mitsuba's built-in ``light``
    (``ours``: this project's equivalent)."""
    d = punctual_scene("point", integrator, res=res)
    d["light"] = dict((LIGHTS if ours else BUILTINS)[light])
    return d


def _max_rel(a, ref):
    return float(np.abs(a - ref).max() / ref.max())


def _np(v):
    return np.asarray(v, dtype=np.float64).ravel()


# --------------------------------------------------------------- descriptions

def test_point_equals_point_light_field_by_field():
    ours = describe(mi.load_dict(LIGHTS["point"]))
    theirs = describe(mi.load_dict(BUILTINS["point"]))
    assert set(theirs) == set(ours)
    for k in ours:
        if k in ("emitter", "texture"):
            continue
        a, b = theirs[k], ours[k]
        if isinstance(b, (str, bool, float)):
            assert a == b, k
        else:
            np.testing.assert_allclose(_np(a), _np(b), rtol=1e-6, err_msg=k)
    # and where the emitter itself puts the light
    ds, _ = theirs["emitter"].sample_direction(dr.zeros(mi.Interaction3f), mi.Point2f(0.5))
    np.testing.assert_allclose(_np(theirs["position"]), _np(ds.p), rtol=1e-6)


def test_directional_is_the_direction_of_travel():
    """Against the emitter's own sample: toward the light is -direction,
    and our directional_light at the same direction agrees."""
    e = mi.load_dict(BUILTINS["directional"])
    d = describe(e)
    it = dr.zeros(mi.Interaction3f)
    ds, w = e.sample_direction(it, mi.Point2f(0.5))
    np.testing.assert_allclose(_np(d["direction"]), -_np(ds.d), atol=1e-6)
    given = np.array(BUILTINS["directional"]["direction"])
    np.testing.assert_allclose(_np(d["direction"]), given / np.linalg.norm(given), atol=1e-6)
    ours = describe(mi.load_dict(LIGHTS["directional"]))
    np.testing.assert_allclose(_np(d["direction"]), _np(ours["direction"]), atol=1e-6)
    np.testing.assert_allclose(_np(d["irradiance"]), [2.0] * 3, rtol=1e-6)
    assert d["constant"] and d["type"] == "directional"


def test_spot_geometry_and_its_linear_profile_against_the_emitter():
    """Position, axis and angles as given; Mitsuba's own sample gives the
    full intensity on the described axis, (cutoff - theta) / (cutoff -
    beam) between the described angles (the 'linear' profile) and nothing
    just past the outer one."""
    e = mi.load_dict(BUILTINS["spot"])
    d = describe(e)
    p, a = _np(d["position"]), _np(d["direction"])
    np.testing.assert_allclose(p, [-1.0, 3.5, 1.0], atol=1e-6)
    axis = -p / np.linalg.norm(p)
    np.testing.assert_allclose(a, axis, atol=1e-6)
    inner, outer = float(_np(d["inner_angle"])[0]), float(_np(d["outer_angle"])[0])
    assert abs(inner - math.radians(25)) < 1e-6 and abs(outer - math.radians(40)) < 1e-6
    assert d["falloff"] == "linear" and d["type"] == "spot"
    assert describe(mi.load_dict(LIGHTS["spot"]))["falloff"] == "smoothstep"
    # points at distance 2 from the light, at angle theta from the described axis
    side = np.cross(axis, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    thetas = np.array([0.0, 0.5 * (inner + outer), outer + 0.01])
    pts = p + 2.0 * (np.cos(thetas)[:, None] * axis + np.sin(thetas)[:, None] * side)
    it = dr.zeros(mi.Interaction3f, len(thetas))
    it.p = mi.Point3f(*(mi.Float(pts[:, i]) for i in range(3)))
    _, w = e.sample_direction(it, mi.Point2f(0.5))
    got = np.asarray(w)[0] * 4.0 / 20.0                    # / (I / d^2)
    np.testing.assert_allclose(got, [1.0, 0.5, 0.0], atol=1e-4)


def test_area_describes_its_shape_one_sided():
    for key in ("light_rectangle", "light_disk", "light_sphere"):
        d = scenes.build("area_lights", res=(8, 8), spp=1, max_depth=2)
        d[key]["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": [3, 4, 5]}}
        scene = mi.load_dict(d)
        e = [x for x in scene.emitters() if x.get_shape().id() == key][0]
        desc = describe(e)
        assert desc["type"] == "area" and desc["two_sided"] is False and desc["constant"]
        assert desc["shape"] == scenes.AREA_LIGHTS[key][0], key
        np.testing.assert_allclose(_np(desc["radiance"]), [3, 4, 5], rtol=1e-6)
        np.testing.assert_allclose(desc["center"], scenes.AREA_LIGHTS[key][1], atol=1e-5)
        if desc["shape"] != "sphere":          # the emitting side, toward the scene
            n = np.array(scenes.AREA_LIGHTS[key][3])
            np.testing.assert_allclose(desc["normal"], n / np.linalg.norm(n), atol=1e-5)


def test_textured_area_is_not_constant():
    s = mi.load_dict({"type": "rectangle", "emitter": {"type": "area", "radiance": {
        "type": "checkerboard", "color0": {"type": "rgb", "value": [0.1] * 3},
        "color1": {"type": "rgb", "value": [0.9] * 3}}}})
    d = describe(s.emitter())
    assert d["constant"] is False and d["radiance"] is None and d["texture"] is not None


def test_unknown_emitters_still_raise_one_line():
    bitmap = mi.Bitmap(np.ones((4, 4, 3), dtype=np.float32))
    projector = mi.load_dict({"type": "projector",
                              "irradiance": {"type": "bitmap", "bitmap": bitmap}})

    class Bare(mi.Emitter):               # a Python emitter with no describe()
        pass

    for e in (projector, Bare(mi.Properties())):
        with pytest.raises(TypeError) as err:
            describe(e)
        text = str(err.value)
        assert "\n" not in text and "no description" in text and "allowed" in text


# ------------------------------------------------------ shadows on built-ins

@pytest.mark.parametrize("light", sorted(BUILTINS))
def test_shadow_maps_of_builtins_agree_with_ray_traced_shadows(light):
    ref = render_dict(_scene(light, {"type": "deferred"}))
    none = render_dict(_scene(light, {"type": "deferred", "shadows": "none"}))
    assert rel_l1(none, ref) > 0.05
    for kind, tol in MAP_TOL.items():
        img = render_dict(_scene(light, {"type": "deferred", "shadows": kind}))
        assert rel_l1(img, ref) < tol, kind


@pytest.mark.parametrize("light", ["point", "spot"])
def test_shadow_volumes_of_builtins_match_ray_tracing(light):
    """Icosphere casters (closed meshes): as test_deferred_shadows, the
    volume's shadows equal ray-traced ones but on a few silhouette pixels."""
    d = _scene(light, {"type": "deferred"})
    for key in ("s_lambert", "s_pbr", "s_phong"):
        sph = d[key]
        d[key] = scenes.icosphere(sph["center"], sph["radius"], sph["bsdf"], 2)
    ref = render_dict(d)
    d["integrator"] = {"type": "deferred", "shadows": "volume"}
    img = render_dict(d)
    differ = np.abs(img - ref).max(axis=2) > 1e-4 * ref.max()
    assert differ.sum() <= 8, differ.sum()


@pytest.mark.parametrize("light", ["point", "directional"])
def test_contact_shadows_of_builtins_equal_those_of_our_lights(light):
    """Same light geometry and emission: the built-in's image with a
    shadow map and contact shadows equals our light's, and the contact
    shadows darken some pixels."""
    integ = {"type": "deferred", "shadows": "shadow_map", "shadow_bias": 0.05,
             "contact_shadows": True}
    img = render_dict(_scene(light, integ, res=(48, 36)))
    ours = render_dict(_scene(light, integ, res=(48, 36), ours=True))
    assert _max_rel(img, ours) < SAME_TOL
    plain = render_dict(_scene(light, dict(integ, contact_shadows=False), res=(48, 36)))
    assert np.all(img <= plain + 1e-6) and 0 < (img < plain - 1e-6).mean() < 0.2


# ------------------------------------------------ analytic area on built-ins

def _area_scene(emitter_type, light="light_rectangle", res=(32, 18)):
    d = scenes.build("area_lights", res=res, spp=1, max_depth=2)
    for k in list(d):
        if k.startswith("sphere_") or (k in scenes.AREA_LIGHTS and k != light):
            del d[k]
    d["floor"]["bsdf"] = {"type": "lambert", "reflectance": {"type": "rgb", "value": [0.7] * 3}}
    d["sensor"]["film"]["rfilter"] = {"type": "box"}
    d[light]["emitter"] = {"type": emitter_type,
                           "radiance": {"type": "rgb", "value": [12.0, 10.0, 8.0]}}
    return d


def _area_render(d, seed=3, **integrator):
    d = dict(d)
    d["integrator"] = dict({"type": "deferred", "shadows": "none", "hide_emitters": True},
                           **integrator)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        img = np.asarray(mi.render(mi.load_dict(d), seed=seed), dtype=np.float64)
    return img, [w for w in caught if w.category.__name__ == "AreaFallbackWarning"]


#: test_deferred_area.LAMBERT_TOL: per-pixel |ltc - mc| / max(mc) on a
#: Lambert floor (ltc exact; the 4096-sample reference's noise <= 3.5e-4).
LAMBERT_TOL = 2e-3


@pytest.mark.parametrize("light", ["light_rectangle", "light_disk"])
def test_ltc_on_builtin_area_is_analytic_and_equals_area_light(light):
    img, fallback = _area_render(_area_scene("area", light), area="ltc")
    assert not fallback, [str(w.message) for w in fallback]
    ours, _ = _area_render(_area_scene("area_light", light), area="ltc")
    assert ours.max() > 0 and _max_rel(img, ours) < SAME_TOL
    if light == "light_rectangle":
        mc, _ = _area_render(_area_scene("area", light), area="mc", area_samples=4096)
        assert _max_rel(img, mc) < LAMBERT_TOL
        rp, fallback = _area_render(_area_scene("area", light), area="representative_point")
        assert not fallback and _max_rel(rp, mc) < LAMBERT_TOL


def test_pcss_on_builtin_disk_equals_area_light():
    """PCSS sizes its filter from the described area and its blockers from
    the described centre: the built-in disk gives our disk's image."""
    imgs = []
    for t in ("area", "area_light"):
        d = _area_scene(t, "light_disk", res=(48, 27))
        d["sphere_2"] = scenes._sphere([0.0, 0.35, 0.3], 0.35, d["floor"]["bsdf"])
        imgs.append(_area_render(d, area="ltc", shadows="pcss")[0])
    open_ = _area_render(d, area="ltc")[0]
    assert _max_rel(imgs[0], imgs[1]) < SAME_TOL and rel_l1(imgs[1], open_) > 0.01
