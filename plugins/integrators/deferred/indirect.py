"""Indirect light in ``deferred`` (``indirect_diffuse``,
``indirect_specular``): each method one object of :data:`METHODS` /
:data:`SPECULAR`.

Which light paths each term of ``deferred`` covers, so that every path is
counted once: the direct terms (punctual, area, environment, ambient)
cover emitter -> shading point -> camera; the camera sees emission
directly; the indirect terms cover the paths with at least one more
surface between the emitter and the shading point (emitter -> ... ->
surface -> shading point -> camera), through the shading point's diffuse
lobes (``indirect_diffuse``) or its glossy and specular ones
(``indirect_specular``).  What arrives at the shading point from the next
surface is therefore that surface's radiance *minus its emitter's*
(which the direct terms count; a ``pbr`` material's ``emissive`` is not
an emitter, no direct term lights with it, so it stays), and nothing
along directions that escape to the environment (the environment's light
is the IBL's): :func:`radiance_past_first_hit`.

``probes`` (diffuse; Majercik et al. 2019, :mod:`shading.realtime.indirect.probes`):
a grid over the scene's bounds (or ``probe_box``) of cells
``probe_spacing`` wide (-1: 8 along the longest axis) or ``probe_grid`` =
nx, ny, nz cells, a probe at each cell's centre (none on the box's faces,
the walls of a room), each baked by ``path_ref`` (``probe_spp`` paths
per ray of the sphere quadrature, ``indirect_max_depth``), SH of order
``probe_sh_order``, interpolated with the back-face weight and, with
``probe_visibility`` = chebyshev, the distance-moment test against
leaks.  The bake is static-scene data, timed as precompute: it is kept
per scene object and settings in the integrator, and on disk in the user
cache (``shading.usercache``, kind ``probes``) keyed by the scene's
content (every shape's and emitter's parameters: :func:`scene_digest`),
the settings and the code version, so a second run of the same scene
reads it back.  A scene whose geometry, materials or lights change must be
baked again: a new scene object does it (its content is hashed anew); a
scene changed in place through ``mi.traverse`` keeps the integrator's
bake until the settings change.

``probes`` (specular; Lagarde & Zanuttini 2012,
:mod:`shading.realtime.indirect.reflection`): reflection probes, each a
cube map of the radiance past the first hit captured by ``path_ref``
(``refl_probe_spp`` paths a texel of ``refl_probe_res``^2 a face),
prefiltered into the split-sum levels, read along each shading point's
reflection direction projected on its box proxy, through each material's
split-sum specular.  One probe per box of ``refl_probe_boxes`` (captured
at its centre), the boxes also their influence volumes, blended where
they overlap (``refl_probe_blend``); without boxes one probe over
``probe_box`` (else the scene's bounds) captured at ``refl_probe_center``
(default: the box's centre).  Outside every box they read nothing (the
distant environment is the IBL's).

``ssr`` (specular; McGuire & Mara 2014,
:mod:`shading.realtime.screen_space.ssr`): screen-space reflections.
The frame's radiance without the reflections and without the emitters'
own emission (what the direct terms count) is averaged per pixel into a
colour buffer (each pixel from its lanes that see its centre's surface);
each shading point's mirror direction is marched through a pixel-centre
depth buffer of the camera (``ssr_steps``, ``ssr_thickness``,
``ssr_max_distance``, ``ssr_refine``), and where it hits, the colour
there is the reflected radiance, weighted by the fade at the screen's
border (``ssr_edge_fade``) and by the roughness hand-over
(``ssr_max_roughness``); the rest of the weight reads the fallback,
the reflection probe (``ssr_fallback`` = probes) or nothing beyond the
environment's IBL (environment).  Through each material's split-sum
specular, as the probe: the reflected colour is read along one direction,
sharp at every roughness below the cut-off (a real-time renderer blurs it
by a mip chain or samples the lobe).  One bounce: the colour buffer has
no reflections of its own.  Paths it covers: emitter -> ... -> a surface
on the screen -> shading point -> camera, as the probes'.

``mc`` (diffuse, specular, or both): the exact complement, ``path_ref``'s
own estimator past the first bounce.  Per camera sample, one direction
sampled from the shading point's BSDF restricted to the term's lobes
(both terms: the whole BSDF, one sample), weighted f cos / pdf, and along
it :func:`radiance_past_first_hit` by ``path_ref`` at
``indirect_max_depth`` (its vertices counted from the shading point).
Unbiased: with every direct term exact (``area`` = mc, the environment
by mc) ``deferred`` then converges to ``path_ref``'s image.  Gradients
flow through the shading point's BSDF (the sampled weight), not along the
rest of the path.
"""
from __future__ import annotations

