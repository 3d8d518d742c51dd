"""Real spherical harmonics: basis, projection of an environment, the
clamped-cosine convolution that turns radiance into irradiance, evaluation.

Papers:
- Ramamoorthi & Hanrahan 2001, "An Efficient Representation for Irradiance
  Environment Maps", SIGGRAPH: irradiance as the SH convolution
  E_lm = A_l L_lm (Eq. 7-8) with the clamped-cosine coefficients A_l
  (Eq. 8-9); 9 coefficients (order 2) suffice for diffuse lighting.
- Sloan 2008, "Stupid Spherical Harmonics (SH) Tricks", GDC: the real basis
  written as polynomials in (x, y, z) of a unit vector (Appendix A2).

Basis convention.  Order ``L`` holds the bands l = 0..L, ``sh_count(L) =
(L+1)^2`` functions, at index ``l (l + 1) + m`` for m = -l..l.  For a unit
direction d = (x, y, z), theta measured from +z, phi from +x toward +y:

    Y_l0  = K_l0 P_l(z)
    Y_lm  = sqrt(2) K_lm Pbar_l^m(z) C_m(x, y)      m > 0
    Y_l-m = sqrt(2) K_lm Pbar_l^m(z) S_m(x, y)      m > 0
    K_lm  = sqrt((2l + 1)/(4 pi) (l - m)!/(l + m)!)

with C_m + i S_m = (x + i y)^m = sin^m(theta) e^(i m phi) and
Pbar_l^m = P_l^m / sin^m(theta), a polynomial in z, so that every Y_lm is a
polynomial in (x, y, z) of degree l, for any order.  P_l^m has no
Condon-Shortley phase (Ramamoorthi & Hanrahan's sign: Y_11 = +0.488603 x;
Sloan's table carries (-1)^m); irradiance and evaluation do not depend on the
sign, only the coefficients' signs do.  Derived constants for orders <= 2
(checked in tests/test_sh.py against these closed forms):

    Y_00 = 1/(2 sqrt(pi))            = 0.282095
    Y_1m = sqrt(3/(4 pi)) (y, z, x)  = 0.488603 (y, z, x)         m = -1, 0, 1
    Y_2-2 = sqrt(15/(4 pi)) x y      = 1.092548 x y
    Y_2-1 = sqrt(15/(4 pi)) y z      = 1.092548 y z
    Y_20 = sqrt(5/(16 pi)) (3z^2-1)  = 0.315392 (3 z^2 - 1)
    Y_21 = sqrt(15/(4 pi)) x z       = 1.092548 x z
    Y_22 = sqrt(15/(16 pi)) (x^2-y^2) = 0.546274 (x^2 - y^2)

Quadrature.  :func:`sphere_quadrature` integrates over the sphere with
Gauss-Legendre nodes in z = cos(theta), separately on each hemisphere
(z in [-1, 0] and [0, 1]), times uniform phi.  With ``n`` nodes per
hemisphere and ``4 n`` phi nodes it is exact for every spherical polynomial
of degree <= 2n - 1 on each hemisphere, hence exact (to float rounding) for
the Gram matrix of any order <= n - 1 and for a function that is polynomial
on each hemisphere such as the clamped-cosine sky max(z, 0) (the horizon is a
quadrature boundary, so its kink costs nothing).  For a general environment
the error is that of the function's smoothness; for a lat-long map of
W x H texels, n >= H / 2 puts at least one node per texel row.

Directions here are world directions omega pointing from the surface toward
the environment; ``radiance(omega)`` is the RGB radiance arriving from omega.
"""
from __future__ import annotations

import importlib
import math
import sys

import drjit as dr
import numpy as np

from ... import bounds
from ...arrays import DEFAULT_MODULE, backend

#: Default Gauss-Legendre nodes per hemisphere for sh_project: 64 x 2 z-nodes
#: times 256 phi-nodes = 32768 directions, one or more per texel of a
#: 256 x 128 lat-long environment (its rows are 1.4 degrees apart, the nodes
#: at most 1.4 degrees), exact for SH products up to order 63.
N_PROJECT = 64

