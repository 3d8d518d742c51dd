"""The whole-frame family: configurations that render a whole frame, scored
against the full converged reference (the error a user sees).

The other families each measure one part of the lighting (image-based
lighting, area lights, shadows, ambient occlusion) against its own truth,
``path_ref`` at ``max_depth`` 2.  A renderer ships a frame: ``deferred``
with one method chosen per part, or a path tracer.  This family's methods
(:data:`METHODS`, listed with the others by :mod:`.catalog`):

- ``frame_deferred_cheap``, ``frame_deferred_middle``,
  ``frame_deferred_best``: ``deferred`` with its parts chosen together
  (:data:`COMBOS`: the cheapest, a middle and the most accurate setting of
  each part), direct light only; the knob is the camera rays per pixel;
- ``frame_deferred_middle_probes``, ``frame_deferred_best_probes``: the
  same with irradiance probes for the indirect diffuse light (a quick
  bake and the default one; best adds the reflection probe for the
  indirect specular light; best_ssr screen-space reflections over that
  probe, and a 16^3 probe grid); ``frame_deferred_best_mc``: the best direct
  parts with ``path_ref``'s estimator past the first hit for the indirect
  diffuse and specular light, the exact end of the scale for the indirect
  terms.  The probes' bake is timed apart (``precompute_s``, with the
  environment's maps), not in the frame time: it is static-scene data;
- ``frame_path_ref``: ``path_ref`` at the full reference's depth
  (:data:`shading.tools.bench.run.FULL_DEPTH`) at several spp: the
  converging alternative.

``path_ref`` at ``max_depth`` 2 (what every ``deferred`` configuration
approximates) is not repeated here: it is each scene's own family baseline
(``path_ref_area``, ``path_ref_ao``), whose rows carry the same
full-reference columns.

Its scenes (:data:`SCENES`) are bench scenes: ``area_rectangle``
(an area light over glossy metal spheres and a floor: the area and shadow
parts), ``ao_sky`` (spheres on a floor under the sky: image-based
lighting and ambient occlusion), ``cornell_pbr`` (a closed box where
indirect light is a third of the image) and ``interior``
(``scenes.two_rooms``: a room lit only through a doorway in a thin wall,
with a glossy floor: indirect light is all of it).  The family's own ``relmse`` / ``flip``
are against the scene's reference (max_depth 2); ``relmse_full`` /
``flip_full`` against the full-depth one are its chart's axes
(:func:`shading.tools.bench.charts.whole_frame_chart`).
"""
from __future__ import annotations

from typing import Dict

from .registry import (SPP_DENOISED, SPP_DENOISED_QUICK, SPP_FULL, SPP_QUICK, Methods,
                       denoised, denoiser_missing, with_integrator)
from .scenes import full_depth

#: The family's name, as it appears in charts and in the report.
WHOLE_FRAME = "whole frame"

#: The family's methods, by name.
METHODS = Methods()

#: The existing bench scenes the family runs on (its methods join their
#: own families there).
SCENES = ("area_rectangle", "ao_sky", "cornell_pbr", "interior")

#: Camera rays per pixel of the deferred configurations: 1 (aliased edges,
#: the real-time case), 2 (where best_ssr meets issue 24's goal on
#: cornell_pbr: FLIP 0.059 at 0.28x path_ref's time for it), 4 (the other
#: families' setting), 16.
CAMERA_SPP_FULL = (1, 2, 4, 16)
CAMERA_SPP_QUICK = (1, 4)

