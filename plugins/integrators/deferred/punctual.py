"""Punctual lights in ``deferred`` (point, spot, directional: any delta
emitter): exact, the light's own ``sample_direction`` (exact for a delta
light) times the BSDF's ``eval`` (the material inside its wrappers, times
a normal map's shadowing: plugins.integrators.surfaces), visibility by the ``shadows`` technique
(plugins.integrators.deferred.visibility)."""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from shading.estimators import finite

from plugins.integrators._common import is_punctual  # noqa: F401 (deferred's modules read it here)


def shade(g, si, lights, sub):
    """The light of the punctual ``lights`` ((index in scene.emitters(),
    emitter) pairs) reflected at the shading point ``si`` toward si.wi;
    ``sub`` (plugins.integrators.deferred.subsurface.SubsurfacePoint)
    replaces the BSDF on subsurface lanes.  With ``g.state.clusters``
    (plugins.integrators.deferred.clustered) each lane loops over its
    cluster's lights only (primal frames); else every light is shaded
    everywhere."""
    valid = g.valid
    # a normal map's shadowing and horizon test (at the hits themselves)
    bump = g.resolved is not None and si is g.si
    clusters = g.state.clusters
    L = dr.zeros(mi.Spectrum, dr.width(valid))
    # differential passes keep every light's own call: the table holds
    # detached copies of the lights' parameters
    if clusters is not None and lights and not g.ad:
        from plugins.integrators.deferred.clustered import shade_clustered
        L += shade_clustered(g, si, clusters, sub, bump,
                             lambda d, p, w, si, act: _one(g, si, d, p, w, act, sub, bump))
        lights = clusters.rest                      # not in the table: everywhere
    for _, e in lights:
        ds, w = e.sample_direction(si, mi.Point2f(0.5), valid)   # delta: the light itself
        L += _one(g, si, ds.d, ds.p, w, valid & (ds.pdf != 0), sub, bump, e)
    return L


def _one(g, si, d, p, w, active, sub, bump, e=None):
    """One light sample at ``si``: ``d`` the unit direction toward the
    light, ``p`` its position, ``w`` its value (I * profile * falloff);
    with the emitter ``e``, its shadow map / volume and contact shadows
    apply."""
    ctx = mi.BSDFContext()
    vis = g.state.visibility
    act = mi.Bool(active)
    wo = si.to_local(d)
    f = g.bsdf.eval(ctx, si, wo, act)
    k = g.resolved.light_factor(si, wo) if bump else None
    if k is not None:
        f *= k
    f, wrap = sub.punctual(g, si, wo, f)     # wrap: lit past the terminator, no shadow test
    c = finite(f * w)
    if vis.raytraced:
        test = act & (dr.max(dr.detach(c)) > 0) & ~wrap
        act &= ~vis.occluded(g.scene, si, p, test)
    if e is not None:
        v = vis.technique(g.scene, si, e, act)
        if v is not None:
            c *= dr.select(wrap, 1.0, v)
    return dr.select(act, c, 0.0)