#: Largest order evaluated: (L+1)^2 Float arrays per call; the recurrence is
#: stable in float32 far beyond, the limit only bounds kernel size.
ORDER_MAX = 16


def sh_count(order: int) -> int:
    """Number of real SH functions of bands 0..order: (order + 1)^2."""
    return (int(order) + 1) ** 2


def sh_index(l: int, m: int) -> int:
    """Position of Y_lm in the basis lists and coefficient rows: l(l+1)+m."""
    return l * (l + 1) + m


def _order_of(count: int) -> int:
    order = math.isqrt(int(count)) - 1
    if sh_count(order) != count:
        raise ValueError(f"sh: {count} coefficients is not a square (order+1)^2")
    return order


def _check_order(order):
    if int(order) != order or not 0 <= order <= ORDER_MAX:
        raise ValueError(f"sh: order must be an integer in [0, {ORDER_MAX}], got {order!r}")
    return int(order)


def _module(like):
    """The Dr.Jit module of ``like``: a module itself, an array's or array
    type's backend, or drjit.auto.ad (shading.arrays.DEFAULT_MODULE) for None."""
    if like is None:
        return importlib.import_module(DEFAULT_MODULE)
    if isinstance(like, type) and dr.is_jit_v(like):     # a type: mi.Float, Array3f
        return sys.modules[dr.leaf_t(like).__module__]
    if hasattr(like, "Float") and hasattr(like, "Array3f"):
        return like
    return backend(like)


def k_lm(l: int, m: int) -> float:
    """Normalisation K_lm = sqrt((2l+1)/(4 pi) (l-|m|)!/(l+|m|)!).

    Ref: Sloan 2008, "Stupid SH Tricks", Eq. (4) (any text on the real
    basis); makes ∫ Y_lm^2 dω = 1 with the sqrt(2) of m != 0.
    """
    m = abs(m)
    return math.sqrt((2 * l + 1) / (4.0 * math.pi)
                     * math.factorial(l - m) / math.factorial(l + m))


def sh_basis(order, d):
    """The real orthonormal SH basis Y_lm(d), l <= order, as a list.

    Ref: Sloan 2008, "Stupid Spherical Harmonics (SH) Tricks", Appendix A2:
    each Y_lm as a polynomial in (x, y, z).  Built here by the recurrences
    (no Condon-Shortley phase, see the module docstring)
        Pbar_m^m = (2m - 1)!!,   Pbar_{m+1}^m = (2m + 1) z Pbar_m^m,
        (l - m) Pbar_l^m = (2l - 1) z Pbar_{l-1}^m - (l + m - 1) Pbar_{l-2}^m,
        C_m = x C_{m-1} - y S_{m-1},   S_m = x S_{m-1} + y C_{m-1},
    which are polynomials: no angle, no division by sin(theta), exact at the
    poles.

    Args:
        order: highest band, integer in [0, ORDER_MAX].
        d: unit Dr.Jit 3-vector (any backend, any width).
    Returns:
        list of sh_count(order) Float arrays of d's backend, index l(l+1)+m.
    """
    order = _check_order(order)
    x, y, z = d.x, d.y, d.z
    out = [None] * sh_count(order)
    c_m, s_m = dr.ones(type(x), dr.width(x)), dr.zeros(type(x), dr.width(x))
    p_mm = 1.0  # (2m-1)!!
    for m in range(order + 1):
        if m > 0:
            c_m, s_m = x * c_m - y * s_m, x * s_m + y * c_m
            p_mm *= 2 * m - 1
        p_prev, p = None, p_mm                        # Pbar_{l-1}^m, Pbar_l^m at l = m
        for l in range(m, order + 1):
            if l == m + 1:
                p_prev, p = p, (2 * m + 1) * z * p
            elif l > m + 1:
                p_prev, p = p, ((2 * l - 1) * z * p - (l + m - 1) * p_prev) / (l - m)
            k = k_lm(l, m)
            if m == 0:
                out[sh_index(l, 0)] = k * p + dr.zeros(type(x), dr.width(x))
            else:
                out[sh_index(l, m)] = (math.sqrt(2.0) * k) * p * c_m
                out[sh_index(l, -m)] = (math.sqrt(2.0) * k) * p * s_m
    return out


