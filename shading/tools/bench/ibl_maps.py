"""Failure maps of the image-based-lighting family (issue 10, part 4).

Pure measurement: each map is one function returning plain numbers
(numpy grids and summary values); :func:`heatmap_*` draw them and
:func:`report_section` writes the bench report's section.  Deterministic
(fixed seeds, fixed quadratures), sized by run mode 'tiny' | 'quick' |
'full' like the stability maps.  An environment is either a name
('sky': ``scenes.SKY_EXR``, 'sun': ``scenes.SUN_EXR``, 'constant': L = 1)
or a ``radiance(omega)`` callable as in shading.realtime.ibl.sh / shading.realtime.ibl.cubemap.

Maps:

a. :func:`split_sum_map`: split-sum error over roughness x view angle on a
   flat surface (normal +y), white metal and white dielectric ``pbr``.  The
   split-sum value is the one the ``deferred`` integrator computes, through
   the same weights (shading.models.pbr.split_sum_weights_pbr):
   P(r, r_eq) (F0 scale + bias) with r = reflect(v, n), (scale, bias) =
   shading.models.dfg.dfg_scale_bias(mu_v, r_eq, 'correlated'), plus for the
   dielectric kd/pi (1 - F(mu_v)) (1 - F_avg(F0)) E(n), E from the
   irradiance map at deferred's default resolution.  The reference is
   ∫ L(l) f(v, l) cos dl by importance sampling shading.models.pbr's own sampler
   (sample_pbr / eval_pbr / pdf_pbr) combined by MIS with the envmap's own
   sampling; its standard error per cell is returned (``se``) and stated
   in the report.  View directions lie in the
   plane of the normal and the environment's brightest direction (the sun),
   on the side whose mirror direction sweeps through it.
b. :func:`sh_ringing_map`: the unclamped SH irradiance E_sh(n) (orders 2
   and 4, shading.realtime.ibl.sh as deferred projects it) over the sphere against the
   exact irradiance (Gauss-Legendre sphere quadrature, shading.realtime.ibl.sh.
   sphere_quadrature, at many more nodes); the negative lobes before the
   clamp, the error after it.
c. :func:`prefilter_res_map`: prefiltered-map error (shading.realtime.ibl.cubemap.
   prefilter_map, deferred's sample count) over prefilter_res x roughness
   against direct importance sampling of the same Karis integral (no cube
   map) around the sun; :func:`irradiance_res_map`: irradiance-map error
   over irradiance_res against the exact irradiance.

Relative errors are in Rec. 709 luminance (shading.models.pbr.luminance).

Measured at 'full' (2 cores, llvm_ad_rgb; reference
standard error <= 0.5 % in every split-sum cell).  Split sum, white metal,
with the former 6 levels linear in roughness: |error| > 20 % in 92 of 132
cells under the sun, 90 under the sky; up to +1262 % (sun) at roughness
0.05, 40 degrees, where the lookup read 1/4 of the roughness-0.2 level
that holds the blurred sun 10 degrees away.  The levels' share of the
error (map minus the exact prefilter at the cell's roughness and
direction; now by GGX and envmap samples with MIS, 2^20 a cell, before
by GGX samples alone, 2^16, 2-3 % noisy near the sun), levels' error
within a tenth of the split sum's own: with 10 levels on Filament's
quadratic mapping and GGX samples alone, 66 / 37 of 132 cells (sun / sky,
metal; median 1.8 % / 5.5 %, largest 28 % / 50 %); with the levels of
shading.realtime.ibl.cubemap (the mirror and 21 levels at a constant
alpha ratio, each at its own resolution, read by Catmull-Rom in log
alpha, from the mirror to level 1 by a quadratic in alpha^2; the bright
excess found by environment samples drawn inside each quadrant of a
texel in proportion to its bilinear patch; filtered reads capped where
the lobe changes faster than the footprint; rough levels at least 3/8
of res), at prefilter_res 256 and
1024 samples: 127 / 124 of 132 (sun / sky; median |levels'| 0.04 %; the
other 5 sun cells undecidable, so every decidable sun cell meets it);
dielectric 131 and 131 (sun: the other undecidable); at res 128: 123 /
125, dielectric 131 / 131; at deferred's defaults (128, 64): 118 / 114,
dielectric 129 / 126.  What remains is the sky's roughness 0.05 at 30
(0.012 % against 0.010 % allowed), 75 (0.086 / 0.073), 85 (0.053 /
0.044) and 89 degrees (0.85 / 0.39; dielectric 0.80 / 0.27): mirror
directions 1-15 degrees above its horizon, whose edge is 1.4 degrees in
the 256 x 128 envmap.  At 89
degrees level 1 (alpha 0.0031, a lobe about one texel wide at 256) reads
-1.25 % against Karis' integral, -0.34 % of it the source cube's, the
rest its own bilinear reads (1-D along the elevation: -1.2 % at worst
between texel centres, Catmull-Rom +-0.3 %); at 128 the source alone is
-2.4 %.  At res 128 the sun's narrow lobes failed instead (roughness 0.05
at 60 degrees: level 1 +4.1 %, the sun's edge read across texels);
cells whose own error is below the measurement's noise cannot be
decided.
White dielectric: > 5 % in 52 (sun) / 55 (sky) cells, from 30-50 degrees
on at roughness <= 0.5 to 80-85 degrees at 0.8-1; > 20 % in 24 / 32
cells, mostly at 75-89 degrees.  SH order 2 rings to -1.8 % of the
maximum over 7.8 % of the sphere (order 4: -0.02 %, 0.1 %); after the
clamp the error is up to 7.4 % (order 2) / 4.1 % (order 4) of the
maximum.  Prefiltered map, relative RMS error near the sun at the levels'
own roughness: 0.2 % (roughness 0) and 2.4 % (0.2) at res 256, 74 % /
60 % at res 8, and at res 128 9 % (0.4), 20 % (0.6); between levels
(0.05, 0.1, 0.3) 13-36 % at every resolution.  Irradiance map: 13 % of
the maximum at res 2, 2.8 % at 8, 0.31 % at 32 (the default), 0.21 % at
64.
"""
from __future__ import annotations

import math
import os
from typing import Callable, Dict, Optional, Union

import numpy as np

from .. import plots
from .charts import DPI, grid_axes, markdown_table, section

