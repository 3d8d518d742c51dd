"""Clustered light culling for ``deferred``'s punctual lights (issue 26).

Olsson, Billeter & Assarsson 2012, "Clustered Deferred and Forward
Shading" (HPG): the view frustum is cut into screen tiles of ``tile``
pixels times ``slices`` depth slices, spaced exponentially in view depth
between the scene's nearest and farthest depth (their Sec. 4.2); each
light is listed in the clusters its sphere of influence may reach, and a
shading point loops over its own cluster's list only.

A light's sphere of influence is where its windowed falloff is non-zero:
a ``point_light`` or ``spot_light`` with a finite ``radius`` r_max (the
seed's window saturate(1 - (d / r_max)^4)^2 is exactly 0 from d = r_max
on, shading.models.lights.window_radius), so leaving a light out of a
cluster its sphere does not reach changes nothing: the culled image is
the unculled one to float rounding.  Lights without a bound (an infinite
radius, Mitsuba's ``point``, ``spot`` and ``directional``) are listed in
every cluster.  The assignment is conservative: a light is listed in the
clusters of its sphere's view-space bounding box, projected through its
eight corners (a box in front of the camera projects inside the hull of
its corners; one reaching behind the camera is first clipped at the camera
plane).  A shading point whose projection falls off the screen
or outside the depth range (a Gouraud vertex outside the view) reads an
extra cluster listing every light.

The list is built on the host once per render (the camera moves), the
loop over a cluster's lights is one symbolic ``dr.while_loop`` whose body
calls each light through Mitsuba's emitter pointer array
(``scene.emitters_dr()``): one light's code in the kernel whatever the
light count.
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.integrators.light_table import LightTable, table_entry, vec3 as _vec3
from shading import bounds

#: Defaults of ``cluster_tile`` (pixels) and ``cluster_slices``.
TILE = 16
SLICES = 16


def light_bound(e):
    """(centre numpy 3-vector, radius) of emitter ``e``'s sphere of
    influence, or None (no bound: every cluster)."""
    r = getattr(e, "radius", None)
    p = getattr(e, "position", None)
    if r is None or p is None or not math.isfinite(float(r)):
        return None
    return np.array(_vec3(p), dtype=np.float64), float(r)


class Clusters:
    """The clusters of one camera and one set of punctual lights.

    ``lights``: (index, emitter) pairs, the index what the lists hold (a
    row of the light table); ``camera``: a
    shading.realtime.screen_space.screen.ScreenCamera; ``depth_range``:
    (near, far) view depths of the scene's bounds.  Attributes: ``counts``,
    ``offsets`` (UInt32 per cluster, the last the every-light cluster),
    ``items`` (UInt32 indices), ``n`` (clusters), ``table`` (the
    :class:`LightTable` of the lights, or None), statistics ``mean_count``,
    ``bounded``."""

    def __init__(self, lights, camera, depth_range, tile=TILE, slices=SLICES, table=None,
                 bounds=None):
        """``bounds``: (centres (L, 3), radii (L,)) numpy arrays, as the
        table holds them, an infinite radius for no bound (default: read
        from each emitter, :func:`light_bound`)."""
        self.table = table
        self.camera = camera
        W, H = camera.size
        self.tile, self.slices = int(tile), int(slices)
        self.tx, self.ty = -(-W // self.tile), -(-H // self.tile)
        near, far = depth_range
        self.z0 = max(float(near), 1e-4)
        self.z1 = max(float(far), self.z0 * (1.0 + 1e-3))
        n = self.tx * self.ty * self.slices
        self.n = n
        L = len(lights)
        if bounds is None:
            found = [light_bound(e) for _, e in lights]
            centres = np.array([b[0] if b else np.zeros(3) for b in found]).reshape(L, 3)
            radii = np.array([b[1] if b else math.inf for b in found], dtype=np.float64)
        else:
            centres, radii = bounds
        finite = np.isfinite(radii)
        self.bounded = int(finite.sum())
        # per light: half-open slice, row and column ranges (everything for
        # an unbounded light, nothing for one outside the frustum)
        lo = np.zeros((L, 3), dtype=np.int64)
        hi = np.tile(np.array([self.slices, self.ty, self.tx], dtype=np.int64), (L, 1))
        if self.bounded:
            lo[finite], hi[finite] = self._cluster_boxes(centres[finite], radii[finite])
        cl, li = self._pairs(lo, hi)
        index = np.array([i for i, _ in lights], dtype=np.uint32)
        counts = np.bincount(cl, minlength=n).astype(np.uint32)
        items = index[li]
        # the every-light cluster, last
        counts = np.concatenate([counts, [L]]).astype(np.uint32)
        items = np.concatenate([items, index]).astype(np.uint32)
        offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.uint32)
        self.mean_count = float(counts[:-1].mean()) if n else 0.0
        self.counts, self.offsets = mi.UInt32(counts), mi.UInt32(offsets)
        self.items = mi.UInt32(items if items.size else np.zeros(1, np.uint32))

    # ------------------------------------------------------------ host side
    def _pairs(self, lo, hi):
        """(cluster, light) index pairs of every cluster in each light's
        half-open (slice, row, column) box ``lo``, ``hi`` (L, 3), sorted by
        cluster then light: enumerated box by box (work in the pairs, not
        in clusters x lights)."""
        dims = np.maximum(hi - lo, 0)
        count = dims.prod(axis=1)
        li = np.repeat(np.arange(len(count)), count)
        k = np.arange(len(li)) - np.repeat(np.cumsum(count) - count, count)
        d = dims[li]
        plane = d[:, 1] * d[:, 2]
        s_ = lo[li, 0] + k // np.maximum(plane, 1)
        r = k % np.maximum(plane, 1)
        y = lo[li, 1] + r // np.maximum(d[:, 2], 1)
        x = lo[li, 2] + r % np.maximum(d[:, 2], 1)
        cl = (s_ * self.ty + y) * self.tx + x
        order = np.lexsort((li, cl))
        return cl[order], li[order]

    def _slices_of(self, z):
        t = np.log(np.maximum(z, 1e-30) / self.z0) / math.log(self.z1 / self.z0)
        return np.floor(t * self.slices).astype(np.int64)

    def _cluster_boxes(self, centres, radii):
        """Per sphere (centres (K, 3), radii (K,)): the low and high (K, 3)
        half-open (slice, row, column) ranges it may reach (empty where it
        reaches none)."""
        cam = self.camera
        R = np.array(cam.rotation, dtype=np.float64)
        q = centres @ R.T + np.array(cam.translation, dtype=np.float64)   # (K, 3)
        r = radii
        zlo, zhi = q[:, 2] - r, q[:, 2] + r
        s0 = np.where(zlo > self.z0, np.maximum(self._slices_of(zlo), 0), 0)
        s1 = np.minimum(self._slices_of(zhi) + 1, self.slices)
        s1 = np.where((zhi < self.z0) | (zlo > self.z1), 0, s1)
        signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
        corners = q[:, None, :] + signs[None, :, :] * r[:, None, None]       # (K, 8, 3)
        W, H = cam.film_size
        ox, oy = cam.crop_offset
        sx, sy, sz = cam.scale
        if cam.orthographic:
            ax, ay = corners[..., 0] / sx, corners[..., 1] / sy
        else:
            # a box reaching behind the camera is clipped at depth 1e-6: its
            # corners clamped there are the clipped box's corners
            cz = np.maximum(corners[..., 2], 1e-6) / sz * cam.tan_half_fov_x
            ax, ay = corners[..., 0] / sx / cz, corners[..., 1] / sy / cz
        u = 0.5 * W * (1.0 - ax) - ox
        v = 0.5 * H - 0.5 * W * ay - oy
        x0 = np.maximum(np.floor(u.min(axis=1) / self.tile), 0).astype(np.int64)
        x1 = np.minimum(np.floor(u.max(axis=1) / self.tile) + 1, self.tx).astype(np.int64)
        y0 = np.maximum(np.floor(v.min(axis=1) / self.tile), 0).astype(np.int64)
        y1 = np.minimum(np.floor(v.max(axis=1) / self.tile) + 1, self.ty).astype(np.int64)
        return np.stack([s0, y0, x0], axis=1), np.stack([s1, y1, x1], axis=1)

    # ------------------------------------------------------------ device side
    def cluster_of(self, p, active=True):
        """The cluster (UInt32) of world points ``p``: the every-light
        cluster where the projection is off the screen, outside the depth
        range or not finite."""
        cam = self.camera
        u, v, z = cam.project(cam.to_view(p))
        t = dr.log(dr.maximum(z, 1e-30) / self.z0) * (1.0 / math.log(self.z1 / self.z0))
        xs, ys, ss = dr.floor(u / self.tile), dr.floor(v / self.tile), dr.floor(t * self.slices)
        ok = (xs >= 0) & (xs < self.tx) & (ys >= 0) & (ys < self.ty) & (ss >= 0) \
            & (ss < self.slices) & (z >= self.z0) & dr.isfinite(u) & dr.isfinite(v) \
            & dr.isfinite(z)
        ok &= mi.Bool(active)
        xi, yi = bounds.cell(xs, self.tx), bounds.cell(ys, self.ty)
        si = bounds.cell(ss, self.slices)
        c = (si * self.ty + yi) * self.tx + xi
        return dr.select(ok, c, self.n)


def depth_range(scene, camera):
    """(near, far) view depths of the scene's bounding box (its corners)."""
    bb = scene.bbox()
    lo, hi = np.array(bb.min, dtype=np.float64), np.array(bb.max, dtype=np.float64)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return 1e-3, 1e4
    R = np.array(camera.rotation, dtype=np.float64)
    t = np.array(camera.translation, dtype=np.float64)
    zs = [(R @ np.array([x, y, z]) + t)[2] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
          for z in (lo[2], hi[2])]
    far = max(zs)
    near = max(min(zs), far * 1e-4, 1e-4)
    return near, max(far, near * 1.001)


