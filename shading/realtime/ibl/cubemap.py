"""Cube maps for image-based lighting: a seamless bilinear cube map, the
diffuse irradiance map, and the split-sum prefiltered specular map.

Papers:
- Ramamoorthi & Hanrahan 2001, "An Efficient Representation for Irradiance
  Environment Maps": the quantity an irradiance map stores,
  E(n) = ∫ L(ω) max(n.ω, 0) dω (Eq. 1-2).
- Karis 2013, "Real Shading in Unreal Engine 4", SIGGRAPH course notes,
  "Image-based lighting" (Eq. 4-5 and the PrefilterEnvMap listing): the
  split-sum approximation; the prefiltered map with n = v = r, each texel
  Σ L(l_k) (n.l_k) / Σ (n.l_k) over GGX-sampled l_k; one mip level per
  roughness step.
- Křivánek & Colbert 2008, "Real-time Shading with Filtered Importance
  Sampling", EGSR (and Colbert & Křivánek 2007, GPU Gems 3, ch. 20,
  Eq. 13): filtered importance sampling, each sample reads the source mip
  level lod = max(0.5 log2(Ω_s / Ω_p) + 1, 0), Ω_s = 1/(N pdf) the sample's
  solid angle and Ω_p a source texel's.
- OpenGL 4.6 core specification, Sec. 8.13, Table 8.19: the face and axis
  convention used here.
- Hammersley & Handscomb 1964: the point set (i/N, radical inverse of i),
  shading.warp.hammersley.

Face convention (OpenGL, Table 8.19).  Faces 0..5 are +X, -X, +Y, -Y, +Z,
-Z.  Texel (face f, row i, column j) of a res x res face has face
coordinates s = 2 (j + 1/2)/res - 1, t = 2 (i + 1/2)/res - 1 in (-1, 1)
and centre direction normalize(d), with

    +X: d = ( 1, -t, -s)    -X: d = (-1, -t,  s)
    +Y: d = ( s,  1,  t)    -Y: d = ( s, -1, -t)
    +Z: d = ( s, -t,  1)    -Z: d = (-s, -t, -1)

Texel arrays are numpy (6, res, res, 3) in that order (face, row, column,
RGB).  Directions are world directions toward the environment.

Seams.  Each face is stored with a one-texel border whose values are the
neighbouring face bilinearly sampled at the border texel's direction (the
corner border texel is the mean of the three faces' corner texels), so a
bilinear lookup never reads across a face and is continuous across edges
and corners up to the border's distortion: a jump of ~5 % of one texel's
difference for a smooth environment (clamping to the face edge: ~50 %;
tests/test_cubemap.py).
"""
from __future__ import annotations

import functools
import math

import drjit as dr
import numpy as np

from ... import bounds
from ...estimators import mis_weight_power
from ...models import microfacet, pbr
from ...frame import basis_from_normal, to_world
from .sh import (SUPERSAMPLE, _module, cell_mean_radiance, cell_mean_radiance_dr,
                 radiance_numpy, sphere_quadrature)
from ...rng import tea
from ...warp import hammersley

#: Per face: (major axis, s axis U, t axis V), d = major + s U + t V
#: (OpenGL Table 8.19, see the module docstring).
FACES = np.array([
    [[1, 0, 0], [0, 0, -1], [0, -1, 0]],
    [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],
    [[0, 1, 0], [1, 0, 0], [0, 0, 1]],
    [[0, -1, 0], [1, 0, 0], [0, 0, -1]],
    [[0, 0, 1], [1, 0, 0], [0, -1, 0]],
    [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],
], dtype=np.float64)

#: Default Gauss-Legendre nodes per hemisphere for irradiance_map: 32 -> 8192
#: directions; the irradiance of the analytic environments is then within
#: 2e-3 relative (tests/test_cubemap.py), below the bilinear error of 32^2.
N_IRRADIANCE = 32

#: Lanes (texels x quadrature nodes) per irradiance kernel: ~4 M lanes keep
#: the block-summed RGB intermediate near 50 MB.
IRRADIANCE_CHUNK = 1 << 22

#: Smallest face resolution of a prefiltered level.  A rough level is
#: smooth except where a small bright source crosses its lobes' horizon (a
#: sun-sized feature at any alpha): at alpha 0.6, under the sun, bilinear
#: reads at random directions were up to 9 % off at 16, 3 % at 32, 1.5 % at
#: 48 (4096 samples a texel, against Karis' integral there); 48 adds about
#: 0.8 s to the default precompute.
LEVEL_RES_MIN = 48

#: ... and at least this fraction of the map's res, so a finer map refines
#: its rough levels too (at the same share of the precompute): a rough
#: level's bilinear reads in a sun's tails, where P falls as theta^-4 with
#: the angle to it, err by ~h^2 P'' / 8 at texel h whatever the alpha (at
#: alpha 0.25 under the sun, 30 degrees from it, 1024 samples: +0.24 % at
#: 48, +0.09 % at 96, against Karis' integral).  3/8: res 128 keeps 48.
LEVEL_RES_FRACTION = 0.375

#: Smallest mip of the FIS source chain (a face of 2 x 2 texels: res >= 2
#: keeps the clamped bilinear of the border pass well defined).
MIP_RES_MIN = 2

#: Default lod bias of filtered importance sampling.  Colbert & Křivánek
#: (GPU Gems 3, ch. 20, Eq. 13) add +1 (one mip blurrier than the sample's
#: footprint); with 64 samples that blur makes the smooth sky max(z, 0) at
#: roughness 1 come out 11 % low, against 4 % with 0 (tests/test_cubemap.py),
#: and 0 already removes the aliasing (LearnOpenGL's prefilter uses 0).
FIS_LOD_BIAS = 0.0

#: Largest filter of a filtered importance sample, as a fraction of the
#: angular scale on which the lobe changes where it lies: a sample at chord
#: c = |l - n| reads no coarser than FIS_FOOTPRINT_MAX (4 alpha^2 + c^2) / c
#: (GGX's D(h) ~ 1 / (alpha^2 + theta_h^2)^2 changes by a factor e over
#: about that, theta_l = 2 theta_h).  Křivánek & Colbert's footprint
#: 1 / (N pdf) grows as the square of the distance in a narrow lobe's
#: tails, where the lobe falls as its fourth power, and a box-filtered read
#: there weighs the far side of the footprint like the near one: under the
#: bench's sky near the zenith, levels 1-5 (alpha 0.006-0.017) came out
#: 0.05-0.2 % too bright at 256 samples, within 0.04 % with the cap (the
#: split sum's own error at roughness 0.1 there is 0.3 %).
FIS_FOOTPRINT_MAX = 0.25

#: Floor of the sample pdf in the FIS footprint 1/(N pdf): pdfs of GGX
#: reflection samples with n.l > 0 are >= 1/(4 pi) > 1e-30, so only
#: directions that get zero weight anyway reach it.
PDF_MIN = 1e-30

#: Floor of Σ (n.l): with N >= 1 samples its true value is > 0 (half of the
#: GGX reflection lobe at n = v lies above the horizon); guards N = 0 lanes.
WEIGHT_SUM_MIN = 1e-20

#: Lanes per prefilter kernel (texels x samples): ~4 M lanes keep the
#: block-summed intermediate (3 floats a lane) near 50 MB.
PREFILTER_CHUNK = 1 << 22

#: The narrowest filtered level's lobe in source texels: its GGX alpha is
#: ALPHA_TEXELS x (2 / res), a texel's angle at a face centre (alpha
#: 0.0063 at res 128: a lobe about as wide as a texel, below which a level
#: differs from the mirror only by its tails, which the lookup takes in
#: alpha^2 from the mirror: see level_of_alpha).
ALPHA_TEXELS = 0.4

#: Target ratio of successive levels' alphas.  GGX is self-similar in
#: alpha (D_alpha(theta) ~ g(theta / alpha) / alpha^2 for small alpha),
#: so levels at a constant ratio interpolate every lobe width equally well;
#: at the default 128^2 that is 21 levels.
LEVEL_ALPHA_RATIO = 1.3

#: Face resolution of a filtered level of GGX alpha: ceil(RES_PER_ALPHA /
#: alpha) (a texel of 2 / res rad at most 0.4 alpha: bilinear reads lower a lobe-wide peak by < 1 %),
#: capped at the map's res and at least LEVEL_RES_MIN and LEVEL_RES_FRACTION
#: x res (but no more than res).
RES_PER_ALPHA = 5.0

#: GGX samples of the roughest level per sample of the narrowest (wide
#: lobes over a small bright source; the environment samples below take
#: the source itself): level k takes samples (1 + (this - 1) r_k).
PREFILTER_SAMPLES_GROWTH = 4

#: At most this many more GGX samples a texel on a level coarser than res
#: (see level_samples): the rough levels' noise (median 0.34 % a texel at
#: 256 samples, 0.15 % at 1024, alpha 0.6 under the sun) for little time,
#: their texels being few.
SAMPLES_PER_TEXEL_SHARE = 4.0

#: The source's bright excess: each texel's radiance above EXCESS_MEAN
#: times the environment's mean luminance (in luminance, the texel's RGB
#: scaled) is prefiltered apart from the rest (see prefilter_map): GGX
#: samples read it at mip 0 and environment samples take it in proportion
#: to its power, so a small bright source's contribution through the GGX
#: tails (P ~ alpha^2 / theta^4 far from the lobe) is found at every
#: texel, not by one GGX sample in thousands, and the filtered mips of the
#: remainder hold no sun to smear (at 4x the mean, the sun's plateau left in
#: the remainder was 10 % of the roughest level beside it, read blurred).
#: Quick split-sum map under the sun (with linear blending of levels):
#: levels' error within a tenth of the own in 53 of 63 cells at 1x, 52 at
#: 2x and 4x (sampling noise decides).
EXCESS_MEAN = 1.0

#: Environment samples per texel per GGX sample (on the excess alone).
#: More help the narrow levels beside a sun (a texel facing it, alpha
#: 0.008, 64 samples: 9 % off at 1x, 0.5 % at 4x) at about 1.4x the
#: precompute a doubling; more ``samples`` buy the same.
ENV_SAMPLE_FRACTION = 1.0