# ------------------------------------------------------------ run sizes
#: Roughness rows of the split-sum map.
SS_ROUGHNESS = {"full": (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
                "quick": (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0),
                "tiny": (0.05, 0.3, 1.0)}
#: View angles (degrees from the normal) of the split-sum map: denser
#: toward grazing, where the n = v = r assumption fails.
SS_ANGLES = {"full": (0, 10, 20, 30, 40, 50, 60, 70, 75, 80, 85, 89),
             "quick": (0, 20, 40, 50, 60, 70, 80, 85, 89),
             "tiny": (0, 50, 80, 89)}
#: Reference samples per split-sum cell (each a pbr sample and, for an
#: envmap, an environment sample, by MIS): relative standard error
#: <= 0.35 % at 2^16, 0.5 % at 2^18 over the full maps (BSDF sampling
#: alone: 7 % at 2^20 under the sky's small sun).
SS_SAMPLES = {"full": 1 << 18, "quick": 1 << 16, "tiny": 1 << 12}
#: Samples of the exact prefiltered integral per split-sum cell (the
#: split sum without its levels; GGX and envmap samples by MIS): its
#: relative standard error <= 0.1 % at 2^18 under the sun.
SS_EXACT_SAMPLES = {"full": 1 << 20, "quick": 1 << 18, "tiny": 1 << 12}
#: The split-sum map's prefiltered map (prefilter_res, prefilter_samples):
#: deferred's settings at their best, not its defaults (128, 64: see the
#: report's note), since the map shows the method's own error.  1024
#: samples: the narrow levels' point set is the same at every texel, so
#: its quadrature error is a bias ~ 1/samples, 0.16 % at roughness 0.1
#: under the sky at 256, 0.05 % at 1024.  Res 256 (Filament's cmgen
#: default size): at 128 the narrow levels' texels, about one lobe wide,
#: are read bilinearly across the sun's edge, +2.6 % at roughness 0.05
#: and 60 degrees against the exact prefilter, +0.6 % at 256 (about 4
#: minutes a prefilter at 256, 70 s at 128).
SS_PREFILTER = {"full": (256, 1024), "quick": (128, 256), "tiny": (32, 16)}
#: deferred's defaults (prefilter_res, prefilter_samples), whose levels'
#: error the map reports beside (not at tiny).
SS_DEFAULT = (128, 64)
#: Irradiance map of the dielectric's diffuse term: deferred's default 32.
SS_IRRADIANCE_RES = {"full": 32, "quick": 32, "tiny": 8}

#: SH orders of the ringing map.
SH_ORDERS = (2, 4)
#: Lat-long grid (rows over theta, columns over phi) of the SH and
#: irradiance-resolution maps.
LATLONG = {"full": (48, 96), "quick": (32, 64), "tiny": (12, 24)}
#: Gauss-Legendre nodes per hemisphere of the exact irradiance: 8 n^2
#: directions, ~ 360 of them inside the 4-degree sun at n = 192.
EXACT_N = {"full": 192, "quick": 128, "tiny": 48}
#: Sub-samples per side of each node's cell in that quadrature.
EXACT_SUPERSAMPLE = 4

#: prefilter_res columns and roughness rows of the resolution map.
PF_RES = {"full": (8, 16, 32, 64, 128, 256), "quick": (8, 16, 32, 64, 128), "tiny": (8, 32)}
PF_ROUGHNESS = {"full": (0.0, 0.05, 0.1, 0.2, 0.3, 0.5), "quick": (0.0, 0.1, 0.2, 0.5),
                "tiny": (0.0, 0.2)}
#: GGX samples per prefiltered texel: deferred's default.
PF_SAMPLES = {"full": 64, "quick": 64, "tiny": 16}
#: Lookup directions (a Fibonacci set on a cap around the sun) and
#: reference samples per direction (Hammersley, rotated per direction).
PF_DIRECTIONS = {"full": 256, "quick": 128, "tiny": 32}
PF_REF_SAMPLES = {"full": 1 << 16, "quick": 1 << 14, "tiny": 1 << 11}
#: Half-angle of that cap (degrees): the sun (4 degrees) and its
#: highlight up to roughness 0.5.
PF_CAP_DEG = 20.0
#: irradiance_res columns of the irradiance-resolution map.
IRR_RES = {"full": (2, 4, 8, 16, 32, 64), "quick": (2, 4, 8, 16, 32, 64), "tiny": (2, 8, 32)}

#: Report thresholds on |relative error| of the split-sum map.
THRESHOLDS = (0.05, 0.20)
#: A cell's threshold verdict is "unresolved" when |error| is within this
#: many reference standard errors of the threshold.
UNRESOLVED_SE = 2.0
#: Most lanes per Dr.Jit launch (memory on 2 cores).
CHUNK = 1 << 21
#: Seeds of the reference estimators.
SEED = 0x5EED
#: Cap around the brightest node whose centroid is the sun's direction
#: (the sun_env disc has a 4-degree radius).
BRIGHT_ANGLE_DEG = 6.0
#: Density floor of the reference estimators' divisions.
PDF_MIN = 1e-30
#: Luminance below which a relative error is not formed (divide guard).
LUM_MIN = 1e-12

Env = Union[str, Callable]


# ------------------------------------------------------------ environments
def environment(env: Env) -> Callable:
    """The radiance callable of an environment name or callable: envmaps
    through deferred's own adapter (plugins.integrators.deferred.
    environment_radiance: Mitsuba's ``envmap.eval`` with si.wi = -omega)."""
    if callable(env):
        return env
    import mitsuba as mi
    if env == "constant":
        return lambda w: mi.Array3f(1.0 + 0.0 * w.x)
    import scenes
    from plugins.integrators.deferred import environment_radiance
    path = {"sky": scenes.SKY_EXR, "sun": scenes.SUN_EXR}[env]
    emitter = mi.load_dict({"type": "envmap", "filename": path})
    radiance = environment_radiance(emitter)
    radiance.emitter = emitter          # for the reference's environment sampling
    return radiance


def _lum_np(rgb):
    rgb = np.asarray(rgb, dtype=np.float64)
    return 0.212671 * rgb[0] + 0.715160 * rgb[1] + 0.072169 * rgb[2]


def brightest_direction(radiance, n: int = 64) -> np.ndarray:
    """Unit world direction of the sun: the luminance-weighted mean of the
    sphere quadrature's nodes within BRIGHT_ANGLE_DEG of the brightest one
    (a node alone is off the disc's centre by up to a node spacing, ~1
    degree at n = 64).  Arbitrary for a constant environment."""
    import mitsuba as mi
    from shading.realtime.ibl import sh
    omega, w = sh.sphere_quadrature(n, mi.Float)
    y = _lum_np(sh.radiance_numpy(radiance, omega))
    d = np.array(omega, dtype=np.float64)
    d = d.reshape(3, -1) if d.shape[0] == 3 else d.T
    top = d[:, int(np.argmax(y))]
    near = (top @ d) > math.cos(math.radians(BRIGHT_ANGLE_DEG))
    c = (d[:, near] * (w * y)[near]).sum(axis=1)
    return c / np.linalg.norm(c) if np.linalg.norm(c) > 0 else top


def _plane(radiance):
    """(n, t): the surface normal +y and the unit tangent toward the
    brightest direction's azimuth (+z when it is straight above)."""
    s = brightest_direction(radiance)
    n = np.array([0.0, 1.0, 0.0])
    t = s - n * s[1]
    t = t / np.linalg.norm(t) if np.linalg.norm(t) > 1e-6 else np.array([0.0, 0.0, 1.0])
    return n, t


# ------------------------------------------------------------ a. split sum
def split_sum_value(radiance, mu, roughness, base_color, metallic, pref, E_n, r_world,
                    exact_samples: int = 0):
    """deferred's split-sum shading of a pbr (single scattering,
    'correlated' G2) at one view cosine: RGB numpy (3,), through the
    weights deferred uses (shading.models.pbr.split_sum_weights_pbr).
    ``exact_samples`` > 0: the prefiltered radiance is Karis' integral
    computed exactly at the lookup's roughness
    (:func:`prefiltered_reference`, that many samples) instead of read from
    ``pref``'s levels: the split sum without its levels' error; then
    returns (RGB, the luminance's standard error)."""
    import mitsuba as mi
    from shading.models.pbr import physical_params_pbr, split_sum_weights_pbr
    p = physical_params_pbr(mi.Color3f(base_color), mi.Float(metallic), mi.Float(roughness))
    diff_w, spec_w, r_eq = split_sum_weights_pbr(mi.Float(mu), p)
    if exact_samples:
        P, P_se = prefiltered_reference(radiance, np.asarray(r_world, float).reshape(3, 1),
                                        float(np.array(r_eq).ravel()[0]), exact_samples,
                                        with_se=True)
        spec = mi.Color3f(*(float(c) for c in np.asarray(P).reshape(3))) * spec_w
        diff = diff_w * mi.Color3f(E_n)
        return (np.array(spec + diff, dtype=np.float64).reshape(3),
                float(P_se[0]) * _lum_np(np.array(spec_w, dtype=np.float64).reshape(3)))
    r = mi.Array3f(*(mi.Float(float(c)) for c in r_world))
    spec = mi.Color3f(pref.lookup(r, r_eq)) * spec_w
    diff = diff_w * mi.Color3f(E_n)
    return np.array(spec + diff, dtype=np.float64).reshape(3)


def reference_radiance(radiance, n, t, angles_deg, roughness, base_color, metallic,
                       samples, seed=SEED):
    """∫ L(l) f(v, l) cos dl for each view angle: (mean RGB (A, 3), standard
    error of the luminance (A,)).  v = cos(a) n - sin(a) t (local wi =
    (-sin a, 0, cos a) in the frame (t, n x t, n)).

    Per sample, one direction from shading.models.pbr's own sampler (sample_pbr,
    pdf_pbr) and, when ``radiance`` carries its Mitsuba ``emitter`` (see
    :func:`environment`), one from the envmap's own importance sampling
    (``sample_direction`` / ``pdf_direction``), combined by the power
    heuristic (Veach 1997, Sec. 9.2): a small bright sun, which the BSDF
    sampler alone finds rarely at high roughness, is then sampled
    directly.  Without an emitter, BSDF sampling alone."""
    import drjit as dr
    import mitsuba as mi
    from shading.config import PbrConfig
    from shading.estimators import mis_weight_power
    from shading.models.pbr import eval_pbr, pdf_pbr, physical_params_pbr, sample_pbr
    config = PbrConfig()
    b = np.cross(n, t)
    frame = mi.Frame3f(*(mi.Vector3f(*(float(c) for c in v)) for v in (t, b, n)))
    emitter = getattr(radiance, "emitter", None)
    A = len(angles_deg)
    per = max(1, min(samples, CHUNK // A))
    s1 = np.zeros((A, 3))
    s_y, s_y2 = np.zeros(A), np.zeros(A)
    done = 0
    while done < samples:
        k = min(per, samples - done)
        idx = dr.arange(mi.UInt32, A * k)
        a = idx // k
        # in bounds: a = idx // k < A, the number of angles
        ang = dr.gather(mi.Float, mi.Float(np.radians(np.asarray(angles_deg, float))), a)
        sin_a, cos_a = dr.sincos(ang)
        wi = mi.Vector3f(-sin_a, 0.0, cos_a)
        rng = mi.PCG32(A * k, initstate=mi.UInt64(seed) + mi.UInt64(A * done),
                       initseq=mi.UInt64(idx) + mi.UInt64(A * done))
        u1 = rng.next_float32()
        u2 = mi.Point2f(rng.next_float32(), rng.next_float32())
        p = physical_params_pbr(mi.Color3f(base_color), mi.Float(metallic), mi.Float(roughness))
        wo, _ = sample_pbr(wi, p, u1, u2, config)
        f = eval_pbr(wi, wo, p, config)
        pdf = pdf_pbr(wi, wo, p, config)
        w_world = dr.normalize(frame.to_world(wo))
        L = mi.Color3f(radiance(w_world))
        ok = (pdf > 0) & (wo.z > 0)
        if emitter is None:
            val = dr.select(ok, L * f / dr.maximum(pdf, PDF_MIN), 0.0)
        else:
            it = dr.zeros(mi.Interaction3f, A * k)
            ds = dr.zeros(mi.DirectionSample3f, A * k)
            ds.d = w_world
            p_env = emitter.pdf_direction(it, ds)
            val = dr.select(ok, L * f * mis_weight_power(pdf, p_env) / dr.maximum(pdf, PDF_MIN),
                            0.0)
            # --- the environment's own sample
            ds_e, _ = emitter.sample_direction(it, mi.Point2f(rng.next_float32(),
                                                              rng.next_float32()))
            wo_e = frame.to_local(ds_e.d)
            f_e = eval_pbr(wi, wo_e, p, config)
            p_b = pdf_pbr(wi, wo_e, p, config)
            L_e = mi.Color3f(radiance(ds_e.d))
            ok_e = (ds_e.pdf > 0) & (wo_e.z > 0)
            val += dr.select(ok_e, L_e * f_e * mis_weight_power(ds_e.pdf, p_b)
                             / dr.maximum(ds_e.pdf, PDF_MIN), 0.0)
        y = 0.212671 * val.x + 0.715160 * val.y + 0.072169 * val.z
        s1 += np.array(dr.block_sum(mi.Array3f(val), k), dtype=np.float64).T.reshape(A, 3)
        s_y += np.array(dr.block_sum(y, k), dtype=np.float64).reshape(A)
        s_y2 += np.array(dr.block_sum(y * y, k), dtype=np.float64).reshape(A)
        done += k
    mean = s1 / samples
    var = np.maximum(s_y2 / samples - (s_y / samples) ** 2, 0.0)
    return mean, np.sqrt(var / samples)


MATERIALS = {"metal": ((1.0, 1.0, 1.0), 1.0), "dielectric": ((1.0, 1.0, 1.0), 0.0)}


def split_sum_map(mode: str = "quick", env: Env = "sun", material: str = "metal",
                  roughness=None, angles=None, samples: Optional[int] = None) -> dict:
    """Relative luminance error of deferred's split sum against the
    converged integral, per (roughness, view angle).  Returns a dict with
    ``error`` (R x A, signed: split-sum / reference - 1), ``se`` (the
    reference's relative standard error), ``split_sum``, ``reference``
    (luminances), axes and the prefiltered map's settings."""
    import mitsuba as mi
    from shading.realtime.ibl import cubemap
    radiance = environment(env)
    roughness = tuple(roughness or SS_ROUGHNESS[mode])
    angles = tuple(angles or SS_ANGLES[mode])
    samples = int(samples or SS_SAMPLES[mode])
    base_color, metallic = MATERIALS[material]
    res, pf_samples = SS_PREFILTER[mode]
    pref = _prefiltered(env, radiance, res, pf_samples)
    # deferred's defaults beside it: the levels' error at the defaults, for
    # the report's note
    pref_default = None if mode == "tiny" else \
        _prefiltered(env, radiance, SS_DEFAULT[0], SS_DEFAULT[1])
    n, t = _plane(radiance)
    irr = cubemap.irradiance_map(radiance, SS_IRRADIANCE_RES[mode], like=mi.Float)
    E_n = np.array(irr.lookup(mi.Array3f(*(mi.Float(float(c)) for c in n))),
                   dtype=np.float64).reshape(3)
    err = np.zeros((len(roughness), len(angles)))
    se, own, level = np.zeros_like(err), np.zeros_like(err), np.zeros_like(err)
    level_se, level_default = np.zeros_like(err), np.full_like(err, np.nan)
    y_ss, y_ref = np.zeros_like(err), np.zeros_like(err)
    for i, r in enumerate(roughness):
        ref, ref_se = reference_radiance(radiance, n, t, angles, r, base_color, metallic,
                                         samples, seed=SEED + i)
        for j, a in enumerate(angles):
            ar = math.radians(a)
            v = math.cos(ar) * n - math.sin(ar) * t
            r_w = 2.0 * float(np.dot(v, n)) * n - v           # reflect(v, n), as deferred
            val = split_sum_value(radiance, math.cos(ar), r, base_color, metallic, pref, E_n,
                                  r_w)
            exact, exact_se = split_sum_value(radiance, math.cos(ar), r, base_color, metallic,
                                              pref, E_n, r_w,
                                              exact_samples=SS_EXACT_SAMPLES[mode])
            y_ss[i, j], y_ref[i, j] = _lum_np(val), _lum_np(ref[j])
            den = max(y_ref[i, j], LUM_MIN)
            err[i, j] = y_ss[i, j] / den - 1.0
            se[i, j] = ref_se[j] / den
            own[i, j] = _lum_np(exact) / den - 1.0
            level[i, j] = (y_ss[i, j] - _lum_np(exact)) / den
            level_se[i, j] = exact_se / den
            if pref_default is not None:
                val_d = split_sum_value(radiance, math.cos(ar), r, base_color, metallic,
                                        pref_default, E_n, r_w)
                level_default[i, j] = (_lum_np(val_d) - _lum_np(exact)) / den
    return {"name": "split-sum error, %s, %s" % (_env_name(env), material), "kind": "split_sum",
            "env": _env_name(env), "material": material, "roughness": list(roughness),
            "angles": list(angles), "error": err, "se": se, "split_sum": y_ss,
            "own_error": own, "level_error": level, "level_error_default": level_default,
            "default_prefilter": SS_DEFAULT, "level_se": level_se, "exact_samples": SS_EXACT_SAMPLES[mode],
            "reference": y_ref, "samples": samples, "prefilter_res": res,
            "prefilter_samples": pf_samples, "irradiance_res": SS_IRRADIANCE_RES[mode],
            "plane_tangent": t.tolist()}


_PREFILTERED = {}


def _prefiltered(env, radiance, res, samples):
    """deferred's prefiltered map of a named environment, made once per
    (name, res, samples) in a process: the metal and dielectric maps of
    an environment share it (callables are not cached)."""
    import mitsuba as mi
    from shading.realtime.ibl import cubemap
    key = (env, int(res), int(samples)) if isinstance(env, str) else None
    if key in _PREFILTERED:
        return _PREFILTERED[key]
    pref = cubemap.prefilter_map(radiance, res=res, samples=samples, like=mi.Float)
    if key is not None:
        for k in [k for k in _PREFILTERED if k[0] != env]:
            del _PREFILTERED[k]             # one environment's maps at a time in memory
        _PREFILTERED[key] = pref
    return pref


def level_verdicts(m: dict):
    """Per cell of a split-sum map: (the levels' error within a tenth of the
    own, whether that can be decided: |own| and |own| / 10 both more than
    UNRESOLVED_SE standard errors of what measures them, the reference's
    and the exact prefilter's)."""
    own, level = np.abs(m["own_error"]), np.abs(m["level_error"])
    se_own = m["se"] + m.get("level_se", 0.0)
    se_level = m.get("level_se", np.zeros_like(level))
    decidable = (own > UNRESOLVED_SE * se_own) & (0.1 * own > UNRESOLVED_SE * se_level)
    return level <= 0.1 * own, decidable


def _env_name(env):
    return env if isinstance(env, str) else getattr(env, "__name__", "callable")


def split_sum_summary(m: dict) -> dict:
    """Cells over each threshold, the largest |error| and where, the
    largest reference standard error."""
    e = np.abs(m["error"])
    i, j = np.unravel_index(int(np.argmax(e)), e.shape)
    out = {"max_abs": float(e[i, j]), "at": (m["roughness"][i], m["angles"][j]),
           "max_se": float(np.max(m["se"])), "cells": int(e.size)}
    for th in THRESHOLDS:
        cells = [(m["roughness"][a], m["angles"][b]) for a, b in zip(*np.nonzero(e > th))]
        out["over_%g" % th] = cells
        # cells whose verdict against th could flip within UNRESOLVED_SE
        # standard errors of the reference
        out["unresolved_%g" % th] = int(np.sum(np.abs(e - th) < UNRESOLVED_SE * m["se"]))
        # per roughness: the smallest view angle from which the error exceeds th
        first = {}
        for a, r in enumerate(m["roughness"]):
            over = [m["angles"][b] for b in range(e.shape[1]) if e[a, b] > th]
            if over:
                first[r] = min(over)
        out["from_angle_%g" % th] = first
    return out


# ------------------------------------------------------------ exact irradiance
def latlong_directions(h: int, w: int) -> np.ndarray:
    """(3, h w) unit directions at texel centres of a lat-long grid in
    Mitsuba's envmap frame: theta = pi (i + 1/2)/h from +y, phi = 2 pi
    (j + 1/2)/w, d = (sin phi sin theta, cos theta, -cos phi sin theta)."""
    th = np.pi * (np.arange(h) + 0.5) / h
    ph = 2.0 * np.pi * (np.arange(w) + 0.5) / w
    T, P = np.meshgrid(th, ph, indexing="ij")
    return np.stack([np.sin(P) * np.sin(T), np.cos(T), -np.cos(P) * np.sin(T)]).reshape(3, -1)


def _lane_chunks(items: int, inner: int):
    """Launches of at most CHUNK lanes over items x inner, each yielding
    (item index, inner index) UInt32 arrays, item-major (so that
    dr.block_sum(., inner) gives one value per item)."""
    import drjit as dr
    import mitsuba as mi
    per = max(CHUNK // inner, 1)
    for a in range(0, items, per):
        idx = dr.arange(mi.UInt32, (min(items, a + per) - a) * inner)
        yield idx // inner + a, idx % inner


def exact_irradiance(radiance, dirs: np.ndarray, n: int) -> np.ndarray:
    """E(d) = ∫ L(ω) max(d.ω, 0) dω at directions ``dirs`` (3, D) by
    shading.realtime.ibl.sh.sphere_quadrature(n), each node's radiance the mean over its
    cell (shading.realtime.ibl.sh.cell_mean_radiance, EXACT_SUPERSAMPLE^2 sub-samples:
    a node read alone aliases a small sun), in Dr.Jit (lanes = direction x
    node, block-summed): RGB (3, D) float64."""
    import drjit as dr
    import mitsuba as mi
    from shading.realtime.ibl import sh
    omega, w = sh.sphere_quadrature(n, mi.Float)
    wl = sh.cell_mean_radiance(radiance, n, EXACT_SUPERSAMPLE, mi.Float) * w
    weighted = mi.Array3f(*(mi.Float(c) for c in wl))
    Q = dr.width(omega)
    D = dirs.shape[1]
    nrm = mi.Array3f(*(mi.Float(c) for c in dirs))
    out = []
    for tt, q in _lane_chunks(D, Q):
        # in bounds: _lane_chunks yields tt < D and q < Q (nrm: D, omega and weighted: Q)
        cos = dr.maximum(dr.dot(dr.gather(mi.Array3f, nrm, tt), dr.gather(mi.Array3f, omega, q)),
                         0.0)
        out.append(np.array(dr.block_sum(dr.gather(mi.Array3f, weighted, q) * cos, Q),  # in bounds: q < Q
                            dtype=np.float64))
    return np.concatenate(out, axis=1)


def _solid_angle_weights(h, w):
    th = np.pi * (np.arange(h) + 0.5) / h
    return np.repeat(np.sin(th)[:, None], w, axis=1)


# ------------------------------------------------------------ b. SH ringing
def sh_ringing_map(mode: str = "quick", env: Env = "sun", orders=SH_ORDERS) -> dict:
    """Unclamped SH irradiance (deferred's projection: shading.realtime.ibl.sh.sh_project
    at its default quadrature, sh_irradiance_coeffs, sh_eval(clamp=False))
    against the exact irradiance, on a lat-long grid.  Per order: the
    luminance map E_sh / max E, its most negative value relative to the
    maximum, the solid-angle fraction where it is negative, and the error
    after the clamp (max |clamp(E_sh) - E| / max E; RMS of the relative
    error where E > 1 % of its maximum)."""
    import mitsuba as mi
    from shading.realtime.ibl import sh
    radiance = environment(env)
    h, w = LATLONG[mode]
    dirs = latlong_directions(h, w)
    y_exact = _lum_np(exact_irradiance(radiance, dirs, EXACT_N[mode])).reshape(h, w)
    y_max = float(np.max(y_exact))
    wgt = _solid_angle_weights(h, w)
    d = mi.Array3f(*(mi.Float(c) for c in dirs))

    def stats(c):
        y_sh = _lum_np(np.array(sh.sh_eval(c, d, clamp=False), dtype=np.float64)).reshape(h, w)
        y_cl = np.maximum(y_sh, 0.0)
        sig = y_exact > 0.01 * y_max
        rel = (y_cl - y_exact)[sig] / y_exact[sig]
        return {
            "unclamped": y_sh / y_max,
            "clamped_error": (y_cl - y_exact) / y_max,
            "min_rel": float(np.min(y_sh)) / y_max,
            "negative_fraction": float(np.sum(wgt * (y_sh < 0)) / np.sum(wgt)),
            "clamped_max_abs": float(np.max(np.abs(y_cl - y_exact))) / y_max,
            "clamped_rms_rel": float(np.sqrt(np.mean(rel ** 2))) if rel.size else 0.0,
        }
    per_order, windowed = {}, {}
    for order in orders:
        c = sh.sh_irradiance_coeffs(sh.sh_project(radiance, order, like=mi.Float))
        per_order[order] = stats(c)
        for window in sh.SH_WINDOWS:
            q = per_order[order] if window == "none" else stats(sh.sh_windowed(c, window))
            windowed[(order, window)] = {k: v for k, v in q.items()
                                         if k not in ("unclamped", "clamped_error")}
    return {"name": "SH ringing, %s" % _env_name(env), "kind": "sh", "env": _env_name(env),
            "shape": (h, w), "exact": y_exact / y_max, "max_exact": y_max,
            "exact_n": EXACT_N[mode], "orders": per_order, "windows": windowed}


# ------------------------------------------------------------ c. resolution
def cap_directions(center: np.ndarray, count: int, cap_deg: float) -> np.ndarray:
    """(3, count) Fibonacci points on the spherical cap of half-angle
    ``cap_deg`` around ``center``: a deterministic, even set."""
    k = np.arange(count) + 0.5
    z = 1.0 - (1.0 - math.cos(math.radians(cap_deg))) * k / count
    phi = np.pi * (3.0 - math.sqrt(5.0)) * np.arange(count)
    s = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    local = np.stack([s * np.cos(phi), s * np.sin(phi), z])
    c = center / np.linalg.norm(center)
    a = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.cross(a, c)
    t /= np.linalg.norm(t)
    b = np.cross(c, t)
    return t[:, None] * local[0] + b[:, None] * local[1] + c[:, None] * local[2]


def prefiltered_reference(radiance, dirs: np.ndarray, roughness: float, samples: int,
                          seed=SEED, with_se: bool = False):
    """Karis' prefiltered integral at n = v = r, straight from the
    environment (no cube map, no mip chain):
    P = ∫ L(l) g(l) dl / ∫ g(l) dl, g = D(h) max(n.l, 0) / 4 (D(h)/4 the
    density of l = reflect(n, h), h ~ D(h)(n.h), the visible-normal
    sampler at v = n).  Denominator: Σ max(n.l_i, 0) over the GGX samples
    (Hammersley, rotated per direction: Cranley-Patterson, PCG32 shifts).
    Numerator: those samples and, when ``radiance`` carries its Mitsuba
    ``emitter`` (:func:`environment`), as many of the envmap's own
    importance samples (``sample_direction`` / ``pdf_direction``),
    combined by the power heuristic (Veach 1997, Sec. 9.2): a small bright
    sun seen through the GGX tails, which one GGX sample in thousands
    reaches, is sampled directly.  RGB (3, D); with ``with_se`` also the
    luminance's standard error (D,) (iid estimate: an upper bound for the
    stratified points)."""
    import drjit as dr
    import mitsuba as mi
    from shading.estimators import mis_weight_power
    from shading.models.microfacet import pdf_vndf_reflect_ggx, sample_vndf_ggx
    from shading.models.pbr import LUMINANCE_RGB, alpha_from_roughness
    from shading.warp import hammersley
    alpha = float(alpha_from_roughness(roughness))
    D = dirs.shape[1]
    emitter = getattr(radiance, "emitter", None)
    u = hammersley(samples)
    uh1, uh2 = mi.Float(u[0]), mi.Float(u[1])
    rot = mi.PCG32(D, initstate=mi.UInt64(seed), initseq=dr.arange(mi.UInt64, D))
    sx, sy = rot.next_float32(), rot.next_float32()
    nrm = mi.Array3f(*(mi.Float(c) for c in dirs))
    up = mi.Vector3f(0, 0, 1)
    out, ses = [], []
    for dd, i in _lane_chunks(D, samples):
        # in bounds: dd < D (sx, sy, nrm) and i < samples (uh1, uh2), by _lane_chunks
        x = dr.gather(mi.Float, uh1, i) + dr.gather(mi.Float, sx, dd)
        y = dr.gather(mi.Float, uh2, i) + dr.gather(mi.Float, sy, dd)   # in bounds: as above
        uu = mi.Point2f(x - dr.floor(x), y - dr.floor(y))
        m = sample_vndf_ggx(up, alpha, alpha, uu)
        l_loc = 2.0 * m.z * m - up
        n_w = mi.Vector3f(dr.gather(mi.Array3f, nrm, dd))        # in bounds: dd < D
        fr = mi.Frame3f(n_w)
        l_w = dr.normalize(fr.to_world(l_loc))
        wgt = dr.maximum(l_loc.z, 0.0)
        val = mi.Array3f(radiance(l_w)) * wgt
        if emitter is not None:
            it = dr.zeros(mi.Interaction3f, dr.width(i))
            ds = dr.zeros(mi.DirectionSample3f, dr.width(i))
            ds.d = l_w
            p_b = pdf_vndf_reflect_ggx(up, l_loc, alpha, alpha)
            val *= mis_weight_power(p_b, emitter.pdf_direction(it, ds))
            rng = mi.PCG32(dr.width(i), initstate=mi.UInt64(seed) + 1,
                           initseq=mi.UInt64(dd) * mi.UInt64(samples) + mi.UInt64(i))
            ds_e, _ = emitter.sample_direction(it, mi.Point2f(rng.next_float32(),
                                                              rng.next_float32()))
            e_loc = fr.to_local(ds_e.d)
            p_e_b = pdf_vndf_reflect_ggx(up, e_loc, alpha, alpha)
            g = p_e_b * dr.maximum(e_loc.z, 0.0)
            val += dr.select(ds_e.pdf > 0, mi.Array3f(radiance(ds_e.d)) * g
                             * mis_weight_power(ds_e.pdf, p_e_b) / dr.maximum(ds_e.pdf, PDF_MIN),
                             0.0)
        lum = dr.dot(val, mi.Array3f(*LUMINANCE_RGB))
        num = np.array(dr.block_sum(val, samples), dtype=np.float64)
        den = np.maximum(np.array(dr.block_sum(wgt, samples), dtype=np.float64), 1e-30)
        s1 = np.array(dr.block_sum(lum, samples), dtype=np.float64)
        s2 = np.array(dr.block_sum(lum * lum, samples), dtype=np.float64)
        out.append(num / den)
        var = np.maximum(s2 / samples - (s1 / samples) ** 2, 0.0)
        ses.append(np.sqrt(var / samples) * samples / den)
    P = np.concatenate(out, axis=1)
    return (P, np.concatenate(ses)) if with_se else P


def _rel_rms(y, y_ref):
    return float(np.sqrt(np.mean((y - y_ref) ** 2)) / max(np.sqrt(np.mean(y_ref ** 2)), LUM_MIN))


def prefilter_res_map(mode: str = "quick", env: Env = "sun", resolutions=None,
                      roughness=None) -> dict:
    """Relative RMS luminance error of PrefilteredMap.lookup(r, roughness)
    over lookup directions r on a cap of PF_CAP_DEG around the sun, per
    (roughness, prefilter_res), against :func:`prefiltered_reference`.
    Lookups between the map's levels (shading.realtime.ibl.cubemap.
    level_alphas) include the interpolation between them."""
    import mitsuba as mi
    from shading.realtime.ibl import cubemap
    radiance = environment(env)
    resolutions = tuple(resolutions or PF_RES[mode])
    roughness = tuple(roughness or PF_ROUGHNESS[mode])
    sun = brightest_direction(radiance)
    dirs = cap_directions(sun, PF_DIRECTIONS[mode], PF_CAP_DEG)
    d = mi.Array3f(*(mi.Float(c) for c in dirs))
    refs = [_lum_np(prefiltered_reference(radiance, dirs, r, PF_REF_SAMPLES[mode], SEED + k))
            for k, r in enumerate(roughness)]
    err = np.zeros((len(roughness), len(resolutions)))
    for j, res in enumerate(resolutions):
        pref = cubemap.prefilter_map(radiance, res=res, samples=PF_SAMPLES[mode], like=mi.Float)
        for i, r in enumerate(roughness):
            y = _lum_np(np.array(pref.lookup(d, r), dtype=np.float64))
            err[i, j] = _rel_rms(y, refs[i])
    return {"name": "prefiltered map vs prefilter_res, %s" % _env_name(env), "kind": "prefilter",
            "env": _env_name(env), "roughness": list(roughness), "res": list(resolutions),
            "error": err, "samples": PF_SAMPLES[mode], "directions": PF_DIRECTIONS[mode],
            "ref_samples": PF_REF_SAMPLES[mode], "cap_deg": PF_CAP_DEG}


def irradiance_res_map(mode: str = "quick", env: Env = "sun", resolutions=None) -> dict:
    """Irradiance-map error over irradiance_res: per resolution and polar
    band of a lat-long grid, the largest |E_map - E| / max E over the
    band's azimuths; summary max and RMS of that relative error."""
    import mitsuba as mi
    from shading.realtime.ibl import cubemap
    radiance = environment(env)
    resolutions = tuple(resolutions or IRR_RES[mode])
    h, w = LATLONG[mode]
    dirs = latlong_directions(h, w)
    y_exact = _lum_np(exact_irradiance(radiance, dirs, EXACT_N[mode])).reshape(h, w)
    y_max = float(np.max(y_exact))
    d = mi.Array3f(*(mi.Float(c) for c in dirs))
    band = np.zeros((h, len(resolutions)))
    max_rel, rms_rel = [], []
    for j, res in enumerate(resolutions):
        irr = cubemap.irradiance_map(radiance, res, like=mi.Float)
        y = _lum_np(np.array(irr.lookup(d), dtype=np.float64)).reshape(h, w)
        e = np.abs(y - y_exact) / y_max
        band[:, j] = e.max(axis=1)
        max_rel.append(float(e.max()))
        rms_rel.append(float(np.sqrt(np.mean(e ** 2))))
    theta = [180.0 * (i + 0.5) / h for i in range(h)]
    return {"name": "irradiance map vs irradiance_res, %s" % _env_name(env),
            "kind": "irradiance", "env": _env_name(env), "res": list(resolutions),
            "theta": theta, "error": band, "max_rel": max_rel, "rms_rel": rms_rel,
            "exact_n": EXACT_N[mode]}


# ------------------------------------------------------------ the whole run
def run_ibl_maps(mode: str = "quick", progress: bool = False) -> dict:
    """Every map at ``mode``: split sum (sky, sun x metal, dielectric), SH
    ringing (sun; and a constant environment as the control), prefilter
    and irradiance resolution (sun)."""
    steps = [("split_sum", (e, mat)) for e in ("sky", "sun") for mat in ("metal", "dielectric")]
    steps += [("sh", ("sun",)), ("prefilter", ("sun",)), ("irradiance", ("sun",))]
    out = {"mode": mode, "split_sum": [], "sh": None, "prefilter": None, "irradiance": None}
    for kind, args in steps:
        if progress:
            print("ibl maps: %s %s" % (kind, " ".join(args)), flush=True)
        if kind == "split_sum":
            out["split_sum"].append(split_sum_map(mode, args[0], args[1]))
        elif kind == "sh":
            out["sh"] = sh_ringing_map(mode, args[0])
        elif kind == "prefilter":
            out["prefilter"] = prefilter_res_map(mode, args[0])
        else:
            out["irradiance"] = irradiance_res_map(mode, args[0])
    return out


# ------------------------------------------------------------ figures
def _slug(name):
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_").replace("__", "_")


def _grid_figure(grid, xt, yt, xlabel, ylabel, title, path, cbar, cmap="magma", vmin=None,
                 vmax=None, annotate="%.2f", norm=None, labels=None):
    plt = plots.pyplot()
    fig, ax = plt.subplots(figsize=(0.55 * len(xt) + 2.2, 0.32 * len(yt) + 1.4), dpi=DPI)
    im = ax.imshow(grid, cmap=cmap, vmin=None if norm else vmin, vmax=None if norm else vmax,
                   norm=norm, aspect="auto", origin="lower")
    if annotate and grid.size <= 400:
        for (i, j), v in np.ndenumerate(grid if labels is None else labels):
            ax.text(j, i, annotate % v, ha="center", va="center", fontsize=5, color="k")
    grid_axes(ax, fig, im, ["%g" % v for v in xt], ["%g" % v for v in yt], xlabel, ylabel,
              title, label=7, cbar=cbar)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def heatmap_split_sum(m: dict, path: str) -> str:
    """Signed relative error, roughness (rows) x view angle (columns)."""
    e = m["error"]
    lim = max(0.05, float(np.nanmax(np.abs(np.clip(e, -1, 1)))))
    return _grid_figure(np.clip(e, -1, 1), m["angles"], m["roughness"],
                        "view angle from the normal (degrees)", "roughness",
                        "%s: split-sum / reference - 1 (luminance)" % m["name"], path,
                        "relative error (colour clipped to [-1, 1], numbers not)",
                        cmap="RdBu_r", vmin=-lim, vmax=lim, labels=e)


def heatmap_sh(m: dict, path: str) -> str:
    """Lat-long maps: per order the unclamped E_sh / max E (diverging at 0,
    the negative lobes in blue) and the error after the clamp."""
    from matplotlib.colors import TwoSlopeNorm
    plt = plots.pyplot()
    orders = sorted(m["orders"])
    fig, axes = plt.subplots(2, len(orders) + 1, figsize=(3.0 * (len(orders) + 1), 4.2), dpi=DPI,
                             squeeze=False)
    h, w = m["shape"]
    ext = (0, 360, 180, 0)

    def panel(ax, img, title, cmap, norm=None, vmin=None, vmax=None, label=""):
        im = ax.imshow(img, cmap=cmap, norm=norm, vmin=vmin, vmax=vmax, extent=ext,
                       aspect="auto")
        ax.set_title(title, fontsize=7)
        ax.set_xlabel("phi (degrees, envmap frame)", fontsize=6)
        ax.set_ylabel("theta from +y (degrees)", fontsize=6)
        ax.tick_params(labelsize=5)
        cb = fig.colorbar(im, ax=ax, fraction=0.05)
        cb.ax.tick_params(labelsize=5)
        cb.set_label(label, fontsize=6)

    panel(axes[0, 0], m["exact"], "exact E / max E", "magma", vmin=0, vmax=1, label="E / max E")
    axes[1, 0].axis("off")
    for k, o in enumerate(orders):
        q = m["orders"][o]
        lo = min(float(q["unclamped"].min()), -1e-3)
        panel(axes[0, k + 1], q["unclamped"],
              "order %d unclamped (min %.3f)" % (o, q["min_rel"]), "RdBu_r",
              norm=TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=max(float(q["unclamped"].max()), 1e-3)),
              label="E_sh / max E")
        lim = max(float(np.abs(q["clamped_error"]).max()), 1e-3)
        panel(axes[1, k + 1], q["clamped_error"], "order %d clamped - exact" % o, "RdBu_r",
              vmin=-lim, vmax=lim, label="(E_sh+ - E) / max E")
    fig.suptitle(m["name"], fontsize=8)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def heatmap_prefilter(m: dict, path: str) -> str:
    return _grid_figure(m["error"], m["res"], m["roughness"], "prefilter_res (face texels)",
                        "roughness", "%s: relative RMS error (luminance, %d directions "
                        "within %g deg of the sun)" % (m["name"], m["directions"], m["cap_deg"]),
                        path, "relative RMS error")


def heatmap_irradiance(m: dict, path: str) -> str:
    step = max(1, len(m["theta"]) // 12)
    rows = m["error"][::step]
    return _grid_figure(rows, m["res"], [round(t) for t in m["theta"][::step]],
                        "irradiance_res (face texels)", "theta from +y (degrees)",
                        "%s: max over phi of |E_map - E| / max E" % m["name"], path,
                        "error / max E", annotate="%.3f")


def all_figures(maps: dict, fig_dir: str) -> Dict[str, str]:
    """PNG per map in ``fig_dir`` (ibl_*.png); stored in maps['figures']."""
    os.makedirs(fig_dir, exist_ok=True)
    out = {}
    for m in maps["split_sum"]:
        out[m["name"]] = heatmap_split_sum(
            m, os.path.join(fig_dir, "ibl_split_sum_%s_%s.png" % (m["env"], m["material"])))
    if maps.get("sh"):
        out[maps["sh"]["name"]] = heatmap_sh(maps["sh"], os.path.join(fig_dir, "ibl_sh_ringing.png"))
    if maps.get("prefilter"):
        out[maps["prefilter"]["name"]] = heatmap_prefilter(
            maps["prefilter"], os.path.join(fig_dir, "ibl_prefilter_res.png"))
    if maps.get("irradiance"):
        out[maps["irradiance"]["name"]] = heatmap_irradiance(
            maps["irradiance"], os.path.join(fig_dir, "ibl_irradiance_res.png"))
    maps["figures"] = out
    return out


# ------------------------------------------------------------ report
def _cells(cells):
    return ", ".join("(%g, %g°)" % c for c in cells) if cells else "none"


def report_section(maps: dict, out_dir: str) -> str:
    figs = maps.get("figures", {})

    L = ["## Image-based lighting failure maps\n",
         "Mode %s. Produced by `shading.tools.bench.ibl_maps`; relative errors in luminance.\n"
         % maps["mode"]]
    for m in maps["split_sum"]:
        s = split_sum_summary(m)
        L += section(m["name"], figs, out_dir)
        L.append("Flat surface (normal +y), view in the plane of the normal and the brightest "
                 "direction; split sum as `deferred` computes it (prefilter_res %d, %d samples; "
                 "dielectric diffuse from the irradiance map at %d) against %d "
                 "samples per cell (`pbr`'s sampler and the envmap's, power heuristic; "
                 "largest relative standard error %.2g %%). "
                 "Largest |error| %.1f %% at roughness %g, %g°. |error| > 5 %%: %d of %d cells "
                 "(from angle, per roughness: %s); > 20 %%: %d cells (%s). Verdicts within %g standard "
                 "errors of the threshold: %d (5 %%), %d (20 %%).\n" % (
                     m["prefilter_res"], m["prefilter_samples"], m["irradiance_res"],
                     m["samples"], 100 * s["max_se"], 100 * s["max_abs"], s["at"][0], s["at"][1],
                     len(s["over_0.05"]), s["cells"],
                     ", ".join("%g: %g°" % kv for kv in s["from_angle_0.05"].items()) or "none",
                     len(s["over_0.2"]), _cells(s["over_0.2"]), UNRESOLVED_SE,
                     s["unresolved_0.05"], s["unresolved_0.2"]))
        if "level_error" in m:
            own, level = m["own_error"], m["level_error"]
            ok, decidable = level_verdicts(m)
            L.append("The error split in two: the split sum's own (its prefiltered radiance "
                     "computed exactly at each cell's roughness and direction, %d samples, "
                     "GGX and envmap samples by MIS) and the levels' (the map's value minus "
                     "that exact one, over the reference). Levels' error within a tenth of "
                     "the own in %d of %d cells; %d cells cannot be decided (the own error or "
                     "a tenth of it within %g standard errors of the measurement: %d of "
                     "them meet it as measured); median |levels'| %.2f %%, largest %.2f %%. "
                     "Cells: own / levels'.\n"
                     % (m.get("exact_samples", 0), int(ok.sum()), ok.size,
                        int((~decidable).sum()), UNRESOLVED_SE, int((ok & ~decidable).sum()),
                        100 * float(np.median(np.abs(level))),
                        100 * float(np.abs(level).max())))
            if np.isfinite(m.get("level_error_default", np.nan)).all():
                ok_d, dec_d = level_verdicts(dict(m, level_error=m["level_error_default"]))
                L.append("At deferred's defaults (prefilter_res %d, %d samples), the levels' "
                         "error is within a tenth of the own in %d of %d cells (%d undecidable); "
                         "median |levels'| %.2f %%, largest %.2f %%.\n"
                         % (*m["default_prefilter"], int(ok_d.sum()), ok_d.size,
                            int((~dec_d).sum()),
                            100 * float(np.median(np.abs(m["level_error_default"]))),
                            100 * float(np.abs(m["level_error_default"]).max())))
            L += markdown_table("roughness \\ angle", ["%g°" % a for a in m["angles"]], [
                ("%g" % r, ["%+.3f / %+.3f" % (own[i, j], level[i, j])
                            for j in range(len(m["angles"]))])
                for i, r in enumerate(m["roughness"])])
            L.append("")
    sh_m = maps.get("sh")
    if sh_m:
        L += section(sh_m["name"], figs, out_dir)
        L.append("Exact irradiance by sphere quadrature (n = %d, %d nodes); SH projected as "
                 "`deferred` does (shading.realtime.ibl.sh defaults).\n" % (sh_m["exact_n"],
                                                                8 * sh_m["exact_n"] ** 2))
        L.append("| order | most negative E_sh / max E | sphere fraction < 0 | clamped: max "
                 "|ΔE| / max E | clamped: RMS relative error (E > 1 % max) |")
        L.append("|---|---|---|---|---|")
        for o, q in sorted(sh_m["orders"].items()):
            L.append("| %d | %.4f | %.1f %% | %.3f | %.1f %% |" % (
                o, q["min_rel"], 100 * q["negative_fraction"], q["clamped_max_abs"],
                100 * q["clamped_rms_rel"]))
        L.append("")
        if sh_m.get("windows"):
            L.append("Windowed (`sh_window`, Sloan 2008: band l scaled by sigma_l, width "
                     "order + 1): ringing (most negative, fraction < 0) against blur (the "
                     "clamped errors).\n")
            L.append("| order | window | most negative E_sh / max E | sphere fraction < 0 | "
                     "clamped: max abs(ΔE) / max E | clamped: RMS relative error |")
            L.append("|---|---|---|---|---|---|")
            for (o, win), q in sorted(sh_m["windows"].items()):
                L.append("| %d | %s | %.4f | %.1f %% | %.3f | %.1f %% |" % (
                    o, win, q["min_rel"], 100 * q["negative_fraction"], q["clamped_max_abs"],
                    100 * q["clamped_rms_rel"]))
            L.append("")
    pf = maps.get("prefilter")
    if pf:
        L += section(pf["name"], figs, out_dir)
        L.append("Relative RMS error of `PrefilteredMap.lookup` (%d samples per texel) over %d "
                 "directions within %g° of the sun, against the same integral sampled straight "
                 "from the environment (%d rotated Hammersley samples per direction).\n" % (
                     pf["samples"], pf["directions"], pf["cap_deg"], pf["ref_samples"]))
        L += markdown_table("roughness", ["res %d" % r for r in pf["res"]],
                            [("%g" % r, ["%.3f" % v for v in pf["error"][i]])
                             for i, r in enumerate(pf["roughness"])])
        L.append("")
    ir = maps.get("irradiance")
    if ir:
        L += section(ir["name"], figs, out_dir)
        L += markdown_table("irradiance_res", ["%d" % r for r in ir["res"]], [
            ("%s |ΔE| / max E" % what, ["%.4f" % v for v in ir[key]])
            for what, key in (("max", "max_rel"), ("RMS", "rms_rel"))])
        L.append("")
    return "\n".join(L)
