"""Denoised path tracing: a learned denoiser after any render.

The competitor a user would pick for a fast frame: a few path-traced
samples per pixel, then Intel Open Image Denoise (OIDN 2.x, its ``RT``
filter, CPU device; the optional package ``pyoidn``: ``pip install
'shading[denoise]'``), fed the noisy HDR colour and, optionally, two
auxiliary images of the first non-delta hit (:func:`features`): its albedo
and its shading normal.  On CUDA variants Mitsuba's own OptiX denoiser
(``mi.OptixDenoiser``) is used where it exists (written against Mitsuba's
documented API, untested here: no GPU).

**The pixel filter matters.**  OIDN's networks expect each pixel's noise to
be its own: "Weighted pixel sampling (sometimes called *splatting*)
introduces correlation between neighboring pixels, which causes the
denoising to fail (the noise will not be filtered)" (OIDN API
documentation, the ``RT`` filter).  Mitsuba's default reconstruction filter
is a Gaussian splatted over up to 5 x 5 pixels: on ``cornell_pbr`` at 128²,
4 spp, the denoised image then differs from its input by 0.35 % of the mean
and FLIP stays at 0.106; with a box filter the same call brings FLIP from
0.106 to 0.067.  ``render --denoise`` therefore renders with a box filter,
and :func:`denoise` is for box-filtered images.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

#: The extra and the package it installs.
EXTRA = "pip install 'shading[denoise]' (or: pip install pyoidn)"

#: OIDN's quality modes (pyoidn's names).
QUALITIES = ("high", "balanced", "fast")

#: Perfect-specular (delta) bounces followed before the features are read.
MAX_DELTA = 8


class DenoiserUnavailable(ImportError):
    """No denoiser: the optional package pyoidn is not installed (and no
    OptiX denoiser on this variant)."""


def _pyoidn():
    try:
        import pyoidn
    except ImportError:
        raise DenoiserUnavailable("denoising needs the optional package pyoidn (Intel Open "
                                  "Image Denoise): " + EXTRA) from None
    return pyoidn


def _optix():
    """mi.OptixDenoiser on a CUDA variant where Mitsuba has it, else None."""
    import mitsuba as mi
    variant = mi.variant() or ""
    if variant.startswith("cuda") and hasattr(mi, "OptixDenoiser"):
        return mi.OptixDenoiser
    return None


def available() -> bool:
    """Whether :func:`denoise` can run here (pyoidn importable, or the
    OptiX denoiser of a CUDA variant)."""
    try:
        if _optix() is not None:
            return True
    except ImportError:
        pass
    try:
        _pyoidn()
        return True
    except DenoiserUnavailable:
        return False


def backend() -> Optional[str]:
    """'optix', 'oidn' or None."""
    try:
        if _optix() is not None:
            return "optix"
    except ImportError:
        pass
    return "oidn" if available() else None


def splatting_filter(film) -> Optional[str]:
    """The name of ``film``'s reconstruction filter when it splats samples
    into neighbouring pixels (any but a box: the denoiser then leaves the
    noise, module docstring), else None."""
    rf = film.rfilter()
    return None if rf.is_box_filter() else str(rf).split("[")[0].strip()


def _image(value, name: str, shape=None) -> np.ndarray:
    """``value`` (numpy, a Mitsuba TensorXf or Bitmap, anything array-like)
    as a float32 (H, W, C) array, checked."""
    try:
        a = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError("denoise: %s must be an image array (H, W, 3), got %s"
                         % (name, type(value).__name__)) from None
    if a.ndim != 3 or a.shape[2] not in ((3, 4) if shape is None else (3,)) \
            or min(a.shape[:2]) < 1:
        raise ValueError("denoise: %s has shape %s; allowed: (H, W, 3)%s"
                         % (name, a.shape, " or (H, W, 4)" if shape is None else ""))
    if shape is not None and a.shape[:2] != shape:
        raise ValueError("denoise: %s has size %dx%d, the colour %dx%d; they must match"
                         % (name, a.shape[1], a.shape[0], shape[1], shape[0]))
    bad = int(np.count_nonzero(~np.isfinite(a)))
    if bad:
        raise ValueError("denoise: %s has %d non-finite values (NaN or Inf); allowed: finite "
                         "values" % (name, bad))
    return a


def denoise(color, albedo=None, normal=None, *, hdr: bool = True, clean_aux: bool = False,
            quality: str = "high") -> np.ndarray:
    """The denoised image of ``color`` (linear RGB or RGBA, H x W, a
    box-filtered render: module docstring), with the optional auxiliary
    images ``albedo`` (in [0, 1]) and ``normal`` (world-space shading
    normals in [-1, 1]) of :func:`features`.

    - ``hdr``: colour is HDR (radiance, any range >= 0); False for LDR in
      [0, 1]; ``clean_aux``: the auxiliary images are noise-free (leave
      False for :func:`features` at a few spp);
    - ``quality``: 'high' (default), 'balanced' or 'fast'.

    Negative colour values (a negative-lobed reconstruction filter's) are
    clamped to 0; an alpha channel is passed through.  Returns float32
    (H, W, C).  Raises :class:`DenoiserUnavailable` (one line, how to
    install it) without pyoidn, ValueError (naming the parameter) for bad
    input."""
    if quality not in QUALITIES:
        raise ValueError("denoise: quality = %r; allowed: %s" % (quality, ", ".join(QUALITIES)))
    if normal is not None and albedo is None:
        raise ValueError("denoise: normal needs albedo too (OIDN's RT filter takes albedo, "
                         "or albedo and normal)")
    c = _image(color, "color")
    rgb = np.ascontiguousarray(np.maximum(c[..., :3], 0.0))
    aux = {}
    if albedo is not None:
        aux["albedo"] = np.ascontiguousarray(np.clip(_image(albedo, "albedo", c.shape[:2]),
                                                     0.0, 1.0))
    if normal is not None:
        aux["normal"] = np.ascontiguousarray(np.clip(_image(normal, "normal", c.shape[:2]),
                                                     -1.0, 1.0))
    if not hdr:
        rgb = np.clip(rgb, 0.0, 1.0)
    optix = _optix()
    if optix is not None:                       # CUDA variants: untested here (no GPU)
        out = _denoise_optix(optix, rgb, aux)
    else:
        out = _pyoidn().denoise(rgb, aux.get("albedo"), aux.get("normal"), hdr=bool(hdr),
                                clean_aux=bool(clean_aux), quality=quality)
    out = np.maximum(np.asarray(out, dtype=np.float32), 0.0)
    if c.shape[2] == 4:
        out = np.concatenate([out, c[..., 3:]], axis=2)
    return out


def _denoise_optix(OptixDenoiser, rgb, aux):
    """mi.OptixDenoiser (Mitsuba 3.5+'s wrapper of the OptiX AI denoiser):
    the normals in the sensor's frame are not known here, so only colour
    and albedo are passed.  Untested: no GPU on the machines this was
    written on."""
    import mitsuba as mi
    h, w = rgb.shape[:2]
    den = OptixDenoiser(input_size=mi.ScalarVector2u(w, h), albedo="albedo" in aux,
                        normals=False, temporal=False)
    kwargs = {"albedo": mi.TensorXf(aux["albedo"])} if "albedo" in aux else {}
    return np.array(den(mi.TensorXf(rgb), **kwargs))


def features(scene, spp: int = 4, seed: int = 0, sensor=0, max_delta: int = MAX_DELTA):
    """The denoiser's auxiliary images of ``scene``'s camera: per pixel, the
    albedo and the shading normal of the first non-delta hit, averaged over
    ``spp`` camera rays jittered in the pixel (a box filter, as the colour
    must be): (albedo, normal), float32 numpy (H, W, 3).

    Through perfect-specular (delta) surfaces the ray follows the sampled
    delta lobe (up to ``max_delta`` bounces) and the albedo carries its
    weight, as OIDN's documentation recommends for mirrors and glass.  The
    albedo of a non-delta hit is the BSDF sample's weight f cos / pdf (one
    sample per ray: its mean over the pixel's rays estimates the
    directional albedo, for every BSDF, metals included), clamped to [0, 1];
    an emitter seen directly (the environment included) gives its radiance
    clamped to [0, 1] and no normal."""
    import drjit as dr
    import mitsuba as mi
    if isinstance(sensor, int):
        sensor = scene.sensors()[sensor]
    spp = int(spp)
    if spp < 1:
        raise ValueError("features: spp = %d; allowed: an integer >= 1" % spp)
    film = sensor.film()
    w, h = (int(v) for v in film.crop_size())
    n = w * h * spp
    idx = dr.arange(mi.UInt32, n)
    pix = idx // spp if spp > 1 else idx
    sampler = mi.load_dict({"type": "independent", "sample_count": spp})
    sampler.seed(seed, n)
    pos = mi.Vector2f(mi.Float(pix % w), mi.Float(pix // w)) + sampler.next_2d()
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    ray, _ = sensor.sample_ray(sensor.shutter_open(), 0.5,
                               pos * mi.ScalarVector2f(1.0 / w, 1.0 / h), aperture)

    throughput = mi.Spectrum(1.0)
    albedo = dr.zeros(mi.Spectrum, n)
    normal = dr.zeros(mi.Vector3f, n)
    active = mi.Bool(True)
    ctx = mi.BSDFContext()
    for depth in range(max_delta + 1):
        si = scene.ray_intersect(ray, active)
        hit = active & si.is_valid()
        emitter = si.emitter(scene, active)
        seen = active & (emitter != None)             # noqa: E711 (an emitter or the sky)
        Le = dr.clip(mi.Spectrum(emitter.eval(si, seen)), 0.0, 1.0)
        albedo = dr.select(seen, throughput * Le, albedo)
        surface = hit & ~seen
        bsdf = si.bsdf(ray)
        flags = bsdf.flags()
        delta = mi.has_flag(flags, mi.BSDFFlags.Delta) & ~mi.has_flag(flags, mi.BSDFFlags.Smooth)
        bs, weight = bsdf.sample(ctx, si, sampler.next_1d(surface), sampler.next_2d(surface),
                                 surface)
        weight = dr.select(surface & (bs.pdf > 0), mi.Spectrum(weight), 0.0)
        last = depth == max_delta
        final = surface & (~delta | last)
        value = dr.clip(weight, 0.0, 1.0)
        if last:                        # still on a delta lobe: its throughput alone
            value = dr.select(delta, 1.0, value)
        albedo = dr.select(final, throughput * value, albedo)
        normal = dr.select(final, si.sh_frame.n, normal)
        throughput = throughput * weight
        active = surface & delta & (dr.max(weight) > 0)
        if last or not dr.any(active):          # no lane on a mirror or glass: done
            break
        ray = si.spawn_ray(si.to_world(bs.wo))
    if spp > 1:
        albedo = dr.block_sum(albedo, spp) / spp
        normal = dr.block_sum(normal, spp) / spp
    a = np.array(mi.TensorXf(dr.ravel(albedo), shape=(h, w, 3)))
    nrm = np.array(mi.TensorXf(dr.ravel(normal), shape=(h, w, 3)))
    return a.astype(np.float32), nrm.astype(np.float32)
