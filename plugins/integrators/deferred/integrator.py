"""``deferred``: shades the first visible surface from a G-buffer, the way a
real-time renderer does, with each part of the lighting computed by a
method the user chooses; its ground truth is ``path_ref`` with max_depth 2.

What a pixel receives (camera rays stratified within the pixel, ``spp`` of
them, through the scene's sampler and film):

- the radiance emitted toward the camera by what the ray sees: an area
  light, the environment on a miss (both hidden by ``hide_emitters``, as in
  ``path_ref``), ``pbr``'s ``emissive`` (never hidden: a material);
- punctual lights (point, spot, directional, any delta emitter): exact, the
  light's own ``sample_direction`` (exact for a delta light) times the
  BSDF's ``eval``, visibility by a shadow ray (``shadows`` = raytraced) or
  none;
- area lights: by the ``area`` method (below);
- the environment: ``ibl_diffuse`` and ``ibl_specular`` (below), no
  visibility for the approximations (a real-time IBL has none; the error
  against path_ref includes it);
- ``ambient`` (RGB radiance) times the diffuse albedo: the seed's
  "Total Phong" L = ambient + diffuse + specular term.

No indirect bounces.

Image-based lighting per material (identified by its attributes, the
structural options read from the instance, never by class name):

=============  ==============================================  ==============================================
material       diffuse (sh / irradiance_map: E(n) from          specular (split_sum: prefiltered radiance
               shading.sh / shading.cubemap)                    P(r, roughness) at r = reflect(v, n))
=============  ==============================================  ==============================================
pbr            kd/pi (1 - F(mu_v)) (1 - F_avg(F0)) E(n),        P (F0 scale + bias), (scale, bias) =
               the BSDF's Fresnel-weighted diffuse integrated   shading.dfg.dfg_scale_bias(mu_v, r_eq,
               over the hemisphere (exact for a uniform         geometry); multiscatter: P E_s(mu_v), the
               environment); multiscatter: kd/pi (1 - E_s(mu_v))  compensated albedo (shading.multiscatter.
               E(n)                                            e_spec_ggx).  Anisotropic: the isotropic-
                                                                equivalent roughness r_eq (shading.multiscatter.
                                                                roughness_isotropic_equivalent) in both
lambert,       rho/pi E(n) (subsurface: rho = its albedo)       none
subsurface
phong,         normalized: k_d/pi E(n); classic (f = k_d):      P(r, r_eq) k_s A(mu_v, n), A the lobe's own
blinn_phong    k_d E(n)                                         directional albedo (shading.lobe_albedo: a
                                                                table over (mu, n) by importance sampling the
                                                                lobe), the prefiltered map read at the GGX
                                                                roughness of Walter et al. 2007, Sec. 5.2,
                                                                alpha = sqrt(2 / (n_b + 2)), n_b = n for
                                                                Blinn-Phong and 4 n for Phong (its lobe around
                                                                R is about twice as wide in angle as the
                                                                half-vector one): the lobe's shape is
                                                                approximated, its energy is not
any other      Monte Carlo of the whole BSDF with env_samples   (same)
=============  ==============================================  ==============================================

Area lights (``area``), per material:

=============  =================================================  =============================================
method         pbr / lambert / Phong family diffuse                specular
=============  =================================================  =============================================
ltc            E = pi L_e I(P), I the clamped cosine integrated     pbr: L_e I_ltc(P) (F0 scale + bias), I_ltc the
(default)      over the light's polygon clipped to the horizon     fitted LTC of the GGX lobe (shading.ltc, our
               (shading.polygon: exact for rectangles, disks and   own table, ``ltc_size`` nodes per axis) over
               spheres within 4e-5), times the split-sum diffuse   the polygon (Heitz et al. 2016, Eq. 2), the
               weight (pbr), rho/pi (lambert), k_d/pi (Phong)      magnitude and Fresnel the split-sum's (the DFG
                                                                   table; E_s with multiscatter).  Phong family:
                                                                   Monte Carlo (area_samples, glossy lobe only)
representative Karis 2013 / Lagarde & de Rousiers 2014 (see        the GGX lobe evaluated toward the most
_point         shading.representative_point): exact form factors   representative point, energy-normalised
mc             the light's own sampling (area_samples per hit,     (same; exact in expectation)
               a shifted rank-1 lattice), the BSDF's eval: the
               same estimator as path_ref's emitter sampling
=============  =================================================  =============================================

The analytic methods take constant-radiance rectangles, disks and spheres
(one- or two-sided; a sphere is the disk of its silhouette); a textured
light, a mesh or any other shape is lit by Monte Carlo with an
``AreaFallbackWarning`` naming it (never silently), and so are BSDFs of no
known model.  Shadows of area lights: ``mc`` traces a shadow ray per
sample; ``ltc`` and ``representative_point`` multiply their unshadowed
result by the fraction of area_samples shadow rays that reach the light
(``shadows`` = raytraced) or by nothing (``none``: the analytic methods
alone, what their error maps measure).  With ``shadows`` = none ``mc`` has
no shadow rays either, so the methods compare like for like.

Shadows (``shadows``): ``raytraced`` casts a shadow ray per punctual
light and, for area lights, per Monte Carlo sample (the analytic methods
take the fraction of area_samples rays that reach the light); the real-time
techniques of plugins.integrators._shadows replace the ray per light:
``shadow_map`` (nearest texel), ``pcf`` (pcf_kernel^2 bilinear taps),
``pcss`` (Fernando 2005: blocker search, penumbra from the light's size;
hard on punctual lights), ``volume`` (silhouette extrusion of closed
meshes with depth-fail counting, Everitt & Kilgard 2002; other shapes by
ray tracing with a warning).  Maps and volumes are built once per scene and
light at each render, timed as precompute (``last_precompute_s``), as a
real-time renderer re-renders them every frame; area lights' maps are
rendered from their centre.  ``contact_shadows`` multiplies a screen-space
march toward each light over the camera's depth buffer (built per render).

Shading frequency (``shading``, the seed's "Shading Frequencies"): all of
the lighting above (punctual, area, environment, ambient) is evaluated
per pixel at the hit (``phong``: interpolated normals, what path_ref
does), once per triangle at its centroid with the face normal and given
to the whole face (``flat``), or at the triangle's three vertices with
their vertex normals and interpolated with the hit's barycentric
coordinates (``gouraud``); each point is seen along its own view
direction; emission stays per pixel.  The frequencies are simulated per
pixel (a vertex is lit once for every pixel that needs it), so their
images are a real-time renderer's, their cost is not.  Shapes without
vertices (Mitsuba's sphere, disk) are shaded per pixel with a
``ShadingFrequencyWarning`` naming them; ``scenes.icosphere`` is a
tessellated sphere.

Ambient occlusion (``ao``) multiplies the approximated environment terms
(sh, irradiance_map, split_sum: they have no visibility of their own) and
the ambient term, never punctual or area lights and never the Monte Carlo
environment (which traces its own shadow rays): ``material`` reads pbr's
``ao`` texture (1 on other materials), ``raytraced`` is the cosine-weighted
unoccluded fraction within ``ao_radius`` by ``ao_samples`` rays per pixel,
``ssao`` / ``gtao`` the screen-space images of the ambient_occlusion
integrator (Bavoil & Sainz 2008 style; Jimenez et al. 2016), computed from
one G-buffer of the camera per render.  It is computed once per pixel at
the pixel's hit (also under flat / gouraud shading), detached.

``mc`` computes that part (the BSDF restricted to its diffuse or glossy
lobes through the BSDFContext, or the whole BSDF when both parts are mc) by
Monte Carlo with ``env_samples`` samples per hit: emitter sampling and BSDF
sampling combined by the power heuristic, visibility ray-traced: with both
parts mc it is path_ref's direct lighting of the environment (the same
integral and estimators, other random numbers).  ``none`` switches a part
off (for every material).  Monte Carlo samples of a hit are a randomly
shifted rank-1 lattice (one shift per hit from the sampler): each sample is
uniformly distributed, so the estimate is unbiased, and the set is
stratified.

Environment precomputation (SH projection, irradiance map, prefiltered map)
depends only on the environment's parameter values and the settings; it is
cached between renders and timed apart: ``last_precompute_s`` (0 on a cache
hit), ``last_frame_s`` (the render without precompute), ``timings()``.

Differentiable (through ``mi.render``, ``dr.backward``/``dr.forward``): the
image is recomputed attached in the AD passes; material parameters (read
with ``eval_attribute_1/3`` and the BSDF's ``eval``), punctual light
parameters (intensity, position, direction through ``sample_direction``),
area and environment radiance where Monte Carlo or direct emission reads
it.  Precomputed environment data are detached (environment parameters get
no gradient through sh / irradiance_map / split_sum).  Detached sampling,
no geometry gradients (as path_ref).

Parameters
----------
================== =========== ================================ ==========================================
name               default     allowed                          meaning
================== =========== ================================ ==========================================
shading            phong       phong, gouraud, flat             shading frequency (below)
ao                 none        none, material, raytraced,       ambient occlusion of the approximated
                               ssao, gtao                       environment and the ambient term (below)
ao_radius          -1          -1 (unlimited) or > 0            occluder distance (raytraced) / radius
                                                                (ssao, gtao; -1 means 1 there)
ao_samples         16          integer >= 1                     rays per hit (raytraced), samples (ssao)
ao_slices          4           integer >= 1                     gtao slices per pixel
ao_steps           8           integer >= 1                     gtao horizon steps per slice side
ao_thickness       -1          -1 (unlimited) or > 0            ssao / gtao thickness heuristic
shadows            raytraced   raytraced, none, shadow_map,     visibility of punctual and area lights
                               pcf, pcss, volume                (below)
shadow_map_res     1024        integer >= 2                     shadow map resolution (per cube face)
pcf_kernel         3           odd integer >= 1                 PCF footprint in texels
shadow_bias        0           >= 0                             constant depth bias (scene units)
slope_bias         1           >= 0                             slope-scaled bias, in units of the derived
                                                                acne threshold
normal_offset      0           >= 0                             normal offset (texels)
contact_shadows    false       boolean                          multiply screen-space contact shadows in
contact_length     0.1         > 0                              contact march length (scene units)
contact_steps      16          integer >= 1                     contact march steps
contact_thickness  0.05        > 0                              contact depth-buffer thickness
area               ltc         ltc, representative_point, mc    direct lighting by area lights
ltc_size           64          integer in [8, 64]               LTC table nodes per axis (resampled)
area_samples       16          integer >= 1                     samples per hit per area light (mc,
                                                                Phong specular, shadow fractions)
ibl_diffuse        sh          sh, irradiance_map, mc, none     diffuse lighting by the environment
ibl_specular       split_sum   split_sum, mc, none              specular lighting by the environment
env_samples        64          integer >= 1                     samples per hit of the mc methods
ambient            0           RGB (or float) >= 0              constant ambient radiance x diffuse albedo
sh_order           2           integer in [0, 8]                highest SH band (2: 9 coefficients)
irradiance_res     32          integer >= 2                     irradiance cube map face resolution
prefilter_res      128         integer >= 8                     prefiltered map face resolution (level 0)
prefilter_samples  64          integer >= 1                     GGX samples per prefiltered texel
hide_emitters      false       boolean                          camera rays see neither the environment
                                                                nor area lights (they pass through)
sss                none        none, screen_space,              subsurface materials (below)
                               preintegrated
sss_taps           0 (auto)    0, or odd integer in [1, 255]    screen_space: taps of the separable
                                                                kernel per pass (direction); 0: chosen
                                                                per image from the kernel's width in
                                                                pixels (17 .. 255, below)
sss_lut_size       64          integer in [2, 64]               preintegrated: table nodes N along
                                                                curvature, 2 N + 1 along N.L
                                                                (resampled; 64 = the committed 64 x 129)
================== =========== ================================ ==========================================

Subsurface scattering (``sss``, issue 14).  The ``subsurface`` material
(plugins/bsdfs/subsurface.py, identified by its attributes sss_sigma_t and
albedo: model key ('subsurface',)) is a medium behind a dielectric
boundary; its own eval/sample are the boundary, so deferred shades it as a
Lambert surface of its ``albedo`` through the Lambert code paths of every
light type (punctual, area ltc / representative_point / mc, environment
sh / irradiance_map / mc, ambient; the Monte Carlo paths use a Lambert
eval, pdf and cosine sampling on its lanes); it has no specular term.
``none``: that Lambert surface.  ``preintegrated`` (Penner & Borshukov
2011, "Pre-Integrated Skin Shading", Eq. 1): for punctual lights max(0,
N.L) is replaced by shading.sss_screen.preintegrated_diffuse(N.L, k, mfp,
albedo), the table of the profile integrated around a ring of curvature k,
k = (|dn/du| / |dp/du| + |dn/dv| / |dp/dv|) / 2 from the G-buffer
(:func:`curvature_gbuffer`: 1/r on a sphere, 0 on flat faces), per pixel at
its hit; lanes lit past the terminator (N.L <= 0) get no shadow ray, map
or contact test (the surface itself would occlude them); area lights, the
environment and ambient are shaded as ``none``.  ``screen_space``
(Jimenez, Zsolnai, Jarabo, Freude, Auzinger, Wu, von der Pahlen, Wimmer &
Gutierrez 2015, "Separable Subsurface Scattering"): the subsurface lanes'
diffuse radiance at albedo 1 (every light type) is averaged into a
per-pixel image, blurred by shading.sss_screen.blur_diffuse (the separable
projected-Burley kernel, its width from the mfp, the depth of a
pixel-centre G-buffer and the sensor's projection, following the surface;
perspective and orthographic sensors), gathered back per lane and
multiplied by the albedo (the specular, none here, is never blurred).
Budget knobs (the bench's): ``sss_taps``, the kernel's taps per pass
(shading.sss_screen.kernel_burley_1d: the same 16 d reach, coarser cells
with fewer taps; the default 0 picks the count per image with
shading.sss_screen.auto_taps so that taps are at most 2 pixels apart
within 10 d: 17 on narrow kernels, up to 255 on wide ones, where a fixed
17 leaves gaps of 10-20 pixels and the blur bands near shadow edges),
and ``sss_lut_size`` N, the pre-integrated table
resampled bilinearly to N x (2 N + 1) nodes (shading.sss_screen.
preintegrated_lut; the defaults are the committed kernel and table).
Measured against path_ref's random walk on a sphere of radius 2-7 mfp
under a directional light (tests/test_deferred_sss.py): the light's shape
(images scaled to the walk's sum) is off by rel. L1 0.30 (none), 0.19
(preintegrated), 0.24 (screen_space); unscaled the images are ~3.2x the
walk's, which loses light at its rough ior-1.4 boundary.  Behind an index-matched
boundary (ior 1, where the material's albedo is defined;
tests/test_sss_spheres.py) the light is right within 1 % on a sphere of
32 mfp and 5 % at 8 (none, screen_space, preintegrated alike), 1.1x at 2
and 2.0-2.3x at 0.5 mfp (light the walk loses through the far side); the
shape errors there: none 0.56 / 0.37 / 0.17 / 0.08 at R/mfp 0.5 / 2 / 8
/ 32, screen_space 0.45 / 0.27 / 0.14 / 0.08, preintegrated 0.25 / 0.16
/ 0.12 / 0.07.

References: Karis 2013, "Real Shading in Unreal Engine 4" (split sum,
representative point); Heitz, Dupuy, Hill & Neubelt 2016, "Real-Time
Polygonal-Light Shading with Linearly Transformed Cosines"; Lagarde & de
Rousiers 2014, "Moving Frostbite to PBR";
Ramamoorthi & Hanrahan 2001 (SH irradiance); Křivánek & Colbert 2008
(filtered importance sampling, in shading.cubemap); Walter et al. 2007,
"Microfacet Models for Refraction through Rough Surfaces", Sec. 5.2 (Phong
exponent -> GGX alpha); Veach 1997, Eq. 9.13 (power heuristic); Kulla &
Conty 2017 (compensated albedo E_s); Penner & Borshukov 2011 and Jimenez
et al. 2015 (``sss``, above).
"""
from __future__ import annotations