import hashlib
import os
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.integrators.deferred import environment as _environment
from shading import progress
from shading.estimators import finite
from shading.realtime.indirect import probes as _probes

#: Probes along the scene's longest axis when ``probe_spacing`` is -1.
AUTO_PROBES = 8

#: Face resolution of each probe's octahedral distance-moment map.
MOMENT_RES = 8


class Off:
    """``none``: no indirect light (the direct terms only)."""
    baked = False
    monte_carlo = False
    screen_space = False

    def key(self, s):
        return None

    def bakes(self, s) -> bool:
        """Whether the method needs its bake under settings ``s``."""
        return self.baked


class Probes(Off):
    """``probes``: the irradiance probe grid (module docstring)."""
    baked = True

    def key(self, s):
        return ("probes", s.probe_spacing, s.probe_grid, s.probe_box, s.probe_sh_order,
                s.probe_spp, s.probe_quadrature, s.indirect_max_depth, s.probe_visibility)


class MonteCarlo(Off):
    """``mc``: path_ref's estimator past the first bounce (module docstring)."""
    monte_carlo = True


class ReflectionProbes(Off):
    """``probes`` (specular): box-projected reflection probes
    (shading.realtime.indirect.reflection; module docstring)."""
    baked = True

    def key(self, s):
        return ("reflection", s.refl_probe_res, s.refl_probe_spp, s.refl_probe_center,
                s.probe_box, s.refl_probe_boxes, s.refl_probe_blend, s.prefilter_samples,
                s.indirect_max_depth, s.refl_probe_parallax)


class ScreenSpace(ReflectionProbes):
    """``ssr``: screen-space reflections of the frame's own colour
    (shading.realtime.screen_space.ssr; module docstring), the
    reflection probe (``ssr_fallback`` = probes: baked as for ``probes``)
    or nothing (environment: the IBL's) where they miss."""
    screen_space = True

    def bakes(self, s) -> bool:
        return s.ssr_fallback == "probes"


#: ``indirect_diffuse``
METHODS = {"none": Off(), "probes": Probes(), "mc": MonteCarlo()}
#: ``indirect_specular``
SPECULAR = {"none": Off(), "probes": ReflectionProbes(), "ssr": ScreenSpace(),
            "mc": MonteCarlo()}
VISIBILITY = ("chebyshev", "none")
#: ``ssr_fallback``: what a screen-space reflection that misses reads
SSR_FALLBACKS = ("probes", "environment")
#: A lane sees its pixel centre's surface when their view depths differ by
#: at most this fraction (the colour buffer of ``ssr``)
SSR_SAME_SURFACE = 1e-2
#: ``ssr_thickness`` = -1: the depth buffer's thickness, times the scene's diameter
SSR_THICKNESS = 0.02

#: The lobes of each indirect term, for the BSDF sampling of ``mc``.
DIFFUSE_LOBES = mi.BSDFFlags.Diffuse
SPECULAR_LOBES = mi.BSDFFlags.Glossy | mi.BSDFFlags.Delta

_PATH_TRACERS = {}


def path_tracer(max_depth: int):
    """A ``path_ref`` at ``max_depth`` (one per depth: it holds no scene)."""
    if max_depth not in _PATH_TRACERS:
        _PATH_TRACERS[max_depth] = mi.load_dict({"type": "path_ref",
                                                 "max_depth": int(max_depth)})
    return _PATH_TRACERS[max_depth]


def radiance_past_first_hit(integ, scene, sampler, ray, active):
    """Along each ray, the radiance arriving from the surface it hits minus
    that surface's emitter's radiance (``integ``'s one-path estimate,
    primal, detached), 0 where it escapes or off ``active``; and the hit
    (SurfaceInteraction3f) and whether there is one."""
    with dr.suspend_grad():
        L, _, _, _ = integ.sample(dr.ADMode.Primal, scene, sampler, ray, None, None,
                                  mi.Bool(active))
        si = scene.ray_intersect(ray, active)
        hit = active & si.is_valid()
        le = si.emitter(scene).eval(si, hit)
        return dr.select(hit, finite(mi.Spectrum(L) - le), 0.0), si, hit


