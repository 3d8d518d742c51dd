"""Generic measurements every BSDF must pass (STYLE.md habits 8-11): chi-square
of the sampler, eval_pdf / sample-weight consistency, directional albedo,
reciprocity and NaN/Inf scans, in the local frame.  Shared by the test suite
(tests/bsdf_checks.py re-exports it), the bench's stability maps and the
BRDF explorer.

Each helper returns measurements; the caller decides what to assert, so a
failure message shows numbers.  All random numbers come from numpy
generators with explicit seeds.

Typical use::

    from shading.tools.checks import chi2
    ok, msg = chi2({'type': 'pbr', 'roughness': 0.3}, cos_theta_i=0.2)
    assert ok, msg
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np


# ----------------------------------------------------------------- directions

def incident(cos_theta: float, phi: float = 0.0) -> mi.ScalarVector3f:
    """A unit local direction with the given cos(theta) and azimuth."""
    s = float(np.sqrt(max(0.0, 1.0 - cos_theta * cos_theta)))
    return mi.ScalarVector3f(s * np.cos(phi), s * np.sin(phi), cos_theta)


def sphere_directions(n: int, seed: int, upper_only: bool = False) -> np.ndarray:
    """``n`` directions uniform on the sphere (or the upper hemisphere), as
    an (n, 3) float64 array; the first k of them do not depend on n."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if upper_only:
        v[:, 2] = np.abs(v[:, 2])
    return v


def vector3f(v: np.ndarray) -> mi.Vector3f:
    """An (n, 3) array as a Dr.Jit vector of width n."""
    return mi.Vector3f(v[:, 0], v[:, 1], v[:, 2])


def random_directions(n: int, seed: int, upper_only: bool = False) -> mi.Vector3f:
    """:func:`sphere_directions` as a Dr.Jit vector."""
    return vector3f(sphere_directions(n, seed, upper_only))


def surface_interaction(wi, n: int, uv=(0.5, 0.5)) -> mi.SurfaceInteraction3f:
    """A surface interaction at the origin with local frame = world frame;
    ``wi`` is one direction (broadcast to the n lanes) or n of them.

    The broadcast is done here, once: a one-lane wi would keep everything
    computed from it one lane wide, and reverse-mode AD answers every later
    broadcast with a horizontal reduction evaluated as a kernel of its own
    (the tabulated Kulla-Conty gradient check compiled 202 of them, 30 s
    cold, for 256 lanes)."""
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = (wi if isinstance(wi, mi.Vector3f) else mi.Vector3f(wi)) + dr.zeros(mi.Vector3f, n)
    si.uv = mi.Point2f(*uv)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1))
    si.dp_du = mi.Vector3f(1, 0, 0)
    si.dp_dv = mi.Vector3f(0, 1, 0)
    return si


def uniforms(n: int, seed: int, dims: int = 3) -> np.ndarray:
    """(n, dims) float32 uniforms in [0, 1); the first k rows do not
    depend on n."""
    return np.random.default_rng(seed).random((n, dims)).astype(np.float32)


def sample_uniforms(n: int, seed: int):
    """The (sample1, sample2) arguments of ``BSDF.sample`` for n lanes."""
    u = uniforms(n, seed)
    return mi.Float(u[:, 0]), mi.Point2f(u[:, 1], u[:, 2])


def receiver_interaction(p: np.ndarray, normal) -> mi.SurfaceInteraction3f:
    """Surface interactions at the (n, 3) points ``p`` facing ``normal``
    (one direction for every lane): the receivers of an emitter's
    ``sample_direction``."""
    it = dr.zeros(mi.SurfaceInteraction3f, p.shape[0])
    it.p = mi.Point3f(p[:, 0], p[:, 1], p[:, 2])
    normal = [float(x) for x in normal]
    it.n = mi.Normal3f(*normal)
    it.sh_frame = mi.Frame3f(mi.Vector3f(*normal))
    return it


def count_nonfinite(x) -> int:
    """Number of NaN/Inf components of a Dr.Jit value (detached)."""
    return int(np.sum(~np.isfinite(np.array(dr.detach(x)))))


def enable_grads(obj, prefixes=None):
    """``(params, keys)``: ``mi.traverse(obj)`` with gradients enabled on
    the keys starting with one of ``prefixes``, or (None) on every
    differentiable floating-point parameter."""
    params = mi.traverse(obj)
    keys = []
    for k in params.keys():
        if prefixes is not None:
            if any(k.startswith(g) for g in prefixes):
                keys.append(k)
            continue
        try:
            if not (params.flags(k) & mi.ParamFlags.NonDifferentiable.value) and \
                    dr.is_diff_v(params[k]) and dr.is_float_v(params[k]):
                keys.append(k)
        except Exception:  # not a Dr.Jit value
            continue
    for k in keys:
        dr.enable_grad(params[k])
    params.update()
    return params, keys