import hashlib
import math
import time
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba.ad.integrators.common import ADIntegrator
from plugins.common import (ParameterError, check_keys, check_range, get_bool, get_choice,
                            get_float)
from plugins.integrators._common import (check_no_geometry_gradients, finite, get_int,
                                         mis_weight_power, relative_grad,
                                         scene_has_emissive_bsdf)
from shading import phong as phong_model
from shading.config import PbrConfig
from shading.diffuse import eval_lambert, pdf_cosine_hemisphere, sample_cosine_hemisphere
from shading.lobe_albedo import albedo_lobe
from shading.pbr import alpha_from_roughness, physical_params_pbr, split_sum_weights_pbr

from plugins.emitters import describe as describe_emitter
from shading import cubemap as _cubemap
from shading import polygon as _polygon
from shading import representative_point as _rp
from shading import sh as _sh

PLUGIN = "deferred"

SHADOWS = ("raytraced", "none", "shadow_map", "pcf", "pcss", "volume")
#: Shadow-technique options passed to plugins.integrators._shadows.
SHADOW_OPTIONS = ("shadow_map_res", "pcf_kernel", "shadow_bias", "slope_bias", "normal_offset")
IBL_DIFFUSE = ("sh", "irradiance_map", "mc", "none")
IBL_SPECULAR = ("split_sum", "mc", "none")
AREA = ("ltc", "representative_point", "mc")
SHADING = ("phong", "gouraud", "flat")
AO = ("none", "material", "raytraced", "ssao", "gtao")
SSS = ("none", "screen_space", "preintegrated")

#: Area-light shapes the analytic methods (ltc, representative_point) handle
#: (and meshes of at most MESH_TRIANGLES_MAX triangles, each a polygon: the
#: kernel grows with each, so larger meshes are lit by Monte Carlo).
ANALYTIC_SHAPES = ("rectangle", "disk", "sphere")
MESH_TRIANGLES_MAX = 32

#: LTC table sizes the ``ltc_size`` knob allows (shading.ltc resamples the
#: committed table; LTC_SIZE_DEFAULT is the committed resolution).
LTC_SIZE_MIN, LTC_SIZE_DEFAULT = 8, 64


class ShadingFrequencyWarning(UserWarning):
    """A shape without vertices (Mitsuba's sphere, disk, ...) is shaded per
    pixel under ``shading`` = flat or gouraud."""


class AreaFallbackWarning(UserWarning):
    """An area light an analytic ``area`` method cannot handle (textured
    radiance, a mesh or other shape) is lit by Monte Carlo instead."""

#: Highest SH band accepted: 81 coefficients; beyond, the clamped cosine's
#: coefficients are ~1e-3 of A_0 and the kernel only grows.
SH_ORDER_MAX = 8

#: Least prefiltered face resolution (shading.cubemap.LEVEL_RES_MIN).
PREFILTER_RES_MIN = 8

#: Generators of the rank-1 lattice of the Monte Carlo samples of one hit:
#: sample j of n is frac(shift + (j/n, j G2, j G3), ...) with the
#: R-sequence constants 1/phi_2, 1/phi_2^2 (Roberts 2018; phi_2 the plastic
#: number) and sqrt(2) - 1 for the 1-D lobe choice.
LATTICE_G2 = 0.7548776662466927
LATTICE_G3 = 0.5698402909980532
LATTICE_G1 = 0.41421356237309515

#: Material models the approximations know (kind codes are ids > 0).
MODEL_OTHER = ("other",)
#: The subsurface medium (plugins/bsdfs/subsurface.py), shaded as a Lambert
#: surface of its ``albedo`` (its own eval is the dielectric boundary).
MODEL_SUBSURFACE = ("subsurface",)
#: Model keys shaded by the Lambert code paths, and the attribute holding
#: their diffuse albedo rho.
LAMBERT_ATTR = {("lambert",): "reflectance", MODEL_SUBSURFACE: "albedo"}

#: Least |dp/du| (scene units per unit of the parameter) for the curvature
#: estimate |dn/du| / |dp/du|: below it (a sphere's pole, a degenerate
#: parametrisation) that axis is left out of the average.
CURVATURE_DP_MIN = 1e-8

_FLAG_DELTA = int(mi.EmitterFlags.DeltaPosition) | int(mi.EmitterFlags.DeltaDirection)
_LAMBERT_FLAGS = int(mi.BSDFFlags.DiffuseReflection) | int(mi.BSDFFlags.FrontSide)


# --------------------------------------------------------------------------
# Material identification (Python, per BSDF instance: structural options)
# --------------------------------------------------------------------------

def _has(inst, name) -> bool:
    try:
        return bool(dr.all(inst.has_attribute(name)))
    except Exception:           # a BSDF whose has_attribute refuses the name
        return False