def sphere_quadrature(n: int, like=None):
    """Deterministic quadrature over the unit sphere: (directions, weights).

    Gauss-Legendre in z = cos(theta) on [-1, 0] and on [0, 1], n nodes each
    (numpy.polynomial.legendre.leggauss), times 4n uniform phi nodes at
    phi_j = 2 pi (j + 1/2)/(4n).  Exact for spherical polynomials of degree
    <= 2n - 1 on each hemisphere (see the module docstring); weights sum to
    4 pi.

    Args:
        n: nodes per hemisphere in z, >= 1.
        like: a Dr.Jit module or array whose backend the directions use
            (default drjit.auto.ad).
    Returns:
        (Array3f of 8 n^2 unit directions, numpy float64 weights in sr).
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"sphere_quadrature: n must be >= 1, got {n}")
    t, w = np.polynomial.legendre.leggauss(n)
    z = np.concatenate([0.5 * (t - 1.0), 0.5 * (t + 1.0)])
    wz = np.concatenate([0.5 * w, 0.5 * w])
    n_phi = 4 * n
    phi = 2.0 * np.pi * (np.arange(n_phi) + 0.5) / n_phi
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    r = np.sqrt(np.maximum(1.0 - zz * zz, 0.0))
    dirs = np.stack([r * np.cos(pp), r * np.sin(pp), zz]).reshape(3, -1)
    weights = (wz[:, None] * (2.0 * np.pi / n_phi) * np.ones_like(pp)).reshape(-1)
    m = _module(like)
    return m.Array3f(*(m.Float(c) for c in dirs)), weights


#: Sub-samples per quadrature cell side (in cos theta and phi) when the
#: radiance is read for a projection: each node then carries the mean of
#: L over its cell, not L at one point, so an environment with a feature
#: smaller than the node spacing (a sun against ~2.8 degree cells at
#: n = 32) keeps its power instead of aliasing: reading L at the nodes gave
#: +23 % irradiance at sunlit normals of the sky; a 2-degree-radius disc
#: (a sun blurred over a few envmap texels) now comes out within 1.8 % at
#: 6 random directions (measured; 4 sub-samples left 10 %, and a
#: 0.5-degree disc still 10 %: it is then sub-sample noise).  The price on
#: smooth environments is the cell mean's offset from the node: 2e-4
#: relative at n = 32, 5e-5 at n = 64 for L = omega_z (measured).
SUPERSAMPLE = 8


def quadrature_cells(n: int):
    """The cell of every node of :func:`sphere_quadrature`, in (z, phi):
    numpy arrays (z_lo, z_width, phi_width), node order.  The cells tile
    the sphere: in z the boundaries are the cumulative Gauss-Legendre
    weights of each hemisphere (each node lies inside its cell, by the
    separation theorem of Chebyshev, Markov and Stieltjes), in phi the 4n
    uniform bins around the phi nodes; a cell's solid angle is its node's
    weight."""
    t, w = np.polynomial.legendre.leggauss(int(n))
    hw = 0.5 * w
    start = np.concatenate([[0.0], np.cumsum(hw)[:-1]])
    z_lo = np.concatenate([start - 1.0, start])
    z_w = np.concatenate([hw, hw])
    n_phi = 4 * int(n)
    z_lo = np.repeat(z_lo, n_phi)
    z_w = np.repeat(z_w, n_phi)
    return z_lo, z_w, 2.0 * np.pi / n_phi


def _cell_directions(n: int, supersample: int):
    """The stratified sub-sample directions of :func:`cell_mean_radiance`:
    numpy (3, 8 n^2 s^2), node-major (each node's s^2 sub-samples in a
    row)."""
    s = int(supersample)
    z_lo, z_w, dphi = quadrature_cells(n)
    q = z_lo.size
    n_phi = 4 * int(n)
    phi_lo = np.tile(np.arange(n_phi) * dphi, q // n_phi)
    off = (np.arange(s) + 0.5) / s
    z = (z_lo[:, None, None] + z_w[:, None, None] * off[None, :, None]) \
        * np.ones((1, 1, s))
    phi = (phi_lo[:, None, None] + dphi * off[None, None, :]) * np.ones((1, s, 1))
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z]).reshape(3, -1)


def cell_mean_radiance(radiance, n: int, supersample: int = SUPERSAMPLE, like=None):
    """Mean radiance over each cell of :func:`sphere_quadrature` (numpy
    float64, (3, 8 n^2), node order), from ``supersample``^2 stratified
    sub-samples per cell, uniform in z and phi (hence in solid angle).
    ``supersample`` 1 reads L at the cell's (z, phi) midpoint, not at the
    node: use the nodes themselves (radiance_numpy) for exact quadrature
    of polynomials."""
    s = int(supersample)
    dirs = _cell_directions(n, s)
    m = _module(like)
    omega = m.Array3f(*(m.Float(c) for c in dirs))
    L = radiance_numpy(radiance, omega).reshape(3, -1, s * s)
    return L.mean(axis=2)


def cell_mean_radiance_dr(radiance, n: int, supersample: int = SUPERSAMPLE, like=None):
    """:func:`cell_mean_radiance` (or, at ``supersample`` 0, the radiance at
    the nodes) as a Dr.Jit Array3f of width 8 n^2, differentiable in what
    ``radiance`` returns: the gradient path of the projections."""
    m = _module(like)
    if not supersample:
        return m.Array3f(radiance(sphere_quadrature(n, m)[0]))
    s = int(supersample)
    dirs = _cell_directions(n, s)
    L = m.Array3f(radiance(m.Array3f(*(m.Float(c) for c in dirs))))
    dr.eval(L)          # once: block_sum would evaluate each channel's radiance anew
    return dr.block_sum(L, s * s) * (1.0 / (s * s))


def radiance_numpy(radiance, omega):
    """``radiance(omega)`` evaluated and read back as float64 (3, N)."""
    value = radiance(omega)
    out = np.array(value, dtype=np.float64)
    if out.ndim == 1:                  # a grey Float: the same in R, G, B
        out = np.broadcast_to(out, (3, out.shape[0]))
    return np.broadcast_to(out, (3, dr.width(omega)))


def sh_project(radiance, order, n=N_PROJECT, like=None, supersample=SUPERSAMPLE):
    """Projection of an environment onto the real SH basis, by quadrature.

    Ref: Ramamoorthi & Hanrahan 2001, Eq. 7: L_lm = ∫ L(ω) Y_lm(ω) dω, here
    Σ_q w_q L(ω_q) Y_lm(ω_q) over :func:`sphere_quadrature` (n nodes per
    hemisphere; exact when L is a spherical polynomial of degree <= 2n-1-order
    on each hemisphere), summed in float64.

    Args:
        radiance: callable, Array3f of unit world directions ω (toward the
            environment) -> Array3f RGB radiance arriving from ω.
        order: highest band.
        n: Gauss-Legendre nodes per hemisphere (default N_PROJECT).
        like: Dr.Jit module or array naming the backend of the directions
            handed to ``radiance`` (default drjit.auto.ad).
        supersample: L read as its mean over each node's cell from
            supersample^2 sub-samples (default SUPERSAMPLE: features
            smaller than the nodes keep their power); 0 reads L at the
            nodes (exact for spherical polynomials, aliases a small sun).
    Returns:
        numpy float64 array (sh_count(order), 3): row l(l+1)+m holds L_lm.
    """
    order = _check_order(order)
    omega, w = sphere_quadrature(n, like)
    if supersample:
        L = cell_mean_radiance(radiance, n, supersample, like)  # (3, N), no aliasing
    else:
        L = radiance_numpy(radiance, omega)                     # at the nodes: exact
    Y = np.array([np.array(b, dtype=np.float64) for b in sh_basis(order, omega)])
    return (Y * w) @ L.T


def sh_project_dr(radiance, order, n=N_PROJECT, like=None, supersample=SUPERSAMPLE):
    """:func:`sh_project` in Dr.Jit, differentiable in what ``radiance``
    returns: a flat Float of sh_count(order) x 3 (row-major, (k, channel)),
    each coefficient summed in float32.  The gradient path: the primal
    stays :func:`sh_project`'s float64 sum."""
    order = _check_order(order)
    m = _module(like)
    omega, w = sphere_quadrature(n, m)
    L = cell_mean_radiance_dr(radiance, n, supersample, m)
    Y = np.array([np.array(b, dtype=np.float64) for b in sh_basis(order, omega)])
    Yw = Y * np.array(w, dtype=np.float64)[None, :]
    K = Yw.shape[0]
    flat = dr.zeros(m.Float, 3 * K)
    for k in range(K):
        yk = m.Float(Yw[k].astype(np.float32))
        for c in range(3):
            dr.scatter(flat, dr.sum(yk * L[c]), m.UInt32(3 * k + c))  # in bounds: < 3 K
    return flat


