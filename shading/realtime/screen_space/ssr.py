"""Screen-space reflections: a ray march through the camera's depth buffer,
in pure Dr.Jit (no Mitsuba).

The reflected ray of a shading point is traced against the surfaces the
camera sees, and where it meets one the frame's own colour at that pixel is
its radiance.  Ref: McGuire & Mara 2014, "Efficient GPU Screen-Space Ray
Tracing", JCGT 3(4), Sec. 2-3: the ray's segment of length
``max_distance`` is clipped to the near plane, its two ends projected, and
the segment marched in *screen space*, the homogeneous coordinates (q / z,
1 / z) interpolated linearly between the projected ends (perspective-
correct: 1 / z is affine in screen position), so that the samples are
evenly spaced in pixels, at most ``steps`` of them and at least one pixel
apart.  At each sample the ray's depth interval since the previous sample
is compared with the visible surface, which is taken to be a slab
``thickness`` deep behind the depth buffer: the ray hits where the
interval reaches behind the surface without lying wholly behind the slab
(their Listing 1's ``rayZMax >= sceneZMax && rayZMin <= sceneZMin``, with
sceneZMin the surface and sceneZMax = surface + thickness).  A hit is then
refined by bisection between the last sample in front and the first
behind (``refine`` halvings; their Sec. 3.2 "binary search refinement" of
strided marches), and rejected when the ray meets the surface from behind
(the surface's normal along the ray: the depth buffer does not hold the
side it would see).

As in :mod:`shading.realtime.shadows.contact_shadow`, the visible surface
at a sample is not its pixel's centre depth but the pixel's tangent plane
intersected with the sample's view ray (``surface_depth``): a ray leaving a
plane then never meets that plane again, whatever the sub-pixel position
of its samples.

What SSR cannot see is the method's failure, not a bug: surfaces off the
screen or hidden behind others (the ray leaves the screen, or passes
behind an occluder thicker than the depth buffer says: ``thickness`` too
small leaks, too large invents hits), and the view dependence of the hit
surface (the frame's colour is what it sends to the camera, not to the
shading point).  :func:`edge_fade` weights hits near the screen's border
down, so that the hand-over to the fallback is gradual.
"""
from __future__ import annotations

import drjit as dr

from ... import bounds
from ...arrays import backend
from ..shadows.contact_shadow import DEPTH_EPS_REL, surface_depth

#: Perspective: the clipped ray ends at no less than this fraction of its
#: start's view depth (the near plane of the march; McGuire & Mara's
#: ``nearPlaneZ``, relative so that it needs no camera setting).
NEAR_FRACTION = 1e-2


class Hit:
    """What :func:`trace` returns per lane: ``hit`` (Bool), ``index``
    (UInt32, the hit pixel, row-major; 0 where no hit), ``u``, ``v`` (its
    continuous screen position; 0 where no hit), ``distance`` (world distance along the
    ray to the hit), ``left`` (Bool: the ray left the screen before any
    hit, the off-screen failure)."""

    def __init__(self, hit, index, u, v, distance, left):
        self.hit, self.index, self.u, self.v = hit, index, u, v
        self.distance, self.left = distance, left


def _segment(camera, p, d, max_distance):
    """The march's view-space segment: its end e (clipped to the near
    plane), the projected ends (u0, v0), (u1, v1) and their homogeneous
    weights k0, k1 (1 / depth; 1 for an orthographic camera)."""
    m = backend(*p)
    L = m.Float(max_distance) + 0.0 * p[2]
    if not camera.orthographic:
        near = NEAR_FRACTION * p[2]
        toward = d[2] < 0.0
        clip = (near - p[2]) / dr.select(toward, d[2], -1.0)
        L = dr.select(toward, dr.minimum(L, clip), L)
    e = p + d * L
    u0, v0, _ = camera.project(p)
    u1, v1, _ = camera.project(e)
    if camera.orthographic:
        one = m.Float(1.0) + 0.0 * p[2]
        return e, (u0, v0, one), (u1, v1, one)
    return e, (u0, v0, dr.rcp(p[2])), (u1, v1, dr.rcp(e[2]))


def _at(camera, p, e, a, b, s):
    """The view point, screen position and depth of the segment at screen
    fraction ``s`` (perspective-correct: the homogeneous point lerped)."""
    u = dr.lerp(a[0], b[0], s)
    v = dr.lerp(a[1], b[1], s)
    k = dr.lerp(a[2], b[2], s)
    q = (p * a[2] + (e * b[2] - p * a[2]) * s) / k
    return q, u, v


