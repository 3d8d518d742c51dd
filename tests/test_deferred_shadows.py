"""``deferred``'s shadow techniques (``shadows`` = raytraced | none |
shadow_map | pcf | pcss | volume, ``contact_shadows``) against its own
ray-traced shadows on the same scenes (the techniques themselves are tested
against ray casts in test_shadows.py; here: that deferred applies each to
the right lights and terms)."""
from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

import scenes
from render_checks import rel_l1, render_dict
from test_deferred import punctual_scene


#: Measured rel. L1 against raytraced on punctual_scene at 64 x 48 with the
#: default 1024^2 maps: shadow_map <= 0.0010, pcf <= 0.0029; no shadows:
#: 0.064-0.095.
MAP_TOL = {"shadow_map": 0.003, "pcf": 0.006}


@pytest.mark.parametrize("light", ["point", "spot", "directional"])
def test_shadow_maps_agree_with_ray_traced_shadows(light):
    ref = render_dict(punctual_scene(light, {"type": "deferred"}, res=(64, 48)))
    none = render_dict(punctual_scene(light, {"type": "deferred", "shadows": "none"},
                                      res=(64, 48)))
    assert rel_l1(none, ref) > 0.05
    for kind, tol in MAP_TOL.items():
        img = render_dict(punctual_scene(light, {"type": "deferred", "shadows": kind},
                                         res=(64, 48)))
        assert rel_l1(img, ref) < tol, kind


def test_shadow_volumes_of_closed_meshes_match_ray_tracing():
    """Icosphere casters (closed meshes) and a point light: the volume's
    shadows equal ray-traced ones but on a few silhouette pixels."""
    d = punctual_scene("point", {"type": "deferred"}, res=(64, 48))
    for key in ("s_lambert", "s_pbr", "s_phong"):
        sph = d[key]
        d[key] = scenes.icosphere(sph["center"], sph["radius"], sph["bsdf"], 2)
    ref = render_dict(d)
    d["integrator"] = {"type": "deferred", "shadows": "volume"}
    img = render_dict(d)
    differ = np.abs(img - ref).max(axis=2) > 1e-4 * ref.max()
    assert differ.sum() <= 8, differ.sum()


def test_pcss_softens_area_light_shadows_like_the_ray_traced_fraction():
    """The disk light of area_lights over its floor and spheres: PCSS's
    soft shadow against the fraction of 64 shadow rays (ltc either way);
    the hard map from the light's centre is further off."""
    d = scenes.build("area_lights", res=(48, 27), spp=1, max_depth=2)
    for k in ("light_rectangle", "light_sphere"):
        del d[k]
    d["sensor"]["film"]["rfilter"] = {"type": "box"}
    d["integrator"] = {"type": "deferred", "area_samples": 64, "hide_emitters": True}
    ref = render_dict(d)
    d["integrator"] = {"type": "deferred", "shadows": "pcss", "hide_emitters": True}
    pcss = render_dict(d)
    d["integrator"] = {"type": "deferred", "shadows": "shadow_map", "hide_emitters": True}
    hard = render_dict(d)
    e_pcss, e_hard = rel_l1(pcss, ref), rel_l1(hard, ref)
    assert e_pcss < 0.06 and e_pcss < e_hard, (e_pcss, e_hard)


def test_contact_shadows_only_darken_and_leave_open_surfaces_lit():
    base = punctual_scene("directional", {"type": "deferred", "shadows": "shadow_map",
                                          "shadow_bias": 0.05}, res=(48, 36))
    img = render_dict(base)
    base["integrator"]["contact_shadows"] = True
    con = render_dict(base)
    assert np.all(con <= img + 1e-6)
    assert 0 < (con < img - 1e-6).mean() < 0.2


@pytest.mark.parametrize("props,name", [({"shadows": "stencil"}, "shadows"),
                                        ({"pcf_kernel": 2}, "pcf_kernel"),
                                        ({"contact_steps": 0}, "contact_steps")])
def test_bad_shadow_parameters_are_one_line_errors(props, name):
    with pytest.raises(Exception) as e:
        mi.load_dict(dict({"type": "deferred"}, **props))
    assert "'%s'" % name in str(e.value) and "deferred" in str(e.value)


@pytest.mark.parametrize("light", ["point", "spot", "directional"])
def test_pcf_and_pcss_against_path_ref(light):
    """path_ref (max_depth 2) with one delta light is deterministic at 1 spp
    and shades the same points as deferred (same seed): the filtered maps
    differ from it only along shadow edges (measured rel. L1: pcf 0.0020-0.0029,
    pcss 0.0006-0.0013, ray-traced 0 exactly, no shadows 0.064-0.095)."""
    ref = render_dict(punctual_scene(light, {"type": "path_ref", "max_depth": 2}, res=(64, 48)))
    for kind in ("pcf", "pcss"):
        img = render_dict(punctual_scene(light, {"type": "deferred", "shadows": kind},
                                         res=(64, 48)))
        assert rel_l1(img, ref) < 0.006, kind
