"""Box-projected (parallax-corrected) reflection probes.

A reflection probe is a prefiltered cube map (the split-sum levels of
:func:`shading.realtime.ibl.cubemap.prefilter_map`) of the radiance
arriving at one capture point ``c``.  Read as a distant environment at a
shading point p != c it shows every surface in the wrong place; Lagarde &
Zanuttini 2012 ("Local Image-based Lighting With Parallax-corrected
Cubemaps", SIGGRAPH 2012 talk, Sec. "Parallax correction"; the same
construction as Bjorke 2004, GPU Gems Ch. 19, "Image-Based Lighting")
correct the lookup with a proxy of the geometry, an axis-aligned box
[lo, hi]: the reflected ray p + t d leaves the box at

    t* = min over axes a of max((lo_a - p_a) / d_a, (hi_a - p_a) / d_a),

and the probe is read in the direction h - c of that exit point h = p +
t* d.  Exact for a mirror reflection of a room that *is* the box, with
surfaces whose radiance does not depend on the direction it leaves them
(Lambert): the probe then stored, toward c, the radiance h sends toward p.
For rough lobes the corrected direction stands for the whole lobe (the
talk's approximation).  A point outside the box reads nothing (its
reflections are the distant environment's, which the image-based lighting
covers).  ``parallax`` False reads the probe as a distant environment
everywhere (what the correction fixes; the failure map's other panel).
"""
from __future__ import annotations

import drjit as dr
import numpy as np

from shading.arrays import backend


def box_exit(p, d, lo, hi):
    """The distance t* >= 0 along p + t d to where the ray leaves the box
    [lo, hi] (module docstring) and whether p lies inside it (closed box).
    ``lo``, ``hi``: 3 Python floats.  A zero component of d never limits
    t* (its slab is never left); t* is finite for finite p inside and a
    non-zero finite d."""
    m = backend(p)
    inside = m.Bool(True)
    t = m.Float(float("inf"))
    for a in range(3):
        pa, da = p[a], d[a]
        inside &= (pa >= lo[a]) & (pa <= hi[a])
        nz = da != 0.0
        inv = dr.select(nz, dr.rcp(dr.select(nz, da, 1.0)), 0.0)
        far = dr.maximum((lo[a] - pa) * inv, (hi[a] - pa) * inv)
        t = dr.minimum(t, dr.select(nz, far, float("inf")))
    return dr.maximum(t, 0.0), inside


def box_projected_direction(p, d, lo, hi, center):
    """The direction the probe captured at ``center`` (3 floats) is read
    in for the reflected ray p + t d (module docstring), normalised, and
    whether p lies inside the box; zero where the ray's exit is not finite."""
    m = backend(p)
    t, inside = box_exit(p, d, lo, hi)
    h = p + d * t
    v = h - m.Array3f(*(float(c) for c in center))
    ok = inside & dr.isfinite(t) & (dr.squared_norm(v) > 0.0)
    return dr.select(ok, dr.normalize(dr.select(ok, v, m.Array3f(0.0, 0.0, 1.0))),
                     m.Array3f(0.0)), ok


class ReflectionProbe:
    """A prefiltered map captured at ``center`` with its box proxy [lo, hi]
    (3 floats each, center inside).  :meth:`at` gives the lookup of one
    wavefront of shading points, which reads like a prefiltered map
    (``lookup(d, roughness, active)``), so any consumer of the
    environment's split-sum map takes it unchanged."""

    def __init__(self, prefiltered, center, lo, hi, parallax: bool = True):
        lo = tuple(float(x) for x in lo)
        hi = tuple(float(x) for x in hi)
        c = tuple(float(x) for x in center)
        if not all(np.isfinite(lo + hi + c)) or not all(a <= b for a, b in zip(lo, hi)):
            raise ValueError("ReflectionProbe: the box [%r, %r] must be finite with lo <= hi"
                             % (lo, hi))
        if not all(a <= x <= b for a, x, b in zip(lo, c, hi)):
            raise ValueError("ReflectionProbe: the capture point %r must lie in its box "
                             "[%r, %r]" % (c, lo, hi))
        self.map, self.center, self.lo, self.hi = prefiltered, c, lo, hi
        #: False: read as a distant environment (no box projection), everywhere
        self.parallax = bool(parallax)

    def at(self, p):
        """The probe's lookup at the shading points ``p`` (Array3f)."""
        probe = self

        class _At:
            def lookup(self, d, roughness, active=True):
                if not probe.parallax:
                    return probe.map.lookup(d, roughness, active)
                v, ok = box_projected_direction(p, d, probe.lo, probe.hi, probe.center)
                ok &= active
                return dr.select(ok, probe.map.lookup(v, roughness, ok), 0.0)
        return _At()


def influence_weight(p, lo, hi, blend):
    """The weight of a probe whose influence volume is the box [lo, hi] at
    the points ``p``: 0 outside, rising linearly from a tiny positive value
    on the box's faces to 1 at ``blend`` (scene units) inside them (0: 1
    everywhere inside).  :class:`ReflectionProbeSet` normalises the weights
    of the volumes that contain a point, so the ramp only shapes the
    transition where volumes overlap (the usual blending of game engines'
    reflection probes: Unity's and Unreal's box volumes with a blend
    distance)."""
    m = backend(p)
    inside = m.Bool(True)
    depth = m.Float(float("inf"))
    for a in range(3):
        inside &= (p[a] >= lo[a]) & (p[a] <= hi[a])
        depth = dr.minimum(depth, dr.minimum(p[a] - lo[a], hi[a] - p[a]))
    if blend <= 0:
        return dr.select(inside, 1.0, 0.0)
    w = dr.clip(depth * (1.0 / blend), WEIGHT_MIN, 1.0)
    return dr.select(inside & dr.isfinite(depth), w, 0.0)


#: The weight of an influence volume on its own faces (> 0: a point on a
#: face of a single volume still reads its probe fully after normalising).
WEIGHT_MIN = 1e-4


class ReflectionProbeSet:
    """Several :class:`ReflectionProbe`, each over its box, blended by
    their influence volumes (the boxes themselves, :func:`influence_weight`
    with ``blend``): at a point inside one or more boxes, the probes'
    lookups weighted by their normalised weights; outside every box,
    nothing (the distant environment's light is the IBL's).  Reads like a
    single probe (:meth:`at`)."""

    def __init__(self, probes, blend: float = 0.0):
        self.probes = list(probes)
        if not self.probes:
            raise ValueError("ReflectionProbeSet: needs at least one probe")
        self.blend = float(blend)
        if not np.isfinite(self.blend) or self.blend < 0:
            raise ValueError("ReflectionProbeSet: blend must be finite and >= 0, got %r"
                             % (blend,))

    def at(self, p):
        """The blended lookup at the shading points ``p`` (Array3f)."""
        if len(self.probes) == 1:
            return self.probes[0].at(p)
        weights = [influence_weight(p, pr.lo, pr.hi, self.blend) for pr in self.probes]
        total = weights[0]
        for w in weights[1:]:
            total = total + w
        inv = dr.select(total > 0, dr.rcp(dr.select(total > 0, total, 1.0)), 0.0)
        lookups = [pr.at(p) for pr in self.probes]

        class _At:
            def lookup(self, d, roughness, active=True):
                out = None
                for w, lk in zip(weights, lookups):
                    on = (w > 0) & active
                    v = lk.lookup(d, roughness, on) * dr.select(on, w * inv, 0.0)
                    out = v if out is None else out + v
                return out
        return _At()
