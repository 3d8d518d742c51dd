"""Image-based lighting in ``deferred`` (``ibl_diffuse``, ``ibl_specular``):
each method one object of :data:`DIFFUSE` or :data:`SPECULAR`.

A deterministic method precomputes from the environment's radiance once
per environment and settings (cached by the integrator, timed apart) and
gives each shading point its irradiance E(n) (diffuse: SH, Ramamoorthi &
Hanrahan 2001; an irradiance cube map) or its prefiltered radiance
P(r, roughness) (specular: Karis 2013's split sum with filtered importance
sampling); the material adapters (plugins.integrators.deferred.materials)
turn them into light.  ``mc`` is path_ref's estimator for the environment
(emitter and BSDF sampling, power heuristic, shadow rays) on the BSDF's
diffuse or glossy lobes, the whole BSDF when both parts are ``mc``, and
lights every BSDF no adapter models.  Adding a method is one class here and
one registry line.
"""
from __future__ import annotations

import hashlib

import drjit as dr
import mitsuba as mi
import numpy as np

from shading.estimators import finite, mis_weight_power, relative_grad
from plugins.integrators.deferred.gbuffer import block_mean
from plugins.integrators.deferred.subsurface import standin_eval_pdf, standin_sample
from shading.realtime.ibl import cubemap as _cubemap
from shading.realtime.screen_space.ao import specular_occlusion_lagarde
from shading.realtime.ibl import sh as _sh
from shading.warp import LATTICE_G1, LATTICE_G2, LATTICE_G3, lattice


class Off:
    """``none``: the part is switched off (for every material)."""
    monte_carlo = False
    deterministic = False

    def key(self, s):
        return None


class MonteCarlo(Off):
    """``mc``: env_samples per hit, emitter and BSDF sampling with the power
    heuristic and shadow rays (:func:`env_mc`)."""
    monte_carlo = True


class ShIrradiance(Off):
    """``sh``: the SH projection of the radiance to ``sh_order``, convolved
    with the clamped cosine (shading.realtime.ibl.sh.sh_irradiance_coeffs)."""
    deterministic = True

    def key(self, s):
        return ("sh", s.sh_order, s.sh_window)

    def precompute(self, radiance, s):
        """The coefficients as a flat Float (row-major (K, 3)), made once:
        the frames read them by gather without a copy from the host."""
        c = _sh.sh_windowed(_sh.sh_irradiance_coeffs(
            _sh.sh_project(radiance, s.sh_order, like=mi.Float)), s.sh_window)
        return mi.Float(np.asarray(c, dtype=np.float32).reshape(-1))

    def attached(self, data, radiance, s):
        """The coefficients as a flat Float carrying the gradient of the
        projection (linear in the radiance) on top of the cached values."""
        d = _sh.sh_project_dr(radiance, s.sh_order, like=mi.Float)
        scale = np.repeat(_sh.sh_scale_factors(s.sh_order, s.sh_window), 3)
        return mi.Float(np.asarray(data, dtype=np.float32).reshape(-1)) + \
            (d - dr.detach(d)) * mi.Float(scale.astype(np.float32))

    def irradiance(self, data, n_w, active=True):
        return mi.Spectrum(_sh.sh_eval(data, mi.Array3f(n_w), clamp=True))


class IrradianceMap(Off):
    """``irradiance_map``: a cube map of E(n), ``irradiance_res`` texels per
    face side (shading.realtime.ibl.cubemap.irradiance_map)."""
    deterministic = True

    def key(self, s):
        return ("irradiance_map", s.irradiance_res)

    def precompute(self, radiance, s):
        return _cubemap.irradiance_map(radiance, res=s.irradiance_res, like=mi.Float)

    def attached(self, data, radiance, s):
        return _cubemap.irradiance_attached(data, radiance, like=mi.Float)

    def irradiance(self, data, n_w, active=True):
        return mi.Spectrum(data.lookup(mi.Array3f(n_w), active))


class SplitSum(Off):
    """``split_sum``: the prefiltered map (shading.realtime.ibl.cubemap.prefilter_map,
    ``prefilter_res``, ``prefilter_samples``)."""
    deterministic = True

    def key(self, s):
        return ("split_sum", s.prefilter_res, s.prefilter_samples)

    def precompute(self, radiance, s):
        return _cubemap.prefilter_map(radiance, res=s.prefilter_res,
                                      samples=s.prefilter_samples, like=mi.Float)

    def attached(self, data, radiance, s):
        return _cubemap.prefilter_attached(data, radiance, like=mi.Float)