def material_model(inst) -> tuple:
    """The model key of a BSDF instance: ('pbr', geometry, multiscatter,
    multiscatter_fresnel), ('phong' | 'blinn_phong', normalized),
    ('lambert',), ('subsurface',) or ('other',).

    The kind comes from the attributes the BSDF reports (metallic +
    roughness + base_color: pbr-like; exponent + diffuse/specular
    reflectance: a Phong family lobe; reflectance alone on a purely diffuse
    BSDF: Lambert); the structural options (not attributes, constants per
    BSDF) from the instance: pbr's ``m_config`` (a PbrConfig), the Phong
    family's ``m_normalized`` and ``m_lobe``.  A BSDF that reports the
    attributes but not the options (Mitsuba's principled, a twosided
    wrapper) is 'other': Monte Carlo, never a guessed model."""
    if inst is None:
        return MODEL_OTHER
    if _has(inst, "sss_sigma_t") and _has(inst, "albedo"):
        return MODEL_SUBSURFACE
    if _has(inst, "metallic") and _has(inst, "roughness") and _has(inst, "base_color"):
        c = getattr(inst, "m_config", None)
        if isinstance(c, PbrConfig):
            return ("pbr", c.geometry, c.multiscatter, c.multiscatter_fresnel)
        return MODEL_OTHER
    if _has(inst, "exponent") and _has(inst, "diffuse_reflectance") \
            and _has(inst, "specular_reflectance"):
        lobe = getattr(inst, "m_lobe", None)
        norm = getattr(inst, "m_normalized", None)
        if lobe in ("phong", "blinn_phong") and isinstance(norm, bool):
            return (lobe, norm)
        return MODEL_OTHER
    if _has(inst, "reflectance") and int(inst.flags()) == _LAMBERT_FLAGS:
        return ("lambert",)
    return MODEL_OTHER


def _block_mean(cls, value, n):
    """The mean of each block of ``n`` consecutive lanes of ``value`` (the
    copies of one shading point made by DeferredIntegrator._replicated_hits), as ``cls``."""
    return cls(dr.block_sum(value, n)) * (1.0 / n) if n > 1 else value


def _is_subsurface(bsdf):
    """Per lane: whether the BSDF is a subsurface medium (a vectorised
    dispatch on the instances' model keys; False on a miss)."""
    return dr.dispatch(bsdf, lambda inst: mi.Bool(material_model(inst) == MODEL_SUBSURFACE))


def curvature_gbuffer(si):
    """Mean curvature magnitude of the surface at the hit, from the
    G-buffer's derivatives: k = (|dn/du| / |dp/du| + |dn/dv| / |dp/dv|) / 2
    (si.dn_du, si.dn_dv need RayFlags.dNSdUV).  On a sphere of radius r,
    dn/du = dp/du / r in every parametrisation, so k = 1/r exactly; on a
    plane (or a mesh without vertex normals) k = 0.  An axis with
    |dp| < CURVATURE_DP_MIN (a pole) is left out; 0 where both are."""
    total, count = mi.Float(0.0), mi.Float(0.0)
    for dp, dn in ((si.dp_du, si.dn_du), (si.dp_dv, si.dn_dv)):
        l_p = dr.norm(dp)
        ok = l_p > CURVATURE_DP_MIN
        total += dr.select(ok, dr.norm(dn) / dr.maximum(l_p, CURVATURE_DP_MIN), 0.0)
        count += dr.select(ok, 1.0, 0.0)
    return dr.select(count > 0, total / dr.maximum(count, 1.0), 0.0)


def _scene_models(scene) -> list:
    """Distinct model keys of the scene's BSDFs, in a stable order."""
    keys = []
    for shape in scene.shapes():
        key = material_model(shape.bsdf())
        if key not in keys:
            keys.append(key)
    return keys


def _get_rgb(plugin, props, name, default):
    """A non-negative RGB constant (a float is grey), one-line errors."""
    if name not in props:
        return mi.ScalarColor3f(default)
    value = props.get(name)
    try:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            arr = np.full(3, float(value))
        else:
            arr = np.asarray(value, dtype=np.float64).ravel()
            if arr.size == 1:
                arr = np.full(3, float(arr[0]))
    except Exception:
        arr = None
    if arr is None or arr.size != 3:
        raise ParameterError("%s: parameter '%s' = %r must be an RGB value or a number >= 0"
                             % (plugin, name, value))
    check_range(plugin, name, arr, 0.0, None)
    return mi.ScalarColor3f(*arr.tolist())


