"""Warps from the unit square to directions, in pure Dr.Jit.

Papers:
- Shirley & Chiu 1997, "A Low Distortion Map Between Disk and Square",
  Journal of Graphics Tools 2(3): the concentric map (Sec. 3).
- Malley 1880, as in Pharr, Jakob & Humphreys 2016, "Physically Based
  Rendering" 3rd ed., Sec. 13.6.3: a uniform disk point lifted to the
  hemisphere is cosine distributed, p(w) = cos(theta) / pi.

These are the math modules' own samplers, so that a formula that samples
runs without Mitsuba; they compute the same maps as Mitsuba's
``mi.warp.square_to_uniform_disk_concentric`` and
``mi.warp.square_to_cosine_hemisphere`` (tests/test_math_layer.py compares
them), which keeps a plugin's samples identical to Mitsuba's built-ins
that use those maps (``lambert`` against ``diffuse``).
"""
import drjit as dr

from .arrays import backend


def square_to_disk_concentric(u):
    """Concentric map of [0, 1)^2 onto the unit disk.

    Ref: Shirley & Chiu 1997, Sec. 3: with (a, b) = 2u - 1, the wedge
    |a| > |b| maps to radius r = a, angle phi = (pi/4) b/a; the wedge
    |a| <= |b| to r = b, phi = pi/2 - (pi/4) a/b.  Area preserving: a
    uniform u gives a uniform point on the disk.

    u: Dr.Jit 2-vector in [0, 1]^2.  Returns a 2-vector of u's backend
    (the centre, with phi = 0, for u = (1/2, 1/2)).
    """
    a = 2.0 * u.x - 1.0
    b = 2.0 * u.y - 1.0
    wedge_b = dr.abs(a) < dr.abs(b)
    r = dr.select(wedge_b, b, a)
    t = dr.select(wedge_b, a, b)
    phi = (0.25 * dr.pi) * t / dr.select(r == 0, 1.0, r)
    phi = dr.select(wedge_b, 0.5 * dr.pi - phi, phi)
    phi = dr.select((a == 0) & (b == 0), 0.0, phi)
    s, c = dr.sincos(phi)
    return backend(u).Array2f(r * c, r * s)


def square_to_cosine_hemisphere(u):
    """Cosine-weighted direction on the upper hemisphere (+z).

    Ref: Malley's method (PBR 3rd ed. 13.6.3): the concentric disk point
    (x, y) lifted to z = sqrt(1 - x^2 - y^2); density cos(theta) / pi.

    u: Dr.Jit 2-vector in [0, 1)^2.  Returns a unit 3-vector of u's
    backend with z >= 0 (0 only on the disk's rim).
    """
    p = square_to_disk_concentric(u)
    z = dr.safe_sqrt(1.0 - dr.squared_norm(p))
    return backend(u).Array3f(p.x, p.y, z)


# ---------------------------------------------------------------------------
# A randomly shifted rank-1 lattice (the Monte Carlo samples of one point)
# ---------------------------------------------------------------------------

#: Generators of the R2 sequence (Roberts 2018, "The Unreasonable
#: Effectiveness of Quasirandom Sequences"): 1/phi_2 and 1/phi_2^2, with
#: phi_2 = 1.3247179572... the plastic number (the real root of
#: x^3 = x + 1), the generalised golden ratio of dimension 2.
LATTICE_G2 = 0.7548776662466927
LATTICE_G3 = 0.5698402909980532
#: A third, independent irrational step for a 1-D lattice: sqrt(2) - 1.
LATTICE_G1 = 0.41421356237309515


def lattice(shift, j, generators):
    """Sample ``j`` of a randomly shifted rank-1 lattice: the components
    frac(shift_k + j g_k), one per generator (``shift``: a sequence of
    Floats, one per component, uniform in [0, 1); ``j``: the sample index,
    UInt32 or Float).  With g_0 = 1/n the n samples of a point stratify
    that axis; each sample alone is uniform (the shift is), so an average
    over them is an unbiased estimate.  Returns a list of Floats in [0, 1)."""
    m = backend(*shift)
    fj = m.Float(j)
    out = []
    for s, g in zip(shift, generators):
        x = s + fj * g
        out.append(x - dr.floor(x))
    return out


def hammersley(count: int):
    """Hammersley points (i/N, radical_inverse_2(i)), i < N: numpy (2, N)
    (Hammersley & Handscomb 1964, "Monte Carlo Methods"; Karis 2013 uses the
    same set for the prefiltered map)."""
    import numpy as np
    i = np.arange(count, dtype=np.uint64)
    rev = np.zeros_like(i)
    for b in range(32):
        rev |= ((i >> np.uint64(b)) & np.uint64(1)) << np.uint64(31 - b)
    return np.stack([i / max(count, 1), rev.astype(np.float64) / 2.0 ** 32])
