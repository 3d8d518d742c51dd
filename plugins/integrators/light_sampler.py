"""How ``path_ref`` chooses the light it samples at a vertex
(``light_sampler``): Mitsuba's own choice (``uniform``: uniform over the
emitters, or by their ``sampling_weight``), by power (``power``), or by a
light BVH (``bvh``, shading.light_tree: Conty Estevez & Kulla 2018).

The scene's emitters fall in two sets.  *Bounded* ones have a position
the tree can bound: the seed's ``point_light`` and ``spot_light`` (their
position, intensity, cone and windowed radius read directly), other lights
at a point (Mitsuba's ``point``, ``spot``: position from their bounding
box, intensity probed from 64 directions at unit distance, no cone, no
radius), and emitters on a shape (box: the shape's; orientation: the
shape's normal if it is flat and one-sided, else every direction;
intensity: the mean radiance over 64 points of the shape times its area).
Every other emitter (an environment, a directional light, an emitter
whose probe found nothing) is *free*.  A vertex chooses uniformly among
the free emitters and the bounded set as one more member, then within the
bounded set by the tree (``bvh``) or by power (``power``: pi L A for an
area light, 4 pi I for a point light, the cone's solid angle times I for
a spot).  The probability of the choice is exact for MIS
(:meth:`LightChoice.pdf_direction`).  ``sampling_weight`` is ignored by
``power`` and ``bvh``.
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.emitters._common import zero_wavelengths
from plugins.integrators._common import is_punctual
from plugins.integrators.light_table import LightTable, table_entry
from shading import light_tree

#: Values of path_ref's ``light_sampler``.
KINDS = ("uniform", "power", "bvh")

#: Directions / points a probe of an emitter's intensity uses.
PROBES = 64


def _fibonacci(k):
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = math.pi * (1.0 + 5 ** 0.5) * i
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _channels(x, k):
    """A Float or spectrum of width 1 or ``k`` as a (channels, k) array."""
    a = np.array(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :] if dr.depth_v(x) == 1 else a[:, None]
    return np.broadcast_to(a, (a.shape[0], k))


def _delta_probe(e, centre):
    """Mean intensity (over the sphere, at unit distance) of a light at a
    point ``centre``, probed through its own sample_direction."""
    dirs = _fibonacci(PROBES)
    it = dr.zeros(mi.Interaction3f, PROBES)
    it.p = mi.Point3f(*(centre[None, :] + dirs).T)
    it.n = mi.Normal3f(*(-dirs).T)
    ds, w = e.sample_direction(it, dr.zeros(mi.Point2f, PROBES), True)
    value = _channels(w, PROBES).mean(axis=0)
    d = _channels(ds.dist, PROBES)[0]
    return float(np.mean(np.nan_to_num(value * d * d)))


def _shape_probe(e, shape):
    """(mean radiance toward the normal, unit normals (K, 3)) over PROBES
    points of the emitter's shape."""
    rng = np.random.default_rng(0)
    u = mi.Point2f(*rng.random((PROBES, 2)).T)
    ps = shape.sample_position(0.0, u, True)
    si = mi.SurfaceInteraction3f(ps, zero_wavelengths())
    si.sh_frame = mi.Frame3f(ps.n)
    si.wi = mi.Vector3f(0, 0, 1)
    L = _channels(e.eval(si, True), PROBES).mean(axis=0)
    n = np.array(ps.n, dtype=np.float64).reshape(3, -1).T
    return float(np.mean(np.nan_to_num(L))), n


