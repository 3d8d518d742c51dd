"""Irradiance probes: a regular 3-D grid of spherical-harmonic irradiance
samples, interpolated per shading point with the weights of Majercik et
al. 2019 against light leaking through walls, in pure Dr.Jit (any backend).

Ref: Majercik, Guertin, Nowrouzezahrai, McGuire 2019, "Dynamic Diffuse
Global Illumination with Ray-Traced Irradiance Fields", JCGT 8(2), Sec. 3
(the irradiance field and its probe weights) and Majercik, Marrs, Spjut,
McGuire 2021, "Scaling Probe-Based Real-Time Dynamic Global Illumination
for Production", JCGT 10(2), Sec. 3.1 (the self-shadow bias).  Probes store
their irradiance as SH (Ramamoorthi & Hanrahan 2001, through
:func:`shading.realtime.ibl.sh.sh_irradiance_coeffs`) rather than the
papers' octahedral irradiance maps; the distance moments are octahedral
maps as in the paper (Cigolle et al. 2014, "A Survey of Efficient
Representations for Independent Unit Vectors", JCGT 3(2), Sec. 3.5).

The field at a point p with unit normal n, seen from the direction v
(unit, toward the viewer):

1. the query point is moved off the surface, p_b = p + (b_n n + b_v v) s,
   s the smallest probe spacing (the self-shadow bias: the distance
   moments are not queried at the surface itself);
2. the 8 probes of p_b's grid cell each get the weight
       w_i = t_i * b_i * c_i,
   t_i the trilinear weight of p_b, b_i = ((1 + d_i.n) / 2)^2 + BACKFACE_FLOOR
   the smooth back-face weight (d_i the unit direction from p to probe i:
   a probe behind the surface counts little but never nothing, so a point
   whose cell has probes on one side only is still lit), and c_i the
   visibility: 1 where p_b is no farther from probe i than the mean
   distance mu the probe saw in that direction, else Chebyshev's
   one-sided bound sigma^2 / (sigma^2 + (r - mu)^2), cubed (the paper's
   sharpening), sigma^2 = E[r^2] - mu^2 (variance shadow maps' test);
   weights below CRUSH are crushed by (w / CRUSH)^2 (the paper's cubic
   fall-off near zero);
3. E(p, n) = sum_i w_i E_i(n) / sum_i w_i, E_i(n) the probe's SH
   irradiance (clamped at 0).

A field whose probes all hold the same irradiance returns it exactly,
whatever the weights; with the back-face and visibility weights off a
field linear in position is reproduced exactly (trilinear interpolation).
Non-finite points or normals read probe 0 with finite weights and give a
finite value.
"""
from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Optional, Sequence

import drjit as dr
import numpy as np

from ... import bounds
from ...arrays import backend
from ..ibl.sh import (_order_of, sh_basis, sh_count, sh_eval_gathered, sh_irradiance_coeffs,
                      sphere_quadrature)

#: Floor of the smooth back-face weight (Majercik et al. 2019): a probe
#: straight behind the surface keeps this much of its weight.
BACKFACE_FLOOR = 0.2

#: Weights below this are crushed by (w / CRUSH)^2 (Majercik et al. 2019):
#: a nearly invisible probe fades out instead of tinting the result.
CRUSH = 0.2

#: Exponent of the Chebyshev visibility weight (the paper's sharpening).
CHEBYSHEV_POWER = 3

#: Default self-shadow bias along the normal and toward the viewer, in
#: units of the smallest probe spacing (Majercik et al. 2021's split of
#: one bias into 0.2 n + 0.8 v, at a bias of 0.3 spacings).
NORMAL_BIAS = 0.06
VIEW_BIAS = 0.24

#: A probe whose hits are back faces over more than this fraction of
#: their solid angle is inside geometry (or outside a closed room) and is
#: switched off (Majercik et al. 2021, Sec. 4: the probe classification).
BACKFACE_FRACTION_MAX = 0.25

#: Exponent of the cosine lobe that blends the ray distances into each
#: texel of a probe's moment map (Majercik et al. 2019 blend distances
#: with a high cosine power: each texel sees the distances around it).
MOMENT_LOBE_POWER = 50