def trace(camera, depth, normal_view, valid, p_world, d_world, max_distance, steps=64,
          thickness=0.1, refine=4, jitter=0.5, active=True) -> Hit:
    """March the rays p + t d (world points and unit directions) through
    the depth buffer (module docstring).

    ``camera``: a shading.realtime.screen_space.screen.ScreenCamera;
    ``depth``, ``normal_view``, ``valid``: its pixel-centre G-buffer
    (shading.realtime.screen_space.ao.gbuffer_to_view: view depth, view
    normals toward the camera), one lane per pixel, row-major;
    ``max_distance`` > 0 (scene units) the segment's length; ``steps`` the
    most samples (the stride is max(1 pixel, the segment's pixels /
    steps)); ``thickness`` > 0 (scene units) the slab behind the depth
    buffer; ``refine`` bisections of a hit; ``jitter`` in [0, 1) the
    samples' offset within their stride (Float per lane or a number)."""
    m = backend(*p_world)
    W, H = camera.size
    act = m.Bool(active) & bounds.all_finite(p_world) & bounds.all_finite(d_world)
    p = camera.to_view(p_world)
    d = camera.dir_to_view(d_world)
    if not camera.orthographic:
        act &= p[2] > 0.0
    e, a, b = _segment(camera, p, d, max_distance)
    span = dr.maximum(dr.abs(b[0] - a[0]), dr.abs(b[1] - a[1]))
    act &= dr.isfinite(span)
    n = m.UInt32(bounds.clamp(dr.ceil(span), 1.0, float(steps)))
    inv_n = dr.rcp(m.Float(n))
    jitter = m.Float(jitter) + 0.0 * p[2]
    z_start = p[2]

    def sample(s):
        q, u, v = _at(camera, p, e, a, b, s)
        inside = (u >= 0.0) & (u < W) & (v >= 0.0) & (v < H)
        idx = bounds.cell(v, H) * W + bounds.cell(u, W)
        ok = inside & dr.gather(m.Bool, valid, idx, inside)
        z_s = surface_depth(camera, depth, normal_view, idx, q, ok)
        return q, idx, inside, ok, z_s

    def body(i, hit, left, s_lo, s_hi, z_prev):
        s = (m.Float(i) + jitter) * inv_n
        q, idx, inside, ok, z_s = sample(s)
        z_min = dr.minimum(z_prev, q[2])
        z_max = dr.maximum(z_prev, q[2])
        now = ok & (z_max > z_s * (1.0 + DEPTH_EPS_REL)) & (z_min <= z_s + thickness)
        left = left | ~inside
        s_lo = dr.select(now, s_lo, s)
        return (i + 1, hit | now, left, s_lo, dr.select(now, s, s_hi),
                dr.select(now, z_prev, q[2]))

    zero = m.Float(0.0) + 0.0 * p[2]
    i, hit, left, s_lo, s_hi, _ = dr.while_loop(
        state=(m.UInt32(0), m.Bool(False), m.Bool(False), zero, zero, z_start),
        cond=lambda i, hit, left, s_lo, s_hi, z_prev: act & (i < n) & ~hit & ~left,
        body=body, labels=("i", "hit", "left", "s_lo", "s_hi", "z_prev"), label="ssr march")
    hit &= act
    # --- bisection between the last sample in front and the first behind ---
    for _ in range(int(refine)):
        s = 0.5 * (s_lo + s_hi)
        q, idx, inside, ok, z_s = sample(s)
        behind = ok & (q[2] > z_s * (1.0 + DEPTH_EPS_REL))
        s_hi = dr.select(hit & behind, s, s_hi)
        s_lo = dr.select(hit & ~behind, s, s_lo)
    q, idx, inside, ok, z_s = sample(s_hi)
    hit &= inside & dr.gather(m.Bool, valid, idx, hit & inside)
    # met from behind: the buffer holds the surface's other side
    n_hit = dr.gather(m.Array3f, m.Array3f(normal_view), idx, hit)
    hit &= dr.dot(n_hit, d) < 0.0
    _, u, v = _at(camera, p, e, a, b, s_hi)
    dist = dr.norm(q - p)
    return Hit(hit, dr.select(hit, idx, 0), dr.select(hit, u, 0.0), dr.select(hit, v, 0.0),
               dr.select(hit, dist, 0.0), act & left & ~hit)


def edge_fade(u, v, size, fade):
    """The weight of a hit at screen position (u, v): 1 inside, falling
    linearly to 0 over the last ``fade`` fraction of the image's smaller
    side at each border (0: no fade)."""
    W, H = size
    if fade <= 0:
        return 1.0 + 0.0 * u
    margin = dr.minimum(dr.minimum(u, W - u), dr.minimum(v, H - v))
    return bounds.clamp(margin / (fade * min(W, H)), 0.0, 1.0)


def roughness_fade(roughness, cutoff):
    """The weight of the screen's reflection at ``roughness`` (perceptual)
    against the hand-over to the fallback: 1 up to 0.8 ``cutoff``, then
    linearly to 0 at ``cutoff``, 0 beyond."""
    start = 0.8 * cutoff
    return bounds.clamp((cutoff - roughness) / max(cutoff - start, 1e-12), 0.0, 1.0)
