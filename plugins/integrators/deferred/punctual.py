"""Punctual lights in ``deferred`` (point, spot, directional: any delta
emitter): exact, the light's own ``sample_direction`` (exact for a delta
light) times the BSDF's ``eval`` (the material inside its wrappers, times
a normal map's shadowing: plugins.integrators.surfaces), visibility by the ``shadows`` technique
(plugins.integrators.deferred.visibility)."""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from shading.estimators import finite

#: Emitter flags of a punctual (delta) light.
FLAG_DELTA = int(mi.EmitterFlags.DeltaPosition) | int(mi.EmitterFlags.DeltaDirection)


def is_punctual(e) -> bool:
    return bool(int(e.flags()) & FLAG_DELTA)


def shade(g, si, lights, sub):
    """The light of the punctual ``lights`` reflected at the shading point
    ``si`` toward si.wi; ``sub`` (plugins.integrators.deferred.subsurface.
    SubsurfacePoint) replaces the BSDF on subsurface lanes."""
    ctx = mi.BSDFContext()
    valid, vis = g.valid, g.state.visibility
    L = dr.zeros(mi.Spectrum, dr.width(valid))
    # a normal map's shadowing and horizon test (at the hits themselves)
    bump = g.resolved is not None and si is g.si
    for e in lights:
        ds, w = e.sample_direction(si, mi.Point2f(0.5), valid)   # delta: the light itself
        act = valid & (ds.pdf != 0)
        wo = si.to_local(ds.d)
        f = g.bsdf.eval(ctx, si, wo, act)
        k = g.resolved.light_factor(si, wo) if bump else None
        if k is not None:
            f *= k
        f, wrap = sub.punctual(g, si, wo, f)     # wrap: lit past the terminator, no shadow test
        c = finite(f * w)
        if vis.raytraced:
            test = act & (dr.max(dr.detach(c)) > 0) & ~wrap
            act &= ~vis.occluded(g.scene, si, ds.p, test)
        v = vis.technique(g.scene, si, e, act)
        if v is not None:
            c *= dr.select(wrap, 1.0, v)
        L += dr.select(act, c, 0.0)
    return L