#: The deferred configurations, one setting per part, from cheap to
#: accurate (each part's settings are the ones its family measures:
#: registry's deferred methods):
#:
#: - image-based lighting: order-1 SH + a 16^2 prefiltered map / order-2
#:   SH + 64^2 / a 32^2 irradiance map + 128^2;
#: - area lights: representative points / LTC / LTC, each with the
#:   shadows below;
#: - shadows: a 256^2 shadow map / 3x3 PCF of a 512^2 map / ray traced
#:   (16 rays per area light and hit).  The maps are rebuilt at every
#:   render, inside the frame time, as a real-time renderer re-renders them
#:   each frame: on 2 CPU cores a 512^2 cube map of the area light costs
#:   0.31 s a frame, a 1024^2 one 1.3-1.6 s (measured on area_rectangle),
#:   so the shadows family's 1024^2 is out of a whole frame's reach here;
#: - ambient occlusion: none / GTAO (4 slices) / ray traced (16 rays).
COMBOS: Dict[str, dict] = {
    "cheap": {"ibl_diffuse": "sh", "sh_order": 1, "ibl_specular": "split_sum",
              "prefilter_res": 16, "area": "representative_point", "shadows": "shadow_map",
              "shadow_map_res": 256, "ao": "none"},
    "middle": {"ibl_diffuse": "sh", "sh_order": 2, "ibl_specular": "split_sum",
               "prefilter_res": 64, "area": "ltc", "shadows": "pcf", "shadow_map_res": 512,
               "pcf_kernel": 3, "ao": "gtao", "ao_slices": 4, "ao_radius": 1.0},
    "best": {"ibl_diffuse": "irradiance_map", "irradiance_res": 32,
             "ibl_specular": "split_sum", "prefilter_res": 128, "area": "ltc",
             "shadows": "raytraced", "area_samples": 16, "ao": "raytraced", "ao_samples": 16,
             "ao_radius": 1.0},
}

#: The indirect combinations: a direct setting above plus indirect light
#: (the quick bake: 4 paths x 128 rays a probe; the default: 16 x 512;
#: best_ssr on a 16^3 grid, 8x the default's probes: on cornell_pbr at
#: 256^2, 1 spp, FLIP 0.059 against 0.068 on the default grid, 7 s of
#: bake against 1 s).
COMBOS.update({
    "middle_probes": dict(COMBOS["middle"], indirect_diffuse="probes", probe_spp=4,
                          probe_quadrature=4),
    "best_probes": dict(COMBOS["best"], indirect_diffuse="probes", indirect_specular="probes"),
    "best_ssr": dict(COMBOS["best"], indirect_diffuse="probes", indirect_specular="ssr",
                     probe_grid="16, 16, 16"),
    "best_mc": dict(COMBOS["best"], indirect_diffuse="mc", indirect_specular="mc"),
})


def _settings(combo: dict) -> str:
    return ", ".join("%s=%s" % kv for kv in combo.items())


def _deferred_frame(level: str):
    combo = COMBOS[level]

    @METHODS.method("frame_deferred_" + level, WHOLE_FRAME, "spp", CAMERA_SPP_FULL, CAMERA_SPP_QUICK,
            requires=("deferred",),
            description="deferred, the %s setting of every part (%s); the knob is the camera "
                        "rays per pixel" % (level, _settings(combo)))
    def build(scene, d, budget):
        return with_integrator(d, dict({"type": "deferred"}, **combo)), int(budget)
    return build


for _level in COMBOS:
    _deferred_frame(_level)


@METHODS.method("frame_path_ref_oidn", WHOLE_FRAME, "spp", SPP_DENOISED, SPP_DENOISED_QUICK,
                requires=("path_ref", "denoised"), check=denoiser_missing,
                description="path_ref at the full reference's depth, then Open Image Denoise "
                            "with the first non-delta hit's albedo and normal (time includes "
                            "both)")
def _frame_path_ref_oidn(scene, d, budget):
    return with_integrator(d, denoised({"type": "path_ref", "max_depth": full_depth(scene)},
                                       True)), budget


@METHODS.method("frame_path_ref", WHOLE_FRAME, "spp", SPP_FULL, SPP_QUICK, requires=("path_ref",),
        description="path_ref at the full reference's depth: the whole frame by path tracing")
def _frame_path_ref(scene, d, budget):
    return with_integrator(d, {"type": "path_ref", "max_depth": full_depth(scene)}), budget