def light_bounds(e):
    """The tree's record of emitter ``e`` as a dict (lo, hi, axis, theta_o,
    theta_e, phi, reach, power), or None for a free emitter."""
    flags = e.flags()
    if flags & (int(mi.EmitterFlags.Infinite) | int(mi.EmitterFlags.DeltaDirection)):
        return None
    if hasattr(e, "position") and hasattr(e, "radius") and hasattr(e, "intensity"):
        # the seed's point_light / spot_light
        p = np.array([float(e.position[i][0]) for i in range(3)])
        I = float(np.mean(np.array(e.intensity.mean(), dtype=np.float64)))
        rec = dict(lo=p, hi=p, axis=np.array([0.0, 0.0, 1.0]), theta_o=math.pi,
                   theta_e=0.5 * math.pi, phi=I, reach=float(e.radius), power=4 * math.pi * I)
        if hasattr(e, "cos_theta_o"):
            a = np.array(e.axis(), dtype=np.float64).ravel()[:3]
            cos_o = float(np.array(e.cos_theta_o).ravel()[0])
            cos_i = float(np.array(e.cos_theta_i).ravel()[0])
            rec.update(axis=a, theta_o=0.0, theta_e=math.acos(max(-1.0, min(1.0, cos_o))),
                       power=2 * math.pi * (1.0 - 0.5 * (cos_o + cos_i)) * I)
        return rec if I > 0 else None
    bb = e.bbox()
    if not bb.valid():
        return None
    lo, hi = np.array(bb.min, dtype=np.float64), np.array(bb.max, dtype=np.float64)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    shape = e.get_shape()
    if shape is None:
        if not (flags & int(mi.EmitterFlags.DeltaPosition)) or np.any(hi - lo > 0):
            return None
        I = _delta_probe(e, 0.5 * (lo + hi))
        return dict(lo=lo, hi=hi, axis=np.array([0.0, 0.0, 1.0]), theta_o=math.pi,
                    theta_e=0.5 * math.pi, phi=I, reach=math.inf,
                    power=4 * math.pi * I) if I > 0 else None
    L, normals = _shape_probe(e, shape)
    area = float(np.array(shape.surface_area()).ravel()[0])
    if not (L > 0 and area > 0):
        return None
    mean_n = normals.mean(axis=0)
    flat = np.linalg.norm(mean_n) > 1 - 1e-4 and not getattr(e, "two_sided", False)
    axis = mean_n / max(np.linalg.norm(mean_n), 1e-30) if flat else np.array([0.0, 0.0, 1.0])
    sides = 2.0 if getattr(e, "two_sided", False) else 1.0
    return dict(lo=lo, hi=hi, axis=axis, theta_o=0.0 if flat else math.pi,
                theta_e=0.5 * math.pi, phi=L * area, reach=math.inf,
                power=sides * math.pi * L * area)


def _key(e):
    v = getattr(e, "version", None)
    if v is not None:
        return (id(e), v)
    bb = e.bbox()
    return (id(e), tuple(bb.min), tuple(bb.max)) if bb.valid() else (id(e),)


#: Emitters called one by one (a direct call each, masked to its lanes) up
#: to this many, instead of through Mitsuba's emitter pointer: a virtual
#: call traces every emitter of the scene every frame, a thousand Python
#: lights included (50 ms at 1024 lights).
DIRECT_CALLS = 8

#: No row of the light table.
NO_ROW = 0xFFFFFFFF