def sh_scale_factors(order: int, window: str = "none") -> np.ndarray:
    """Per coefficient k, the factor A_l sigma_l that
    :func:`sh_irradiance_coeffs` and :func:`sh_windowed` apply (both are
    diagonal): numpy (sh_count(order),)."""
    ones = np.ones((sh_count(order), 1))
    return sh_windowed(sh_irradiance_coeffs(ones), window)[:, 0]


def a_l(l: int) -> float:
    """Clamped-cosine coefficient A_l = 2 pi ∫_0^1 P_l(t) t dt.

    Ref: Ramamoorthi & Hanrahan 2001, Eq. 8-9.  The Funk-Hecke formula
    turns the convolution with the zonal kernel max(cos, 0) into the
    factor A_l = sqrt(4 pi / (2l+1)) (kernel's l0 coefficient); evaluated,
        A_0 = pi, A_1 = 2 pi / 3, A_l = 0 for odd l > 1,
        A_l = 2 pi (-1)^(l/2 - 1) / ((l + 2)(l - 1)) * l! / (2^l ((l/2)!)^2)
    for even l >= 2: A_2 = pi/4, A_4 = -pi/24 (derived here from the
    Legendre integral, checked in tests/test_sh.py by quadrature).
    """
    if l == 0:
        return math.pi
    if l == 1:
        return 2.0 * math.pi / 3.0
    if l % 2:
        return 0.0
    h = l // 2
    return (2.0 * math.pi * (-1) ** (h - 1) / ((l + 2) * (l - 1))
            * math.factorial(l) / (2 ** l * math.factorial(h) ** 2))