def _digest(obj) -> str:
    """Hash of every numeric parameter value of a Mitsuba object (its
    traverse()), the cache key of the precomputed environment."""
    h = hashlib.sha1()
    params = mi.traverse(obj)
    for key in sorted(params.keys()):
        v = params[key]
        try:
            if isinstance(v, (mi.ScalarTransform4f, mi.Transform4f)):
                a = np.asarray(v.matrix, dtype=np.float64)
            elif hasattr(mi, "ScalarAffineTransform4f") and isinstance(
                    v, (mi.ScalarAffineTransform4f, mi.AffineTransform4f)):
                a = np.asarray(v.matrix, dtype=np.float64)
            else:
                a = np.asarray(v, dtype=np.float64)
        except Exception:
            a = np.frombuffer(str(v).encode(), dtype=np.uint8)
        h.update(key.encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def environment_radiance(env):
    """The ``radiance`` callable of shading.sh / shading.cubemap for an
    environment emitter: unit world directions omega (from the surface
    toward the environment) -> RGB radiance arriving from omega, through
    the emitter's own ``eval`` (a surface interaction whose wi = -omega,
    what path_ref's miss hands it), detached."""
    def radiance(omega):
        with dr.suspend_grad():
            omega = mi.Vector3f(omega)
            si = dr.zeros(mi.SurfaceInteraction3f, dr.width(omega))
            si.wi = -omega
            value = mi.Array3f(env.eval(si))
            dr.eval(value)
            return value
    return radiance


def _const(cls, values):
    """A Dr.Jit vector of type ``cls`` from a numpy / Python 3-vector."""
    return cls(*(float(x) for x in values))


def _lattice_2d(shift, j, n, g):
    """frac(shift + (j/n, j g)): sample j of a randomly shifted lattice."""
    x = shift.x + mi.Float(j) * (1.0 / n)
    y = shift.y + mi.Float(j) * g
    return mi.Point2f(x - dr.floor(x), y - dr.floor(y))


def _lattice_1d(shift, j, g):
    x = shift + mi.Float(j) * g
    return x - dr.floor(x)


def phong_equivalent_roughness(n, lobe):
    """Artist roughness (alpha = roughness^2) of the GGX lobe standing in for
    a Phong-family lobe of exponent n in the prefiltered map.

    Ref: Walter et al. 2007, Sec. 5.2: the Phong microfacet distribution of
    exponent n_b and Beckmann/GGX of alpha are alike for
    alpha = sqrt(2 / (n_b + 2)).  Blinn-Phong's (N.H)^n is that
    distribution (n_b = n); Phong's (R.V)^n measures the angle from R,
    about twice the half-vector angle, so cos^n(2 theta_h) ~ cos^(4n)(theta_h):
    n_b = 4 n.  Returns sqrt(alpha) in (0, 1]."""
    n_b = n * (4.0 if lobe == "phong" else 1.0)
    alpha = dr.sqrt(2.0 / (dr.maximum(n_b, 0.0) + 2.0))
    return dr.sqrt(alpha)


class DeferredIntegrator(ADIntegrator):
    __doc__ = __doc__

    ALLOWED = ("shadows", "area", "ltc_size", "area_samples", "ibl_diffuse", "ibl_specular",
               "env_samples", "shading", "ao", "ao_radius", "ao_samples", "ao_slices", "ao_steps",
               "ao_thickness") + SHADOW_OPTIONS + (
               "contact_shadows", "contact_length", "contact_steps", "contact_thickness",
               "ambient", "sh_order", "irradiance_res", "prefilter_res", "prefilter_samples",
               "hide_emitters", "sss", "sss_taps", "sss_lut_size")

    def __init__(self, props):
        check_keys(PLUGIN, props, self.ALLOWED)
        self.shadows = get_choice(PLUGIN, props, "shadows", "raytraced", SHADOWS)
        self.area = get_choice(PLUGIN, props, "area", "ltc", AREA)
        self.ltc_size = get_int(PLUGIN, props, "ltc_size", LTC_SIZE_DEFAULT, LTC_SIZE_MIN)
        if self.ltc_size > LTC_SIZE_DEFAULT:
            raise ParameterError("%s: parameter 'ltc_size' = %d is out of range; allowed: "
                                 "integer in [%d, %d]" % (PLUGIN, self.ltc_size, LTC_SIZE_MIN,
                                                          LTC_SIZE_DEFAULT))
        self.area_samples = get_int(PLUGIN, props, "area_samples", 16, 1)
        self.shading = get_choice(PLUGIN, props, "shading", "phong", SHADING)
        from plugins.integrators import _shadows
        opts = {}
        for name in SHADOW_OPTIONS:
            if name in props:
                opts[name] = props.get(name)
        try:
            _shadows.check_options(opts)
        except ParameterError as e:
            raise ParameterError(str(e).replace(_shadows.PLUGIN, PLUGIN, 1)) from None
        self.shadow_options = opts
        self.contact = get_bool(PLUGIN, props, "contact_shadows", False)
        self.contact_length = get_float(PLUGIN, props, "contact_length", 0.1, 1e-12)
        self.contact_steps = get_int(PLUGIN, props, "contact_steps", 16, 1)
        self.contact_thickness = get_float(PLUGIN, props, "contact_thickness", 0.05, 1e-12)
        self._contact = None
        self._shadow_cache = None       # maps / volumes of the current render
        self.ao = get_choice(PLUGIN, props, "ao", "none", AO)
        self.ao_radius = get_float(PLUGIN, props, "ao_radius", -1.0)
        if not (self.ao_radius == -1.0 or self.ao_radius > 0):
            raise ParameterError("%s: parameter 'ao_radius' = %g is out of range; allowed: -1 "
                                 "(unlimited, raytraced only) or > 0" % (PLUGIN, self.ao_radius))
        if self.ao in ("ssao", "gtao") and self.ao_radius == -1.0:
            self.ao_radius = 1.0            # the screen-space methods need a finite radius
        self.ao_samples = get_int(PLUGIN, props, "ao_samples", 16, 1)
        self.ao_slices = get_int(PLUGIN, props, "ao_slices", 4, 1)
        self.ao_steps = get_int(PLUGIN, props, "ao_steps", 8, 1)
        self.ao_thickness = get_float(PLUGIN, props, "ao_thickness", -1.0)
        if not (self.ao_thickness == -1.0 or self.ao_thickness > 0):
            raise ParameterError("%s: parameter 'ao_thickness' = %g is out of range; allowed: "
                                 "-1 (unlimited) or > 0" % (PLUGIN, self.ao_thickness))
        self._sensor = None
        self._pixel = None
        self._has_sub = False
        self._warned = set()
        self._warned_shapes = set()
        self._orthographic = False
        self.ibl_diffuse = get_choice(PLUGIN, props, "ibl_diffuse", "sh", IBL_DIFFUSE)
        self.ibl_specular = get_choice(PLUGIN, props, "ibl_specular", "split_sum", IBL_SPECULAR)
        self.env_samples = get_int(PLUGIN, props, "env_samples", 64, 1)
        self.ambient = _get_rgb(PLUGIN, props, "ambient", 0.0)
        self.sh_order = get_int(PLUGIN, props, "sh_order", 2, 0)
        if self.sh_order > SH_ORDER_MAX:
            raise ParameterError("%s: parameter 'sh_order' = %d is out of range; allowed: "
                                 "integer in [0, %d]" % (PLUGIN, self.sh_order, SH_ORDER_MAX))
        self.irradiance_res = get_int(PLUGIN, props, "irradiance_res", 32, 2)
        self.prefilter_res = get_int(PLUGIN, props, "prefilter_res", 128, PREFILTER_RES_MIN)
        self.prefilter_samples = get_int(PLUGIN, props, "prefilter_samples", 64, 1)
        self.hide = get_bool(PLUGIN, props, "hide_emitters", False)
        self.sss = get_choice(PLUGIN, props, "sss", "none", SSS)
        from shading import sss_screen as _sss_screen
        self.sss_taps = get_int(PLUGIN, props, "sss_taps", _sss_screen.N_TAPS_AUTO, 0)
        if self.sss_taps != _sss_screen.N_TAPS_AUTO and (
                self.sss_taps % 2 == 0 or self.sss_taps > _sss_screen.N_TAPS_MAX):
            raise ParameterError("%s: parameter 'sss_taps' = %d is out of range; allowed: odd "
                                 "integer in [1, %d], or 0 (auto: from the kernel's width in "
                                 "pixels)" % (PLUGIN, self.sss_taps, _sss_screen.N_TAPS_MAX))
        self.sss_lut_size = get_int(PLUGIN, props, "sss_lut_size", _sss_screen.LUT_SIZE_MAX,
                                    _sss_screen.LUT_SIZE_MIN)
        if self.sss_lut_size > _sss_screen.LUT_SIZE_MAX:
            raise ParameterError("%s: parameter 'sss_lut_size' = %d is out of range; allowed: "
                                 "integer in [%d, %d]" % (PLUGIN, self.sss_lut_size,
                                                          _sss_screen.LUT_SIZE_MIN,
                                                          _sss_screen.LUT_SIZE_MAX))
        # Skip ADIntegrator.__init__ (max_depth/rr_depth mean nothing here);
        # the C++ base reads 'hide_emitters'.
        mi.CppADIntegrator.__init__(self, props)
        self._cache_key = None
        self._cache = {}
        self.last_precompute_s = 0.0
        self.last_precompute_cached = False
        self.last_frame_s = 0.0

    def to_string(self):
        return ("DeferredIntegrator[shading=%s, shadows=%s, area=%s, ltc_size=%d, "
                "area_samples=%d, ibl_diffuse=%s, ibl_specular=%s, env_samples=%d, ambient=%s, "
                "sh_order=%d, irradiance_res=%d, prefilter_res=%d, prefilter_samples=%d, "
                "hide_emitters=%s, sss=%s, sss_taps=%d, sss_lut_size=%d]"
                % (self.shading, self.shadows, self.area, self.ltc_size, self.area_samples,
                   self.ibl_diffuse, self.ibl_specular, self.env_samples, list(self.ambient),
                   self.sh_order, self.irradiance_res, self.prefilter_res,
                   self.prefilter_samples, self.hide, self.sss, self.sss_taps,
                   self.sss_lut_size))

    def aov_names(self):
        return []

    def timings(self) -> dict:
        """Seconds of the last render: 'precompute' (0 when the cache
        served it; 'cached' says so) and 'frame' (the render without it)."""
        return {"precompute": self.last_precompute_s, "frame": self.last_frame_s,
                "cached": self.last_precompute_cached}

    # ------------------------------------------------------------ precompute
    def _settings(self):
        s = []
        if self.ibl_diffuse == "sh":
            s.append(("sh", self.sh_order))
        elif self.ibl_diffuse == "irradiance_map":
            s.append(("irradiance_map", self.irradiance_res))
        if self.ibl_specular == "split_sum":
            s.append(("split_sum", self.prefilter_res, self.prefilter_samples))
        return tuple(s)

    def precompute(self, scene) -> float:
        """Compute (or take from the cache) what depends only on the scene,
        not the camera: SH irradiance coefficients, irradiance map,
        prefiltered map of the environment, and the shadow maps / volumes
        of ``shadows``.  Returns the seconds spent (0 on cache hits)."""
        t_env = self._precompute_environment(scene)
        t_sh = sum(self._shadow(scene, e).precompute_s for e in scene.emitters()
                   if self._has_shadow_object(e))
        if self._contact is not None:
            t_sh += self._contact.precompute_s
            self._contact.precompute_s = 0.0
        self.last_precompute_s = t_env + t_sh
        self.last_precompute_cached = self.last_precompute_s == 0.0
        return self.last_precompute_s

    def _has_shadow_object(self, e):
        return self.shadows not in ("raytraced", "none") and not e.is_environment()

    def _shadow(self, scene, e):
        """The shadow technique of emitter ``e`` (plugins.integrators._shadows),
        built once per render: kept in self._shadow_cache, which _release
        empties when the render ends."""
        from plugins.integrators._shadows import build_shadow
        if self._shadow_cache is None:
            self._shadow_cache = {}
        return build_shadow(self.shadows, scene, describe_emitter(e), cache=self._shadow_cache,
                            **self.shadow_options)

    def _release(self):
        """Forget what holds the scene (shadow maps and volumes keep their
        scene; held by the integrator, which the scene holds, they would
        form a cycle through C++ that Python's collector cannot free, and
        the leaked scene's emitters stayed registered: Mitsuba's particle
        tracer on a later scene then dispatched to one of them).  Maps are
        therefore rebuilt at each render, as a real-time renderer re-renders
        its shadow maps every frame; the build is timed as precompute."""
        self._shadow_cache = None

    def _precompute_environment(self, scene) -> float:
        env = scene.environment()
        settings = self._settings()
        if env is None or not settings:
            self._cache, self._cache_key = {}, None
            return 0.0
        key = (_digest(env), settings)
        if key == self._cache_key:
            return 0.0
        t0 = time.perf_counter()
        radiance = environment_radiance(env)
        cache = {}
        with dr.suspend_grad():
            # like=mi.Float: the maps live on the variant's backend (the
            # math's default, drjit.auto, would pick CUDA on a GPU machine
            # even under llvm_ad_rgb)
            if self.ibl_diffuse == "sh":
                cache["sh"] = _sh.sh_irradiance_coeffs(
                    _sh.sh_project(radiance, self.sh_order, like=mi.Float))
            elif self.ibl_diffuse == "irradiance_map":
                cache["irradiance"] = _cubemap.irradiance_map(radiance, res=self.irradiance_res,
                                                              like=mi.Float)
            if self.ibl_specular == "split_sum":
                cache["prefiltered"] = _cubemap.prefilter_map(
                    radiance, res=self.prefilter_res, samples=self.prefilter_samples,
                    like=mi.Float)
            dr.eval()
            dr.sync_thread()
        self._cache, self._cache_key = cache, key
        return time.perf_counter() - t0

    # ------------------------------------------------------------ rendering
    def _use_sensor(self, scene, sensor):
        """Remember whether the camera is orthographic (the view direction
        of a vertex under flat / gouraud shading is then the ray's)."""
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        self._sensor = sensor
        self._orthographic = str(sensor).startswith("OrthographicCamera")
        if self.contact:
            from plugins.integrators._shadows import ContactShadows
            self._contact = ContactShadows(scene, sensor, self.contact_length,
                                           self.contact_steps, self.contact_thickness)

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        self._use_sensor(scene, sensor)
        self.precompute(scene)
        t0 = time.perf_counter()
        try:
            img = super().render(scene, sensor, seed, spp, develop, evaluate)
            dr.eval(img)
            dr.sync_thread()
        finally:
            self._release()
        self.last_frame_s = time.perf_counter() - t0
        return img

    def render_forward(self, scene, params, sensor=0, seed=0, spp=0):
        check_no_geometry_gradients(PLUGIN, params)
        self._use_sensor(scene, sensor)
        self.precompute(scene)
        try:
            return super().render_forward(scene, params, sensor, seed, spp)
        finally:
            self._release()

    def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
        check_no_geometry_gradients(PLUGIN, params)
        self._use_sensor(scene, sensor)
        self.precompute(scene)
        try:
            return super().render_backward(scene, params, grad_in, sensor, seed, spp)
        finally:
            self._release()

    def sample_rays(self, scene, sensor, sampler):
        """ADIntegrator.sample_rays with the pixel offsets stratified: the
        spp samples of a pixel fill an nx x ny grid of cells (nx ny = spp,
        ny the largest divisor <= sqrt(spp)), each jittered by the
        sampler's 2-D sample; at spp = 1 this is exactly the base class's
        ray (the same sampler draw)."""
        film = sensor.film()
        film_size = film.crop_size()
        rfilter = film.rfilter()
        border_size = rfilter.border_size()
        if film.sample_border():
            film_size += 2 * border_size
        spp = sampler.sample_count()
        ny = max(d for d in range(1, int(math.isqrt(spp)) + 1) if spp % d == 0)
        nx = spp // ny

        idx_sample = dr.arange(mi.UInt32, dr.prod(film_size) * spp)
        idx = idx_sample // dr.opaque(mi.UInt32, spp) if spp > 1 else idx_sample
        k = idx_sample - idx * spp                      # sample index within the pixel
        pos = mi.Vector2i()
        pos.y = idx // film_size[0]
        pos.x = dr.fma(mi.UInt32(mi.Int32(-film_size[0])), pos.y, idx)
        if film.sample_border():
            pos -= border_size
        pos += mi.Vector2i(film.crop_offset())

        jitter = sampler.next_2d()
        if spp > 1:
            cell = mi.Vector2f(mi.Float(k % nx), mi.Float(k // nx))
            jitter = (cell + jitter) * mi.ScalarVector2f(1.0 / nx, 1.0 / ny)
        pos_f = mi.Vector2f(pos) + jitter

        scale = dr.rcp(mi.ScalarVector2f(film.crop_size()))
        offset = -mi.ScalarVector2f(film.crop_offset()) * scale
        pos_adjusted = dr.fma(pos_f, scale, offset)

        aperture_sample = mi.Vector2f(0.0)
        if sensor.needs_aperture_sample():
            aperture_sample = sampler.next_2d()
        time_ = sensor.shutter_open()
        if sensor.shutter_open_time() > 0:
            time_ += sampler.next_1d() * sensor.shutter_open_time()
        wavelength_sample = 0
        if mi.is_spectral:
            wavelength_sample = sampler.next_1d()
        with dr.resume_grad():
            ray, weight = sensor.sample_ray_differential(
                time=time_, sample1=wavelength_sample, sample2=pos_adjusted,
                sample3=aperture_sample)
        splatting_pos = mi.Vector2f(pos) if rfilter.is_box_filter() else pos_f
        self._pixel = mi.Vector2f(pos)          # the lanes' pixels, for screen-space AO
        return ray, weight, splatting_pos

    # ------------------------------------------------------------ shading
    def _first_hit(self, scene, ray, active):
        """The surface the camera ray sees (behind area emitters when they
        are hidden), as path_ref finds it."""
        pi = scene.ray_intersect_preliminary(ray, coherent=True, active=active)
        if self.hide:
            skip = active & pi.is_valid() & (pi.shape.emitter() != None)  # noqa: E711
            si_skip = pi.compute_surface_interaction(ray, mi.RayFlags.Minimal, skip)
            pi_behind = self.skip_area_emitters(scene, si_skip.spawn_ray(ray.d), True, skip)
            pi[skip] = pi_behind
        flags = mi.RayFlags.All
        if self.sss == "preintegrated":
            flags = flags | mi.RayFlags.dNSdUV          # the curvature's dn/du, dn/dv
        return pi.compute_surface_interaction(ray, ray_flags=flags), pi

    @staticmethod
    def _replicated_hits(si, active, n):
        """n copies of every shading point, lane i n + j for point i, copy j
        (gathered: the copies are the same interactions, attached)."""
        w = max(dr.width(si.p), dr.width(active))
        idx = dr.arange(mi.UInt32, w * n)
        src = idx // n if n > 1 else idx
        j = idx - src * n
        # in bounds: src < w; a width-1 si or active broadcasts (Dr.Jit
        # gathers from a size-1 source return that value)
        si_r = dr.gather(mi.SurfaceInteraction3f, si, src)
        act = dr.gather(mi.Bool, active, src)                       # in bounds: as above
        return si_r, act & si_r.is_valid(), src, j

    def sample(self, mode, scene, sampler, ray, δL=None, state_in=None, active=True, **kwargs):
        """Shade one camera ray per lane; see ADIntegrator.sample.  Every
        mode computes the radiance; the differential modes compute it
        attached (the base class splats it and propagates the film's
        gradient), with detached sampling."""
        ad = mode != dr.ADMode.Primal
        if self._cache_key is None and self._settings() and scene.environment() is not None:
            self.precompute(scene)      # called through a wrapper (aov) without render()
        ray = mi.Ray3f(dr.detach(ray))
        active = mi.Bool(active)
        with dr.resume_grad(when=ad):
            L, valid = self._shade(scene, sampler, ray, active, ad)
        return L, valid, [], L

    def _shade(self, scene, sampler, ray, active, ad):
        si, pi = self._first_hit(scene, ray, active)
        valid = active & si.is_valid()
        bsdf = si.bsdf(ray)
        models = _scene_models(scene)
        ids = {key: i + 1 for i, key in enumerate(models)}
        # Per-lane model id (0 on a miss): the instance's structural options
        # are Python constants, so one dispatch maps each BSDF to its key.
        mid = dr.dispatch(bsdf, lambda inst: mi.UInt32(ids.get(material_model(inst), 0)))
        self._has_sub = MODEL_SUBSURFACE in ids         # Lambert stand-in in the MC paths

        # ---------------------- Emission toward the camera ----------------------
        show = mi.Bool(active)
        if self.hide:
            show &= si.is_valid()               # hidden environment (area: skipped)
        L = mi.Spectrum(finite(si.emitter(scene).eval(si, show)))
        if scene_has_emissive_bsdf(scene):
            front = valid & (mi.Frame3f.cos_theta(si.wi) > 0)
            Le_mat = mi.Spectrum(bsdf.eval_attribute_3("emissive", si, front))
            L += finite(dr.select(front, Le_mat, 0.0))

        # ------------------- Lighting, at the shading frequency -----------------
        occ = self._occlusion(scene, sampler, si, bsdf, valid, mid, ids)
        curv = None
        if self.sss == "preintegrated" and MODEL_SUBSURFACE in ids:
            curv = dr.detach(curvature_gbuffer(si))     # per pixel, at the pixel's hit
        sub = None
        if self.sss == "screen_space" and MODEL_SUBSURFACE in ids:
            sub = valid & (mid == ids[MODEL_SUBSURFACE])
        if self.shading == "phong":
            lit = self._lighting(scene, sampler, si, bsdf, valid, mid, ids, models, ad, occ,
                                 curv)
            if sub is not None:
                lit = self._sss_screen_space(scene, si, bsdf, sub, lit)
            return L + lit, valid
        lit = dr.zeros(mi.Spectrum, dr.width(valid))
        for si_k, weight in self._frequency_points(scene, ray, pi, si, valid):
            c = weight * self._lighting(scene, sampler, si_k, bsdf, valid, mid, ids, models,
                                        ad, occ, curv)
            if sub is None:
                L += c
            else:
                lit += c
        if sub is not None:
            L += self._sss_screen_space(scene, si, bsdf, sub, lit)
        return L, valid

    def _sss_screen_space(self, scene, si, bsdf, sub, lit):
        """``sss`` = screen_space (Jimenez et al. 2015): the subsurface
        lanes' ``lit`` (their diffuse radiance at albedo 1, every light
        type) averaged per pixel (scatter_add by the lanes' pixels, the AO
        lookup in reverse), blurred by shading.sss_screen.blur_diffuse
        (depth from a pixel-centre G-buffer, the kernel scaled by the
        sensor's projection, following the surface), gathered back per lane
        and multiplied by the lane's albedo.  Other lanes keep ``lit``."""
        from plugins.integrators import _screen_space as _ss
        from shading.sss_screen import blur_diffuse
        sensor = self._sensor if self._sensor is not None else scene.sensors()[0]
        if self._pixel is None or dr.width(self._pixel) != dr.width(sub):
            raise RuntimeError("%s: sss = 'screen_space' needs the camera samples' pixels; "
                               "render through mi.render" % PLUGIN)
        film = sensor.film()
        cam = _ss.camera_from_sensor(sensor, PLUGIN)
        w, h = (int(v) for v in film.crop_size())
        idx, inside = _ss.pixel_index(self._pixel, film)
        inside &= sub

        # ------------- Per-pixel diffuse radiance of the subsurface lanes -------
        acc = dr.zeros(mi.Color3f, w * h)
        dr.scatter_add(acc, mi.Color3f(lit), idx, inside)
        cnt = dr.zeros(mi.Float, w * h)
        dr.scatter_add(cnt, mi.Float(1.0), idx, inside)
        img = acc / dr.maximum(cnt, 1.0)

        # ---------------- Pixel-centre G-buffer: depth, mfp, albedo -------------
        with dr.suspend_grad():
            ray, _, _ = _ss.pixel_centre_rays(sensor)
            si_c = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True)
            bsdf_c = si_c.bsdf()
            sub_c = si_c.is_valid() & _is_subsurface(bsdf_c) & (cnt > 0)
            mfp_c = mi.Color3f(bsdf_c.eval_attribute_3("mfp", si_c, sub_c))
            alb_c = mi.Color3f(bsdf_c.eval_attribute_3("albedo", si_c, sub_c))
            mfp_c = dr.select(sub_c, mfp_c, 1.0)         # off the material: unused, finite
            depth = cam.to_view(si_c.p)[2]
        ppu = cam.pixels_per_unit(1.0)      # at view depth 1 (blur_diffuse divides by depth)
        blurred = blur_diffuse(img, depth, sub_c, mfp_c, ppu, width=w, height=h,
                               albedo_rgb=alb_c, perspective=not cam.orthographic,
                               n_taps=self.sss_taps)

        # -------------------- Back to the lanes, times the albedo ---------------
        val = dr.gather(mi.Color3f, blurred, idx, inside)
        albedo = mi.Spectrum(bsdf.eval_attribute_3("albedo", si, sub))
        return dr.select(inside, mi.Spectrum(val), lit) * dr.select(sub, albedo, 1.0)

    def _occlusion(self, scene, sampler, si, bsdf, valid, mid, ids):
        """The ambient occlusion A in [0, 1] of each pixel's shading point by
        the ``ao`` method (1 for none): pbr's ``ao`` texture (material; 1 on
        other materials), the cosine-weighted unoccluded fraction within
        ao_radius by ao_samples rays (raytraced: shifted-lattice directions,
        ambient_occlusion.visibility_raytraced), or the screen-space image
        of the camera view (ssao, gtao: plugins.integrators._screen_space,
        from one G-buffer per render)."""
        if self.ao == "none":
            return mi.Float(1.0)
        if self.ao == "material":
            occ = mi.Float(1.0)
            for key, i in ids.items():
                if key[0] == "pbr":
                    m = valid & (mid == i)
                    occ = dr.select(m, bsdf.eval_attribute_1("ao", si, m), occ)
            return occ
        from plugins.integrators import _screen_space as _ss
        from plugins.integrators.ambient_occlusion import visibility_raytraced
        with dr.suspend_grad():
            if self.ao == "raytraced":
                n = self.ao_samples
                si_r, act, src, j = self._replicated_hits(si, valid, n)
                # in bounds: src < w, the sampler's wavefront width
                shift = dr.gather(mi.Point2f, sampler.next_2d(), src)
                u = _lattice_2d(shift, j, n, LATTICE_G2)
                nrm = si_r.sh_frame.n
                nrm = dr.select(mi.Frame3f.cos_theta(si_r.wi) < 0, -nrm, nrm)
                vis = visibility_raytraced(scene, si_r, nrm, u,
                                           None if self.ao_radius < 0 else self.ao_radius, act)
                return _block_mean(mi.Float, vis, n)
            sensor = self._sensor if self._sensor is not None else scene.sensors()[0]
            img, _ = _ss.ao_image(scene, sensor, self.ao, self.ao_radius,
                                  samples=self.ao_samples, slices=self.ao_slices,
                                  steps=self.ao_steps,
                                  thickness=None if self.ao_thickness < 0 else self.ao_thickness,
                                  plugin=PLUGIN)
            if self._pixel is None or dr.width(self._pixel) != dr.width(valid):
                raise RuntimeError("%s: ao = '%s' needs the camera samples' pixels; render "
                                   "through mi.render" % (PLUGIN, self.ao))
            return _ss.ao_at(img, self._pixel, sensor.film())

    def _frequency_points(self, scene, ray, pi, si, valid):
        """(interaction, weight) pairs whose weighted lighting is a pixel's
        under ``shading`` = flat (the triangle's centroid, the face normal as
        the shading normal: one colour per face) or gouraud (its three
        vertices, vertex normals, weighted by the hit's barycentric
        coordinates: the vertex colours interpolated).  Each point is seen
        from the camera along its own view direction.  Lanes on shapes
        without vertices (sphere, disk, ...) keep the pixel's own
        interaction (shaded per pixel, warned once per shape)."""
        self._warn_no_vertices(scene)
        mesh = valid & si.shape.is_mesh()
        if self.shading == "flat":
            corners = [(1.0 / 3.0, 1.0 / 3.0)]
        else:
            corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]
        b1, b2 = pi.prim_uv.x, pi.prim_uv.y
        bary = [1.0 - b1 - b2, b1, b2]
        out = []
        for k, (u, v) in enumerate(corners):
            pi_k = type(pi)(pi)
            pi_k.prim_uv = mi.Point2f(u, v)
            si_k = pi_k.compute_surface_interaction(ray, mi.RayFlags.All, mesh)
            if self.shading == "flat":
                si_k.sh_frame = mi.Frame3f(si_k.n)
            view = -ray.d if self._orthographic else dr.normalize(ray.o - si_k.p)
            si_k.wi = si_k.to_local(view)
            si_k = dr.select(mesh, si_k, si)
            w = mi.Float(1.0) if len(corners) == 1 else dr.select(mesh, bary[k], 1.0 / 3.0)
            out.append((si_k, w))
        return out

    def _warn_no_vertices(self, scene):
        for shape in scene.shapes():
            if shape.is_mesh() or shape.id() in self._warned_shapes:
                continue
            self._warned_shapes.add(shape.id())
            warnings.warn("%s: shading = '%s': shape %r (%s) has no vertices; it is shaded "
                          "per pixel (tessellate it, e.g. scenes.icosphere, to compare "
                          "shading frequencies on it)"
                          % (PLUGIN, self.shading, shape.id(), type(shape).__name__),
                          ShadingFrequencyWarning, stacklevel=3)

    def _lighting(self, scene, sampler, si, bsdf, valid, mid, ids, models, ad, occ, curv=None):
        """The light a shading point reflects toward si.wi: punctual lights,
        area lights, the environment, ambient (no emission); ``occ`` (the
        ambient occlusion) multiplies the approximated environment and the
        ambient term; ``curv`` (sss = preintegrated) the G-buffer curvature
        of the subsurface lanes."""
        ctx = mi.BSDFContext()
        emitters = list(scene.emitters())
        env = scene.environment()
        punctual = [e for e in emitters if int(e.flags()) & _FLAG_DELTA]
        area = [e for e in emitters if not (int(e.flags()) & _FLAG_DELTA)
                and not e.is_environment()]
        other = [ids[k] for k in models if k == MODEL_OTHER]
        L = dr.zeros(mi.Spectrum, dr.width(valid))
        sub = mi.Bool(False)
        if MODEL_SUBSURFACE in ids:
            sub = valid & (mid == ids[MODEL_SUBSURFACE])
            rho_sub = self._lambert_rho(MODEL_SUBSURFACE, si, bsdf, sub)
        pre = curv is not None and MODEL_SUBSURFACE in ids
        if pre:
            from shading.sss_screen import preintegrated_diffuse
            mfp_sub = mi.Color3f(bsdf.eval_attribute_3("mfp", si, sub))
            mfp_sub = dr.select(sub, mfp_sub, 1.0)      # off the material: unused, finite
            alb_sub = mi.Color3f(bsdf.eval_attribute_3("albedo", si, sub))

        # ---------------------------- Punctual lights ---------------------------
        for e in punctual:
            ds, w = e.sample_direction(si, mi.Point2f(0.5), valid)   # delta: the light itself
            act = valid & (ds.pdf != 0)
            wo = si.to_local(ds.d)
            f = bsdf.eval(ctx, si, wo, act)
            wrap = mi.Bool(False)       # lit past the terminator (pre-integrated): no shadow test
            if MODEL_SUBSURFACE in ids:
                # the subsurface BSDF's eval is its dielectric boundary: Lambert of its albedo
                if pre:
                    D = mi.Spectrum(preintegrated_diffuse(wo.z, curv, mfp_sub, alb_sub,
                                                          lut_size=self.sss_lut_size))
                    f_sub = dr.select(si.wi.z > 0, rho_sub * dr.inv_pi * D, 0.0)
                    wrap = sub & (wo.z <= 0)
                else:
                    f_sub = mi.Spectrum(eval_lambert(rho_sub, si.wi, wo))
                f = dr.select(sub, f_sub, f)
            c = finite(f * w)
            if self.shadows == "raytraced":
                test = act & (dr.max(dr.detach(c)) > 0) & ~wrap
                occluded = scene.ray_test(si.spawn_ray_to(ds.p), test)
                act &= ~occluded
            vis = self._technique_visibility(scene, si, e, act)
            if vis is not None:
                c *= dr.select(wrap, 1.0, vis)
            L += dr.select(act, c, 0.0)

        # ------------------------------ Area lights -----------------------------
        if area:
            L += self._area_lights(scene, sampler, si, bsdf, valid, mid, ids, models, area, ad)

        # ------------------------------ Environment -----------------------------
        if env is not None and not (self.ibl_diffuse == "none" and self.ibl_specular == "none"):
            L += self._environment(scene, sampler, si, bsdf, valid, mid, ids, models,
                                   other, env, ad, occ)

        # -------------------------------- Ambient -------------------------------
        if any(float(a) > 0 for a in self.ambient):
            kd = self._diffuse_albedo(si, bsdf, valid, mid, ids)
            L += kd * mi.Spectrum(self.ambient) * occ
        return L

    # ------------------------------------------------------------ area lights
    def _analytic_lights(self, area):
        """The area lights the analytic methods handle (descriptions of
        constant-radiance rectangles, disks and spheres) and the rest, left
        to Monte Carlo with a warning once per emitter: textured radiance
        and shapes without a polygon (meshes, cylinders, ...)."""
        analytic, rest = [], []
        for e in area:
            try:
                d = describe_emitter(e)
            except TypeError:
                d = {"type": "other"}
            reason = None
            if d.get("type") != "area":
                reason = "is not an area_light"
            elif not d["constant"]:
                reason = "has a textured radiance (out of scope for %s)" % self.area
            elif d["shape"] == "disk" and self.area == "representative_point" and abs(
                    np.linalg.norm(d["axes"][0]) - np.linalg.norm(d["axes"][1])) > 1e-4 * d["radius"]:
                reason = "is an elliptical disk (representative_point takes circular ones)"
            elif d["shape"] == "mesh" and self.area == "representative_point":
                reason = "is a mesh (representative_point takes rectangles, disks, spheres)"
            elif d["shape"] == "mesh" and self._mesh_triangles(d) is None:
                reason = "is a mesh of more than %d triangles" % MESH_TRIANGLES_MAX
            elif d["shape"] not in ANALYTIC_SHAPES + ("mesh",):
                reason = "is a %s, not a rectangle, disk, sphere or mesh" % d["shape"]
            if reason is None:
                analytic.append(d)
                continue
            rest.append(e)
            shape = e.get_shape()
            name = (shape.id() if shape is not None and shape.id() else e.id()) \
                or str(e).split("\n")[0]
            if (name, reason) not in self._warned:
                self._warned.add((name, reason))
                warnings.warn("%s: area = '%s': emitter %r %s; it is lit by Monte Carlo "
                              "(area_samples = %d) instead" % (PLUGIN, self.area, name, reason,
                                                               self.area_samples),
                              AreaFallbackWarning, stacklevel=2)
        return analytic, rest

    @staticmethod
    def _mesh_triangles(d):
        """The world-space triangles of a mesh light (``d['triangles']``,
        set on first use), or None beyond MESH_TRIANGLES_MAX of them."""
        if "triangles" not in d:
            mesh = d["shape_object"]
            if mesh.face_count() > MESH_TRIANGLES_MAX:
                return None
            params = mi.traverse(mesh)
            pos = np.asarray(params["vertex_positions"], dtype=np.float64).reshape(-1, 3)
            faces = np.asarray(params["faces"], dtype=np.int64).reshape(-1, 3)
            d["triangles"] = [pos[f] for f in faces]
        return d["triangles"]

    def _area_lights(self, scene, sampler, si, bsdf, valid, mid, ids, models, area, ad):
        """Direct light of the area emitters by the ``area`` method: Monte
        Carlo (exact BSDF, the light's own sampling) or, for constant
        rectangles, disks and spheres, LTC / representative point on the
        materials that have them (pbr: diffuse and specular; lambert;
        the Phong family's diffuse, its specular by Monte Carlo); other
        BSDFs by Monte Carlo of the whole BSDF."""
        out = dr.zeros(mi.Spectrum, dr.width(valid))
        if self.area == "mc":
            analytic, rest = [], list(area)
        else:
            analytic, rest = self._analytic_lights(area)
        if rest:
            out += self._area_mc(scene, sampler, si, valid, rest, None, ad)
        if not analytic:
            return out
        lights = [d["emitter"] for d in analytic]
        is_other = mi.Bool(False)
        is_phong = mi.Bool(False)
        for key, i in ids.items():
            if key == MODEL_OTHER:
                is_other |= mid == i
            elif key[0] in ("phong", "blinn_phong"):
                is_phong |= mid == i
        if any(k == MODEL_OTHER for k in models):
            out += self._area_mc(scene, sampler, si, valid & is_other, lights, None, ad)
        if any(k[0] in ("phong", "blinn_phong") for k in models):
            out += self._area_mc(scene, sampler, si, valid & is_phong, lights,
                                 mi.BSDFFlags.GlossyReflection, ad)
        for d in analytic:
            c = self._area_analytic(si, bsdf, valid, mid, ids, d)
            if self.shadows == "raytraced":
                c *= self._area_visibility(scene, sampler, si, valid & ~is_other,
                                           d["emitter"])
            vis = self._technique_visibility(scene, si, d["emitter"], valid, d)
            if vis is not None:
                c *= vis
            out += c
        return out

    def _technique_visibility(self, scene, si, e, active, desc=None):
        """The product of the light's shadow technique (a map or a volume:
        ``shadows`` other than raytraced / none) and contact shadows, or
        None when neither applies (ray-traced shadows are cast where the
        light is sampled)."""
        vis = None
        if self.shadows not in ("raytraced", "none"):
            vis = self._shadow(scene, e).visibility(si, active)
        if self._contact is not None:
            c = self._contact.visibility(si, desc or describe_emitter(e), active)
            vis = c if vis is None else vis * c
        return vis

    def _area_mc(self, scene, sampler, si, mask, lights, lobes, ad):
        """Monte Carlo direct light of ``lights``: area_samples emitter
        samples per hit (a shifted rank-1 lattice), the BSDF restricted to
        ``lobes`` (None: all), shadow rays with shadows = raytraced; a
        shadow map / volume and contact shadows multiply each light's
        estimate per hit."""
        n = self.area_samples
        ctx = mi.BSDFContext()
        if lobes is not None:
            ctx.type_mask = int(lobes)
        si_r, act_r, src, j = self._replicated_hits(si, mask, n)
        bsdf_r = si_r.bsdf()
        out = dr.zeros(mi.Spectrum, dr.width(mask))
        for e in lights:
            # in bounds: src < w, the sampler's wavefront width
            shift = dr.gather(mi.Point2f, sampler.next_2d(), src)
            u = _lattice_2d(shift, j, n, LATTICE_G2)
            ds, w = e.sample_direction(si_r, u, act_r)
            act = act_r & (ds.pdf != 0)
            if ad:                  # detached sample, radiance re-evaluated attached
                val = e.eval_direction(si_r, ds, act)
                inv_pdf = dr.select(ds.pdf != 0, dr.rcp(dr.select(ds.pdf != 0,
                                                                   dr.detach(ds.pdf), 1.0)), 0)
                w = dr.replace_grad(w, val * inv_pdf)
            if self._has_sub:
                f, _ = self._standin_eval_pdf(ctx, si_r, bsdf_r, si_r.to_local(ds.d), act)
            else:
                f = bsdf_r.eval(ctx, si_r, si_r.to_local(ds.d), act)
            c = finite(f * w)
            if self.shadows == "raytraced":
                test = act & (dr.max(dr.detach(c)) > 0)
                act &= ~scene.ray_test(si_r.spawn_ray_to(ds.p), test)
            c = dr.select(act, c, 0.0)
            c = _block_mean(mi.Spectrum, c, n)
            vis = self._technique_visibility(scene, si, e, mask)
            out += c if vis is None else c * vis
        return out

    def _area_visibility(self, scene, sampler, si, mask, e):
        """Fraction of area_samples shadow rays toward points the light
        samples (its own sample_direction, a shifted lattice) that reach
        it: the analytic methods' shadows (the unweighted form of the
        ratio estimator of Heitz, Hill & McGuire 2018, "Combining Analytic
        Direct Illumination and Stochastic Shadows"); 1 where no sample
        sees the light's emitting side."""
        n = self.area_samples
        si_r, act_r, src, j = self._replicated_hits(si, mask, n)
        # in bounds: src < w, the sampler's wavefront width
        shift = dr.gather(mi.Point2f, sampler.next_2d(), src)
        u = _lattice_2d(shift, j, n, LATTICE_G2)
        with dr.suspend_grad():
            ds, _ = e.sample_direction(si_r, u, act_r)
            act = act_r & (ds.pdf != 0)
            seen = act & ~scene.ray_test(si_r.spawn_ray_to(ds.p), act)
            hits = dr.block_sum(dr.select(seen, 1.0, 0.0), n) if n > 1 else dr.select(seen, 1.0, 0.0)
            tries = dr.block_sum(dr.select(act, 1.0, 0.0), n) if n > 1 else dr.select(act, 1.0, 0.0)
        return dr.select(tries > 0, hits / dr.maximum(tries, 1.0), 1.0)

    def _light_polygons(self, si, d):
        """The light as world-space polygons, each with the mask of shading
        points on its emitting side and, for a sphere, the mask of points
        inside it (which a two-sided sphere surrounds: its integral is 1)."""
        if d["shape"] == "sphere":
            c, u, v, outside = _polygon.sphere_silhouette(
                si.p, _const(mi.Point3f, d["center"]), mi.Float(float(d["radius"])))
            side = mi.Bool(True) if d["two_sided"] else outside
            return [(_polygon.disk_vertices(c, u, v), side, ~outside)]
        if d["shape"] == "mesh":
            out = []
            for tri in d["triangles"]:
                p = [_const(mi.Point3f, q) for q in tri]
                n = dr.cross(p[1] - p[0], p[2] - p[0])
                side = mi.Bool(True) if d["two_sided"] else dr.dot(si.p - p[0], n) > 0
                out.append((p, side, mi.Bool(False)))
            return out
        c = _const(mi.Point3f, d["center"])
        ax, ay = (_const(mi.Vector3f, a) for a in d["axes"])
        poly = (_polygon.rectangle_vertices if d["shape"] == "rectangle"
                else _polygon.disk_vertices)(c, ax, ay)
        side = mi.Bool(True) if d["two_sided"] else \
            dr.dot(si.p - c, _const(mi.Vector3f, d["normal"])) > 0
        return [(poly, side, mi.Bool(False))]

    def _light_integrals(self, si, d, frame, ltc=None):
        """Sum over the light's polygons of the clamped-cosine integral
        (``ltc`` None) or of the LTC integral of inverse matrix ``ltc``, on
        their emitting side; 1 inside a two-sided sphere."""
        total = mi.Float(0.0)
        for poly_w, side, inside in self._light_polygons(si, d):
            poly = _polygon.to_frame(poly_w, si.p, *frame)
            val = _polygon.clamped_cosine_integral(poly) if ltc is None \
                else _polygon.ltc_integral(poly, *ltc)
            val = dr.select(inside & d["two_sided"], 1.0, val)
            total += dr.select(side, val, 0.0)
        return total

    def _area_analytic(self, si, bsdf, valid, mid, ids, d):
        """One constant area light on the approximated materials by the
        ``area`` method (LTC or representative point); zero on other
        BSDFs' lanes (they are lit by Monte Carlo) and on the Phong
        family's specular (idem)."""
        out = dr.zeros(mi.Spectrum, dr.width(valid))
        n_w = si.sh_frame.n
        mu = mi.Frame3f.cos_theta(si.wi)
        v_w = si.to_world(si.wi)
        front = valid & (mu > 0)
        # LTC frame: z = n, x toward the view's projection on the tangent plane
        t_raw = v_w - n_w * mu
        t_len = dr.norm(t_raw)
        t1 = dr.select(t_len > 1e-6, t_raw / dr.maximum(t_len, 1e-6), si.sh_frame.s)
        t2 = dr.cross(n_w, t1)
        frame = (t1, t2, n_w)
        if self.area == "ltc":
            e_diff = dr.pi * self._light_integrals(si, d, frame)
        else:
            e_diff = self._rp_terms(si, d, mi.Float(1.0)).e_diffuse
        L_e = mi.Spectrum(d["radiance"])
        for key, i in ids.items():
            if key == MODEL_OTHER:
                continue
            m = front & (mid == i)
            if key[0] == "pbr":
                config = PbrConfig(geometry=key[1], multiscatter=key[2],
                                   multiscatter_fresnel=key[3])
                p = self._pbr_params(si, bsdf, m)
                diff_w, spec_w, r_eq = split_sum_weights_pbr(mu, p, config)
                if self.area == "ltc":
                    from shading import ltc as _ltc      # noqa: the table's consumer
                    size = None if self.ltc_size == LTC_SIZE_DEFAULT else self.ltc_size
                    a, b, c, dd = _ltc.ltc_inverse(r_eq, mu, geometry=key[1], size=size)
                    i_spec = self._light_integrals(si, d, frame, (a, b, c, dd))
                    total = diff_w * e_diff + spec_w * i_spec
                else:
                    total = self._representative_point_pbr(si, bsdf, d, r_eq, e_diff, spec_w, m)
            elif key in LAMBERT_ATTR:                   # lambert, subsurface
                rho = self._lambert_rho(key, si, bsdf, m)
                total = rho * dr.inv_pi * e_diff
            else:                                        # phong, blinn_phong: diffuse
                lobe, normalized = key
                k_d = mi.Spectrum(bsdf.eval_attribute_3("diffuse_reflectance", si, m))
                total = k_d * (dr.inv_pi * e_diff if normalized else e_diff)
            out += dr.select(m, finite(total * L_e), 0.0)
        return out

    def _rp_terms(self, si, d, alpha):
        """shading.representative_point's terms of light ``d`` at the hit:
        exact e_diffuse, the representative direction and its weight for a
        lobe of GGX ``alpha``."""
        n_w = si.sh_frame.n
        v_w = si.to_world(si.wi)
        if d["shape"] == "sphere":
            return _rp.sphere_light(si.p, n_w, v_w, alpha, _const(mi.Point3f, d["center"]),
                                    mi.Float(float(d["radius"])))
        c = _const(mi.Point3f, d["center"])
        normal = _const(mi.Vector3f, d["normal"])
        if d["shape"] == "rectangle":
            ax, ay = (_const(mi.Vector3f, a) for a in d["axes"])
            return _rp.rectangle_light(si.p, n_w, v_w, alpha, c, ax, ay, normal,
                                       two_sided=bool(d["two_sided"]))
        return _rp.disc_light(si.p, n_w, v_w, alpha, c, normal, mi.Float(float(d["radius"])),
                              two_sided=bool(d["two_sided"]))

    def _representative_point_pbr(self, si, bsdf, d, r_eq, e_diff, spec_w, m):
        """pbr under one light by representative points (Karis 2013;
        Lagarde & de Rousiers 2014, Sec. 4.7): the BSDF's diffuse part
        f_d(v, l_d) (its own Fresnel weighting toward the light) times the
        exact e_diffuse, plus its specular part toward the representative
        point times the normalised solid angle w_specular, capped at the
        lobe's directional albedo ``spec_w`` (what a light filling the whole
        hemisphere would reflect: the widened-lobe normalisation overshoots
        it several times for glossy lobes seen near grazing)."""
        rp = self._rp_terms(si, d, alpha_from_roughness(r_eq))
        ctx_s, ctx_d = mi.BSDFContext(), mi.BSDFContext()
        ctx_s.type_mask = int(mi.BSDFFlags.GlossyReflection)
        ctx_d.type_mask = int(mi.BSDFFlags.DiffuseReflection)
        wo_s = si.to_local(rp.l_specular)
        wo_d = si.to_local(rp.l_diffuse)
        f_s = mi.Spectrum(bsdf.eval(ctx_s, si, wo_s, m))
        f_d = mi.Spectrum(bsdf.eval(ctx_d, si, wo_d, m)) \
            / dr.maximum(mi.Frame3f.cos_theta(wo_d), _rp.COS_DIFFUSE_MIN)
        return f_d * e_diff + dr.minimum(f_s * rp.w_specular, spec_w)

    # ------------------------------------------------------------ materials
    def _pbr_params(self, si, bsdf, m):
        p = physical_params_pbr(mi.Color3f(bsdf.eval_attribute_3("base_color", si, m)),
                                bsdf.eval_attribute_1("metallic", si, m),
                                bsdf.eval_attribute_1("roughness", si, m),
                                bsdf.eval_attribute_1("anisotropic", si, m),
                                bsdf.eval_attribute_1("specular", si, m))
        return p

    def _lambert_rho(self, key, si, bsdf, m):
        """rho of a Lambert-shaded model (LAMBERT_ATTR): lambert's
        reflectance, subsurface's albedo; 1 for subsurface under sss =
        screen_space (the blur takes the diffuse radiance at albedo 1 and
        applies the albedo after it)."""
        if key == MODEL_SUBSURFACE and self.sss == "screen_space":
            return mi.Spectrum(1.0)
        return mi.Spectrum(bsdf.eval_attribute_3(LAMBERT_ATTR[key], si, m))

    def _standin_eval_pdf(self, ctx, si, bsdf, wo, act):
        """bsdf.eval_pdf, except on subsurface lanes (whose eval is their
        dielectric boundary): Lambert of their albedo (shading.diffuse),
        the cosine pdf, honouring the context's diffuse flag."""
        f, pdf = bsdf.eval_pdf(ctx, si, wo, act)
        if not self._has_sub:
            return f, pdf
        sub = act & _is_subsurface(bsdf)
        if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0):
            return dr.select(sub, 0.0, f), dr.select(sub, 0.0, pdf)
        rho = self._lambert_rho(MODEL_SUBSURFACE, si, bsdf, sub)
        f_l = mi.Spectrum(eval_lambert(rho, si.wi, wo))
        pdf_l = dr.select(si.wi.z > 0, pdf_cosine_hemisphere(wo), 0.0)
        return dr.select(sub, f_l, f), dr.select(sub, pdf_l, pdf)

    def _standin_sample(self, ctx, si, bsdf, u1, u2, act):
        """bsdf.sample with the Lambert stand-in of :meth:`_standin_eval_pdf`
        on subsurface lanes (cosine sampling, weight = albedo)."""
        bs, w = bsdf.sample(ctx, si, u1, u2, act)
        if not self._has_sub:
            return bs, w
        sub = act & _is_subsurface(bsdf)
        if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0):
            bs.pdf = dr.select(sub, 0.0, bs.pdf)
            return bs, dr.select(sub, 0.0, w)
        wo = sample_cosine_hemisphere(u2)
        pdf = pdf_cosine_hemisphere(wo)
        ok = sub & (si.wi.z > 0) & (wo.z > 0) & (pdf > 0)
        bs.wo = dr.select(sub, wo, bs.wo)
        bs.pdf = dr.select(sub, dr.select(ok, pdf, 0.0), bs.pdf)
        bs.eta = dr.select(sub, 1.0, bs.eta)
        bs.sampled_type = dr.select(sub, mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
                                    bs.sampled_type)
        bs.sampled_component = dr.select(sub, mi.UInt32(0), bs.sampled_component)
        rho = self._lambert_rho(MODEL_SUBSURFACE, si, bsdf, ok)
        return bs, dr.select(sub, dr.select(ok, rho, 0.0), w)

    def _diffuse_albedo(self, si, bsdf, valid, mid, ids):
        """The diffuse albedo the ambient term multiplies: pbr
        (1 - metallic) base_color, lambert rho, subsurface albedo, Phong
        family k_d, any other BSDF its eval_diffuse_reflectance."""
        kd = dr.zeros(mi.Spectrum, dr.width(valid))
        for key, i in ids.items():
            m = valid & (mid == i)
            if key[0] == "pbr":
                p = self._pbr_params(si, bsdf, m)
                v = p.diffuse_albedo
            elif key in LAMBERT_ATTR:                   # lambert, subsurface
                v = self._lambert_rho(key, si, bsdf, m)
            elif key[0] in ("phong", "blinn_phong"):
                v = bsdf.eval_attribute_3("diffuse_reflectance", si, m)
            else:
                v = bsdf.eval_diffuse_reflectance(si, m)
            kd = dr.select(m, mi.Spectrum(v), kd)
        return kd

    def _environment(self, scene, sampler, si, bsdf, valid, mid, ids, models, other, env, ad,
                     occ=1.0):
        diffuse_m, specular_m = self.ibl_diffuse, self.ibl_specular
        out = dr.zeros(mi.Spectrum, dr.width(valid))
        approx_kinds = [ids[k] for k in models if k != MODEL_OTHER]
        is_other = mi.Bool(False)
        for i in other:
            is_other |= mid == i

        # -------- Monte Carlo parts: one pass for the approximated materials
        # with their mc lobes, one for other BSDFs (whole BSDF).
        passes = []
        mc_diff, mc_spec = diffuse_m == "mc", specular_m == "mc"
        if mc_diff or mc_spec:
            if mc_diff and mc_spec:
                passes.append((None, valid))                   # whole BSDF, every lane
            else:
                lobes = mi.BSDFFlags.DiffuseReflection if mc_diff else (
                    mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.DeltaReflection)
                passes.append((lobes, valid & ~is_other))
                if other:
                    passes.append((None, valid & is_other))
        elif other:
            passes.append((None, valid & is_other))
        for lobes, mask in passes:
            out += self._env_mc(scene, sampler, si, mask, lobes, env, ad)

        if not approx_kinds or (diffuse_m in ("mc", "none") and specular_m in ("mc", "none")):
            return out

        # ---------------- Deterministic approximations (per material model)
        n_w = si.sh_frame.n
        mu = mi.Frame3f.cos_theta(si.wi)
        v_w = si.to_world(si.wi)
        r_w = dr.normalize(2.0 * mu * n_w - v_w)           # mirror direction of v about n
        front = valid & (mu > 0)
        E = None
        if diffuse_m == "sh":
            E = mi.Spectrum(_sh.sh_eval(self._cache["sh"], mi.Array3f(n_w), clamp=True))
        elif diffuse_m == "irradiance_map":
            E = mi.Spectrum(self._cache["irradiance"].lookup(mi.Array3f(n_w)))
        pref = self._cache.get("prefiltered") if specular_m == "split_sum" else None

        for key, i in ids.items():
            if key == MODEL_OTHER:
                continue
            m = front & (mid == i)
            diff = spec = None
            if key[0] == "pbr":
                config = PbrConfig(geometry=key[1], multiscatter=key[2],
                                   multiscatter_fresnel=key[3])
                p = self._pbr_params(si, bsdf, m)
                diff_w, spec_w, r_eq = split_sum_weights_pbr(mu, p, config)
                if E is not None:
                    diff = diff_w * E
                if pref is not None:
                    spec = mi.Spectrum(pref.lookup(mi.Array3f(r_w), r_eq)) * spec_w
            elif key in LAMBERT_ATTR:                   # lambert, subsurface
                if E is not None:
                    diff = self._lambert_rho(key, si, bsdf, m) * dr.inv_pi * E
            else:                                        # phong, blinn_phong
                lobe, normalized = key
                k_d = mi.Spectrum(bsdf.eval_attribute_3("diffuse_reflectance", si, m))
                k_s = mi.Spectrum(bsdf.eval_attribute_3("specular_reflectance", si, m))
                n_exp = phong_model.clamp_exponent(bsdf.eval_attribute_1("exponent", si, m))
                if E is not None:
                    diff = k_d * (dr.inv_pi if normalized else 1.0) * E
                if pref is not None:
                    albedo = albedo_lobe(lobe, normalized, mu, n_exp)
                    rough = phong_equivalent_roughness(n_exp, lobe)
                    spec = mi.Spectrum(pref.lookup(mi.Array3f(r_w), rough)) * k_s * albedo
            total = dr.zeros(mi.Spectrum, dr.width(valid))
            if diff is not None:
                total += diff
            if spec is not None:
                total += spec
            out += dr.select(m, finite(total * occ), 0.0)
        return out

    def _env_mc(self, scene, sampler, si, mask, lobes, env, ad):
        """Direct lighting by the environment, env_samples per hit: emitter
        sampling and BSDF sampling with the power heuristic, shadow rays
        (path_ref's estimator at max_depth 2, for the environment alone),
        the BSDF restricted to ``lobes`` (None: all)."""
        n = self.env_samples
        ctx = mi.BSDFContext()
        if lobes is not None:
            ctx.type_mask = int(lobes)
        si, act, src, j = self._replicated_hits(si, mask, n)
        bsdf = si.bsdf()
        # in bounds: src < w, the sampler's wavefront width
        shift_em = dr.gather(mi.Point2f, sampler.next_2d(), src)
        shift_b2 = dr.gather(mi.Point2f, sampler.next_2d(), src)    # in bounds: as above
        shift_b1 = dr.gather(mi.Float, sampler.next_1d(), src)      # in bounds: as above
        u_em = _lattice_2d(shift_em, j, n, LATTICE_G2)
        u_b2 = _lattice_2d(shift_b2, j, n, LATTICE_G3)
        u_b1 = _lattice_1d(shift_b1, j, LATTICE_G1)

        # ---------------------------- Emitter sampling --------------------------
        ds, w_em = env.sample_direction(si, u_em, act)
        act_em = act & (ds.pdf != 0)
        if ad:
            val = env.eval_direction(si, ds, act_em)
            inv_pdf = dr.select(ds.pdf != 0, dr.rcp(dr.select(ds.pdf != 0,
                                                               dr.detach(ds.pdf), 1.0)), 0.0)
            w_em = dr.replace_grad(w_em, val * inv_pdf)
        wo = si.to_local(ds.d)
        f_em, pdf_b = self._standin_eval_pdf(ctx, si, bsdf, wo, act_em)
        c_em = finite(f_em * w_em * mis_weight_power(ds.pdf, pdf_b))
        test = act_em & (dr.max(dr.detach(c_em)) > 0)
        c_em = dr.select(test & ~scene.ray_test(si.spawn_ray(ds.d), test), c_em, 0.0)

        # ----------------------------- BSDF sampling ----------------------------
        bs, w_b = self._standin_sample(ctx, si, bsdf, u_b1, u_b2, act)
        act_b = act & (bs.pdf > 0) & (dr.max(dr.detach(w_b)) > 0)
        if ad:
            f_b = self._standin_eval_pdf(ctx, si, bsdf, bs.wo, act_b)[0] if self._has_sub \
                else bsdf.eval(ctx, si, bs.wo, act_b)
            w_b = dr.detach(w_b) * relative_grad(f_b)
        ray_b = si.spawn_ray(si.to_world(bs.wo))
        act_b &= ~scene.ray_test(ray_b, act_b)
        si_env = dr.zeros(mi.SurfaceInteraction3f, dr.width(act_b))
        si_env.wi = -ray_b.d
        Le = env.eval(si_env, act_b)
        ds_b = dr.zeros(mi.DirectionSample3f, dr.width(act_b))
        ds_b.d = ray_b.d
        pdf_em = env.pdf_direction(si, ds_b, act_b)
        delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
        mis_b = dr.select(delta, 1.0, mis_weight_power(bs.pdf, pdf_em))
        c_b = dr.select(act_b, finite(w_b * Le * mis_b), 0.0)

        total = c_em + c_b
        return _block_mean(mi.Spectrum, total, n)


PLUGINS = {PLUGIN: DeferredIntegrator}
