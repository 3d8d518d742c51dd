"""The shading frequency of ``deferred`` (``shading``, the seed's "Shading
Frequencies"): where the lighting is evaluated for a pixel.

- ``phong``: per pixel at the hit, interpolated normals (what path_ref does);
- ``flat``: once per triangle at its centroid with the face normal, given to
  the whole face;
- ``gouraud``: at the triangle's three vertices with their vertex normals,
  interpolated with the hit's barycentric coordinates.

Each point is seen along its own view direction; emission stays per pixel.
The frequencies are simulated per pixel (a vertex is lit once for every
pixel that needs it), so their images are a real-time renderer's, their
cost is not.  Shapes without vertices (Mitsuba's sphere, disk) are shaded
per pixel with a :class:`ShadingFrequencyWarning` naming them.
"""
from __future__ import annotations

import warnings

import drjit as dr
import mitsuba as mi

#: The ``shading`` methods: the barycentric corners each evaluates (None:
#: the pixel's own interaction); the settings' choices come from here.
METHODS = {"phong": None, "gouraud": ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)),
           "flat": ((1.0 / 3.0, 1.0 / 3.0),)}


class ShadingFrequencyWarning(UserWarning):
    """A shape without vertices (Mitsuba's sphere, disk, ...) is shaded per
    pixel under ``shading`` = flat or gouraud."""


def points(g, warned_shapes):
    """(interaction, weight) pairs whose weighted lighting is a pixel's:
    the hit itself under ``phong``; the triangle's centroid with the face
    normal as the shading normal (``flat``: one colour per face) or its
    three vertices with their vertex normals weighted by the hit's
    barycentric coordinates (``gouraud``: the vertex colours
    interpolated).  Lanes on shapes without vertices keep the pixel's own
    interaction (warned once per shape)."""
    s = g.settings
    corners = METHODS[s.shading]
    si, pi, ray, valid = g.si, g.pi, g.ray, g.valid
    if corners is None:
        return [(si, None)]
    _warn_no_vertices(g.scene, s.shading, warned_shapes)
    mesh = valid & si.shape.is_mesh()
    b1, b2 = pi.prim_uv.x, pi.prim_uv.y
    bary = [1.0 - b1 - b2, b1, b2]
    out = []
    for k, (u, v) in enumerate(corners):
        pi_k = type(pi)(pi)
        pi_k.prim_uv = mi.Point2f(u, v)
        si_k = pi_k.compute_surface_interaction(ray, mi.RayFlags.All, mesh)
        if s.shading == "flat":
            si_k.sh_frame = mi.Frame3f(si_k.n)
        view = -ray.d if g.state.orthographic else dr.normalize(ray.o - si_k.p)
        si_k.wi = si_k.to_local(view)
        si_k = dr.select(mesh, si_k, si)
        w = mi.Float(1.0) if len(corners) == 1 else dr.select(mesh, bary[k], 1.0 / 3.0)
        out.append((si_k, w))
    return out


def _warn_no_vertices(scene, shading, warned_shapes):
    for shape in scene.shapes():
        if shape.is_mesh() or shape.id() in warned_shapes:
            continue
        warned_shapes.add(shape.id())
        warnings.warn("deferred: shading = '%s': shape %r (%s) has no vertices; it is shaded "
                      "per pixel (tessellate it, e.g. scenes.icosphere, to compare "
                      "shading frequencies on it)"
                      % (shading, shape.id(), type(shape).__name__),
                      ShadingFrequencyWarning, stacklevel=4)