#: The variance floor of the visibility test (squared world units, times
#: the spacing squared): keeps a probe whose distances all agree from
#: cutting everything just past its mean.
VARIANCE_FLOOR = 1e-6

#: Floor of a probe's back-face and visibility weight before the crush
#: (Majercik et al. 2019's shader): a point that every probe of its cell
#: sees as hidden still gets their trilinear mean, not black.
WEIGHT_FLOOR = 1e-6


# ---------------------------------------------------------------------------
# Octahedral mapping of directions (Cigolle et al. 2014, Sec. 3.5)
# ---------------------------------------------------------------------------

def _sign_not_zero(x):
    return dr.select(x >= 0.0, 1.0, -1.0)


def octahedral_encode(d):
    """Unit 3-vectors -> points of the square [-1, 1]^2: project onto the
    octahedron |x| + |y| + |z| = 1, then fold the lower half (z < 0) over
    the square's corners.  Not finite or zero directions give (0, 0)."""
    m = backend(d)
    l1 = dr.abs(d.x) + dr.abs(d.y) + dr.abs(d.z)
    ok = bounds.all_finite(d) & (l1 > 0.0)
    inv = dr.select(ok, dr.rcp(dr.select(ok, l1, 1.0)), 0.0)
    x, y, z = (dr.select(ok, c, 0.0) * inv for c in (d.x, d.y, d.z))
    fx = (1.0 - dr.abs(y)) * _sign_not_zero(x)
    fy = (1.0 - dr.abs(x)) * _sign_not_zero(y)
    return m.Array2f(dr.select(z < 0.0, fx, x), dr.select(z < 0.0, fy, y))


def octahedral_decode(e):
    """Inverse of :func:`octahedral_encode`: points of [-1, 1]^2 -> unit
    3-vectors."""
    m = backend(e)
    z = 1.0 - dr.abs(e.x) - dr.abs(e.y)
    fx = (1.0 - dr.abs(e.y)) * _sign_not_zero(e.x)
    fy = (1.0 - dr.abs(e.x)) * _sign_not_zero(e.y)
    x = dr.select(z < 0.0, fx, e.x)
    y = dr.select(z < 0.0, fy, e.y)
    return dr.normalize(m.Array3f(x, y, z))


