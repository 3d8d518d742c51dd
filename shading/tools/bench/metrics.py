"""Image error metrics: relative MSE and FLIP.

- relMSE, Ref: Rousselle, Knaus, Zwicker 2011, "Adaptive Sampling and
  Reconstruction using Greedy Error Minimization", Sec. 4:
  relMSE = mean over pixels and channels of (x - r)^2 / (r^2 + eps).
- FLIP, Ref: Andersson et al. 2020, "FLIP: A Difference Evaluator for
  Alternating Images" (NVIDIA's ``flip-evaluator`` package).  We use the
  **LDR** variant on displayed images: each linear image is clipped to
  [0, 1] and sRGB-encoded (IEC 61966-2-1 transfer function), or exposed and
  tone-mapped first (:class:`Display`), the same display transform for
  reference and test, at FLIP's default 67 pixels per
  degree.  LDR-FLIP judges what a viewer of the PNG sees; HDR-FLIP (several
  exposures) would cost several times more per image and the bench images
  stay mostly below 1.
"""
from __future__ import annotations

import os

import numpy as np

from .. import tonemap

#: FLIP (flip-evaluator) runs on OpenMP, whose threads spin after each call
#: by default and then fight Dr.Jit's for the cores: measured on 2 cores, a
#: 16x16 FLIP took 0.15 s that way and 0.3 ms with passive waiting (256x256:
#: 0.20 -> 0.17 s).  Set before flip-evaluator loads libgomp (this module
#: imports it on first use; the bench and ``recommend`` both measure through
#: here); a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

#: Default tolerances: mean LDR-FLIP 0.05 is about where a difference stops
#: being visible side by side on these small images (FLIP's own scale:
#: 0 identical, 1 maximal); relMSE 1e-2 is 10 % RMS relative error.  The
#: bench's report and ``recommend`` both default to them.
DEFAULT_TOL = {"flip": 0.05, "relmse": 1e-2}

#: relMSE regulariser: keeps near-black reference pixels from dominating
#: (the value Rousselle et al. use).
RELMSE_EPS = 1e-2



def _weighted_mean(per_pixel: np.ndarray, weights) -> float:
    """The mean of a per-pixel (H, W[, C]) map, weighted per pixel by
    ``weights`` (H, W; None: unweighted)."""
    if weights is None:
        return float(np.mean(per_pixel))
    w = np.asarray(weights, dtype=np.float64)
    if per_pixel.ndim == 3:
        per_pixel = per_pixel.mean(axis=2)
    if w.shape != per_pixel.shape:
        raise ValueError("weights %s do not match the image %s" % (w.shape, per_pixel.shape))
    total = w.sum()
    if not total > 0:
        raise ValueError("weights: every pixel has weight 0")
    return float((per_pixel * w).sum() / total)


def relmse(image: np.ndarray, reference: np.ndarray, eps: float = RELMSE_EPS,
           weights=None) -> float:
    """Relative mean squared error of ``image`` against ``reference``
    (same shape, linear radiance), over the pixels weighted by ``weights``
    (H, W; e.g. the scene's coverage; None: the whole frame).  Non-finite
    pixels count as infinitely wrong (the result is inf), so a NaN never
    hides in an average."""
    x = np.asarray(image, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if x.shape != r.shape:
        raise ValueError("image %s and reference %s differ in shape" % (x.shape, r.shape))
    if not np.all(np.isfinite(x)):
        return float("inf")
    return _weighted_mean((x - r) ** 2 / (r * r + eps), weights)


# How a viewer sees an image (exposure, tone mapper): tools.tonemap's, the
# one display of the PNG previews, the CLI's options and FLIP.
Display, RAW = tonemap.Display, tonemap.RAW


def to_ldr_srgb(image: np.ndarray, display: Display = RAW) -> np.ndarray:
    """Linear RGB -> display sRGB in [0, 1] as ``display`` shows it (by
    default clip, then the sRGB OETF); non-finite values become 0."""
    from shading.tools import imageio
    return imageio.tonemap(image, display.exposure, display.tonemap).astype(np.float32)


def _rgb(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    return a[:, :, :3]


def flip_available() -> bool:
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def flip(image: np.ndarray, reference: np.ndarray, weights=None,
         display: Display = RAW) -> float:
    """Mean LDR-FLIP error (0 = identical, 1 = maximal) of the images as
    ``display`` shows them, over the pixels weighted by ``weights`` (H, W;
    None: the whole frame); NaN when the ``flip-evaluator`` package is not
    installed."""
    if not flip_available():
        return float("nan")
    error_map, mean = _flip(image, reference, display)
    return mean if weights is None else _weighted_mean(error_map, weights)


def flip_map(image: np.ndarray, reference: np.ndarray, display: Display = RAW) -> np.ndarray:
    """FLIP's per-pixel error (H, W) of the images as ``display`` shows
    them; its mean is :func:`flip`.  Needs ``flip-evaluator``."""
    return _flip(image, reference, display)[0]


def _flip(image, reference, display):
    import flip_evaluator as fl
    ref = np.ascontiguousarray(to_ldr_srgb(_rgb(reference), display))
    test = np.ascontiguousarray(to_ldr_srgb(_rgb(image), display))
    error_map, mean, _ = fl.evaluate(ref, test, "LDR", inputsRGB=True, applyMagma=False,
                                     computeMeanError=True)
    return np.asarray(error_map, dtype=np.float64).reshape(ref.shape[:2]), float(mean)


def pareto_front(points):
    """The points ``(time, error, ...)`` that no other point beats in both
    time and error (faster and at least as accurate), sorted by time (ties:
    the lower error kept); points with a non-finite time or error are left
    out.  The bench's charts and ``recommend``'s part fronts."""
    pts = sorted((p for p in points if np.isfinite(p[0]) and np.isfinite(p[1])),
                 key=lambda p: (p[0], p[1]))
    front, best = [], float("inf")
    for p in pts:
        if p[1] < best:
            front.append(p)
            best = p[1]
    return front


def front_sample(items, time_key: str, error_key: str, points: int) -> list:
    """The ``items`` (dicts) on the front of ``error_key`` against
    ``time_key`` (:func:`pareto_front`), at most ``points`` of them evenly
    along it, fastest first: the points an image page shows."""
    front = [items[i] for _, _, i in pareto_front([(c[time_key], c[error_key], i)
                                                   for i, c in enumerate(items)])]
    if len(front) > points:
        keep = np.unique(np.round(np.linspace(0, len(front) - 1, points)).astype(int))
        front = [front[i] for i in keep]
    return front