def np3(x) -> np.ndarray:
    """A Dr.Jit colour / vector of width n as an (n, 3) float64 numpy array
    (a monochrome spectrum as (n, 1))."""
    a = np.array(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.shape[0] == 3 and a.shape[-1] != 3:
        a = a.T
    return a


# ----------------------------------------------------------------- chi-square

def chi2(bsdf: dict, cos_theta_i: float, phi_i: float = 0.0, sample_count: int = 200_000,
         res: int = 51, seed: int = 0, significance_level: float = 0.01, ires: int = 4):
    """Mitsuba's chi-square test of ``sample`` against ``pdf`` for the BSDF
    described by ``bsdf`` (a load_dict dict), seen from the given incident
    direction.  Sharp lobes need a finer pdf quadrature per histogram cell
    (``ires``, e.g. 16).  Returns ``(passed, messages)``."""
    from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

    sample_func, pdf_func = BSDFAdapter(bsdf["type"], bsdf, wi=incident(cos_theta_i, phi_i))
    test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample_func, pdf_func=pdf_func,
                         sample_dim=3, sample_count=sample_count, res=res, ires=ires, seed=seed)
    passed = test.run(significance_level=significance_level, quiet=True)
    return bool(passed), test.messages


# -------------------------------------------------------------- consistency

def eval_pdf_mismatch(bsdf, wi, n: int = 4096, seed: int = 1) -> tuple[float, float]:
    """Largest |eval_pdf - (eval, pdf)|, relative to the values' scale, over
    random outgoing directions (both hemispheres).  Returns (value, pdf)."""
    ctx = mi.BSDFContext()
    si = surface_interaction(wi, n)
    wo = random_directions(n, seed)
    f, p = bsdf.eval(ctx, si, wo), bsdf.pdf(ctx, si, wo)
    f2, p2 = bsdf.eval_pdf(ctx, si, wo)
    f, f2 = np3(f), np3(f2)
    p, p2 = np.array(p), np.array(p2)
    df = np.max(np.abs(f - f2)) / max(1e-6, np.max(np.abs(f)))
    dp = np.max(np.abs(p - p2)) / max(1e-6, np.max(np.abs(p)))
    return float(df), float(dp)


def sample_weight_mismatch(bsdf, wi, n: int = 4096, seed: int = 2) -> dict:
    """Compare ``sample``'s weight and pdf with ``eval(wo)/pdf(wo)`` and
    ``pdf(wo)`` at the sampled directions.  Returns the largest relative
    differences and the fraction of valid samples."""
    ctx = mi.BSDFContext()
    si = surface_interaction(wi, n)
    u1, u2 = sample_uniforms(n, seed)
    bs, weight = bsdf.sample(ctx, si, u1, u2)
    f, p = bsdf.eval_pdf(ctx, si, bs.wo)
    valid = np.array(bs.pdf) > 0
    w, f, p, bp = np3(weight)[valid], np3(f)[valid], np.array(p)[valid], np.array(bs.pdf)[valid]
    expected = f / np.maximum(p, 1e-30)[:, None]
    scale = np.maximum(np.abs(expected), 1e-3)
    return {
        "weight": float(np.max(np.abs(w - expected) / scale)) if valid.any() else 0.0,
        "pdf": float(np.max(np.abs(bp - p) / np.maximum(p, 1e-3))) if valid.any() else 0.0,
        "valid_fraction": float(valid.mean()),
    }


# ---------------------------------------------------------------- energy

def directional_albedo(bsdf, cos_theta_i: float, n: int = 1 << 18, seed: int = 3,
                       method: str = "uniform"):
    """Directional albedo a(wi) = ∫ f(wi, wo) cos(theta_o) dwo per channel,
    with its standard error.

    ``method='uniform'`` samples wo uniformly on the upper hemisphere (pdf
    1/2π) and uses only ``eval``: independent of the BSDF's own sampler.
    ``method='sample'`` averages the BSDF's sample weights."""
    si = surface_interaction(incident(cos_theta_i), n)
    if method == "uniform":
        u = uniforms(n, seed, 2)
        est = uniform_albedo_estimates(bsdf, si, mi.Point2f(u[:, 0], u[:, 1]))
    else:
        est, _ = sampled_albedo_estimates(bsdf, si, *sample_uniforms(n, seed))
    return est.mean(axis=0), est.std(axis=0) / np.sqrt(n)


def uniform_albedo_estimates(bsdf, si, u2) -> np.ndarray:
    """Per-lane estimates (n, C) of the directional albedo from ``eval``
    alone: 2π f cos at wo uniform on the upper hemisphere (from ``u2``)."""
    wo = mi.warp.square_to_uniform_hemisphere(u2)
    return np3(bsdf.eval(mi.BSDFContext(), si, wo)) * (2.0 * np.pi)


def sampled_albedo_estimates(bsdf, si, u1, u2):
    """Per-lane estimates (n, C) of the directional albedo by the BSDF's own
    sampling (its sample weights), and the ``BSDFSample``."""
    bs, weight = bsdf.sample(mi.BSDFContext(), si, u1, u2)
    return np3(weight), bs


# ---------------------------------------------------------------- reciprocity