class TableCache:
    """The light table of a scene, made again only when its punctual
    lights change: keyed by each light's identity and ``version`` (bumped
    by plugins.emitters._common.PunctualLight.parameters_changed, so that a
    parameter set through mi.traverse is seen; a light without one, which
    the table does not hold, keys by identity alone)."""

    def __init__(self):
        self.key, self.value = None, None

    def get(self, scene, lights=None):
        """(table lights as (row, emitter), rows, LightTable or None, rest,
        (centres, radii)); ``lights``: the scene's punctual lights as
        (index, emitter), if known."""
        from plugins.integrators.deferred.punctual import is_punctual
        if lights is None:
            lights = [(i, e) for i, e in enumerate(scene.emitters()) if is_punctual(e)]
        key = tuple((id(e), getattr(e, "version", None)) for _, e in lights)
        if key != self.key:
            rows, table_lights, rest = [], [], []
            for i, e in lights:
                row = table_entry(e)
                if row is None:
                    rest.append((i, e))
                else:
                    table_lights.append((len(rows), e))
                    rows.append(row)
            self.key = key
            bounds = (np.array([r["position"] for r in rows], dtype=np.float64).reshape(-1, 3),
                      np.array([r["radius"] for r in rows], dtype=np.float64))
            self.value = (table_lights, rows, LightTable(rows) if rows else None, rest, bounds)
        return self.value