def octahedral_texel_directions(res: int) -> np.ndarray:
    """The directions of the centres of a res x res octahedral map's
    texels, (res, res, 3) float64, row-major (row = v, column = u)."""
    c = (np.arange(res) + 0.5) / res * 2.0 - 1.0
    u, v = np.meshgrid(c, c)
    z = 1.0 - np.abs(u) - np.abs(v)
    x = np.where(z < 0, (1.0 - np.abs(v)) * np.where(u >= 0, 1.0, -1.0), u)
    y = np.where(z < 0, (1.0 - np.abs(u)) * np.where(v >= 0, 1.0, -1.0), v)
    d = np.stack([x, y, z], -1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------
# The weights
# ---------------------------------------------------------------------------

def backface_weight(to_probe, n, floor: float = BACKFACE_FLOOR):
    """((1 + d.n) / 2)^2 + floor for the unit direction d from the point to
    the probe and the unit normal n: 1 + floor facing the probe, floor
    with the probe straight behind."""
    t = (1.0 + dr.dot(to_probe, n)) * 0.5
    return t * t + floor


def chebyshev_visibility(r, mean, mean2, power: int = CHEBYSHEV_POWER,
                         variance_floor: float = 0.0):
    """The chance, bounded by Chebyshev's one-sided inequality, that the
    probe sees a point at distance ``r`` given the mean ``mean`` and mean
    square ``mean2`` of the distances it saw in that direction: 1 for
    r <= mean, else (s^2 / (s^2 + (r - mean)^2))^power, s^2 = mean2 -
    mean^2 (at least ``variance_floor``)."""
    var = dr.maximum(mean2 - mean * mean, variance_floor)
    excess = dr.maximum(r - mean, 0.0)
    denom = var + excess * excess
    c = dr.select(denom > 0.0, var / dr.select(denom > 0.0, denom, 1.0), 1.0)
    c = c ** power if power != 1 else c
    return dr.select(r <= mean, 1.0, c)


def crush(w, threshold: float = CRUSH):
    """w, with the weights below ``threshold`` multiplied by
    (w / threshold)^2."""
    return dr.select(w < threshold, w * (w * w) / (threshold * threshold), w)


# ---------------------------------------------------------------------------
# The grid
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ProbeGrid:
    """nx x ny x nz probes at the centres of the cells of a regular grid
    that divides the box [lo, hi] into nx x ny x nz cells (one probe on an
    axis sits at the box's middle along it).  No probe lies on the box's
    faces, which are walls when the box is a room's or the scene's bounds:
    a probe on a wall sees half its sphere behind it.  Points between a
    face and the outer probes read those probes (constant extrapolation).
    Probe (i, j, k) is number i + nx (j + ny k)."""
    lo: tuple
    hi: tuple
    counts: tuple

    def __post_init__(self):
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.all(np.isfinite(lo))
                                                         and np.all(np.isfinite(hi))):
            raise ValueError("ProbeGrid: lo and hi must be finite 3-vectors, got %r, %r"
                             % (self.lo, self.hi))
        if not np.all(hi >= lo):
            raise ValueError("ProbeGrid: hi %r must be >= lo %r on every axis"
                             % (self.hi, self.lo))
        c = tuple(int(x) for x in self.counts)
        if len(c) != 3 or min(c) < 1:
            raise ValueError("ProbeGrid: counts must be three integers >= 1, got %r"
                             % (self.counts,))

    @property
    def count(self) -> int:
        nx, ny, nz = self.counts
        return int(nx) * int(ny) * int(nz)

    def spacing(self) -> np.ndarray:
        """The distance between neighbouring probes per axis: the cells'
        size (the box's extent on an axis of one probe)."""
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        return (hi - lo) / np.asarray(self.counts, float)

    def first(self) -> np.ndarray:
        """The position of probe (0, 0, 0): the first cell's centre."""
        return np.asarray(self.lo, float) + 0.5 * self.spacing()

    def min_spacing(self) -> float:
        s = self.spacing()
        s = s[(np.asarray(self.counts) > 1) & (s > 0)]
        return float(s.min()) if s.size else 1.0

    def positions(self) -> np.ndarray:
        """(count, 3) float64 probe positions, in probe order."""
        o, sp = self.first(), self.spacing()
        axes = [o[a] + sp[a] * np.arange(int(self.counts[a])) for a in range(3)]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x.ravel(), y.ravel(), z.ravel()], -1)