def mc_lobes(s):
    """The BSDF lobes ``mc`` samples under settings ``s`` (0: none)."""
    lobes = 0
    if METHODS[s.indirect_diffuse].monte_carlo:
        lobes |= int(DIFFUSE_LOBES)
    if SPECULAR[s.indirect_specular].monte_carlo:
        lobes |= int(SPECULAR_LOBES)
    return lobes


def shade_mc(g, si):
    """``mc``'s indirect light at the shading point ``si`` (module
    docstring): one BSDF-sampled direction per lane on the chosen lobes."""
    from plugins.integrators.deferred.subsurface import standin_eval_pdf, standin_sample
    from shading.estimators import relative_grad
    s = g.settings
    ctx = mi.BSDFContext()
    ctx.type_mask = mc_lobes(s)
    act = mi.Bool(g.valid)
    bsdf = si.bsdf()
    u1, u2 = g.sampler.next_1d(act), g.sampler.next_2d(act)
    bs, w = standin_sample(g, ctx, si, bsdf, u1, u2, act)
    act &= (bs.pdf > 0) & (dr.max(dr.detach(w)) > 0)
    if g.ad:
        f = standin_eval_pdf(g, ctx, si, bsdf, bs.wo, act)[0]
        w = dr.detach(w) * relative_grad(f)
    ray = si.spawn_ray(si.to_world(bs.wo))
    value = radiance_past_first_hit(path_tracer(s.indirect_max_depth), g.scene, g.sampler,
                                    mi.Ray3f(dr.detach(ray)), act)[0]
    return dr.select(act, finite(w * value), 0.0)