class LightChoice:
    """The light choice of ``kind`` (KINDS) in ``scene``: built on the host
    from the emitters (:func:`light_bounds`), used on the device by
    :meth:`sample_direction`, :meth:`pdf_direction` and :meth:`eval_hit`.

    With ``power`` and ``bvh`` the chosen light is also sampled without a
    call over every emitter: the seed's point and spot lights of constant
    intensity from the light table (plugins.integrators.light_table, their
    own formula), the other emitters by a direct call each where they are
    at most DIRECT_CALLS (else through the emitter pointer); an emitter
    found by a ray is evaluated the same way (only emitters that can be
    hit: none in a scene of punctual lights).  ``uniform`` is Mitsuba's
    scene.sample_emitter_direction and pdf_emitter_direction unchanged."""

    def __init__(self, scene, kind):
        if kind not in KINDS:
            raise ValueError("light_sampler: %r is not one of %s" % (kind, ", ".join(KINDS)))
        self.kind = kind
        self.scene = scene
        emitters = scene.emitters()
        self.count = len(emitters)
        if kind == "uniform" or not emitters:
            return
        recs = [light_bounds(e) for e in emitters]
        tree_ids = [i for i, r in enumerate(recs) if r is not None]
        free_ids = [i for i, r in enumerate(recs) if r is None]
        self.bounded, self.free = len(tree_ids), len(free_ids)
        self.slots = self.free + (1 if tree_ids else 0)
        self.free_ids = mi.UInt32(np.array(free_ids or [0], dtype=np.uint32))
        self.tree_ids = mi.UInt32(np.array(tree_ids or [0], dtype=np.uint32))
        local = np.zeros(len(emitters), dtype=np.uint32)
        in_tree = np.zeros(len(emitters), dtype=bool)
        local[tree_ids] = np.arange(len(tree_ids))
        local[free_ids] = np.arange(len(free_ids))
        in_tree[tree_ids] = True
        # emitter registry id -> index in scene.emitters()
        ids = np.array(dr.reinterpret_array(mi.UInt32, scene.emitters_dr()), dtype=np.int64)
        lookup = np.zeros(int(ids.max()) + 1, dtype=np.uint32)
        lookup[ids] = np.arange(len(ids))
        self.ids = ids
        self.lookup_size = len(lookup)
        self.lookup = mi.UInt32(lookup)
        self.local = mi.UInt32(local)
        self.in_tree = mi.Bool(in_tree)
        self.tree = self.dist = None
        if tree_ids:
            r = [recs[i] for i in tree_ids]
            if kind == "bvh":
                self.tree = light_tree.LightTree(light_tree.Bounds(
                    [x["lo"] for x in r], [x["hi"] for x in r], [x["axis"] for x in r],
                    [x["theta_o"] for x in r], [x["theta_e"] for x in r],
                    [x["phi"] for x in r], [x["reach"] for x in r]), like=mi.Float(0))
            else:
                self.dist = mi.DiscreteDistribution(
                    mi.Float(np.array([x["power"] for x in r], dtype=np.float64)))
        # how each emitter is sampled: a table row, or its own call
        rows, row_of = [], np.full(len(emitters), NO_ROW, dtype=np.uint32)
        for i, e in enumerate(emitters):
            row = table_entry(e)
            if row is not None:
                row_of[i] = len(rows)
                rows.append(row)
        self.table = LightTable(rows) if rows else None
        self.row_of = mi.UInt32(row_of)
        self.called = [(i, e) for i, e in enumerate(emitters) if row_of[i] == NO_ROW]
        #: the emitters a ray can find
        self.hittable = [(i, e) for i, e in enumerate(emitters) if not is_punctual(e)]

    # ------------------------------------------------------------ device side
    def _choose(self, p, n, u, active):
        """(index in scene.emitters(), probability) chosen at p, n by u."""
        slots = self.slots
        s = u * slots
        pick = dr.minimum(mi.UInt32(s), slots - 1)
        u_t = dr.minimum(s - mi.Float(pick), light_tree.ONE_MINUS_EPS)
        free = active & (pick < self.free)
        # in bounds: pick < self.free, the free list's length
        light = dr.gather(mi.UInt32, self.free_ids, pick, free)
        pmf = dr.select(free, 1.0 / slots, 0.0)
        if self.bounded:
            bounded = active & ~free
            if self.tree is not None:
                local, pmf_t = self.tree.sample(p, n, u_t, bounded)
            else:
                local, _, pmf_t = self.dist.sample_reuse_pmf(u_t, bounded)
            # in bounds: local < self.bounded (the tree's / distribution's lights)
            light = dr.select(bounded, dr.gather(mi.UInt32, self.tree_ids, local, bounded),
                              light)
            pmf = dr.select(bounded, pmf_t / slots, pmf)
        return light, pmf

    def _index(self, emitter, active):
        """(index in scene.emitters(), mask) of the EmitterPtr ``emitter``."""
        rid = dr.reinterpret_array(mi.UInt32, emitter)
        ok = mi.Bool(active) & (emitter != None) & (rid < self.lookup_size)   # noqa: E711
        # in bounds: rid < len(lookup), checked in ok
        return dr.gather(mi.UInt32, self.lookup, rid, ok), ok

    def pmf(self, p, n, emitter, active):
        """The probability that the choice at p, n takes ``emitter`` (an
        EmitterPtr)."""
        idx, ok = self._index(emitter, active)
        # in bounds: idx < len(scene.emitters()), from the lookup
        local = dr.gather(mi.UInt32, self.local, idx, ok)
        tree = dr.gather(mi.Bool, self.in_tree, idx, ok)
        pmf = dr.select(ok, 1.0 / self.slots, 0.0)
        if self.bounded:
            if self.tree is not None:
                pmf_t = self.tree.pmf(p, n, local, ok & tree)
            else:
                pmf_t = self.dist.eval_pmf_normalized(local, ok & tree)
            pmf = dr.select(tree, pmf_t / self.slots, pmf)
        return dr.select(ok, pmf, 0.0)

    def _each(self, pairs, mine, call, active, zero):
        """Sum over ``pairs`` ((index, emitter)) of call(emitter, lanes),
        each emitter's lanes those where mine(index) is set: a direct call
        per emitter up to DIRECT_CALLS of them, else None (the caller uses
        the emitter pointer)."""
        if len(pairs) > DIRECT_CALLS:
            return None
        out = zero
        for i, e in pairs:
            m = active & mine(i)
            out = call(e, m, out)
        return out

    def _sample_lights(self, ref, light, sample, active):
        """(ds, weight) of scene emitter ``light`` (UInt32) at ``ref``."""
        scene = self.scene
        width = dr.width(light)
        ds = dr.zeros(mi.DirectionSample3f, width)
        w = dr.zeros(mi.Spectrum, width)
        rest = mi.Bool(active)
        if self.table is not None:
            # in bounds: light < len(scene.emitters())
            row = dr.gather(mi.UInt32, self.row_of, light, active)
            tab = mi.Bool(active) & (row != NO_ROW)
            d, p, value, dist = self.table.sample(ref, row, tab)
            ds.p, ds.d, ds.dist = p, d, dist
            ds.n = mi.Normal3f(0.0)
            ds.pdf = dr.select(tab, 1.0, 0.0)
            ds.delta = mi.Bool(tab)
            ds.time = ref.time
            w = dr.select(tab, value, w)
            rest &= ~tab
        if self.called:
            def call(e, m, acc):
                ds_e, w_e = e.sample_direction(ref, sample, m)
                acc[0][m] = ds_e
                acc[1][m] = w_e
                return acc
            acc = self._each(self.called, lambda i: light == i, call, rest, [ds, w])
            if acc is None:
                # in bounds: light < len(scene.emitters())
                emitter = dr.gather(mi.EmitterPtr, scene.emitters_dr(), light, rest)
                ds_v, w_v = emitter.sample_direction(ref, sample, rest)
                ds[rest] = ds_v
                w[rest] = w_v
            else:
                ds, w = acc
        # in bounds: light < len(scene.emitters())
        ds.emitter = dr.gather(mi.EmitterPtr, scene.emitters_dr(), light, active)
        return ds, w

    def sample_direction(self, ref, n, u, sample, test_visibility, active):
        """Like scene.sample_emitter_direction(ref, sample, test_visibility,
        active), the light chosen by this choice with the uniform ``u`` at
        ref.p of normal ``n`` (a zero vector for none)."""
        scene = self.scene
        if self.kind == "uniform" or self.count == 0:
            return scene.sample_emitter_direction(ref, sample, test_visibility, active)
        light, pmf = self._choose(ref.p, n, u, mi.Bool(active))
        ok = mi.Bool(active) & (pmf > 0)
        ds, w = self._sample_lights(ref, light, sample, ok)
        ok &= (ds.pdf > 0) & dr.isfinite(ds.pdf)
        if test_visibility:
            ok &= ~scene.ray_test(ref.spawn_ray_to(ds.p), ok)
        safe = dr.select(ok, pmf, 1.0)
        ds.pdf = dr.select(ok, ds.pdf * pmf, 0.0)
        return ds, dr.select(ok, w / safe, 0.0)

    def _hit_call(self, emitter, active, call, fallback, zero):
        """call(e, lanes) summed over the emitters a ray can find, each on
        the lanes where ``emitter`` is it; ``fallback()`` through the
        pointer where they are more than DIRECT_CALLS."""
        if not self.hittable:
            return zero
        rid = dr.reinterpret_array(mi.UInt32, emitter)
        active = mi.Bool(active) & (emitter != None)    # noqa: E711
        out = self._each(self.hittable, lambda i: rid == int(self.ids[i]),
                         lambda e, m, acc: dr.select(m, call(e, m), acc), active, zero)
        return fallback(active) if out is None else out

    def eval_hit(self, emitter, si, active):
        """Like emitter.eval(si, active): the radiance of the emitter a ray
        found."""
        if self.kind == "uniform" or self.count == 0:
            return emitter.eval(si, active)
        return self._hit_call(emitter, active, lambda e, m: e.eval(si, m),
                              lambda a: emitter.eval(si, a), mi.Spectrum(0.0))

    def pdf_direction(self, ref, n, ds, active):
        """Like scene.pdf_emitter_direction(ref, ds, active): the density of
        sample_direction producing ``ds`` at ref.p of normal ``n``."""
        if self.kind == "uniform" or self.count == 0:
            return self.scene.pdf_emitter_direction(ref, ds, active)
        if not self.hittable:
            return mi.Float(0.0)
        active = mi.Bool(active) & (ds.emitter != None)    # noqa: E711
        pdf = self._hit_call(ds.emitter, active, lambda e, m: e.pdf_direction(ref, ds, m),
                             lambda a: ds.emitter.pdf_direction(ref, ds, a), mi.Float(0.0))
        return dr.select(active, pdf * self.pmf(ref.p, n, ds.emitter, active), 0.0)


class ChoiceCache:
    """A LightChoice made again only when the scene's emitters change (by
    identity, ``version`` or bounding box)."""

    def __init__(self):
        self.key, self.value = None, None

    def get(self, scene, kind):
        if kind == "uniform":
            return LightChoice(scene, kind)
        key = (id(scene), kind, tuple(_key(e) for e in scene.emitters()))
        if key != self.key:
            self.key, self.value = key, LightChoice(scene, kind)
        return self.value
