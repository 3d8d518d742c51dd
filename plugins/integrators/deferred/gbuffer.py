"""The record every lighting part of ``deferred`` reads: the camera rays'
first hits (the G-buffer), their materials, and the render's context.

One :class:`RenderState` lives for one render (the sensor, the lanes'
pixels, the shadow maps and contact shadows built for it); one
:class:`GBuffer` for one wavefront of camera rays.  The parts
(``punctual``, ``area``, ``environment``, ``occlusion``, ``subsurface``,
``frequency``) take a GBuffer and the shading point ``si`` (the hit itself,
or a vertex or centroid of its triangle under flat / gouraud shading).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import drjit as dr
import mitsuba as mi

from shading.warp import lattice


@dataclass
class RenderState:
    """What one render of ``deferred`` holds: the sensor (and whether it is
    orthographic), the film positions of the camera samples (set by
    ``sample_rays``, read by the screen-space passes), the light-visibility
    objects built for this render (plugins.integrators.deferred.visibility),
    the scene's wrapped materials (plugins.integrators.surfaces.Surfaces)
    and material model keys (plugins.integrators.deferred.materials.
    scene_models; None: found per wavefront)."""
    sensor: Any = None
    orthographic: bool = False
    pixel: Any = None
    visibility: Any = None
    surfaces: Any = None
    models: Any = None
    #: the punctual lights' clusters of this render's camera
    #: (plugins.integrators.deferred.clustered.Clusters), or None
    clusters: Any = None
    #: the scene's emitters by kind, found once per render: punctual ones
    #: as (index in scene.emitters(), emitter), area ones (None: not yet)
    punctual: Any = None
    area: Any = None


@dataclass
class GBuffer:
    """One wavefront of camera rays, shaded: ``si`` / ``pi`` the first hits
    (behind hidden area emitters), ``bsdf`` their BSDFs, ``valid`` the
    lanes that hit a surface, ``materials`` (plugins.integrators.deferred.
    materials.Materials) the per-lane material models, ``ad`` whether the
    values are computed attached (a differential pass), ``resolved`` the
    hits shaded through their wrappers (plugins.integrators.surfaces.
    Resolved; None in a scene without wrappers: ``si`` and ``bsdf`` are
    then the hits' own)."""
    scene: Any
    sampler: Any
    settings: Any
    state: RenderState
    ray: Any
    pi: Any
    si: Any
    bsdf: Any
    valid: Any
    materials: Any
    ad: bool
    env_cache: dict = field(default_factory=dict)
    warned: set = field(default_factory=set)
    curvature: Optional[Any] = None
    resolved: Optional[Any] = None
    #: the baked irradiance probes (indirect_diffuse = probes), or None
    indirect: Optional[Any] = None
    #: the baked reflection probe (indirect_specular = probes), or None
    reflection: Optional[Any] = None
    #: whether the parts run in symbolic conditionals of their own on the
    #: lanes they shade (primal frames not shaded per pixel: inside the
    #: per-pixel conditional they would only repeat its test)
    nested: bool = False
    #: whether the lanes are shaded inside the per-pixel conditional
    #: (DeferredIntegrator._per_pixel), where no lane may read another's
    per_pixel: bool = False

    def replicated(self, si, active, n):
        """n copies of every shading point, lane i n + j for point i, copy j
        (gathered: the copies are the same interactions, attached):
        (si, active & valid, src, j)."""
        if self.per_pixel:
            raise RuntimeError("deferred: n copies of each hit inside the per-pixel "
                               "conditional; DeferredIntegrator._per_pixel must exclude "
                               "this configuration")
        return replicated_hits(si, active, n)

    def lattice_2d(self, src, j, n, g):
        """Sample j of n of each point's shifted lattice (one 2-D shift per
        point from the sampler), as a Point2f."""
        # in bounds: src < w, the sampler's wavefront width
        shift = dr.gather(mi.Point2f, self.sampler.next_2d(), src)
        return mi.Point2f(*lattice((shift.x, shift.y), j, (1.0 / n, g)))


def replicated_hits(si, active, n):
    """n copies of every shading point, lane i n + j for point i, copy j
    (gathered: the copies are the same interactions, attached)."""
    w = max(dr.width(si.p), dr.width(active))
    idx = dr.arange(mi.UInt32, w * n)
    src = idx // n if n > 1 else idx
    j = idx - src * n
    # in bounds: src < w; a width-1 si or active broadcasts (Dr.Jit
    # gathers from a size-1 source return that value)
    si_r = dr.gather(mi.SurfaceInteraction3f, si, src)
    act = dr.gather(mi.Bool, active, src)                       # in bounds: as above
    return si_r, act & si_r.is_valid(), src, j


def block_mean(cls, value, n):
    """The mean of each block of ``n`` consecutive lanes of ``value`` (the
    copies of one shading point made by :func:`replicated_hits`), as ``cls``."""
    return cls(dr.block_sum(value, n)) * (1.0 / n) if n > 1 else value


def const(cls, values):
    """A Dr.Jit vector of type ``cls`` from a numpy / Python 3-vector."""
    return cls(*(float(x) for x in values))