#: Entries of the environment sampler's table: quadrant q holds count_q
#: of them (its exact pmf count_q / size), so a sample is one gather;
#: quadrants below 1 / size of the power are left to the GGX samples.
ENV_TABLE_SIZE = 1 << 18

#: Salt of the prefilter's per-texel rotations of its point set, and the
#: alpha above which a level's texels rotate it (see _prefilter_texels);
#: salt of the environment samples.
SALT_PREFILTER = 0x9F11
SALT_ENV_SAMPLES = 0x9F12
ROTATE_ALPHA_MIN = 0.0625


def level_alphas(levels: int, res: int) -> np.ndarray:
    """The GGX alpha of each level: level 0 is the mirror (ALPHA_MIN), level
    1 alpha_1 = ALPHA_TEXELS 2 / res (capped at 1), the rest geometric from
    alpha_1 to 1 (self-similar lobes: see LEVEL_ALPHA_RATIO)."""
    levels = int(levels)
    if levels < 2:
        return np.full(max(levels, 1), float(microfacet.ALPHA_MIN))
    return np.concatenate([[float(microfacet.ALPHA_MIN)],
                           np.geomspace(_alpha_1(res), 1.0, levels - 1)])


def _alpha_1(res: int) -> float:
    """The narrowest filtered level's alpha: ALPHA_TEXELS x 2 / res, at most 1."""
    return min(ALPHA_TEXELS * 2.0 / int(res), 1.0)


def default_levels(res: int) -> int:
    """Levels at LEVEL_ALPHA_RATIO from alpha_1 to 1 (21 at res 128, 15 at
    32, 11 at 8), plus the mirror."""
    a1 = _alpha_1(res)
    return 2 + max(int(math.ceil(math.log(1.0 / a1) / math.log(LEVEL_ALPHA_RATIO) - 1e-9)), 0)


def level_of_alpha(alpha, alphas):
    """The continuous level index of a GGX alpha: between the mirror and
    level 1 linear in alpha^2 (a lobe below a texel: the level differs from
    the mirror by its tails, which scale as alpha^2), above it linear in
    log alpha (the levels' self-similar spacing, LEVEL_ALPHA_RATIO).
    ``alpha``: Dr.Jit Float; ``alphas``: level_alphas."""
    n = len(alphas)
    if n < 2:
        return 0.0 * alpha
    a0, a1 = float(alphas[0]), float(alphas[1])
    low = (alpha * alpha - a0 * a0) / (a1 * a1 - a0 * a0)
    if n < 3:
        return low
    q = math.log(float(alphas[2]) / a1)
    high = 1.0 + dr.log(dr.maximum(alpha, a1) / a1) / q
    return dr.select(alpha <= a1, low, high)


def level_samples(samples: int, res: int, alpha: float) -> int:
    """GGX samples a texel of a filtered level of ``alpha``: ``samples``
    times (1 + (PREFILTER_SAMPLES_GROWTH - 1) roughness), and on levels
    coarser than res as many more as keep the level's cost that of one at
    res, up to SAMPLES_PER_TEXEL_SHARE x."""
    r_k = level_resolution(res, alpha)
    grow = max(1.0 + (PREFILTER_SAMPLES_GROWTH - 1) * math.sqrt(alpha),
               min((res / r_k) ** 2, SAMPLES_PER_TEXEL_SHARE))
    return int(round(samples * grow))


def level_resolution(res: int, alpha: float) -> int:
    """Face resolution of a level of GGX ``alpha``: ceil(RES_PER_ALPHA /
    alpha), capped at res, at least max(LEVEL_RES_MIN, LEVEL_RES_FRACTION
    res) but no more than res; the mirror (ALPHA_MIN) and every narrow
    level keep res."""
    res = int(res)
    want = int(math.ceil(RES_PER_ALPHA / max(float(alpha), 1e-6)))
    least = max(LEVEL_RES_MIN, int(math.ceil(LEVEL_RES_FRACTION * res)))
    return max(min(want, res), min(least, res))


# ---------------------------------------------------------------------------
# Geometry of the cube (numpy: texel layout; Dr.Jit: direction -> texel)
# ---------------------------------------------------------------------------

def face_coords_np(res: int, pad: int = 0):
    """Face coordinates (s, t) of texel centres, including ``pad`` border
    texels on each side: two arrays of shape (res + 2 pad,)."""
    k = np.arange(-pad, res + pad)
    c = 2.0 * (k + 0.5) / res - 1.0
    return c, c


def texel_directions_np(res: int, pad: int = 0):
    """Unit centre directions of every texel, numpy (6, R, R, 3) with
    R = res + 2 pad (border texels lie beyond the face's edges)."""
    s, t = face_coords_np(res, pad)
    tt, ss = np.meshgrid(t, s, indexing="ij")        # row i <-> t, column j <-> s
    d = (FACES[:, None, None, 0, :] + ss[None, :, :, None] * FACES[:, None, None, 1, :]
         + tt[None, :, :, None] * FACES[:, None, None, 2, :])
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def texel_solid_angles_np(res: int):
    """Exact solid angle of every texel, numpy (6, res, res).

    The solid angle of the face rectangle [s0, s1] x [t0, t1] at distance 1
    is F(s1,t1) - F(s0,t1) - F(s1,t0) + F(s0,t0), F(s,t) = atan2(s t,
    sqrt(s^2 + t^2 + 1)) (the integral of (1 + s^2 + t^2)^(-3/2)); the
    texels of a cube sum to 4 pi.
    """
    e = 2.0 * np.arange(res + 1) / res - 1.0
    ee_t, ee_s = np.meshgrid(e, e, indexing="ij")
    F = np.arctan2(ee_s * ee_t, np.sqrt(ee_s ** 2 + ee_t ** 2 + 1.0))
    omega = F[1:, 1:] - F[:-1, 1:] - F[1:, :-1] + F[:-1, :-1]
    return np.broadcast_to(omega, (6, res, res)).copy()


def face_coords(d):
    """Face index and face coordinates (s, t) in [-1, 1] of directions d.

    The face is the axis of largest |component| (ties to x, then y), its
    sign the component's; s = d.U / |d_major|, t = d.V / |d_major| (OpenGL
    Table 8.19).  d need not be normalised (not zero).
    Returns (UInt32 face, Float s, Float t) of d's backend.
    """
    m = _module(d)
    ax, ay, az = dr.abs(d.x), dr.abs(d.y), dr.abs(d.z)
    is_x = (ax >= ay) & (ax >= az)
    is_y = ~is_x & (ay >= az)
    face = dr.select(is_x, dr.select(d.x >= 0, m.UInt32(0), m.UInt32(1)),
                     dr.select(is_y, dr.select(d.y >= 0, m.UInt32(2), m.UInt32(3)),
                               dr.select(d.z >= 0, m.UInt32(4), m.UInt32(5))))
    major = dr.select(is_x, ax, dr.select(is_y, ay, az))
    g = [dr.gather(m.Float, a, face) for a in _face_axes(m)]  # in bounds: face is 0..5 by select
    s = (d.x * g[0] + d.y * g[1] + d.z * g[2]) / major
    t = (d.x * g[3] + d.y * g[4] + d.z * g[5]) / major
    return face, s, t


#: The faces' (u, v) axes as Dr.Jit arrays, per array module: made once, not
#: uploaded again at every lookup (each upload is a synchronous copy).
_FACE_AXES = {}


def _face_axes(m):
    """[u.x, u.y, u.z, v.x, v.y, v.z] over the six faces (FACES), as six
    Float arrays of module ``m``."""
    if m not in _FACE_AXES:
        _FACE_AXES[m] = [m.Float(FACES[:, 1, i]) for i in range(3)] + \
                        [m.Float(FACES[:, 2, i]) for i in range(3)]
    return _FACE_AXES[m]


# ---------------------------------------------------------------------------
# Storage: one or more cube levels in one flat Dr.Jit array
# ---------------------------------------------------------------------------

class _CubeStack:
    """Cube levels of possibly different resolutions in one flat Float.

    Level k (numpy (6, r_k, r_k, 3)) is stored with ``pad`` border texels
    per side at float offset ``offsets[k]``, row-major (face, row, column,
    RGB), so one gather serves lanes reading different levels.
    """

    def __init__(self, levels, module, pad=1):
        self.module = module
        self.pad = pad
        self.levels = [np.ascontiguousarray(lv, dtype=np.float64) for lv in levels]
        self.res = [lv.shape[1] for lv in self.levels]
        padded = [_pad_level(lv, module) if pad else lv for lv in self.levels]
        sizes = [p.size for p in padded]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.uint32)
        flat = np.concatenate([p.reshape(-1) for p in padded]).astype(np.float32)
        self.data = module.Float(flat)
        self._off = module.UInt32(self.offsets)
        self._res = module.Float(np.array(self.res, dtype=np.float32))

    def taps(self, d, level, active=True):
        """The bilinear taps of directions d in level ``level`` (UInt32 per
        lane, clamped to the last level): (ok, [(base, weight)] x 4), base
        the flat Float index of the tap's red value.  ``ok``: d finite and
        non-zero and ``active`` (the lanes that read)."""
        m = self.module
        ok = bounds.all_finite(d) & (dr.maximum(dr.maximum(dr.abs(d.x), dr.abs(d.y)),
                                                dr.abs(d.z)) > 0) & active
        d = dr.select(ok, d, m.Array3f(0.0, 0.0, 1.0))
        face, s, t = face_coords(d)
        level = dr.minimum(m.UInt32(level), len(self.res) - 1)
        r = dr.gather(m.Float, self._res, level)       # in bounds: level clamped above
        off = dr.gather(m.UInt32, self._off, level)    # in bounds: level clamped above
        width = r + 2.0 * self.pad
        # s, t are finite and in [-1, 1] for finite non-zero d (up to rounding)
        x = bounds.clamp(0.5 * (s + 1.0) * r - 0.5 + self.pad, 0.0, width - 1.0)
        y = bounds.clamp(0.5 * (t + 1.0) * r - 0.5 + self.pad, 0.0, width - 1.0)
        x0 = dr.minimum(dr.floor(x), width - 2.0)
        y0 = dr.minimum(dr.floor(y), width - 2.0)
        fx, fy = x - x0, y - y0
        w = m.UInt32(width)
        row0 = (face * w + m.UInt32(y0)) * w + m.UInt32(x0)
        corners = ((row0, (1.0 - fx) * (1.0 - fy)), (row0 + 1, fx * (1.0 - fy)),
                   (row0 + w, (1.0 - fx) * fy), (row0 + w + 1, fx * fy))
        return ok, [(off + 3 * idx, wt) for idx, wt in corners]

    def lookup(self, d, level, active=True):
        """Bilinear RGB at directions d in level ``level`` (UInt32 per lane,
        clamped to the last level).  A direction that is zero or not finite
        (a camera ray that hit nothing, a degenerate normal), or a lane off
        ``active``, reads nothing and gives 0."""
        m = self.module
        ok, taps = self.taps(d, level, active)
        rgb = [dr.zeros(m.Float, dr.width(ok)) for _ in range(3)]
        for base, wt in taps:
            for c in range(3):
                rgb[c] = dr.fma(dr.gather(m.Float, self.data, base + c, ok), wt, rgb[c])
        return m.Array3f(*rgb)

    def attached(self, levels):
        """A copy whose lookups read ``levels`` instead (Dr.Jit Array3f per
        level, 6 r_k^2 texels in texel order, e.g. carrying gradients),
        padded as the stored levels are (:func:`pad_texels`)."""
        import copy
        if len(levels) != len(self.res):
            raise ValueError("attached: %d levels for a stack of %d" % (len(levels), len(self.res)))
        m = self.module
        out = copy.copy(self)
        flat = dr.zeros(m.Float, dr.width(self.data))
        for k, lv in enumerate(levels):
            padded = pad_texels(lv, self.res[k], m) if self.pad else lv
            base = int(self.offsets[k]) + 3 * dr.arange(m.UInt32, dr.width(padded))
            for c in range(3):
                # in bounds: the level's own padded texels, at its offset
                dr.scatter(flat, padded[c], base + c)
        out.data = flat
        return out