class ProbeField:
    """A :class:`ProbeGrid` with each probe's SH irradiance coefficients
    and, optionally, its distance moments.

    Args:
        grid: the probes.
        irradiance: (count, K, 3) SH irradiance coefficients per probe (the
            radiance's SH convolved with the clamped cosine,
            :func:`shading.realtime.ibl.sh.sh_irradiance_coeffs`).
        moments: None (no visibility test) or (count, R, R, 2): per probe an
            R x R octahedral map of the mean and mean square distance to
            the first surface in each direction.
        like: a Dr.Jit array or module whose backend holds the data.
        active: None (every probe in use) or one 0/1 value per probe: 0 for
            a probe inside geometry or outside the scene's room (most of
            its rays hit back faces), which then weighs nothing.
    """

    def __init__(self, grid: ProbeGrid, irradiance, moments=None, like=None, active=None):
        c = np.asarray(irradiance, dtype=np.float64)
        if c.ndim != 3 or c.shape[0] != grid.count or c.shape[2] != 3:
            raise ValueError("ProbeField: irradiance must have shape (%d, K, 3), got %s"
                             % (grid.count, c.shape))
        self.order = _order_of(c.shape[1])
        self.grid = grid
        self.m = like if isinstance(like, types.ModuleType) else backend(like)
        self.k = c.shape[1]
        self.coeffs = self.m.Float(c.reshape(-1).astype(np.float32))
        self.res = 0
        if moments is not None:
            mo = np.asarray(moments, dtype=np.float64)
            if mo.ndim != 4 or mo.shape[0] != grid.count or mo.shape[1] != mo.shape[2] \
                    or mo.shape[3] != 2:
                raise ValueError("ProbeField: moments must have shape (%d, R, R, 2), got %s"
                                 % (grid.count, mo.shape))
            self.res = mo.shape[1]
            self.moments = self.m.Float(mo.reshape(-1).astype(np.float32))
        act = np.ones(grid.count) if active is None else np.asarray(active, dtype=np.float64)
        if act.shape != (grid.count,):
            raise ValueError("ProbeField: active must have one value per probe (%d), got %s"
                             % (grid.count, act.shape))
        #: 1 for a probe in use, 0 for one inside geometry (bake's back-face test)
        self.active = act
        self._active = self.m.Float(act.astype(np.float32))

    # -- one probe's terms -----------------------------------------------
    def _probe_irradiance(self, index, n, active):
        """E_i(n) of probe ``index`` per lane (clamped at 0); index < count
        (clamped cells), so its coefficients lie inside the array."""
        return self.m.Array3f(*sh_eval_gathered(self.coeffs, index * (3 * self.k), self.k,
                                                n, active))

    def _moments(self, index, d, active):
        """(mean, mean square) distance probe ``index`` saw toward the unit
        direction d (bilinear in its octahedral map, clamped at the edges)."""
        m, res = self.m, self.res
        e = octahedral_encode(d)
        x = bounds.clamp((e.x + 1.0) * 0.5 * res - 0.5, 0.0, res - 1.0)
        y = bounds.clamp((e.y + 1.0) * 0.5 * res - 0.5, 0.0, res - 1.0)
        x0 = bounds.cell(x, max(res - 1, 1))
        y0 = bounds.cell(y, max(res - 1, 1))
        fx, fy = x - m.Float(x0), y - m.Float(y0)
        x1 = dr.minimum(x0 + 1, res - 1)
        y1 = dr.minimum(y0 + 1, res - 1)
        out = [dr.zeros(m.Float, dr.width(index)) for _ in range(2)]
        base = index * (res * res)
        for xi, yi, w in ((x0, y0, (1 - fx) * (1 - fy)), (x1, y0, fx * (1 - fy)),
                          (x0, y1, (1 - fx) * fy), (x1, y1, fx * fy)):
            t = (base + yi * res + xi) * 2
            for c in range(2):
                # in bounds: index < count, xi, yi < res (clamped above)
                out[c] = dr.fma(dr.gather(m.Float, self.moments, t + c, active), w, out[c])
        return out[0], out[1]

    # -- the field ---------------------------------------------------------
    def irradiance(self, p, n, v=None, active=True, backface: bool = True,
                   visibility: Optional[bool] = None, normal_bias: float = NORMAL_BIAS,
                   view_bias: float = VIEW_BIAS):
        """E(p, n) (Array3f) at points p with unit normals n, seen from the
        unit directions v (toward the viewer; None: no view bias).
        ``backface``: the smooth back-face weight; ``visibility``: the
        Chebyshev test (default: when the field has moments)."""
        m, grid = self.m, self.grid
        visibility = self.res > 0 if visibility is None else visibility
        if visibility and self.res == 0:
            raise ValueError("ProbeField.irradiance: visibility needs the probes' moments")
        s = grid.min_spacing()
        ok = bounds.all_finite(p) & bounds.all_finite(n) & m.Bool(active)
        nn = dr.norm(n)
        ok &= (nn > 0.0) & dr.isfinite(nn)
        p = dr.select(ok, p, m.Array3f(grid.lo))
        n = dr.select(ok, n / dr.select(ok, nn, 1.0), m.Array3f(0.0, 0.0, 1.0))
        offset = n * (normal_bias * s)
        if v is not None:
            vn = dr.norm(v)
            good = bounds.all_finite(v) & (vn > 0.0) & dr.isfinite(vn)
            offset += dr.select(good, v / dr.select(good, vn, 1.0), 0.0) * (view_bias * s)
        pb = p + offset
        # Python floats: a numpy scalar on the left of a Dr.Jit array would
        # read the array back (a kernel launch, and new constants per frame)
        o, sp = [float(x) for x in grid.first()], [float(x) for x in grid.spacing()]
        # an axis of one probe, or of a flat box, is constant along it
        counts = [int(c) if sp[a] > 0 else 1 for a, c in enumerate(grid.counts)]
        base, frac = [], []
        for a in range(3):
            if counts[a] == 1:
                base.append(m.UInt32(0))
                frac.append(m.Float(0.0))
                continue
            g = bounds.clamp((pb[a] - o[a]) / sp[a], 0.0, counts[a] - 1.0)
            i = bounds.cell(g, counts[a] - 1)          # the cell's lower corner
            base.append(i)
            frac.append(g - m.Float(i))
        total = m.Array3f(0.0)
        wsum = m.Float(0.0)
        strides = (1, int(grid.counts[0]), int(grid.counts[0]) * int(grid.counts[1]))
        for corner in range(8):
            off = [(corner >> a) & 1 for a in range(3)]
            if any(off[a] and counts[a] == 1 for a in range(3)):
                continue
            idx = [base[a] + off[a] for a in range(3)]
            index = idx[0] * strides[0] + idx[1] * strides[1] + idx[2] * strides[2]
            w = m.Float(1.0)
            for a in range(3):
                if counts[a] > 1:
                    w *= frac[a] if off[a] else 1.0 - frac[a]
            probe = m.Array3f(*(o[a] + m.Float(idx[a]) * sp[a] for a in range(3)))
            c = m.Float(1.0)
            if backface:
                to_probe = probe - p
                dist = dr.norm(to_probe)
                d_true = dr.select(dist > 0.0, to_probe / dr.select(dist > 0.0, dist, 1.0),
                                   n)
                c *= backface_weight(d_true, n)
            if visibility:
                rel = pb - probe
                r = dr.norm(rel)
                d = dr.select(r > 0.0, rel / dr.select(r > 0.0, r, 1.0), n)
                mean, mean2 = self._moments(index, d, ok)
                c *= chebyshev_visibility(r, mean, mean2,
                                          variance_floor=VARIANCE_FLOOR * s * s)
            if backface or visibility:
                c = crush(dr.maximum(c, WEIGHT_FLOOR))
            # in bounds: index < count (clamped cells)
            w *= c * dr.gather(m.Float, self._active, index, ok)
            total += self._probe_irradiance(index, n, ok) * w
            wsum += w
        out = total / dr.select(wsum > 0.0, wsum, 1.0)
        return dr.select(ok, out, 0.0)