#: The ``ibl_diffuse`` and ``ibl_specular`` methods (the settings' choices
#: come from here, in this order).
DIFFUSE = {"sh": ShIrradiance(), "irradiance_map": IrradianceMap(), "mc": MonteCarlo(),
           "none": Off()}
SPECULAR = {"split_sum": SplitSum(), "mc": MonteCarlo(), "none": Off()}


# ---------------------------------------------------------------------------
# Precomputation
# ---------------------------------------------------------------------------

def settings_key(s) -> tuple:
    """What the precomputed data depend on besides the environment: the
    keys of the deterministic methods chosen."""
    keys = [DIFFUSE[s.ibl_diffuse].key(s), SPECULAR[s.ibl_specular].key(s)]
    return tuple(k for k in keys if k is not None)


def _jit_leaves(v):
    """The flat Dr.Jit arrays that make up the value ``v`` (a tensor's
    storage, a vector's or matrix's components, a transform's matrix), or
    None when ``v`` holds no Dr.Jit array of a JIT backend."""
    if isinstance(v, mi.Transform4f) or (hasattr(mi, "AffineTransform4f")
                                         and isinstance(v, mi.AffineTransform4f)):
        v = v.matrix
    if not dr.is_array_v(v) or not dr.is_jit_v(v):
        return None
    if dr.is_tensor_v(v):
        return [v.array]
    if dr.depth_v(v) == 1:
        return [v]
    out = []
    for c in v:
        out += _jit_leaves(c)
    return out


class Fingerprint:
    """Which values a Mitsuba object's parameters hold, without reading
    them: each Dr.Jit array by the indices of its variables, anything else
    by its bytes.  It holds the arrays it names, so that no index it records
    can be reused while it lives; a parameter changed through
    ``mi.traverse(obj)`` (assigned, or written in place: copy on write, the
    fingerprint being a second reference) is a new variable, so a new
    fingerprint.  Equal fingerprints mean equal values; unequal ones may
    still hold equal values (the integrator then compares :func:`digest`s,
    which read every texel)."""

    def __init__(self, obj):
        self._held, key = [], []
        params = mi.traverse(obj)
        for name in sorted(params.keys()):
            v = params[name]
            leaves = _jit_leaves(v)
            if leaves is None:
                key.append((name, _value_bytes(v)))
            else:
                self._held += leaves
                key.append((name, tuple((a.index, dr.width(a)) for a in leaves)))
        self.key = tuple(key)

    def __eq__(self, other):
        return isinstance(other, Fingerprint) and self.key == other.key

    def __hash__(self):
        return hash(self.key)


def _value_bytes(v) -> bytes:
    """A parameter value's bytes (a transform's matrix as float64; an array
    in its own dtype: a float32 texture hashes as such)."""
    try:
        if isinstance(v, (mi.ScalarTransform4f, mi.Transform4f)):
            a = np.asarray(v.matrix, dtype=np.float64)
        elif hasattr(mi, "ScalarAffineTransform4f") and isinstance(
                v, (mi.ScalarAffineTransform4f, mi.AffineTransform4f)):
            a = np.asarray(v.matrix, dtype=np.float64)
        else:
            a = np.asarray(v)
    except Exception:
        a = np.frombuffer(str(v).encode(), dtype=np.uint8)
    return np.ascontiguousarray(a).tobytes()


def digest(obj) -> str:
    """Hash of every numeric parameter value of a Mitsuba object (its
    traverse()), the cache key of the precomputed environment."""
    h = hashlib.sha1()
    params = mi.traverse(obj)
    for key in sorted(params.keys()):
        h.update(key.encode())
        h.update(_value_bytes(params[key]))
    return h.hexdigest()


def environment_radiance(env):
    """The ``radiance`` callable of shading.realtime.ibl.sh / shading.realtime.ibl.cubemap for an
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


def environment_radiance_ad(env):
    """:func:`environment_radiance` attached: the emitter's ``eval`` with
    its parameters' gradients (the texels, the scale)."""
    def radiance(omega):
        si = dr.zeros(mi.SurfaceInteraction3f, dr.width(omega))
        si.wi = -mi.Vector3f(omega)
        return mi.Array3f(env.eval(si))
    return radiance


