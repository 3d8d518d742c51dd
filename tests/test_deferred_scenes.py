"""Every scene of scenes/ renders with every method of ``deferred``'s area,
shadow, ambient-occlusion and shading-frequency options (combined four at
a time, so each option appears once): finite, non-negative, the shape of
path_ref's image.  Accuracy is tested per method elsewhere
(test_deferred_area, test_deferred_shadows, test_deferred_ao,
test_shading_frequency)."""
from __future__ import annotations

import warnings

import mitsuba as mi
import numpy as np
import pytest

import scenes

CONFIGS = [
    # few taps (pcss: 2 x 2 search, 2 x 2 filter; 4 contact steps): under
    # gouraud every light's lookups run three times in one kernel, and the
    # defaults (6 x 6, 8 x 8, 16) took LLVM 88 s to compile on lights_showcase
    # (8.9 s like this); every tap count runs the same code
    dict(area="ltc", shadows="pcss", ao="gtao", shading="gouraud", contact_shadows=True,
         ltc_size=16, pcss_search=2, pcss_samples=2, contact_steps=4),
    dict(area="representative_point", shadows="pcf", ao="ssao", shading="flat"),
    dict(area="mc", shadows="volume", ao="raytraced", ao_samples=2),
    dict(area="ltc", shadows="shadow_map", ao="material"),
]


#: Scenes rendered in the default run: between them every light type (area
#: rectangle, point, spot, directional, environment); the rest are `slow`.
FAST = ("cornell_pbr", "lights_showcase", "material_grid", "area_lights")


@pytest.mark.parametrize("name", [n if n in FAST else pytest.param(n, marks=pytest.mark.slow)
                                  for n in scenes.all_names()])
def test_every_scene_renders_with_every_real_time_option(name):
    d = scenes.build(name, res=(16, 10), spp=1) if name in scenes.names() \
        else scenes.build(name, res=12)
    ref = np.array(mi.render(mi.load_dict(d)))
    for cfg in CONFIGS:
        d["integrator"] = dict({"type": "deferred", "area_samples": 2, "env_samples": 2,
                                "prefilter_res": 16, "prefilter_samples": 4,
                                "shadow_map_res": 64}, **cfg)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # fallbacks (analytic spheres, meshes) warn
            img = np.array(mi.render(mi.load_dict(d)))
        assert img.shape == ref.shape, cfg
        assert np.all(np.isfinite(img)) and img.min() >= 0 and img.max() > 0, cfg