def build(scene, camera, tile=TILE, slices=SLICES, cache=None, lights=None):
    """The Clusters of the scene's table lights (:func:`table_entry`), its
    ``rest`` the punctual lights left out of the table ((index in
    scene.emitters(), emitter) pairs, shaded everywhere as without
    culling); None when no table light has a finite radius.  ``cache``: a
    :class:`TableCache` kept across renders."""
    table_lights, rows, table, rest, bounds = (cache or TableCache()).get(scene, lights)
    if not np.isfinite(bounds[1]).any():
        return None
    clusters = Clusters(table_lights, camera, depth_range(scene, camera), tile, slices,
                        table, bounds)
    clusters.rest = rest
    return clusters


def shade_clustered(g, si, clusters, sub, bump, shade_one):
    """The table lights' light at ``si``, each lane looping over its
    cluster's list; ``shade_one(d, p, w, si, active) -> Spectrum`` shades
    one light sample (plugins.integrators.deferred.punctual)."""
    valid = mi.Bool(g.valid)
    c = clusters.cluster_of(si.p, valid)
    # in bounds: c <= clusters.n, the last entry of both arrays
    count = dr.gather(mi.UInt32, clusters.counts, c, valid)
    off = dr.gather(mi.UInt32, clusters.offsets, c, valid)
    table = clusters.table
    L = dr.zeros(mi.Spectrum, dr.width(valid))
    k = dr.zeros(mi.UInt32, dr.width(valid))

    def cond(k, L):
        return valid & (k < count)

    def body(k, L):
        act = valid & (k < count)
        # in bounds: off + k < off + count, inside this cluster's list
        row = dr.gather(mi.UInt32, clusters.items, off + k, act)
        d, p, w, _ = table.sample(si, row, act)
        L += shade_one(d, p, w, si, act)
        return k + 1, L

    k, L = dr.while_loop((k, L), cond, body, label="deferred clustered lights")
    return L