def needs_gradients(env) -> bool:
    """Whether a parameter of the environment emitter is tracked by AD."""
    params = mi.traverse(env)
    return any(dr.is_array_v(params[k]) and dr.grad_enabled(params[k]) for k in params.keys())


def attached(cache: dict, s, env) -> dict:
    """The precomputed data of :func:`precompute` with the gradients of
    the environment's parameters: each deterministic method's lookups read
    the same values, and their derivative is the precompute's (it is
    linear in the radiance: the projection, the irradiance quadrature, the
    prefilter), taken by running it again in Dr.Jit under AD.  Called
    inside an AD render (render_forward, render_backward) when
    :func:`needs_gradients`: so gradients reach the environment's texels
    and scale through sh, irradiance_map and split_sum, as through mc."""
    radiance = environment_radiance_ad(env)
    out = dict(cache)
    for part, method in (("diffuse", DIFFUSE[s.ibl_diffuse]), ("specular", SPECULAR[s.ibl_specular])):
        if method.deterministic and part in cache:
            out[part] = method.attached(cache[part], radiance, s)
    return out


def precompute(s, env) -> dict:
    """The deterministic methods' data of environment ``env``:
    {'diffuse': ..., 'specular': ...} (only those chosen)."""
    radiance = environment_radiance(env)
    cache = {}
    with dr.suspend_grad():
        # like=mi.Float: the maps live on the variant's backend (the math's
        # default, drjit.auto, would pick CUDA on a GPU machine even under
        # llvm_ad_rgb)
        for part, method in (("diffuse", DIFFUSE[s.ibl_diffuse]),
                             ("specular", SPECULAR[s.ibl_specular])):
            if method.deterministic:
                cache[part] = method.precompute(radiance, s)
        dr.eval()
        dr.sync_thread()
    return cache


# ---------------------------------------------------------------------------
# The part
# ---------------------------------------------------------------------------

def shade(g, si, env, occ=1.0):
    """The environment's light at the shading point ``si``: Monte Carlo for
    the ``mc`` parts and the BSDFs no adapter models, the deterministic
    methods through each material's adapter, times the ambient occlusion
    ``occ`` (the approximations have no visibility of their own)."""
    s = g.settings
    diffuse, specular = DIFFUSE[s.ibl_diffuse], SPECULAR[s.ibl_specular]
    valid, mats = g.valid, g.materials
    out = dr.zeros(mi.Spectrum, dr.width(valid))
    from plugins.integrators.deferred.materials import MODEL_OTHER
    other = mats.has(MODEL_OTHER)
    is_other = mats.where(lambda k: k == MODEL_OTHER)

    # -------- Monte Carlo parts: one pass for the approximated materials
    # with their mc lobes, one for other BSDFs (whole BSDF).
    passes = []
    mc_diff, mc_spec = diffuse.monte_carlo, specular.monte_carlo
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
        out += env_mc(g, si, mask, lobes, env)

    approximated = any(k != MODEL_OTHER for k in mats.models)
    if not approximated or not (diffuse.deterministic or specular.deterministic):
        return out

    # ---------------- Deterministic approximations (per material model)
    def irradiance(n_w, v_w, front):
        return diffuse.irradiance(g.env_cache["diffuse"], n_w, front)
    pref = g.env_cache.get("specular") if specular.deterministic else None

    def approximated_light(si):
        return adapter_light(g, si, irradiance if diffuse.deterministic else None, pref, occ)

    if not g.nested:
        return out + approximated_light(si)
    # Primal frames not shaded per pixel: a symbolic conditional on the
    # lanes with a surface, so that Dr.Jit's LLVM backend skips the SIMD
    # packets of background (most of an asset's frame) instead of computing
    # them masked; the same values.  (Nothing in here evaluates eagerly: no
    # host reads.)
    return out + dr.if_stmt((si,), valid, lambda si: approximated_light(si),
                            lambda si: dr.zeros(mi.Spectrum, dr.width(valid)),
                            mode="symbolic", label="deferred environment")