def probe_grid(lo: Sequence[float], hi: Sequence[float], counts=None,
               spacing: Optional[float] = None) -> ProbeGrid:
    """A grid over [lo, hi] of ``counts`` probes, or of cells as near
    ``spacing`` wide as divide the box (at least one per axis)."""
    if (counts is None) == (spacing is None):
        raise ValueError("probe_grid: give counts or spacing, not %s"
                         % ("both" if counts is not None else "neither"))
    if counts is None:
        if not (spacing > 0 and np.isfinite(spacing)):
            raise ValueError("probe_grid: spacing must be a finite number > 0, got %r"
                             % (spacing,))
        ext = np.asarray(hi, float) - np.asarray(lo, float)
        counts = tuple(int(max(1, round(e / spacing))) for e in ext)
    return ProbeGrid(tuple(float(x) for x in lo), tuple(float(x) for x in hi),
                     tuple(int(c) for c in counts))


def bake(grid: ProbeGrid, trace, order: int = 2, quadrature: int = 16, moment_res: int = 8,
         like=None, progress=None, keep=None) -> ProbeField:
    """The probes of ``grid``, each from rays in the directions of
    :func:`shading.realtime.ibl.sh.sphere_quadrature` (``quadrature`` nodes
    per hemisphere: 8 n^2 rays a probe).

    ``trace(origins, directions)`` (Array3f each, probe-major) returns
    ``(radiance, distance[, backface, hit])``: the radiance arriving at
    the origin from the direction (Array3f), the distance to what it came
    from (Float; the scene's size or more for a ray that escapes) and, if
    given, whether the ray hit the back of a one-sided surface and whether
    it hit any (Bool each): a probe whose hits are back faces over more
    than BACKFACE_FRACTION_MAX of their solid angle is inside geometry or
    outside a closed room, and is switched off.  The SH projection is
    the quadrature's sum L_lm = sum_q w_q L_q Y_lm(w_q) (Ramamoorthi &
    Hanrahan 2001, Eq. 7), convolved to irradiance; each texel of a probe's
    octahedral moment map (``moment_res`` x ``moment_res``; 0: no moments)
    holds the mean and mean square of the distances weighted by
    max(0, c.w)^MOMENT_LOBE_POWER about its centre direction c.
    ``progress(n)``: called after each batch of probes; ``keep``: a dict
    that receives the numpy arrays the field is made of ('irradiance',
    'moments': None without), for storing it."""
    m = like if isinstance(like, types.ModuleType) else backend(like)
    dirs, weights = sphere_quadrature(quadrature, like=m)
    d = np.array(dirs, dtype=np.float64).T            # (Q, 3)
    w = np.array(weights, dtype=np.float64)           # (Q,)
    basis = np.array([np.array(y, dtype=np.float64) for y in sh_basis(order, dirs)])  # (K, Q)
    q, k, pos = len(w), sh_count(order), grid.positions()
    texels = octahedral_texel_directions(moment_res).reshape(-1, 3) if moment_res else None
    lobe = None
    if texels is not None:
        # the lobe over the sphere: its value times each node's solid angle
        lobe = np.maximum(texels @ d.T, 0.0) ** MOMENT_LOBE_POWER * w[None, :]  # (R^2, Q)
        lobe /= np.maximum(lobe.sum(axis=1, keepdims=True), 1e-300)
    coeffs = np.zeros((grid.count, k, 3))
    moments = np.zeros((grid.count, moment_res, moment_res, 2)) if moment_res else None
    backface = np.zeros(grid.count)
    batch = max(1, 65536 // q)
    for start in range(0, grid.count, batch):
        p = pos[start:start + batch]
        origins = np.repeat(p, q, axis=0)
        rays = np.tile(d, (len(p), 1))
        traced = trace(m.Array3f(*(m.Float(origins[:, i].astype(np.float32))
                                   for i in range(3))),
                       m.Array3f(*(m.Float(rays[:, i].astype(np.float32)) for i in range(3))))
        radiance, dist = traced[0], traced[1]
        if len(traced) > 2:                 # the rays that hit a back face, and any surface
            flat = lambda x: np.broadcast_to(np.array(x, dtype=np.float64).reshape(-1),  # noqa
                                             (len(p) * q,)).reshape(len(p), q)
            back = flat(traced[2])
            hit = flat(traced[3]) if len(traced) > 3 else np.ones_like(back)
            backface[start:start + len(p)] = (back @ w) / np.maximum(hit @ w, 1e-300)
        L = np.broadcast_to(np.array(radiance, dtype=np.float64).reshape(3, -1),
                            (3, len(p) * q)).reshape(3, len(p), q)
        L = np.where(np.isfinite(L), L, 0.0)
        coeffs[start:start + len(p)] = np.einsum("kq,q,cpq->pkc", basis, w, L)
        if moments is not None:
            t = np.broadcast_to(np.array(dist, dtype=np.float64).reshape(-1),
                                (len(p) * q,)).reshape(len(p), q)
            t = np.where(np.isfinite(t), t, 0.0)
            moments[start:start + len(p), ..., 0] = (t @ lobe.T).reshape(
                len(p), moment_res, moment_res)
            moments[start:start + len(p), ..., 1] = ((t * t) @ lobe.T).reshape(
                len(p), moment_res, moment_res)
        if progress is not None:
            progress(len(p))
    irr = np.stack([sh_irradiance_coeffs(c) for c in coeffs])
    if keep is not None:
        keep.update(irradiance=irr, moments=moments)
    return ProbeField(grid, irr, moments, like=m, active=backface <= BACKFACE_FRACTION_MAX)