@functools.lru_cache(maxsize=None)
def _pad_taps(r: int):
    """The seamless border as taps of the unpadded level (module docstring):
    numpy (P, 9) texel indices into the (6, r, r) texels and (P, 9)
    weights, P = 6 (r + 2)^2: an inner texel is its own (weight 1), an
    edge border texel the neighbour face's 4 bilinear taps at its
    direction, a corner border texel the mean of its inner diagonal
    neighbour and the two edge border texels beside it."""
    m = _module(None)
    if r < 2:
        raise ValueError(f"cubemap: face resolution must be >= 2, got {r}")
    R = r + 2
    d = texel_directions_np(r, pad=1).reshape(-1, 3).T
    src = _CubeStack([np.zeros((6, r, r, 3))], m, pad=0)
    _, taps = src.taps(m.Array3f(*(m.Float(c) for c in d)), dr.zeros(m.UInt32, d.shape[1]))
    edge_idx = np.stack([np.array(b, dtype=np.int64) // 3 for b, _ in taps], axis=-1)
    edge_w = np.stack([np.array(w, dtype=np.float64) for _, w in taps], axis=-1)
    idx = np.zeros((6, R, R, 9), dtype=np.int64)
    wts = np.zeros((6, R, R, 9))
    idx[..., :4] = edge_idx.reshape(6, R, R, 4)
    wts[..., :4] = edge_w.reshape(6, R, R, 4)
    inner = np.arange(6 * r * r).reshape(6, r, r)
    idx[:, 1:-1, 1:-1, :] = 0
    wts[:, 1:-1, 1:-1, :] = 0.0
    idx[:, 1:-1, 1:-1, 0] = inner
    wts[:, 1:-1, 1:-1, 0] = 1.0
    for i, j, di, dj in ((0, 0, 1, 1), (0, -1, 1, -2), (-1, 0, -2, 1), (-1, -1, -2, -2)):
        diag = (inner[:, di - 1 if di > 0 else di + 1, dj - 1 if dj > 0 else dj + 1])
        idx[:, i, j, 0], wts[:, i, j, 0] = diag, 1.0 / 3.0
        idx[:, i, j, 1:5], wts[:, i, j, 1:5] = idx[:, i, dj, :4], wts[:, i, dj, :4] / 3.0
        idx[:, i, j, 5:9], wts[:, i, j, 5:9] = idx[:, di, j, :4], wts[:, di, j, :4] / 3.0
    return idx.reshape(-1, 9), wts.reshape(-1, 9)


def pad_texels(texels, r: int, module):
    """Dr.Jit Array3f of a level's 6 r^2 texels (texel order) -> its
    6 (r + 2)^2 padded texels (the border of :func:`_pad_taps`);
    differentiable in the texels."""
    m = module
    taps = _pad_taps_dr(int(r), m)
    out = dr.zeros(m.Array3f, dr.width(taps[0][0]))
    for idx, w in taps:
        # in bounds: the taps index the level's 6 r^2 texels
        out += dr.gather(m.Array3f, texels, idx) * w
    return out


_PAD_TAPS_DR = {}


def _pad_taps_dr(r: int, m):
    """:func:`_pad_taps` as Dr.Jit arrays of module ``m`` (the taps with any
    weight), made once: the same buffers at every call, so the kernels of
    a gradient step that read them (and their adjoints' accumulation) hit
    Dr.Jit's kernel cache from one step to the next."""
    key = (r, m)
    if key not in _PAD_TAPS_DR:
        idx, wts = _pad_taps(r)
        taps = [(m.UInt32(idx[:, k].astype(np.uint32)), m.Float(wts[:, k].astype(np.float32)))
                for k in range(idx.shape[1]) if np.any(wts[:, k])]
        dr.eval(taps)
        _PAD_TAPS_DR[key] = taps
    return _PAD_TAPS_DR[key]


def _pad_level(texels, module):
    """(6, r, r, 3) -> (6, r+2, r+2, 3) with the seamless border
    (:func:`_pad_taps`), in float64."""
    r = texels.shape[1]
    idx, wts = _pad_taps(int(r))
    flat = np.asarray(texels, dtype=np.float64).reshape(-1, 3)
    out = np.einsum("pk,pkc->pc", wts, flat[idx])
    return out.reshape(6, r + 2, r + 2, 3)


# ---------------------------------------------------------------------------
# The cube map
# ---------------------------------------------------------------------------

class CubeMap:
    """Six res x res RGB faces with seamless bilinear lookups.

    Storage: ``texels`` (numpy float64, (6, res, res, 3), the face
    convention of the module docstring) and ``data``, the padded faces as
    one flat Dr.Jit Float on the backend of ``like``.
    """

    def __init__(self, texels, like=None):
        texels = np.asarray(texels, dtype=np.float64)
        if texels.ndim != 4 or texels.shape[0] != 6 or texels.shape[1] != texels.shape[2] \
                or texels.shape[3] != 3:
            raise ValueError(f"CubeMap: texels must have shape (6, res, res, 3), got {texels.shape}")
        self.module = _module(like)
        self._stack = _CubeStack([texels], self.module)
        self.texels = self._stack.levels[0]
        self.res = texels.shape[1]
        self.data = self._stack.data

    @staticmethod
    def directions(res, like=None):
        """Texel centre directions and solid angles, in texel order (face,
        row, column): (Array3f unit directions, Float solid angles in sr,
        summing to 4 pi)."""
        m = _module(like)
        d = texel_directions_np(res).reshape(-1, 3).T
        return (m.Array3f(*(m.Float(c) for c in d)),
                m.Float(texel_solid_angles_np(res).reshape(-1)))

    @classmethod
    def from_radiance(cls, radiance, res, like=None, supersample=1):
        """The cube map of ``radiance`` point-sampled at texel centres, or
        with ``supersample`` > 1 averaged over supersample^2 points a texel
        (:func:`source_texels`)."""
        if int(supersample) > 1:
            m = _module(like)
            vals = np.array(source_texels(radiance, res, m, supersample), dtype=np.float64)
        else:
            d, _ = cls.directions(res, like)
            vals = radiance_numpy(radiance, d)
        return cls(vals.T.reshape(6, res, res, 3), like)

    def attached(self, levels):
        """A copy whose lookups read ``levels`` (one Array3f of 6 res^2
        texels, e.g. carrying gradients: :meth:`_CubeStack.attached`)."""
        import copy
        out = copy.copy(self)
        out._stack = self._stack.attached(levels)
        out.data = out._stack.data
        return out

    def lookup(self, d, active=True):
        """Seamless bilinear RGB at directions d (Array3f, any length, not
        necessarily normalised); equals the texel at its centre.  0 where d
        is zero or not finite, or off ``active`` (such lanes read nothing)."""
        return self._stack.lookup(d, dr.zeros(self.module.UInt32, dr.width(d)), active)


def mip_chain(texels, res_min=MIP_RES_MIN):
    """Box-filtered mips of (6, r, r, 3) texels down to res_min: each texel
    the mean of its 2 x 2 children (their solid angles differ by < 1 %
    inside a 2 x 2 block at r >= 8, 3 % at the coarsest; a plain mean
    keeps a constant map constant)."""
    levels = [np.asarray(texels, dtype=np.float64)]
    while levels[-1].shape[1] // 2 >= res_min and levels[-1].shape[1] % 2 == 0:
        t = levels[-1]
        r = t.shape[1] // 2
        levels.append(t.reshape(6, r, 2, r, 2, 3).mean(axis=(2, 4)))
    return levels


def mip_chain_dr(texels, res: int, like=None, res_min=MIP_RES_MIN):
    """:func:`mip_chain` of a Dr.Jit Array3f (6 res^2 texels, texel
    order): a list of Array3f, differentiable in the texels."""
    m = _module(like)
    levels, r = [texels], int(res)
    while r // 2 >= res_min and r % 2 == 0:
        h = r // 2
        f, i, j = np.meshgrid(np.arange(6), np.arange(h), np.arange(h), indexing="ij")
        acc = dr.zeros(m.Array3f, 6 * h * h)
        for a in (0, 1):
            for b in (0, 1):
                child = ((f * r + 2 * i + a) * r + 2 * j + b).ravel().astype(np.uint32)
                acc += dr.gather(m.Array3f, levels[-1], m.UInt32(child))  # in bounds: a child
        levels.append(acc * 0.25)
        r = h
    return levels


# ---------------------------------------------------------------------------
# Diffuse: the irradiance map
# ---------------------------------------------------------------------------

def irradiance_map(radiance, res=32, n=N_IRRADIANCE, like=None, supersample=SUPERSAMPLE):
    """Cube map of the irradiance E(n) = ∫ L(ω) max(n.ω, 0) dω per texel.

    Ref: Ramamoorthi & Hanrahan 2001, Eq. 1-2 (the irradiance environment
    map), by the deterministic sphere quadrature of shading.realtime.ibl.sh
    (sphere_quadrature(n): 8 n^2 directions, radiance evaluated once),
    E(n_t) = Σ_q w_q L(ω_q) max(n_t.ω_q, 0), one Dr.Jit lane per (texel,
    node), block-summed in float32 (relative rounding ~1e-6).  The kink
    of max(., 0) along each texel's horizon limits the quadrature to about
    1e-3 relative at n = 32 (tests/test_cubemap.py states the measured
    error per environment).

    Args:
        radiance: callable, Array3f of unit directions -> Array3f RGB.
        res: face resolution (default 32, the seed's "sufficient" size).
        n: Gauss-Legendre nodes per hemisphere.
        like: Dr.Jit module or array naming the backend.
        supersample: as shading.realtime.ibl.sh.sh_project: L averaged over each
            node's cell (default), or 0 to read it at the nodes.
    Returns: CubeMap of E (W m^-2 for L in W m^-2 sr^-1).
    """
    m = _module(like)
    omega, w = sphere_quadrature(n, m)
    L = cell_mean_radiance(radiance, n, supersample, m) if supersample \
        else radiance_numpy(radiance, omega)                    # (3, Q)
    weighted = m.Array3f(*(m.Float(c) for c in L * w))
    E = np.array(_irradiance_texels(m, weighted, omega, res), dtype=np.float64).T
    out = CubeMap(E.reshape(6, res, res, 3), like)
    out.params = dict(n=n, supersample=supersample)
    return out


def _irradiance_texels(m, weighted, omega, res):
    """E(n_t) = sum_q weighted_q max(n_t.omega_q, 0) for every texel of a
    res^2 cube (Array3f, texel order), one lane per (texel, node), in
    chunks; differentiable in ``weighted``."""
    Q = dr.width(omega)
    normals = texel_directions_np(res).reshape(-1, 3)
    nrm = m.Array3f(*(m.Float(c) for c in normals.T))
    T = normals.shape[0]
    E = dr.zeros(m.Array3f, T)
    per_chunk = max(IRRADIANCE_CHUNK // Q, 1)
    for a in range(0, T, per_chunk):
        count = min(T, a + per_chunk) - a
        idx = dr.arange(m.UInt32, count * Q)
        t, q = idx // Q + a, idx % Q
        # in bounds: t < T (the chunk stops at T), q < Q (idx % Q)
        cos = dr.maximum(dr.dot(dr.gather(m.Array3f, nrm, t), dr.gather(m.Array3f, omega, q)), 0.0)
        # in bounds: q < Q, as above
        val = dr.gather(m.Array3f, weighted, q) * cos
        dr.eval(val)        # once: block_sum would evaluate each channel's lanes anew
        part = dr.block_sum(val, Q)
        dr.scatter(E, part, dr.arange(m.UInt32, count) + a)   # in bounds: a + count <= T
        if not dr.grad_enabled(weighted):
            dr.eval(E)                  # one chunk at a time in memory
    return E


def irradiance_attached(emap, radiance, like=None):
    """The irradiance map ``emap`` (from :func:`irradiance_map`) whose
    lookups carry the gradients of what ``radiance`` returns: the same
    texels, their derivative the map's, linear in the radiance (the
    gradient path: the quadrature run again in Dr.Jit, tracked by AD)."""
    m = _module(like)
    n, ss = emap.params["n"], emap.params["supersample"]
    omega, w = sphere_quadrature(n, m)
    L = cell_mean_radiance_dr(radiance, n, ss, m)
    weighted = L * m.Float(np.asarray(w, dtype=np.float32))
    if not dr.grad_enabled(weighted):
        return emap
    return emap.attached([dr.custom(_IrradianceOp, weighted, emap, omega)])


class _IrradianceOp(dr.CustomOp):
    """The irradiance texels as a function of the quadrature's weighted
    radiance (linear: E_t = Σ_q W_q max(n_t.omega_q, 0)), with their own
    derivatives: forward, the quadrature of the tangent; backward, only the
    texels whose adjoint is non-zero, each node's adjoint Σ_t dE_t
    max(n_t.omega_q, 0) summed per node (block sums, no scatters; AD of the
    quadrature cost 2.1-2.4x the precompute)."""

    def eval(self, weighted, emap, omega):
        self.emap, self.omega = emap, omega
        self.count = dr.width(weighted)
        return _texels_dr(emap.texels, emap.module)

    def forward(self):
        e = self.emap
        self.set_grad_out(_irradiance_texels(e.module, dr.detach(self.grad_in("weighted")),
                                             self.omega, e.res))

    def backward(self):
        e, m = self.emap, self.emap.module
        g = np.array(self.grad_out(), dtype=np.float32)          # (3, T)
        ids = np.nonzero(np.abs(g).sum(axis=0) > 0)[0]
        Q = self.count
        out = dr.zeros(m.Array3f, Q)
        if ids.size:
            normals = texel_directions_np(e.res).reshape(-1, 3)[ids]
            nrm = m.Array3f(*(m.Float(c) for c in normals.T.astype(np.float32)))
            gt = m.Array3f(*(m.Float(c) for c in g[:, ids]))
            T = ids.size
            per_chunk = max(IRRADIANCE_CHUNK // T, 1)
            for a in range(0, Q, per_chunk):
                count = min(Q, a + per_chunk) - a
                idx = dr.arange(m.UInt32, count * T)
                q, t = idx // T + a, idx % T
                n_t = dr.gather(m.Array3f, nrm, t)                    # in bounds: t < T
                # in bounds: q < Q (the chunk stops at Q)
                cos = dr.maximum(dr.dot(n_t, dr.gather(m.Array3f, self.omega, q)), 0.0)
                val = dr.gather(m.Array3f, gt, t) * cos               # in bounds: t < T
                dr.eval(val)
                # in bounds: a + count <= Q
                dr.scatter(out, dr.block_sum(val, T), dr.arange(m.UInt32, count) + a)
        self.set_grad_in("weighted", out)


#: Points a side over which the prefilter's source cube averages each
#: texel (SOURCE_SUPERSAMPLE^2 a texel, weighted by solid angle).  Point
#: samples at texel centres lost or gained part of a sun a texel or two
#: wide: the rough levels under the sky's small sun came out 1 % low at
#: 128^2 (0.06 % from a 512^2 source), whatever the samples.
SOURCE_SUPERSAMPLE = 4

#: The source cube of a prefiltered map at this many times its face
#: resolution (:func:`prefilter_map`'s default source_res; at a power of 2
#: level 0, the mirror, is the source's box mip at res).  1: a source at 2x
#: made deferred's tests 1.6x slower (a frame's precompute, cold), for the
#: accuracy below; pass source_res = 2 res for it.  A narrow level reads the
#: source's bilinear reconstruction, whose blur (a texel's box and the
#: bilinear tent) lowers a sun's peak and spreads its tails as the square
#: of the texel: against Karis' integral over the true environment (a fine
#: quadrature) at alpha 0.01, -0.35 to -0.50 % on the bench's sun at res
#: 128 and -0.09 to -0.13 % at 256; +0.8 to +1.7 % in its tails 10 degrees
#: away at 128, +0.2 to +0.4 % at 256.
SOURCE_RES_FACTOR = 1


def _subtexel_points(res, k, m):
    """k x k points a texel of a res^2 cube, at the centres of a regular
    grid in face coordinates, texel by texel (face, row, column; the
    texel's points consecutive, row-major): (Array3f unit directions,
    Float solid-angle weights (1 + s^2 + t^2)^(-3/2)), made in Dr.Jit (in
    numpy the 6 x 256^2 x 16 points of a default source took 1.5 s)."""
    r, k = int(res), int(k)
    idx = dr.arange(m.UInt32, 6 * r * r * k * k)
    texel, sub = idx // (k * k), idx % (k * k)
    face, rem = texel // (r * r), texel % (r * r)
    s = (m.Float(rem % r) + (m.Float(sub % k) + 0.5) / k) * (2.0 / r) - 1.0
    t = (m.Float(rem // r) + (m.Float(sub // k) + 0.5) / k) * (2.0 / r) - 1.0
    g = [dr.gather(m.Float, a, face) for a in _face_axes(m)]  # in bounds: face < 6
    major = [dr.gather(m.Float, a, face) for a in _face_majors(m)]  # in bounds: face < 6
    d = m.Array3f(major[0] + s * g[0] + t * g[3], major[1] + s * g[1] + t * g[4],
                  major[2] + s * g[2] + t * g[5])
    q = 1.0 + s * s + t * t
    return dr.normalize(d), 1.0 / (q * dr.sqrt(q))


def source_texels(radiance, res, m, supersample=SOURCE_SUPERSAMPLE):
    """Array3f (texel order) of ``radiance`` averaged over each texel of a
    res^2 cube: supersample^2 points at the centres of a regular grid in
    face coordinates, weighted by their solid angle (1 + s^2 + t^2)^(-3/2);
    differentiable in what ``radiance`` returns."""
    k = int(supersample)
    dirs, wts = _subtexel_points(res, k, m)
    val = m.Array3f(radiance(dirs)) * wts
    dr.eval(val, wts)       # once: block_sum would evaluate each channel anew
    return dr.block_sum(val, k * k) / dr.block_sum(wts, k * k)


def _texels_dr(texels, m):
    """numpy (6, r, r, 3) -> Array3f in texel order."""
    t = np.asarray(texels, dtype=np.float32).reshape(-1, 3)
    return m.Array3f(*(m.Float(t[:, c]) for c in range(3)))


# ---------------------------------------------------------------------------
# Specular: the split-sum prefiltered map
# ---------------------------------------------------------------------------

class PrefilteredMap:
    """Prefiltered radiance per GGX level (Karis 2013), looked up at
    (reflection direction, roughness): bilinear within a level, between
    levels by :func:`level_weights` at :func:`level_of_alpha`.

    Attributes: ``levels`` (list of numpy (6, r_k, r_k, 3)), ``alphas`` and
    ``roughness`` (numpy, per level: :func:`level_alphas` of the level
    count and level 0's resolution), ``res`` (per level).
    """

    def __init__(self, levels, module):
        self.module = module
        self._stack = _CubeStack(levels, module)
        self.levels = self._stack.levels
        self.res = self._stack.res
        self.alphas = level_alphas(len(levels), self.res[0])
        a2 = self.alphas ** 2
        # level 2's place on the first segment's axis (alpha^2 from the
        # mirror's to level 1's): the quadratic's third node
        self._tau = float((a2[2] - a2[0]) / (a2[1] - a2[0])) if len(a2) > 2 else None
        self.roughness = np.sqrt(self.alphas)
        self.roughness[0] = 0.0

    def attached(self, levels):
        """A copy whose lookups read ``levels`` (Array3f per level, e.g.
        carrying gradients: :meth:`_CubeStack.attached`)."""
        import copy
        out = copy.copy(self)
        out._stack = self._stack.attached(levels)
        return out

    def level(self, k):
        """Level k as a CubeMap."""
        return CubeMap(self.levels[k], self.module)

    def lookup(self, d, roughness, active=True):
        """Prefiltered radiance at directions d and roughness (Float or
        number, clamped to [0, 1]; NaN reads level 0): Array3f of d's
        backend, 0 where d is zero or not finite, or off ``active`` (such
        lanes read nothing: a G-buffer's background costs no gathers)."""
        m = self.module
        n = len(self.levels)
        r = bounds.clamp(m.Float(roughness) + dr.zeros(m.Float, dr.width(d)), 0.0, 1.0)
        x = bounds.clamp(level_of_alpha(pbr.alpha_from_roughness(r), self.alphas), 0.0, n - 1.0)
        k0 = dr.minimum(dr.floor(x), max(n - 2, 0))
        weights = level_weights(x - k0, k0, n, self._tau)
        k0 = m.UInt32(k0)                                      # x in [0, n - 1]: k0 <= n - 2
        out = m.Array3f(0.0)
        for i, w in zip((-1, 0, 1, 2), weights):
            if n > 2 or i in (0, 1):
                # in bounds: k0 an integer in [0, n - 2], k clamped to [0, n - 1]
                k = dr.minimum(m.UInt32(dr.maximum(m.Int32(k0) + i, 0)), n - 1)
                out += self._stack.lookup(d, k, active) * w
        return dr.maximum(out, 0.0)


def level_weights(t, k0, n, tau=None):
    """Weights of levels k0 - 1 .. k0 + 2 for a lookup at the continuous
    level index k0 + t (t in [0, 1]): from the mirror to level 1 (k0 = 0)
    in alpha^2 (level_of_alpha: t = (alpha^2 - alpha_0^2) / (alpha_1^2 -
    alpha_0^2)), by the quadratic through the mirror, level 1 and level 2
    (at t = ``tau``; linear when tau is None or n < 3): under the bench's
    sun, at roughness 0.05 and 40 degrees (t = 0.16, the sun 10 degrees
    away in the GGX tails), the line was 1.1 % low with levels within
    0.3 % of their own exact values, the quadratic 0.07 % high (the tail
    grows more slowly than alpha^2 toward level 2); between the log-spaced levels
    Catmull-Rom in log alpha (Catmull & Rom 1974: the cubic through the
    two levels with tangents (p_{k+1} - p_{k-1}) / 2).  The outer level
    missing at the rough end (k0 = n - 2) is extrapolated by the quadratic
    through the three levels below it (the segment then reproduces a
    quadratic in log alpha), at the narrow end (k0 = 1) linearly from the
    two above (narrow levels beside a sun are noisy, and a quadratic's
    weights 3, -3, 1 raised the noise: roughness 0.05 at 40 degrees under
    the sun, 0.9 % -> 1.3 %); linear when only two log-spaced levels exist.
    On the sun's environment, against Karis' integral at the lookup's
    alpha, linear blending of levels 1.3x apart in alpha was up to 2.3 %
    off (1.1x apart, 56 levels: 0.3 %), Catmull-Rom 0.2 %; in the last
    segment (roughness 0.9, 0-60 degrees) a linear end was 0.24-0.53 % off,
    the quadratic one 0.01-0.1 %.  The weights sum to 1.  Returns 4
    Floats."""
    t2 = t * t
    t3 = t2 * t
    w0, w1, w2, w3 = (0.5 * (-t + 2.0 * t2 - t3), 0.5 * (2.0 - 5.0 * t2 + 3.0 * t3),
                      0.5 * (t + 4.0 * t2 - 3.0 * t3), 0.5 * (t3 - t2))
    first = k0 <= 1.0                     # level k0 - 1 is the mirror or absent
    last = k0 >= n - 2.0                  # level k0 + 2 is absent
    # p_{k0-1} = 2 p_{k0} - p_{k0+1}
    f1, f2 = w1 + 2.0 * w0, w2 - w0
    # p_{k0+2} = 3 p_{k0+1} - 3 p_{k0} + p_{k0-1}
    l0, l1, l2 = w0 + w3, w1 - 3.0 * w3, w2 + 3.0 * w3
    mirror = k0 < 0.5                     # mirror to level 1
    linear = (mirror & (tau is None or n < 3)) | (first & last)   # or two log levels
    zero = 0.0 * t
    if tau is not None and n >= 3:
        # Lagrange weights of the nodes t = 0, 1, tau (levels 0, 1, 2)
        q0 = (t - 1.0) * (t - tau) / tau
        q1 = t * (t - tau) / (1.0 - tau)
        q2 = t * (t - 1.0) / (tau * (tau - 1.0))
        w1 = dr.select(mirror, q0, w1)
        w2 = dr.select(mirror, q1, w2)
        w3 = dr.select(mirror, q2, w3)
        w0 = dr.select(mirror, zero, w0)
        first = first & ~mirror
    w0 = dr.select(linear | first, zero, dr.select(last, l0, w0))
    w1 = dr.select(linear, 1.0 - t, dr.select(first, f1, dr.select(last, l1, w1)))
    w2 = dr.select(linear, t, dr.select(first, f2, dr.select(last, l2, w2)))
    w3 = dr.select(linear | last, zero, w3)
    return w0, w1, w2, w3


def prefilter_map(radiance, res=128, levels=None, samples=64, source_res=None, fis=True,
                  lod_bias=FIS_LOD_BIAS, env_samples=True, like=None):
    """Split-sum prefiltered environment (Karis 2013) with filtered
    importance sampling (Křivánek & Colbert 2008) and environment samples
    of its bright excess.

    Ref: Karis 2013, "Real Shading in Unreal Engine 4", Eq. 5 and the
    PrefilterEnvMap listing: with n = v = r, texel n of a level of GGX
    alpha holds
        P(n) = ∫ L(l) g(l) dl / ∫ g(l) dl,  g(l) = D(h) max(n.l, 0) / 4,
    h = normalize(n + l) (Karis' Σ L(l_i) (n.l_i) / Σ (n.l_i) over GGX
    samples estimates it; D(h)/4 is their density at n = v).  Here:
    - levels (:func:`level_alphas`): the mirror, then alphas geometric
      from a lobe one source texel wide to 1 (GGX is self-similar in
      alpha), each at its own resolution :func:`level_resolution` and
      sample count :func:`level_samples`; a lookup interpolates in log
      alpha by Catmull-Rom (:func:`level_weights`; alpha^2 below level 1).  Linear in
      roughness over 6 levels (the former layout) a sun's highlight read
      between levels was up to 12x too bright (the bench's split-sum map);
      Filament's quadratic roughness-to-level mapping over 10 levels still
      left errors of 25 % in the GGX tails near a sun;
    - L = L_c + L_x, the excess L_x above EXCESS_MEAN x the mean luminance
      (:class:`EnvSampler`).  L_c by Karis' estimator over GGX samples
      (Hammersley, rotated per texel above ROTATE_ALPHA_MIN), each a
      trilinear read of L_c's mip chain at Křivánek & Colbert's lod =
      max(0.5 log2(Ω_s / Ω_p) + lod_bias, 0), Ω_s = 1 / (samples pdf),
      Ω_p = 4 pi / (6 source_res^2), capped where the lobe changes
      faster than the footprint (FIS_FOOTPRINT_MAX).  L_x by multiple
      importance sampling
      (Veach 1997, Sec. 9.2, power heuristic) of the same GGX samples and
      ENV_SAMPLE_FRACTION environment samples per GGX sample in proportion
      to L_x as lookups reconstruct it (bilinear patches, :class:`EnvSampler`),
      both reading its mip 0 (a filtered read of a sun
      would count it where the environment samples count it too), over
      the same denominator Σ (n.l_i).
    Level 0 is the source cube's box mip at res when source_res is res
    times a power of 2 (the source itself at source_res == res).

    Args:
        radiance: callable, Array3f of unit directions -> Array3f RGB.
        res: face resolution of the narrow levels, >= 2.
        levels: level count (>= 1; default :func:`default_levels`).
        samples: GGX samples per texel of level 1 (more on rougher levels).
        source_res: face resolution of the radiance cube map sampled from
            ``radiance`` (default SOURCE_RES_FACTOR x res; each texel the mean of
            SOURCE_SUPERSAMPLE^2 points: :func:`source_texels`), with its
            box mip chain.
        fis: filtered importance sampling; False reads mip 0 only (plain
            importance sampling: aliases with few samples).
        lod_bias: added to the FIS lod (default FIS_LOD_BIAS).
        env_samples: False: no excess, GGX samples alone (Karis' estimator).
        like: Dr.Jit module or array naming the backend.
    Returns: PrefilteredMap.
    """
    m = _module(like)
    res = int(res)
    levels = default_levels(res) if levels is None else int(levels)
    samples = int(samples)
    if levels < 1 or samples < 1:
        raise ValueError(f"prefilter_map: levels and samples must be >= 1, got {levels}, {samples}")
    source_res = int(source_res or SOURCE_RES_FACTOR * res)
    base = CubeMap.from_radiance(radiance, source_res, m, SOURCE_SUPERSAMPLE)
    params = dict(res=res, levels=levels, samples=samples, source_res=source_res,
                  fis=bool(fis), lod_bias=float(lod_bias), env_samples=bool(env_samples),
                  supersample=SOURCE_SUPERSAMPLE)
    sampler = EnvSampler(base.texels, m, EXCESS_MEAN if env_samples else math.inf)
    texels = _texels_dr(base.texels, m)
    alphas = level_alphas(levels, res)
    out = [np.array(t, dtype=np.float64).T.reshape(6, level_resolution(res, a),
                                                   level_resolution(res, a), 3)
           for a, t in zip(alphas, _prefilter_levels(m, texels, params, sampler))]
    pm = PrefilteredMap(out, m)
    pm.params = params
    pm.sampler = sampler
    return pm


class EnvSampler:
    """The bright excess of a source cube and directions in proportion to
    its bilinear reconstruction.

    Split: texel j of luminance y_j keeps L_j min(1, tau / y_j) in the
    remainder and gives L_j (1 - min(1, tau / y_j)) to the excess, tau =
    ``excess_mean`` x the solid-angle-weighted mean luminance (a fixed
    per-texel scale, made from the primal: linear in the texels, so a
    gradient path splits as the primal does).

    Sampling follows the excess as lookups read it, the bilinear
    reconstruction of its luminance (with the seams' border taps, as
    :class:`CubeMap` reads it).  Each texel is cut into 2 x 2 quadrants,
    on each of which that reconstruction is one bilinear patch in face
    coordinates (its corners: :func:`_quadrant_corners`).  A table of
    ENV_TABLE_SIZE entries holds the quadrants, quadrant q owning the
    entries whose centre falls in its interval of the CDF of power_q =
    the patch's mean x the quadrant's solid angle, so pmf_q = count_q /
    size exactly; inside the quadrant the sample follows the patch
    (the linear marginal in s, then the linear conditional in t, each by
    inversion).  The density of a direction is then
    pdf_omega = pmf_q b(x, y) / (mean_q A_q) (1 + s^2 + t^2)^(3/2), b the
    patch, mean_q its mean, A_q = 1 / res^2 the quadrant's area in face
    coordinates: L_x / pdf varies only with the solid angle's Jacobian
    over a quadrant.  Drawn uniformly inside whole texels, a sun's
    bilinear ramps made the samples' weights vary by the ramp's range: on
    a rough level (alpha 0.45) beside the bench sky's small sun, where the
    excess is 88 % of the value, 0.8 % noise per texel at 1024 samples,
    0.08 % drawn by the patches.  A texel of the excess
    whose quadrants own no entry goes back to the remainder; a quadrant
    without entries is left to the GGX samples (pdf 0: their MIS weight
    is 1 there).  ``empty``: no excess (constant or dark environments, or
    excess_mean = inf)."""

    def __init__(self, texels, module, excess_mean=EXCESS_MEAN):
        m = self.module = module
        t = np.nan_to_num(np.asarray(texels, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        self.res = r = t.shape[1]
        lum = np.maximum(t @ np.array(pbr.LUMINANCE_RGB), 0.0)
        omega_q = texel_solid_angles_np(2 * r).reshape(-1)
        tau = float(excess_mean) * float((lum * texel_solid_angles_np(r)).sum() / (4.0 * math.pi))
        keep = np.where(lum > tau, tau / np.maximum(lum, 1e-300), 1.0) if tau > 0 \
            else np.ones_like(lum)
        # the CDF runs along each face's Morton (Z-order) curve of
        # quadrants, so that samples stratified in the table's entries are
        # stratified in 2-D over a bright region, not along its rows only
        order = _morton_order(2 * r)
        centres = (np.arange(ENV_TABLE_SIZE) + 0.5) / ENV_TABLE_SIZE
        total = 0.0
        for _ in range(4):
            corners = _quadrant_corners(lum * (1.0 - keep))
            power = _corners_mean(corners).reshape(-1) * omega_q
            total = power.sum()
            if not total > 0:
                break
            cdf = np.cumsum(power[order]) / total
            table = order[np.minimum(np.searchsorted(cdf, centres, side="right"),
                                     power.size - 1)]
            counts = np.bincount(table, minlength=power.size)
            # a texel of the excess that no entry draws goes back to the
            # remainder, which the GGX samples read filtered: read at mip 0
            # by them alone, the sky's faint excess beside a small sun was
            # 2-10 % noise on the rough levels (the bench's sky map)
            per_texel = counts.reshape(6, r, 2, r, 2).sum(axis=(2, 4))
            orphan = (per_texel == 0) & (keep < 1.0)
            if not orphan.any():
                break
            keep = np.where(orphan, 1.0, keep)
        self.keep = keep                                     # numpy (6, r, r)
        self._keep = m.Float(keep.reshape(-1).astype(np.float32))
        self.empty = not total > 0
        if self.empty:
            table = np.zeros(ENV_TABLE_SIZE, dtype=np.int64)
            counts = np.zeros(6 * 4 * r * r, dtype=np.int64)
            corners = np.zeros((6, 2 * r + 1, 2 * r + 1))
        self._table = m.UInt32(table.astype(np.uint32))
        self._pmf = m.Float((counts / ENV_TABLE_SIZE).astype(np.float32))
        self._corners = m.Float(corners.reshape(-1).astype(np.float32))

    def split(self, texels):
        """(remainder, excess) of an Array3f of the cube's texels (texel
        order), linear in them."""
        return texels * self._keep, texels * (1.0 - self._keep)

    def _patch(self, q):
        """The four corners (c00, c01, c10, c11: (row, column) offsets) of
        quadrant q's bilinear patch (UInt32 q < 6 (2 res)^2)."""
        m, n = self.module, 2 * self.res
        face, rem = q // (n * n), q % (n * n)
        base = (face * (n + 1) + rem // n) * (n + 1) + rem % n
        # in bounds: base indexes a corner of quadrant q < 6 n^2 in the
        # (6, n + 1, n + 1) corner grid, the other three lie beside it
        return [dr.gather(m.Float, self._corners, base + o) for o in (0, 1, n + 1, n + 2)]

    def sample(self, u, v, w):
        """Directions (unit Array3f) and their densities (1/sr) from three
        uniform Floats in [0, 1)."""
        m, n = self.module, 2 * self.res
        e = bounds.cell(u * ENV_TABLE_SIZE, ENV_TABLE_SIZE)
        q = dr.gather(m.UInt32, self._table, e)            # in bounds: e < ENV_TABLE_SIZE
        face, rem = q // (n * n), q % (n * n)
        row, col = rem // n, rem % n
        c00, c01, c10, c11 = self._patch(q)
        v, w = (bounds.clamp(bounds.finite(x), 0.0, 1.0) for x in (v, w))   # NaN: the corner
        x = _sample_linear(c00 + c10, c01 + c11, v)
        y = _sample_linear(dr.lerp(c00, c01, x), dr.lerp(c10, c11, x), w)
        s = 2.0 * (m.Float(col) + x) / n - 1.0
        t = 2.0 * (m.Float(row) + y) / n - 1.0
        g = [dr.gather(m.Float, a, face) for a in _face_axes(m)]  # in bounds: face < 6
        major = [dr.gather(m.Float, a, face) for a in _face_majors(m)]  # in bounds: face < 6
        d = m.Array3f(major[0] + s * g[0] + t * g[3], major[1] + s * g[1] + t * g[4],
                      major[2] + s * g[2] + t * g[5])
        pmf = dr.gather(m.Float, self._pmf, q)             # in bounds: q < 6 n^2 (the table's)
        return dr.normalize(d), self._density(pmf, (c00, c01, c10, c11), x, y, s, t)

    def pdf(self, d):
        """The density (1/sr) with which :meth:`sample` draws unit
        directions d (0 for zero or non-finite d)."""
        m, n = self.module, 2 * self.res
        ok = bounds.all_finite(d) & (dr.maximum(dr.maximum(dr.abs(d.x), dr.abs(d.y)),
                                                dr.abs(d.z)) > 0)
        d = dr.select(ok, d, m.Array3f(0.0, 0.0, 1.0))
        face, s, t = face_coords(d)
        fx = bounds.clamp(0.5 * (s + 1.0) * n, 0.0, float(n))
        fy = bounds.clamp(0.5 * (t + 1.0) * n, 0.0, float(n))
        col, row = bounds.cell(fx, n), bounds.cell(fy, n)
        q = (face * n + row) * n + col                     # face < 6, row and col < n
        p = dr.gather(m.Float, self._pmf, q, ok)           # in bounds: q < 6 n^2
        corners = self._patch(dr.select(ok, q, 0))
        x, y = fx - m.Float(col), fy - m.Float(row)
        return dr.select(ok, self._density(p, corners, x, y, s, t), 0.0)

    def _density(self, pmf, corners, x, y, s, t):
        c00, c01, c10, c11 = corners
        mean = 0.25 * (c00 + c01 + c10 + c11)
        b = dr.lerp(dr.lerp(c00, c01, x), dr.lerp(c10, c11, x), y)
        q = 1.0 + s * s + t * t
        p = pmf * b / dr.maximum(mean, WEIGHT_SUM_MIN) * q * dr.sqrt(q) * float(self.res ** 2)
        return dr.select(mean > 0, p, 0.0)


def _sample_linear(a0, a1, u):
    """x in [0, 1] with density proportional to (1 - x) a0 + x a1 (a0, a1
    >= 0) by inversion of its CDF, u uniform in [0, 1]: x = u (a0 + a1) /
    (a0 + sqrt(a0^2 + u (a1^2 - a0^2))), the root of the quadratic without
    cancellation; uniform where a0 = a1 = 0."""
    den = a0 + dr.sqrt(dr.maximum(dr.lerp(a0 * a0, a1 * a1, u), 0.0))
    x = dr.select(den > 0, u * (a0 + a1) / dr.maximum(den, WEIGHT_SUM_MIN), u)
    return bounds.clamp(x, 0.0, 1.0)


def _quadrant_corners(values):
    """The bilinear reconstruction of a cube's scalar texels (numpy (6, r,
    r); with the seams' border taps, as :class:`CubeMap` reads it) at the
    corners of every quadrant (half a texel a side): numpy (6, 2r + 1,
    2r + 1), node (a, b) at face coordinates (b / r - 1, a / r - 1).  A
    texel centre holds its own value, an edge's midpoint the mean of the
    two texels beside it, a texel corner the mean of four (border texels
    at the face's edges); on each quadrant the reconstruction is the
    bilinear patch of its four corners."""
    r = values.shape[1]
    idx, wts = _pad_taps(int(r))
    flat = np.asarray(values, dtype=np.float64).reshape(-1)
    padded = np.einsum("pk,pk->p", wts, flat[idx]).reshape(6, r + 2, r + 2)

    def interleave(a, axis):
        mids = 0.5 * (np.take(a, range(0, r + 1), axis) + np.take(a, range(1, r + 2), axis))
        inner = np.take(a, range(1, r + 1), axis)
        shape = list(a.shape)
        shape[axis] = 2 * r + 1
        out = np.empty(shape)
        sl = [slice(None)] * a.ndim
        sl[axis] = slice(0, None, 2)
        out[tuple(sl)] = mids
        sl[axis] = slice(1, None, 2)
        out[tuple(sl)] = inner
        return out
    return interleave(interleave(padded, 2), 1)


def _corners_mean(corners):
    """Mean of each quadrant's bilinear patch, numpy (6, 2r, 2r), from
    :func:`_quadrant_corners`'s grid."""
    c = corners
    return 0.25 * (c[:, :-1, :-1] + c[:, :-1, 1:] + c[:, 1:, :-1] + c[:, 1:, 1:])


@functools.lru_cache(maxsize=None)
def _morton_order(r: int) -> np.ndarray:
    """Texel indices of a (6, r, r) cube, face by face, each face along
    its Morton (Z-order) curve (row and column bits interleaved)."""
    i, j = np.meshgrid(np.arange(r), np.arange(r), indexing="ij")
    code = np.zeros((r, r), dtype=np.int64)
    for b in range(max(int(r - 1).bit_length(), 1)):
        code |= ((j >> b) & 1) << (2 * b) | ((i >> b) & 1) << (2 * b + 1)
    within = np.argsort(code.reshape(-1), kind="stable")
    return (np.arange(6)[:, None] * r * r + within[None, :]).reshape(-1)


def _face_majors(m):
    """The faces' major axes [x, y, z] as three Float arrays of ``m``."""
    key = ("major", m)
    if key not in _FACE_AXES:
        _FACE_AXES[key] = [m.Float(FACES[:, 0, i]) for i in range(3)]
    return _FACE_AXES[key]


def _source_stacks(m, texels, params, sampler):
    """(remainder's mip stack, excess's stack or None) of the source cube's
    ``texels`` (Array3f in texel order), as :func:`prefilter_map` reads
    them; differentiable in the texels."""
    src_res = params["source_res"]
    remainder, excess = sampler.split(texels)
    mips = mip_chain_dr(remainder, src_res, m) if params["fis"] else [remainder]
    source = _CubeStack([np.zeros((6, r, r, 3)) for r in
                         _mip_resolutions(src_res, len(mips))], m).attached(mips)
    bright = None if sampler.empty else \
        _CubeStack([np.zeros((6, src_res, src_res, 3))], m).attached([excess])
    return source, bright


def _source_stacks_transposed(g_source, g_bright, params, sampler, n_mips):
    """The adjoint of :func:`_source_stacks`: numpy adjoints of the two
    stacks' flat data (None for a missing excess) -> numpy (6 r^2, 3)
    adjoint of the source texels (through the border taps, the box mips
    and the split, each transposed in numpy)."""
    src_res = params["source_res"]

    def unpad(g_flat, r, offset):
        idx, wts = _pad_taps(int(r))
        g = np.asarray(g_flat[offset:offset + idx.shape[0] * 3], dtype=np.float64).reshape(-1, 3)
        out = np.zeros((6 * r * r, 3))
        for k in range(idx.shape[1]):
            np.add.at(out, idx[:, k], wts[:, k, None] * g)
        return out
    resolutions = _mip_resolutions(src_res, n_mips)
    offsets, off = [], 0
    for r in resolutions:
        offsets.append(off)
        off += 6 * (r + 2) ** 2 * 3
    g = unpad(g_source, resolutions[-1], offsets[-1])
    for j in range(n_mips - 2, -1, -1):             # a parent's adjoint to its 4 children
        r = resolutions[j]
        h = r // 2
        up = np.repeat(np.repeat(g.reshape(6, h, h, 3), 2, axis=1), 2, axis=2) * 0.25
        g = unpad(g_source, r, offsets[j]) + up.reshape(-1, 3)
    keep = sampler.keep.reshape(-1, 1)
    g = g * keep
    if g_bright is not None:
        g = g + unpad(g_bright, src_res, 0) * (1.0 - keep)
    return g


def _prefilter_chunks(m, texels, params, sampler, only=None, stacks=None):
    """The texels of :func:`prefilter_map`'s levels from the source cube's
    ``texels`` (Array3f in texel order; split by ``sampler``), in chunks:
    yields (level k, numpy texel indices, Array3f values), differentiable
    in the texels.  ``only``: per level the numpy indices to compute (None:
    every texel); a texel's samples are seeded by its own index, so any
    subset gives the values the whole level has there.  ``stacks``: the
    (source, bright) stacks to read instead of those of the texels."""
    res, samples, lod_bias = params["res"], params["samples"], params["lod_bias"]
    src_res = params["source_res"]
    source, bright = stacks or _source_stacks(m, texels, params, sampler)
    omega_p = 4.0 * math.pi / (6.0 * src_res ** 2)
    for k, alpha in enumerate(level_alphas(params["levels"], res)):
        r_k = level_resolution(res, alpha)
        ids = np.arange(6 * r_k * r_k) if only is None else np.asarray(only[k], dtype=np.int64)
        if ids.size == 0:
            continue
        if k == 0 and _mirror_mip(params) is not None:
            mirror = mip_chain_dr(texels, src_res, m, res_min=res)[_mirror_mip(params)]
            # in bounds: ids index the mirror's own 6 res^2 texels
            yield k, ids, dr.gather(m.Array3f, mirror, m.UInt32(ids.astype(np.uint32)))
            continue
        n_k = level_samples(samples, res, alpha) if k else samples
        n_e = 0 if bright is None else max(int(round(ENV_SAMPLE_FRACTION * n_k)), 1)
        u = hammersley(n_k)
        u1, u2 = m.Float(u[0]), m.Float(u[1])
        normals = texel_directions_np(r_k).reshape(-1, 3)
        per_chunk = max(PREFILTER_CHUNK // (n_k + n_e), 1)
        for a in range(0, ids.size, per_chunk):
            sel = ids[a:a + per_chunk]
            nd, tid = normals[sel], m.UInt32(sel.astype(np.uint32))
            num, den = _prefilter_texels(
                m, nd, float(alpha), n_k, u1, u2, source, lod_bias, omega_p, tid,
                level=k, rotate=bool(alpha > ROTATE_ALPHA_MIN), bright=bright,
                sampler=sampler, n_env=n_e)
            if n_e:
                num += _prefilter_env_texels(m, nd, float(alpha), n_k, n_e, sampler, bright,
                                             tid, level=k) * (n_k / n_e)
            yield k, sel, num / dr.maximum(den, WEIGHT_SUM_MIN)


def _mirror_mip(params):
    """j where level 0 is the source's box mip j (source_res = res 2^j),
    else None (level 0 is then prefiltered at ALPHA_MIN)."""
    src, res = int(params["source_res"]), int(params["res"])
    j = 0
    while src > res and src % 2 == 0:
        src //= 2
        j += 1
    return j if src == res else None


def _prefilter_levels(m, texels, params, sampler):
    """The levels of :func:`prefilter_map` (:func:`_prefilter_chunks`),
    each an Array3f in texel order, evaluated a chunk at a time."""
    out = [dr.zeros(m.Array3f, 6 * level_resolution(params["res"], a) ** 2)
           for a in level_alphas(params["levels"], params["res"])]
    for k, ids, part in _prefilter_chunks(m, texels, params, sampler):
        # in bounds: the chunk's texels of level k
        dr.scatter(out[k], part, m.UInt32(ids.astype(np.uint32)))
        dr.eval(out[k])                 # one chunk at a time in memory
    return out


class _PrefilterOp(dr.CustomOp):
    """The prefiltered levels as a function of the source cube's texels,
    with their own derivatives (the map is linear in the texels):

    - forward (render_forward): the prefilter of the texels' tangent, one
      precompute's cost;
    - backward (render_backward): only the level texels whose adjoint is
      non-zero (those a render's lookups read: their bilinear taps) are
      computed again, under AD, and their adjoint sent back to the source
      texels: a frame reads a small part of the map, so this costs a
      fraction of a precompute where re-running the whole prefilter
      under AD cost 2.1-2.4x one (res 128, 64 x 32 environment)."""

    def eval(self, texels, pm):
        self.pm, self.texels = pm, dr.detach(texels)
        m = pm.module
        return [_texels_dr(t, m) for t in pm.levels]

    def forward(self):
        pm = self.pm
        d_texels = dr.detach(self.grad_in("texels"))
        self.set_grad_out(_prefilter_levels(pm.module, d_texels, pm.params, pm.sampler))

    def backward(self):
        pm, m, p = self.pm, self.pm.module, self.pm.params
        grads = self.grad_out()
        only = []
        for g in grads:
            a = np.abs(np.array(g, dtype=np.float32)).sum(axis=0)
            only.append(np.nonzero(a > 0)[0])
        # AD from the filtered samples to the stacks' flat data only; the
        # border taps, mips and split are transposed in numpy (AD through
        # them made accumulation kernels that missed Dr.Jit's kernel cache at
        # every step: 2 s of compilation a backward pass)
        with dr.suspend_grad():
            source, bright = _source_stacks(m, self.texels, p, pm.sampler)
        leaves = [m.Float(source.data)] + ([m.Float(bright.data)] if bright is not None else [])
        import copy
        source, bright = copy.copy(source), copy.copy(bright)
        source.data = leaves[0]
        if bright is not None:
            bright.data = leaves[1]
        g_level0 = np.zeros((6 * p["res"] ** 2, 3))
        with dr.resume_grad():
            for leaf in leaves:
                dr.enable_grad(leaf)
            loss = m.Float(0.0)
            for k, ids, part in _prefilter_chunks(m, self.texels, p, pm.sampler, only,
                                                  stacks=(source, bright)):
                # in bounds: ids are texels of level k (from its adjoint's length)
                g = dr.gather(m.Array3f, dr.detach(grads[k]), m.UInt32(ids.astype(np.uint32)))
                if k == 0 and _mirror_mip(p) is not None:
                    np.add.at(g_level0, ids, np.array(g, dtype=np.float64).T)   # the source's mip
                    continue
                loss += dr.sum(dr.dot(part, g))
            dr.backward_from(loss, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
        g_leaves = [np.array(dr.grad(leaf), dtype=np.float64) for leaf in leaves]
        g_mirror = g_level0
        for _ in range(_mirror_mip(p) or 0):   # a box mip's adjoint: a quarter to each child
            r = int(round(math.sqrt(g_mirror.shape[0] / 6)))
            g_mirror = np.repeat(np.repeat(g_mirror.reshape(6, r, 1, r, 1, 3), 2, axis=2), 2,
                                 axis=4).reshape(-1, 3) * 0.25
        g = _source_stacks_transposed(g_leaves[0], g_leaves[1] if bright is not None else None,
                                      p, pm.sampler, len(source.res)) + g_mirror
        self.set_grad_in("texels", m.Array3f(*(m.Float(g[:, c].astype(np.float32))
                                                for c in range(3))))


def prefilter_attached(pm, radiance, like=None):
    """The prefiltered map ``pm`` (from :func:`prefilter_map`) whose lookups
    carry the gradients of what ``radiance`` returns: the same texels,
    their derivative the prefilter's, linear in the radiance (the source
    cube read again under AD; the prefilter's derivative by
    :class:`_PrefilterOp`, with the primal's samples)."""
    m = _module(like)
    p = pm.params
    texels = source_texels(radiance, p["source_res"], m, p.get("supersample", 1))
    if not dr.grad_enabled(texels):
        return pm
    return pm.attached(list(dr.custom(_PrefilterOp, texels, pm)))


def _mip_resolutions(res: int, count: int):
    return [int(res) >> k for k in range(count)]


def fis_lod(pdf, samples, omega_p, lod_bias=FIS_LOD_BIAS):
    """Source mip level of a filtered importance sample (unclamped).

    Ref: Křivánek & Colbert 2008, "Real-time Shading with Filtered
    Importance Sampling", Sec. 4 (Colbert & Křivánek 2007, GPU Gems 3,
    ch. 20, Eq. 13): lod = 0.5 log2(Ω_s / Ω_p) + bias with the sample's
    solid angle Ω_s = 1 / (samples pdf) and a level-0 texel's Ω_p; each
    level up quadruples a texel's solid angle, hence the 0.5.

    Args: pdf: Float density of the sample (1/sr); samples: their count;
    omega_p: solid angle of a source texel (sr); lod_bias: added.
    """
    omega_s = 1.0 / (samples * dr.maximum(pdf, PDF_MIN))
    return 0.5 * dr.log2(omega_s / omega_p) + lod_bias


def _uniforms(key, level, salt, count):
    """``count`` uniform Floats in [0, 1) per lane, a hash of the lane's
    UInt32 ``key`` and the level (TEA, 8 rounds): a function of the key
    alone, so a texel draws the same numbers in any subset of its level
    (PCG32 streams also depend on the lane's position in the array)."""
    m = _module(key)
    a, b = tea(key, m.UInt32(int(level) ^ int(salt)), 8)
    out = []
    while len(out) < count:
        out += [m.Float(a >> 8) * (1.0 / (1 << 24)), m.Float(b >> 8) * (1.0 / (1 << 24))]
        a, b = tea(a, b, 8)
    return out[:count]


def _prefilter_texels(m, normals, alpha, samples, u1, u2, source, lod_bias, omega_p, tid,
                      level=0, rotate=False, bright=None, sampler=None, n_env=0):
    """The GGX samples' sums over one chunk of prefilter_map's texels:
    numpy (T, 3) normals -> (Array3f numerator, Float denominator) per
    texel, Σ (L_c(l) + w_b L_x(l)) max(n.l, 0) and Σ max(n.l, 0): L_c the
    filtered read of ``source`` (the remainder's mips), L_x the mip-0 read
    of ``bright`` (the excess; none when None), w_b the power-heuristic
    weight against ``n_env`` samples of ``sampler``.  ``tid``: the texels'
    indices in their level (UInt32), ``level``: the level (they seed each
    texel's rotation of the point set)."""
    T = normals.shape[0]
    n_mips = len(source.res)
    idx = dr.arange(m.UInt32, T * samples)
    texel, i = idx // samples, idx % samples
    nrm = m.Array3f(*(m.Float(c) for c in normals.T))
    n = dr.gather(m.Array3f, nrm, texel)           # in bounds: texel < T (idx < T * samples)
    # Each texel's Hammersley set rotated (Cranley-Patterson) by a shift of
    # its own: the same unrotated set at every texel put its point (0, 0)
    # (h = n, so l = n) on every texel's own direction, and the texels
    # facing a small bright source all read it there: a bright spot around
    # the sun on the rough levels (+30 % at roughness 1).
    # On narrow lobes (alpha <= ROTATE_ALPHA_MIN) every sample lies near n
    # anyway and the rotation would only add noise at a source's edge: the
    # set stays as it is there.
    x, y = dr.gather(m.Float, u1, i), dr.gather(m.Float, u2, i)  # in bounds: i < samples
    if rotate:
        sx, sy = _uniforms(tid, level, SALT_PREFILTER, 2)
        x = x + dr.gather(m.Float, sx, texel)                     # in bounds: texel < T
        y = y + dr.gather(m.Float, sy, texel)                     # in bounds: texel < T
    uu = m.Array2f(x - dr.floor(x), y - dr.floor(y))
    up = m.Array3f(0.0, 0.0, 1.0)                               # n = v in the local frame
    h_local = microfacet.sample_vndf_ggx(up, alpha, alpha, uu)
    l_local = 2.0 * h_local.z * h_local - up
    l = to_world(l_local, n)
    # Density of l: G1(v) D(h) / (4 cos theta_v) = D(h) / 4 at v = n.
    pdf = microfacet.pdf_vndf_reflect_ggx(up, l_local, alpha, alpha)
    lod = fis_lod(pdf, samples, omega_p, lod_bias)
    chord = dr.sqrt(dr.maximum(2.0 * (1.0 - l_local.z), 0.0))
    scale = (4.0 * alpha * alpha + chord * chord) / dr.maximum(chord, 1e-12)
    lod = dr.minimum(lod, dr.log2(FIS_FOOTPRINT_MAX * scale / math.sqrt(omega_p)))
    lod = bounds.clamp(lod, 0.0, n_mips - 1.0)
    l0 = dr.minimum(dr.floor(lod), max(n_mips - 2, 0))
    lt = lod - l0
    l0 = m.UInt32(l0)
    L = dr.lerp(source.lookup(l, l0), source.lookup(l, dr.minimum(l0 + 1, n_mips - 1)), lt)
    wgt = dr.maximum(l_local.z, 0.0)
    if bright is not None:
        w_b = mis_weight_power(samples * pdf, n_env * sampler.pdf(dr.normalize(l))) if n_env else 1.0
        L = L + bright.lookup(l, dr.zeros(m.UInt32, dr.width(l))) * w_b
    val = L * wgt
    dr.eval(val, wgt)       # once: block_sum would evaluate each channel's samples anew
    return dr.block_sum(val, samples), dr.block_sum(wgt, samples)


def _prefilter_env_texels(m, normals, alpha, n_lobe, n_env, sampler, bright, tid, level=0):
    """The environment samples' sum over one chunk of prefilter_map's
    texels: Σ w_e L_x(l) g(l) / p_e(l) (Array3f per texel), g = D(h)
    max(n.l, 0) / 4, over n_env samples of ``sampler`` a texel (stratified
    in its table, seeded by texel index ``tid`` and level), w_e the power heuristic
    against the n_lobe GGX samples, L_x the mip-0 read of ``bright``."""
    T = normals.shape[0]
    idx = dr.arange(m.UInt32, T * n_env)
    texel, i = idx // n_env, idx % n_env
    nrm = m.Array3f(*(m.Float(c) for c in normals.T))
    n = dr.gather(m.Array3f, nrm, texel)           # in bounds: texel < T (idx < T * n_env)
    # in bounds: texel < T, the chunk's texels
    u0, u1, u2 = _uniforms(dr.gather(m.UInt32, tid, texel) * n_env + i, level, SALT_ENV_SAMPLES, 3)
    u = dr.minimum((m.Float(i) + u0) / n_env, 0.99999994)
    l, p_e = sampler.sample(u, u1, u2)
    s, t = basis_from_normal(n)
    l_local = m.Array3f(dr.dot(l, s), dr.dot(l, t), dr.dot(l, n))
    up = m.Array3f(0.0, 0.0, 1.0)
    p_b = microfacet.pdf_vndf_reflect_ggx(up, l_local, alpha, alpha)   # D(h) / 4
    w = mis_weight_power(n_env * p_e, n_lobe * p_b) * p_b * dr.maximum(l_local.z, 0.0)
    L = bright.lookup(l, dr.zeros(m.UInt32, dr.width(l)))
    val = dr.select(p_e > 0, L * (w / dr.maximum(p_e, PDF_MIN)), 0.0)
    dr.eval(val)            # once: block_sum would evaluate each channel's samples anew
    return dr.block_sum(val, n_env)