def adapter_light(g, si, irradiance=None, pref=None, occ=1.0):
    """The light every approximated material model makes of an irradiance
    and a prefiltered radiance, through its adapter (the environment's,
    and the indirect probes', whose light enters the same way):
    ``irradiance(n_w, v_w, front)`` the irradiance at the shading normal
    (None: no diffuse part), ``pref`` the prefiltered map (None: no
    specular part); the diffuse part times the ambient occlusion ``occ``,
    the specular part times the specular occlusion
    (``specular_occlusion``: lagarde, Lagarde & de Rousiers 2014's from
    occ, n.v and the roughness; ao: occ itself; none)."""
    valid, mats = g.valid, g.materials
    n_w = si.sh_frame.n
    mu = mi.Frame3f.cos_theta(si.wi)
    v_w = si.to_world(si.wi)
    r_w = dr.normalize(2.0 * mu * n_w - v_w)           # mirror direction of v about n
    front = valid & (mu > 0)
    E = irradiance(n_w, v_w, front) if irradiance is not None else None
    light = dr.zeros(mi.Spectrum, dr.width(valid))
    occluded = g.settings.ao != "none" and not (isinstance(occ, (int, float)) and occ == 1.0)
    so = g.settings.specular_occlusion
    for key, i, ad in mats.adapters():
        if not ad.approximated:
            continue
        m = front & (mats.mid == i)
        diff, spec, rough = ad.environment(g, si, m, mu, E, pref, r_w)
        total = dr.zeros(mi.Spectrum, dr.width(valid))
        if diff is not None:
            total += diff * occ
        if spec is not None:
            if occluded and so == "lagarde" and rough is not None:
                spec = spec * specular_occlusion_lagarde(mu, occ, dr.square(rough))
            elif occluded and so == "ao":
                spec = spec * occ
            total += spec
        light += dr.select(m, finite(total), 0.0)
    return light


def env_mc(g, si, mask, lobes, env):
    """Direct lighting by the environment, env_samples per hit: emitter
    sampling and BSDF sampling with the power heuristic, shadow rays
    (path_ref's estimator at max_depth 2, for the environment alone), the
    BSDF restricted to ``lobes`` (None: all)."""
    scene, sampler = g.scene, g.sampler
    n = g.settings.env_samples
    ctx = mi.BSDFContext()
    if lobes is not None:
        ctx.type_mask = int(lobes)
    si, act, src, j = g.replicated(si, mask, n)
    bsdf = si.bsdf()
    # in bounds: src < w, the sampler's wavefront width
    shift_em = dr.gather(mi.Point2f, sampler.next_2d(), src)
    shift_b2 = dr.gather(mi.Point2f, sampler.next_2d(), src)    # in bounds: as above
    shift_b1 = dr.gather(mi.Float, sampler.next_1d(), src)      # in bounds: as above
    u_em = mi.Point2f(*lattice((shift_em.x, shift_em.y), j, (1.0 / n, LATTICE_G2)))
    u_b2 = mi.Point2f(*lattice((shift_b2.x, shift_b2.y), j, (1.0 / n, LATTICE_G3)))
    u_b1 = lattice((shift_b1,), j, (LATTICE_G1,))[0]

    # ---------------------------- Emitter sampling --------------------------
    ds, w_em = env.sample_direction(si, u_em, act)
    act_em = act & (ds.pdf != 0)
    if g.ad:
        val = env.eval_direction(si, ds, act_em)
        inv_pdf = dr.select(ds.pdf != 0, dr.rcp(dr.select(ds.pdf != 0,
                                                           dr.detach(ds.pdf), 1.0)), 0.0)
        w_em = dr.replace_grad(w_em, val * inv_pdf)
    wo = si.to_local(ds.d)
    f_em, pdf_b = standin_eval_pdf(g, ctx, si, bsdf, wo, act_em)
    c_em = finite(f_em * w_em * mis_weight_power(ds.pdf, pdf_b))
    test = act_em & (dr.max(dr.detach(c_em)) > 0)
    c_em = dr.select(test & ~scene.ray_test(si.spawn_ray(ds.d), test), c_em, 0.0)

    # ----------------------------- BSDF sampling ----------------------------
    bs, w_b = standin_sample(g, ctx, si, bsdf, u_b1, u_b2, act)
    act_b = act & (bs.pdf > 0) & (dr.max(dr.detach(w_b)) > 0)
    if g.ad:
        from plugins.integrators.deferred.materials import MODEL_SUBSURFACE
        f_b = standin_eval_pdf(g, ctx, si, bsdf, bs.wo, act_b)[0] \
            if g.materials.has(MODEL_SUBSURFACE) else bsdf.eval(ctx, si, bs.wo, act_b)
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
    return block_mean(mi.Spectrum, total, n)