def probe_bounds(scene, box=None):
    """The probes' box as (lo, hi) float64 3-vectors: ``box`` (x0, y0, z0,
    x1, y1, z1), else the scene's bounding box (the origin for a scene
    without finite bounds)."""
    if box is not None:
        return np.array(box[:3], dtype=np.float64), np.array(box[3:], dtype=np.float64)
    bb = scene.bbox()
    lo, hi = np.array(bb.min, dtype=np.float64), np.array(bb.max, dtype=np.float64)
    if not (bb.valid() and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return np.zeros(3), np.zeros(3)
    return lo, hi


def probe_grid(scene, spacing: float, counts=None, box=None) -> _probes.ProbeGrid:
    """The probe grid over :func:`probe_bounds`: ``counts`` (nx, ny, nz)
    cells, or cells ``spacing`` wide (-1: AUTO_PROBES along the longest
    axis), a probe at each one's centre."""
    lo, hi = probe_bounds(scene, box)
    if counts is not None:
        return _probes.probe_grid(lo, hi, counts=tuple(int(c) for c in counts))
    if spacing <= 0:
        longest = float(np.max(hi - lo))
        spacing = longest / AUTO_PROBES if longest > 0 else 1.0
    return _probes.probe_grid(lo, hi, spacing=spacing)


def tracer(scene, spp: int, max_depth: int, seed: int = 0):
    """``trace(origins, directions)`` for :func:`probes.bake`: the radiance
    that arrives along each ray from the surface it hits, minus that
    surface's own emission (``path_ref`` at ``max_depth``, ``spp`` paths
    averaged), 0 for rays that escape; and the distance to the hit (the
    scene's diameter times 4 for escaping rays)."""
    integ = path_tracer(max_depth)
    bs = scene.bbox().bounding_sphere() if scene.bbox().valid() else None
    far = 4.0 * 2.0 * (bs.radius if bs is not None and bs.radius > 0 else 1.0)

    def trace(o, d):
        n = dr.width(o)
        idx = dr.arange(mi.UInt32, n * spp) // spp
        origin = mi.Point3f(*(dr.gather(mi.Float, mi.Float(c), idx)  # in bounds: idx < n
                              for c in o))
        direction = mi.Vector3f(*(dr.gather(mi.Float, mi.Float(c), idx)  # in bounds: idx < n
                                  for c in d))
        ray = mi.Ray3f(origin, direction)
        sampler = mi.load_dict({"type": "independent"})
        sampler.seed(seed, n * spp)
        with dr.suspend_grad():
            value, si, hit = radiance_past_first_hit(integ, scene, sampler, ray, True)
            total = dr.zeros(mi.Spectrum, n)
            dr.scatter_reduce(dr.ReduceOp.Add, total, value / spp, idx)   # in bounds: idx < n
            t = dr.select(hit, si.t, far)
            first = dr.arange(mi.UInt32, n) * spp
            dist = dr.gather(mi.Float, t, first)                 # in bounds: < n spp
            # the back of a one-sided surface (its normal along the ray)
            bsdf = si.bsdf(ray)
            one_sided = ~mi.has_flag(bsdf.flags(), mi.BSDFFlags.BackSide)
            back = hit & (dr.dot(si.n, ray.d) > 0.0) & one_sided
            back = dr.gather(mi.Bool, back, first)               # in bounds: < n spp
            hit1 = dr.gather(mi.Bool, hit, first)                # in bounds: < n spp
            dr.eval(total, dist, back, hit1)
        return mi.Array3f(total), dist, back, hit1
    return trace


def scene_digest(scene) -> str:
    """What the light in ``scene`` depends on: each shape's and emitter's
    class, its BSDF's description and every parameter value (their
    traverse(); a shape's includes its BSDF's).  The camera is not in it."""
    parts = []
    for obj in list(scene.shapes()) + list(scene.emitters()):
        h = hashlib.sha256()
        h.update(obj.class_name().encode())
        h.update((_mesh_digest(obj) if isinstance(obj, mi.Mesh) else
                  _environment.digest(obj)).encode())
        bsdf = obj.bsdf() if isinstance(obj, mi.Shape) else None
        if bsdf is not None:
            h.update(bsdf.class_name().encode())
            h.update(str(bsdf).encode())
        parts.append(h.hexdigest())
    # sorted: Mitsuba loads a scene's shapes in parallel, their order varies
    # from one load to the next
    return hashlib.sha256("".join(sorted(parts)).encode()).hexdigest()


#: A mesh's per-vertex parameters, permuted with its triangles by _mesh_digest.
_VERTEX_KEYS = ("vertex_positions", "vertex_normals", "vertex_texcoords")


def _mesh_digest(mesh) -> str:
    """:func:`environment.digest` of a mesh with its triangles in a
    canonical order: Mitsuba merges the shapes that share a BSDF into one
    mesh in the order they were loaded, which varies from one load to the
    next.  Each triangle's corners are rotated to start at its smallest
    position (the winding kept) and the triangles sorted; the per-vertex
    attributes follow them."""
    params = mi.traverse(mesh)
    keys = sorted(params.keys())
    if "faces" not in keys or "vertex_positions" not in keys:
        return _environment.digest(mesh)
    faces = np.asarray(params["faces"], dtype=np.int64).reshape(-1, 3)
    pos = np.asarray(params["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    tri = pos[faces]                                                  # (F, 3 corners, 3)
    # the corner with the lexicographically smallest position starts
    order = np.lexsort((tri[..., 2], tri[..., 1], tri[..., 0]), axis=-1)[:, 0]
    corners = (order[:, None] + np.arange(3)[None, :]) % 3
    faces = np.take_along_axis(faces, corners, axis=1)
    flat = pos[faces].reshape(len(faces), 9)
    faces = faces[np.lexsort(flat.T[::-1])]
    h = hashlib.sha1()
    for key in keys:
        h.update(key.encode())
        if key == "faces":
            continue
        if key in _VERTEX_KEYS:
            v = np.asarray(params[key], dtype=np.float32)
            dim = v.size // max(len(pos), 1)
            if dim and v.size == dim * len(pos):
                h.update(np.ascontiguousarray(v.reshape(len(pos), dim)[faces]).tobytes())
                continue
        h.update(_environment._value_bytes(params[key]))
    return h.hexdigest()


def cache_path(scene, key) -> str:
    """The user-cache file (shading.usercache kind 'probes') of a bake of
    ``scene`` described by ``key`` (a tuple of the bake's settings): keyed
    by the scene's content, ``key``, the code version and the variant."""
    from shading import usercache
    full = (scene_digest(scene), key, usercache.code_version(), mi.variant())
    return os.path.join(usercache.cache_dir("probes"),
                        hashlib.sha256(repr(full).encode()).hexdigest()[:24] + ".npz")


def _read(path) -> dict:
    """The arrays of a cache file, or None (absent, unreadable, not ours)."""
    if not path or not os.path.isfile(path):
        return None
    try:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError):
        return None


def _write(path, arrays: dict) -> None:
    """Store ``arrays`` at ``path`` atomically (a read-only cache is skipped:
    the bake still serves)."""
    if not path:
        return
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = "%s.%d.tmp.npz" % (path[:-4], os.getpid())
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass


def bake(scene, s, cache: bool = True):
    """The ProbeField of ``scene`` under settings ``s``, the seconds spent
    and where it came from: 'disk' (the user cache, :func:`cache_path`) or
    'baked' (then written there; ``cache`` False: neither read nor
    written).  A bake longer than a second shows a progress bar
    (:mod:`shading.progress`)."""
    t0 = time.perf_counter()
    grid = probe_grid(scene, s.probe_spacing, s.probe_grid, s.probe_box)
    path = cache_path(scene, ("irradiance", METHODS[s.indirect_diffuse].key(s), grid.lo,
                              grid.hi, grid.counts, MOMENT_RES)) if cache else None
    z = _read(path)
    if z is not None:
        try:
            field = _probes.ProbeField(grid, z["irradiance"], z["moments"] if z["moments"].size
                                       else None, like=mi.Float, active=z["active"])
            return field, time.perf_counter() - t0, "disk"
        except (KeyError, ValueError):
            pass                        # another layout: bake again
    kept = {}
    with progress.bar(total=grid.count, desc="deferred: baking %d probes" % grid.count,
                      unit="probe", delay=1.0, leave=False) as bar, dr.suspend_grad():
        field = _probes.bake(grid, tracer(scene, s.probe_spp, s.indirect_max_depth),
                             order=s.probe_sh_order, quadrature=s.probe_quadrature,
                             moment_res=MOMENT_RES if s.probe_visibility == "chebyshev"
                             else 0, like=mi.Float, progress=bar.update, keep=kept)
    _write(path, {"irradiance": kept["irradiance"], "active": field.active,
                  "moments": kept["moments"] if kept["moments"] is not None else np.zeros(0)})
    return field, time.perf_counter() - t0, "baked"


def reflection_boxes(scene, s):
    """Each reflection probe's box proxy and capture point, as 3-tuples
    (lo, hi, c): one per box of ``refl_probe_boxes``, captured at its
    centre; without it one over ``probe_box`` (else the scene's bounds),
    captured at ``refl_probe_center`` (else the box's centre)."""
    if s.refl_probe_boxes is not None:
        b = s.refl_probe_boxes
        boxes = [(tuple(b[k:k + 3]), tuple(b[k + 3:k + 6])) for k in range(0, len(b), 6)]
        centre = s.refl_probe_center if len(boxes) == 1 else None
    else:
        boxes = [tuple(tuple(float(x) for x in v) for v in probe_bounds(scene, s.probe_box))]
        centre = s.refl_probe_center
    out = []
    for lo, hi in boxes:
        c = centre if centre is not None else tuple(0.5 * (a + b) for a, b in zip(lo, hi))
        out.append((tuple(float(x) for x in lo), tuple(float(x) for x in hi),
                    tuple(float(x) for x in c)))
    return out


def reflection_blend(s, boxes) -> float:
    """``refl_probe_blend``, -1 resolved: a tenth of the smallest side of
    the boxes (0 for a flat box)."""
    if s.refl_probe_blend >= 0:
        return float(s.refl_probe_blend)
    return 0.1 * min(min(b - a for a, b in zip(lo, hi)) for lo, hi, _ in boxes)


def bake_reflection(scene, s, cache: bool = True):
    """The reflection probes of ``scene`` under settings ``s``
    (:func:`reflection_boxes`; each a cube map captured by path_ref at its
    capture point, ``refl_probe_spp`` paths a texel of
    ``refl_probe_res``^2 a face, the radiance past the first hit:
    :func:`radiance_past_first_hit`; prefiltered into the split-sum levels
    with ``prefilter_samples``) as a ReflectionProbeSet blended by
    ``refl_probe_blend``, the seconds spent and where they came from (as
    :func:`bake`: each probe is cached on its own, by its box and capture
    point)."""
    from plugins.common import ParameterError
    from shading.realtime.indirect.reflection import ReflectionProbeSet
    t0 = time.perf_counter()
    boxes = reflection_boxes(scene, s)
    for lo, hi, c in boxes:
        if not all(a <= x <= b for a, x, b in zip(lo, c, hi)):
            raise ParameterError("deferred: parameter 'refl_probe_center' = %s lies outside "
                                 "the probe box [%s] - [%s]"
                                 % tuple(", ".join("%g" % v for v in t) for t in (c, lo, hi)))
    probes, sources = [], []
    for lo, hi, c in boxes:
        probe, source = _bake_one_reflection(scene, s, lo, hi, c, cache)
        probes.append(probe)
        sources.append(source)
    source = "baked" if "baked" in sources else "disk"
    return ReflectionProbeSet(probes, reflection_blend(s, boxes)), \
        time.perf_counter() - t0, source


def _bake_one_reflection(scene, s, lo, hi, c, cache):
    """One ReflectionProbe (:func:`bake_reflection`) and 'disk' or 'baked'."""
    from shading.arrays import backend
    from shading.realtime.ibl import cubemap as _cubemap
    from shading.realtime.indirect.reflection import ReflectionProbe
    key = ("reflection", s.refl_probe_res, s.refl_probe_spp, s.prefilter_samples,
           s.indirect_max_depth, lo, hi, c)
    path = cache_path(scene, key) if cache else None
    z = _read(path)
    if z is not None and "levels" in z:
        try:
            levels = [z["level%d" % k] for k in range(int(z["levels"]))]
            probe = ReflectionProbe(_cubemap.PrefilteredMap(levels, backend(mi.Float(0.0))),
                                    c, lo, hi, s.refl_probe_parallax)
            return probe, "disk"
        except (KeyError, ValueError):
            pass
    trace = tracer(scene, s.refl_probe_spp, s.indirect_max_depth)

    def radiance(d):
        n = dr.width(d)
        o = mi.Array3f(*(dr.full(mi.Float, float(x), n) for x in c))
        return trace(o, mi.Array3f(d))[0]
    with dr.suspend_grad():
        pref = _cubemap.prefilter_map(radiance, res=s.refl_probe_res,
                                      samples=s.prefilter_samples, like=mi.Float)
    arrays = {"level%d" % k: lv for k, lv in enumerate(pref.levels)}
    arrays["levels"] = np.array(len(pref.levels))
    _write(path, arrays)
    return ReflectionProbe(pref, c, lo, hi, s.refl_probe_parallax), "baked"


def shade_reflection(g, si, probe):
    """The indirect specular light at ``si`` from the reflection probe:
    each approximated material's split-sum specular (its adapter) with the
    probe's box-projected map in place of the environment's."""
    return _environment.adapter_light(g, si, None, probe.at(si.p))


def shade(g, si, field):
    """The indirect diffuse light at ``si``: each approximated material's
    diffuse weight times the probes' irradiance (through its adapter, as
    the environment's irradiance)."""
    visibility = g.settings.probe_visibility == "chebyshev"

    def irradiance(n_w, v_w, front):
        return mi.Spectrum(field.irradiance(si.p, n_w, v_w, front, visibility=visibility))
    return _environment.adapter_light(g, si, irradiance)




class _ScreenReflection:
    """The lookup ``shade_ssr`` hands to the materials' split-sum specular
    in place of a prefiltered map: along the mirror direction ``d`` the
    frame's colour where the screen-space march hits, weighted by the
    edge and roughness fades, the rest from ``fallback`` (a lookup, or
    None: nothing).  The march runs once, on the first lookup (every
    material reads the same mirror direction)."""

    def __init__(self, g, colour, march, fallback):
        self.g, self.colour, self.march, self.fallback = g, colour, march, fallback
        self._hit = None

    def lookup(self, d, roughness, active=True):
        from shading.realtime.screen_space.ssr import roughness_fade
        s = self.g.settings
        if self._hit is None:
            self._hit = self.march(d)
        hit, weight, index = self._hit
        w = dr.select(hit & active, weight * roughness_fade(roughness, s.ssr_max_roughness),
                      0.0)
        value = mi.Spectrum(dr.gather(mi.Color3f, self.colour, index, hit))
        if self.fallback is None:
            return dr.select(active, w * value, 0.0)
        back = mi.Spectrum(self.fallback.lookup(d, roughness, active))
        return dr.select(active, w * value + (1.0 - w) * back, 0.0)


def ssr_scale(scene) -> float:
    """The scene's diameter (its bounding sphere's; 1 without bounds), the
    unit of the ``ssr`` defaults."""
    bb = scene.bbox()
    r = bb.bounding_sphere().radius if bb.valid() else 0.0
    return 2.0 * float(r) if np.isfinite(r) and r > 0 else 1.0


def shade_ssr(g, frame):
    """``indirect_specular`` = ssr at the G-buffer's hits: ``frame`` the
    frame's radiance per lane without the reflections and without the
    emitters' own emission (the direct terms count it), averaged per pixel
    into the colour buffer the reflections read; the reflected rays
    marched through a pixel-centre depth buffer of the camera
    (shading.realtime.screen_space.ssr.trace, McGuire & Mara 2014), each
    approximated material's split-sum specular weighting what they hit
    (through its adapter, as a probe's).  Detached: no gradient flows
    through the reflected colour."""
    from plugins.integrators import screen_space as _ss
    from shading.realtime.screen_space import ssr as _ssr
    from shading.realtime.screen_space.ao import gbuffer_to_view
    s, scene, si = g.settings, g.scene, g.si
    sensor = g.state.sensor if g.state.sensor is not None else scene.sensors()[0]
    pixel = g.state.pixel
    if pixel is None or dr.width(pixel) != dr.width(g.valid):
        raise RuntimeError("deferred: indirect_specular = 'ssr' needs the camera samples' "
                           "pixels; render through mi.render")
    film = sensor.film()
    cam = _ss.camera_from_sensor(sensor, "deferred")
    w, h = (int(v) for v in film.crop_size())
    scale = ssr_scale(scene)
    max_distance = s.ssr_max_distance if s.ssr_max_distance > 0 else scale
    thickness = s.ssr_thickness if s.ssr_thickness > 0 else SSR_THICKNESS * scale
    with dr.suspend_grad():
        gb = _ss.gbuffer(scene, sensor)
        depth, n_view = gbuffer_to_view(cam, gb.position, gb.normal, gb.valid)
        ok = gb.valid & dr.isfinite(depth)
        # the colour buffer: per pixel, the mean of its lanes that see the
        # surface its centre sees (a pixel on an edge would otherwise mix
        # the two sides' colours into what a reflection reads)
        idx, inside = _ss.pixel_index(pixel, film)
        inside &= g.valid
        p = mi.Point3f(dr.detach(si.p))
        z_centre = dr.gather(mi.Float, depth, idx, inside)
        same = inside & (dr.abs(cam.to_view(p)[2] - z_centre) <= SSR_SAME_SURFACE * z_centre)
        frame = mi.Color3f(dr.detach(frame))
        acc = dr.zeros(mi.Color3f, w * h)
        dr.scatter_add(acc, frame, idx, same)
        cnt = dr.zeros(mi.Float, w * h)
        dr.scatter_add(cnt, mi.Float(1.0), idx, same)
        colour = acc / dr.maximum(cnt, 1.0)
        jitter = g.sampler.next_1d(g.valid)

    def march(d):
        """(hit, edge weight, hit pixel) of the mirror rays ``d``."""
        with dr.suspend_grad():
            r = _ssr.trace(cam, depth, n_view, ok, p, mi.Vector3f(dr.detach(d)), max_distance,
                           steps=s.ssr_steps, thickness=thickness, refine=s.ssr_refine,
                           jitter=jitter, active=g.valid)
            return r.hit, _ssr.edge_fade(r.u, r.v, (w, h), s.ssr_edge_fade), r.index
    fallback = g.reflection.at(si.p) if g.reflection is not None else None
    return _environment.adapter_light(g, si, None, _ScreenReflection(g, colour, march,
                                                                     fallback))