def sh_irradiance_coeffs(coeffs):
    """Convolve SH radiance with the clamped cosine: E_lm = A_l L_lm.

    Ref: Ramamoorthi & Hanrahan 2001, Eq. 8 (and :func:`a_l`).  sh_eval of
    the result is E(n) = ∫ L(ω) max(n.ω, 0) dω of the band-limited L.

    Args: coeffs: array (sh_count(order), C).  Returns the same shape.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    order = _order_of(c.shape[0])
    scale = np.array([a_l(l) for l in range(order + 1) for _ in range(2 * l + 1)])
    return c * scale.reshape((-1,) + (1,) * (c.ndim - 1))


#: The windows of :func:`sh_window_factors`.
SH_WINDOWS = ("none", "hanning", "lanczos")


def sh_window_factors(order: int, window: str = "none", width=None) -> np.ndarray:
    """Per band l = 0..order, the factor sigma_l that windows a band-limited
    SH expansion (its coefficients c_lm times sigma_l) against ringing:
    the truncated series' overshoot at sharp features (Gibbs), which makes
    a small bright light's SH irradiance negative behind it.

    Ref: Sloan 2008, "Stupid Spherical Harmonics (SH) Tricks" (GDC),
    Sec. "Windowing": a window applied to the coefficients, the band l's
    factor taken from a 1-D window of width w evaluated at l:
        hanning: sigma_l = (1 + cos(pi l / w)) / 2,
        lanczos: sigma_l = sin(pi l / w) / (pi l / w)   (sigma_0 = 1),
    Lanczos' sigma factors of a truncated Fourier series (Lanczos 1956,
    "Applied Analysis", Ch. IV).  ``width`` w (default order + 1: the
    first band past the expansion would get 0) trades ringing for blur:
    a smaller w blurs more.  'none': all 1.

    Returns: (order + 1,) float64.
    """
    _check_order(order)
    if window not in SH_WINDOWS:
        raise ValueError("sh_window_factors: window must be one of %s, got %r"
                         % (", ".join(SH_WINDOWS), window))
    w = float(order + 1 if width is None else width)
    if not (w > 0 and math.isfinite(w)):
        raise ValueError("sh_window_factors: width must be a finite number > 0, got %r"
                         % (width,))
    l = np.arange(order + 1, dtype=np.float64)
    if window == "hanning":
        return np.where(l <= w, 0.5 * (1.0 + np.cos(np.pi * np.minimum(l / w, 1.0))), 0.0)
    if window == "lanczos":
        return np.sinc(l / w)
    return np.ones(order + 1)


def sh_windowed(coeffs, window: str = "none", width=None):
    """The coefficients (sh_count(order), C) with band l scaled by
    :func:`sh_window_factors` (a copy)."""
    c = np.asarray(coeffs, dtype=np.float64)
    order = _order_of(c.shape[0])
    f = sh_window_factors(order, window, width)
    scale = np.array([f[l] for l in range(order + 1) for _ in range(2 * l + 1)])
    return c * scale.reshape((-1,) + (1,) * (c.ndim - 1))


def sh_eval(coeffs, d, clamp=True):
    """Σ_lm c_lm Y_lm(d) for RGB coefficients, at a batch of directions.

    Ref: Ramamoorthi & Hanrahan 2001, Eq. 11 (E(n) = Σ A_l L_lm Y_lm(n)).

    Args:
        coeffs: array (sh_count(order), 3), e.g. from sh_irradiance_coeffs,
            or a flat Dr.Jit Float of them, row-major (its gradients flow).
        d: unit Dr.Jit 3-vector (any backend, any width).
        clamp: clamp the result at 0 (a band-limited irradiance can ring
            below zero: pass False to see it).
    Returns:
        Array3f of d's backend (differentiable in d, and in a Dr.Jit
        ``coeffs``); 0 where d is not finite.
    """
    ok = bounds.all_finite(d)
    if dr.is_array_v(coeffs):               # a flat Float (K x 3), e.g. with gradients
        coeff, count = coeffs, dr.width(coeffs) // 3
        _order_of(count)
    else:
        c = np.asarray(coeffs, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"sh_eval: coeffs must have shape (K, 3), got {c.shape}")
        # Coefficients as an array read by gather, not literals: a new
        # environment reuses the compiled kernel instead of compiling a fresh one.
        coeff, count = type(d.x)(c.reshape(-1).astype(np.float32)), c.shape[0]
    rgb = sh_eval_gathered(coeff, 0, count, d, ok, clamp)
    return backend(d).Array3f(*(dr.select(ok, v, 0.0) for v in rgb))


def sh_eval_gathered(coeff, base, count: int, d, active, clamp=True):
    """sum_k c_k Y_k(d) with each lane's ``count`` RGB coefficients read
    from the flat array ``coeff`` at ``base`` (a number or a per-lane
    UInt32: one coefficient set among several, e.g. a probe's), row-major
    (k, channel).  Returns the three channels (Floats), clamped at 0 with
    ``clamp``.  The gathers are masked by ``active``: a gather at a literal
    index without a per-lane mask runs eagerly as its own memcpy, 27 small
    synchronous operations (~4 ms) a frame at order 2."""
    basis = sh_basis(_order_of(count), d)
    Float = type(d.x)
    rgb = [dr.zeros(Float, dr.width(d)) for _ in range(3)]
    for k, y in enumerate(basis):
        for ch in range(3):
            # in bounds: base + 3 count <= the array's size (the caller's sets)
            rgb[ch] = dr.fma(y, dr.gather(Float, coeff, base + (3 * k + ch), active), rgb[ch])
    if clamp:
        rgb = [dr.maximum(v, 0.0) for v in rgb]
    return rgb