def reciprocity_error(bsdf, n: int = 4096, seed: int = 4) -> float:
    """Largest |f(wi,wo) - f(wo,wi)| relative to the larger of the two, with
    f = eval / cos(theta_o) (eval includes the cosine of wo), over random
    pairs in the upper hemisphere."""
    ctx = mi.BSDFContext()
    wi = random_directions(n, seed, upper_only=True)
    wo = random_directions(n, seed + 1, upper_only=True)
    f_io = np3(bsdf.eval(ctx, surface_interaction(wi, n), wo)) / np.array(wo.z)[:, None]
    f_oi = np3(bsdf.eval(ctx, surface_interaction(wo, n), wi)) / np.array(wi.z)[:, None]
    scale = np.maximum(np.maximum(np.abs(f_io), np.abs(f_oi)), 1e-4)
    return float(np.max(np.abs(f_io - f_oi) / scale))


# ---------------------------------------------------------------- stability

def stability_directions(min_cos: float = 1e-6) -> tuple[mi.Vector3f, mi.Vector3f]:
    """All pairs from a set of directions that includes the pole, grazing
    angles down to ``min_cos``, the exact horizon and below-horizon ones."""
    cos_values = [1.0, 0.7, 0.3, 1e-2, 1e-4, min_cos, 0.0, -1e-6, -0.5, -1.0]
    dirs = [np.array(incident(c, phi)) for c in cos_values for phi in (0.0, 1.3, 3.0)]
    dirs.append(np.array([1.0, 0.0, 0.0]))  # exactly tangent
    a = np.array([[*d1] for d1 in dirs for _ in dirs])
    b = np.array([[*d2] for _ in dirs for d2 in dirs])
    return mi.Vector3f(a[:, 0], a[:, 1], a[:, 2]), mi.Vector3f(b[:, 0], b[:, 1], b[:, 2])


def nonfinite_counts(bsdf_dict: dict, grad_keys=(), min_cos: float = 1e-6, seed: int = 5) -> dict:
    """Count NaN/Inf in eval, pdf, sample (direction, weight, pdf) and in
    reverse-mode gradients of their sum with respect to each traversed
    parameter in ``grad_keys``, over :func:`stability_directions`."""
    bsdf = mi.load_dict(bsdf_dict)
    params, keys = enable_grads(bsdf, tuple(grad_keys))
    ctx = mi.BSDFContext()
    wi, wo = stability_directions(min_cos)
    n = dr.width(wi)
    si = surface_interaction(wi, n)
    f = bsdf.eval(ctx, si, wo)
    p = bsdf.pdf(ctx, si, wo)
    f2, p2 = bsdf.eval_pdf(ctx, si, wo)
    u1, u2 = sample_uniforms(n, seed)
    bs, w = bsdf.sample(ctx, si, u1, u2)
    counts = {}
    for name, v in (("eval", f), ("pdf", p), ("eval_pdf.value", f2), ("eval_pdf.pdf", p2),
                    ("sample.wo", bs.wo), ("sample.weight", w), ("sample.pdf", bs.pdf)):
        counts[name] = count_nonfinite(v)
    if keys:
        loss = dr.sum(dr.sum(f)) + dr.sum(p) + dr.sum(dr.sum(w)) + dr.sum(dr.sum(f2)) + dr.sum(p2)
        dr.backward(loss)
        for k in keys:
            counts["grad " + k] = count_nonfinite(dr.grad(params[k]))
    return counts


# ---------------------------------------------------------------- gradients

def eval_gradient_and_fd(bsdf_dict: dict, key: str, n: int = 512, seeds=(61, 62),
                         h: float = 1e-3) -> tuple[float, float]:
    """Reverse-mode derivative of L = sum(eval(wi, wo)) over ``n`` random
    upper-hemisphere pairs with respect to the traversed parameter ``key``
    (summed over its channels), and the central finite difference of L with
    step ``h`` on every channel at once.  Returns ``(gradient, fd)``."""
    wi = random_directions(n, seeds[0], upper_only=True)
    wo = random_directions(n, seeds[1], upper_only=True)
    ctx = mi.BSDFContext()

    def loss(bsdf):
        return dr.sum(dr.sum(bsdf.eval(ctx, surface_interaction(wi, n), wo)))

    bsdf = mi.load_dict(bsdf_dict)
    params = mi.traverse(bsdf)
    v0 = params[key]
    kind = type(v0)
    v0 = np.array(v0).ravel()
    dr.enable_grad(params[key])
    params.update()
    dr.backward(loss(bsdf))
    g = float(np.array(dr.grad(params[key])).sum())
    vals = []
    for s in (+1, -1):
        b2 = mi.load_dict(bsdf_dict)
        p2 = mi.traverse(b2)
        p2[key] = kind(*[float(x) for x in v0 + s * h]) if v0.size > 1 else kind(float(v0[0] + s * h))
        p2.update()
        vals.append(float(np.array(loss(b2)).ravel()[0]))
    return g, (vals[0] - vals[1]) / (2 * h)
