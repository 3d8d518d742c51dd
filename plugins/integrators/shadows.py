"""Shadow techniques for ``deferred`` (Mitsuba glue): ray-traced shadow rays,
shadow maps (nearest, PCF, PCSS) rendered by casting rays on a grid from the
light, exact shadow volumes extruded from closed meshes' silhouettes, and
screen-space contact shadows.  The math is in :mod:`shading.realtime.shadows.shadowmap`,
:mod:`shading.realtime.shadows.shadow_volume` and :mod:`shading.realtime.shadows.contact_shadow`.

A helper, not a plugin module (plugins.MODULES lists those); public because the
bench and the tests use it too.

Entry points
------------
``build_shadow(kind, scene, description, **options)`` -> an object with
``visibility(si, active=True) -> mi.Float`` in [0, 1] (one value per lane of
the SurfaceInteraction3f ``si``), ``precompute_s`` (seconds this call spent
building; 0 on a cache hit) and ``build_s`` (the build's own time).
``description`` is ``plugins.emitters.describe(emitter)`` of a point, spot,
directional or area light.  Objects are cached on the scene, the kind, the
options, the light's parameter values and the geometry's vertex positions.

``ContactShadows(scene, sensor, contact_length, contact_steps, thickness)``:
``visibility(si, description, active=True) -> mi.Float``, the screen-space
march over the camera's depth buffer (its G-buffer rendered once, through
``plugins.integrators.screen_space.gbuffer``), to multiply with a map's.

What visibility means, for every kind: the fraction of the light (its
position; an area light's centre for the hard kinds, its extent for pcss)
seen from ``si.p``, and 0 where the light lies behind the surface as the
camera sees it (the geometric normal turned toward the camera, dot <= 0):
reflection only, so that every kind agrees where the shadow is the surface's
own.  Lanes not ``active`` or not valid get 1.

Options (keyword arguments; defaults below)
-------------------------------------------
================== ========== ======================== =======================================
name               default    allowed                  meaning
================== ========== ======================== =======================================
shadow_map_res     1024       integer >= 2             map texels per side (per cube face)
pcf_kernel         3          odd integer >= 1         PCF footprint k x k bilinear taps
shadow_bias        0          >= 0 (scene units)       constant depth bias
slope_bias         1          >= 0                     slope-scaled bias in units of the derived
                                                       acne threshold: slope_bias reach w
                                                       (|g_x| + |g_y|), g the depth slope (tan th)
                                                       (reach 1/2 nearest, (k+1)/2 PCF, r + 1
                                                       PCSS)
normal_offset      0          >= 0 (texels)            receiver moved normal_offset w along its
                                                       normal (sqrt(2)/2 cures nearest acne at
                                                       every light angle)
pcss_light_size    None       None or > 0              the light's width W for PCSS (None: the
                                                       square root of its area; a sphere: of its
                                                       silhouette disc)
pcss_search        6          integer >= 1             blocker-search taps per axis
pcss_samples       8          integer >= 1             PCSS filter taps per axis
volume_open        raytrace   raytrace, error          open meshes and non-mesh shapes under
                                                       ``volume``: cast ray-traced shadows (one
                                                       OpenMeshWarning naming them) or raise
spot_cube_angle    60         degrees in (0, 180]      a spot wider than this gets a cube map
================== ========== ======================== =======================================

Maps: directional - orthographic, a square box fitted to the scene's
bounding box across the direction; spot - a perspective face on the cone's
axis, tan(fov/2) = tan(outer angle) (the cone inscribed), a cube map past
``spot_cube_angle``; point - a cube map; area - a cube map from its centre,
skipping the light's own shape (a one-sided rectangle or disk: texels
behind its plane are empty, nothing there can block its light).  Receivers outside a map are lit.  ``pcss``
needs an area light (a punctual light's penumbra is zero: it is PCF with a
half-texel radius).

Shadow volumes (``volume``): every closed mesh of the scene (welded) except
the light's own shape casts an exact volume (shading.realtime.shadows.shadow_volume) into one
Mitsuba mesh; a camera ray's crossings of it past the shaded point are
counted (depth fail).  Open meshes (a floor rectangle, an open box) and
non-mesh shapes (sphere, disk, cylinder) cannot bound a volume: by default
they cast ray-traced shadows instead (a shadow ray that passes through the
closed casters), with one ``OpenMeshWarning``; ``volume_open`` = error
raises a ParameterError naming them.  An area light gets the volume of its
centre.

Measured (2-core CPU, llvm_ad_rgb; a floor and two boxes, camera rays
through the pixel centres; error = fraction of pixels whose visibility
differs from ``raytraced`` by > 0.5; warm kernels)
-------------------------------------------------------------------------
=============  ===================  ==========================  =====================
kind           build (1024^2 map)   visibility, 64x48 / 256x192  error 64x48 / 256x192
=============  ===================  ==========================  =====================
raytraced      -                    0.4 ms / 0.8 ms              reference
shadow_map     0.07-0.25 s (cube),  0.6 ms / 1.2 ms              3e-4 - 7e-4 (res 1024),
               0.7-1.0 s area cube                               1e-3 - 3e-3 (res 256)
pcf (k = 3)    same                 1.0 ms / 2.5 ms              0 - 2e-4 (mean |diff| 1.5e-3)
pcss (area)    same                 3 ms / 30 ms                 vs a 16x16-ray soft truth:
                                                                 mean |diff| 0.0068 (hard
                                                                 kinds: 0.038)
volume         3-20 ms              2 ms / 13-17 ms (area light  0 - 1e-4 (silhouette pixels)
                                    with a fallback: 13 / 46 ms)
contact        G-buffer 1-8 ms      2.5 ms / 10 ms (16 steps)    restores a contact shadow a
                                                                 0.25 bias lost entirely
=============  ===================  ==========================  =====================

On the area lights of scenes/ (area_lights disk / sphere / rectangle,
cornell_pbr, lights_showcase; 1024^2 maps) the mean |visibility - soft
truth| (16 x 16 shadow rays to the light) is 0.025 / 0.048 / 0.042 / 0.020 /
0.011 for pcss against 0.082 / 0.107 / 0.096 / 0.025 / 0.023 for hard
shadows from the centre; PCSS's remaining error sits at contacts between
receivers (a wall's texels in a floor point's blocker search).

The misclassified area of a nearest map falls as the texel size (the
log-log slope over res 32..256 is -0.9 to -1.1; tests/test_shadows.py).
"""
from __future__ import annotations

import hashlib
import math
import time
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.common import Option, ParameterError, check_int, check_range
from plugins.integrators._common import first_float
from shading.realtime.shadows import shadowmap as sm
from shading.realtime.shadows import shadow_volume as sv

LIGHTS = ("point", "spot", "directional", "area")

#: The techniques' options: one row each (name, kind, default, rule, meaning),
#: the table above, deferred's parameters of the same names.
OPTIONS = (
    Option("shadow_map_res", "int", 1024, "shadow map resolution (per cube face)", lo=2),
    Option("pcf_kernel", "int", 3, "PCF footprint in texels", lo=1, odd=True),
    Option("shadow_bias", "float", 0.0, "constant depth bias (scene units)", lo=0.0),
    Option("slope_bias", "float", 1.0, "slope-scaled bias, in units of the derived acne "
           "threshold", lo=0.0),
    Option("normal_offset", "float", 0.0, "normal offset (texels)", lo=0.0),
    Option("pcss_light_size", "optional_float", None, "the light's width W for PCSS (None: "
           "the square root of its area)", lo=0.0, lo_open=True, allowed="None or > 0"),
    Option("pcss_search", "int", 6, "PCSS blocker-search taps per axis", lo=1),
    Option("pcss_samples", "int", 8, "PCSS filter taps per axis", lo=1),
    Option("volume_open", "choice", "raytrace", "open meshes under volume: ray-traced "
           "shadows (warned) or an error", choices=("raytrace", "error")),
    Option("spot_cube_angle", "float", 60.0, "a spot wider than this (degrees) gets a cube "
           "map", lo=0.0, hi=180.0, lo_open=True),
)

DEFAULTS = {o.name: o.default for o in OPTIONS}

PLUGIN = "deferred"

#: Relative depth tolerance always added to the bias: the light's ray and the
#: camera's ray find the same surface a few float32 ulps apart.
DEPTH_EPS_REL = 2e-5

#: Margin of the directional map's box around the scene's bounds (relative
#: to the bounding box's diagonal): receivers on the bounds stay inside.
ORTHO_MARGIN = 0.01

#: Times a map ray or shadow ray passes through the light's own shape (an
#: area light seen from its centre: a sphere from inside, a rectangle in its
#: plane) before giving up.
SKIP_MAX = 4

#: Most crossings of a volume a camera ray is followed through.
VOLUME_CROSSINGS_MAX = 64

#: Field of view margin of a spot's face (the cone's edge stays inside).
SPOT_FOV_MARGIN = 1.02


class OpenMeshWarning(UserWarning):
    """Shapes that cannot bound a shadow volume cast ray-traced shadows."""


# --------------------------------------------------------------------------
#  Options
# --------------------------------------------------------------------------

def check_options(options) -> dict:
    """The options with defaults filled in, validated (one-line errors)."""
    unknown = [k for k in options if k not in DEFAULTS]
    if unknown:
        raise ParameterError("%s: unknown shadow option%s %s; allowed: %s"
                             % (PLUGIN, "s" if len(unknown) > 1 else "",
                                ", ".join(repr(k) for k in unknown), ", ".join(sorted(DEFAULTS))))
    return {o.name: o.check(PLUGIN, options[o.name]) if o.name in options else o.default
            for o in OPTIONS}


# --------------------------------------------------------------------------
#  Light geometry
# --------------------------------------------------------------------------

def _vec(x) -> np.ndarray:
    """A Dr.Jit / numpy / Mitsuba 3-vector's first lane as float64 numpy."""
    try:
        return np.array([float(np.asarray(x[i]).ravel()[0]) for i in range(3)])
    except (TypeError, IndexError):
        return np.asarray(x, dtype=np.float64).reshape(3)


def _v3(cls, a):
    """A Dr.Jit 3-vector of type ``cls`` from numpy / Python floats."""
    return cls(*(float(x) for x in a))


def light_geometry(desc) -> dict:
    """{'kind': 'point'|'spot'|'directional'|'area', 'position' or
    'direction' (numpy), spot 'axis' and 'outer', area 'shape_object' and
    'size'} from a description."""
    kind = desc.get("type")
    if kind not in LIGHTS:
        raise ParameterError("%s: shadows of a %r light are not supported; allowed: %s"
                             % (PLUGIN, kind, ", ".join(LIGHTS)))
    g = {"kind": kind}
    if kind == "directional":
        d = _vec(desc["direction"])
        g["direction"] = d / np.linalg.norm(d)
    elif kind in ("point", "spot"):
        g["position"] = _vec(desc["position"])
        if kind == "spot":
            a = _vec(desc["direction"])
            g["axis"] = a / np.linalg.norm(a)
            g["outer"] = first_float(desc["outer_angle"])
    else:
        shape = desc["shape"]
        if "center" in desc:
            g["position"] = np.asarray(desc["center"], dtype=np.float64)
        else:
            b = desc["bbox"]
            g["position"] = 0.5 * (_vec(b.min) + _vec(b.max))
        area = float(desc["area"])
        if shape == "sphere":
            area = math.pi * float(desc["radius"]) ** 2       # its silhouette disc
        g["size"] = math.sqrt(max(area, 0.0))
        g["shape_object"] = desc.get("shape_object")
        if shape in ("rectangle", "disk") and not desc.get("two_sided", False):
            nrm = np.asarray(desc["normal"], dtype=np.float64)
            g["front"] = nrm / np.linalg.norm(nrm)
    return g


def _shape_id(shape):
    return int(np.asarray(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape)))[0])


def _skip_table(scene, skip_shapes):
    """Bool per shape registry id: True for the shapes rays pass through
    (one entry past the largest id, False, for every other id)."""
    ids = [_shape_id(s) for s in scene.shapes()]
    table = np.zeros(max(ids) + 2, dtype=bool)
    for s in skip_shapes:
        table[_shape_id(s)] = True
    return mi.Bool(table)


def _skipped(table, si_shape, active):
    # A shape outside scene.shapes() (one inside an instance) has an id past
    # the table: it reads the table's last entry, which is always False.
    sid = dr.minimum(dr.reinterpret_array(mi.UInt32, si_shape), dr.width(table) - 1)
    return dr.gather(mi.Bool, table, sid, active) & active


def intersect_skipping(scene, ray, table, active):
    """scene.ray_intersect that passes through the shapes ``table`` marks
    (at most SKIP_MAX times)."""
    si = scene.ray_intersect(ray, active=active)
    if table is None:
        return si
    # inside a symbolic region (deferred's per-pixel conditional) no lane
    # can be read: every pass runs, masked
    symbolic = dr.flag(dr.JitFlag.SymbolicScope)
    for _ in range(SKIP_MAX):
        skip = _skipped(table, si.shape, active & si.is_valid())
        if not symbolic and not dr.any(skip):
            break
        nxt = scene.ray_intersect(si.spawn_ray(ray.d), active=skip)
        si[skip] = nxt
    return si


def _to_light(geom, p):
    """(unit direction toward the light, distance) from points p."""
    if geom["kind"] == "directional":
        d = geom["direction"]
        return _v3(mi.Vector3f, -d), mi.Float(dr.inf)
    v = _v3(mi.Point3f, geom["position"]) - p
    dist = dr.norm(v)
    return v / dr.maximum(dist, 1e-30), dist


def _camera_normal(si):
    """Geometric normal turned toward the camera (si.wi's side)."""
    n = mi.Vector3f(si.n)
    wi = si.to_world(si.wi)
    return dr.select(dr.dot(n, wi) < 0, -n, n)


def occluded_toward(scene, si, p, active):
    """The ray-traced test of one light sample: whether a surface blocks
    the segment from ``si`` to the point ``p`` (a punctual light's position,
    a point an area light sampled).  The ``raytraced`` technique of every
    deferred light loop."""
    return scene.ray_test(si.spawn_ray_to(p), active)


def occluded_raytraced(scene, geom, si, active, table=None):
    """Shadow rays toward the light (an area light: its centre), passing
    through the shapes ``table`` marks."""
    if geom["kind"] == "directional":
        ray = si.spawn_ray(_v3(mi.Vector3f, -geom["direction"]))
        if table is None:
            return scene.ray_test(ray, active)
        hit = intersect_skipping(scene, ray, table, active)
        return active & hit.is_valid()
    target = _v3(mi.Point3f, geom["position"])
    ray = si.spawn_ray_to(target)
    if table is None:
        return scene.ray_test(ray, active)
    # the ray stops 1 - eps short of the target; a skipped shape restarts it
    hit = intersect_skipping(scene, mi.Ray3f(ray.o, dr.normalize(ray.d)), table, active)
    return active & hit.is_valid() & \
        (dr.norm(hit.p - ray.o) < dr.norm(ray.d) * ray.maxt)


# --------------------------------------------------------------------------
#  Techniques
# --------------------------------------------------------------------------

class _Technique:
    """A shadow technique for one light: ``visibility(si, active)`` in [0, 1].
    Techniques that build something (a map, a volume) set ``cached``: their
    objects are kept (build_shadow) under the options ``build_options``
    names, the ones the build depends on."""
    precompute_s = 0.0
    build_s = 0.0
    cached = False

    def __init__(self, scene, geom, options, kind=None):
        self.scene, self.geom, self.o, self.kind = scene, geom, options, kind

    @staticmethod
    def build_options(o, kind) -> tuple:
        return ()

    def _frame(self, si, active):
        """(valid lanes, unit direction to the light, facing cosine) per lane."""
        act = mi.Bool(active) & si.is_valid()
        l, _ = _to_light(self.geom, si.p)
        n = _camera_normal(si)
        cos = dr.dot(n, l)
        return act, l, n, cos

    def visibility(self, si, active=True):
        raise NotImplementedError


class NoShadow(_Technique):
    """``none``: every lane sees the light."""

    def visibility(self, si, active=True):
        return dr.full(mi.Float, 1.0, dr.width(si.p))


class RayTracedShadow(_Technique):
    """``raytraced``: one shadow ray per lane (Mitsuba's ray_test), the
    reference every other kind is measured against."""

    def __init__(self, scene, geom, options, kind=None):
        super().__init__(scene, geom, options, kind)
        own = geom.get("shape_object")
        self.table = _skip_table(scene, [own]) if own is not None else None

    def visibility(self, si, active=True):
        with dr.suspend_grad():
            act, l, n, cos = self._frame(si, active)
            front = act & (cos > 0)
            occ = occluded_raytraced(self.scene, self.geom, si, front, self.table)
            return dr.select(act, dr.select(front & ~occ, 1.0, 0.0), 1.0)


class ShadowMap(_Technique):
    """``shadow_map`` | ``pcf`` | ``pcss``: a depth map from the light."""
    cached = True

    @staticmethod
    def build_options(o, kind) -> tuple:
        return (o["shadow_map_res"], o["spot_cube_angle"],
                o["pcss_light_size"] if kind == "pcss" else None, None)

    def __init__(self, scene, geom, options, method):
        super().__init__(scene, geom, options, method)
        self.method = method
        res = options["shadow_map_res"]
        kind = geom["kind"]
        if kind == "directional":
            d = geom["direction"]
            t1, t2 = sm.orthonormal_basis(d)
            bb = scene.bbox()
            lo, hi = _vec(bb.min), _vec(bb.max)
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])])
            centre = 0.5 * (lo + hi)
            diag = float(np.linalg.norm(hi - lo))
            margin = ORTHO_MARGIN * diag
            rel = corners - centre
            extent = 2.0 * max(np.max(np.abs(rel @ np.asarray(t1))),
                               np.max(np.abs(rel @ np.asarray(t2)))) + 2 * margin
            z_near = float(np.min(corners @ d)) - margin
            self.proj = sm.OrthoProjection(d, t1, t2, centre, max(extent, 1e-6), z_near, res)
        elif kind == "spot" and math.degrees(geom["outer"]) <= options["spot_cube_angle"]:
            axis = geom["axis"]
            right, up = sm.orthonormal_basis(axis)
            tan_half = math.tan(min(geom["outer"], math.radians(89.0))) * SPOT_FOV_MARGIN
            self.proj = sm.PerspectiveProjection(geom["position"], axis, right, up, tan_half, res)
        else:
            self.proj = sm.CubeProjection(geom["position"], res)
        own = geom.get("shape_object")
        self.table = _skip_table(scene, [own]) if own is not None else None
        self.light_size = options["pcss_light_size"] or geom.get("size", 0.0)
        self._render()

    def _render(self):
        with dr.suspend_grad():
            o, d, offset = self.proj.rays(mi)
            ray = mi.Ray3f(mi.Point3f(o), mi.Vector3f(d))
            si = intersect_skipping(self.scene, ray, self.table, mi.Bool(True))
            if self.table is not None:
                # distance from the light's position, not from a skipped hit
                t = dr.norm(si.p - mi.Point3f(o))
            else:
                t = si.t
            depth = dr.select(si.is_valid(), t + offset, sm.MISS_DEPTH)
            if "front" in self.geom:
                # a one-sided planar light sends nothing behind its plane:
                # what lies there blocks nothing (else PCSS's blocker
                # search finds a ceiling the light hangs under)
                behind = dr.dot(mi.Vector3f(d), _v3(mi.Vector3f, self.geom["front"])) <= 0
                depth = dr.select(behind, sm.MISS_DEPTH, depth)
            self.depth = mi.Float(depth)
            dr.eval(self.depth)
            dep = np.asarray(self.depth)
            finite = dep[dep < sm.MISS_DEPTH]
            self.d_near = float(finite.min()) if finite.size else 1.0

    def visibility(self, si, active=True):
        o = self.o
        with dr.suspend_grad():
            act, l, n, cos = self._frame(si, active)
            front = act & (cos > 0)
            p = mi.Point3f(si.p)
            face, x, y, depth, w, inside = self.proj.locate(p)
            if o["normal_offset"] > 0:
                p = p + n * sm.normal_offset_distance(w, o["normal_offset"])
                face, x, y, depth, w, inside = self.proj.locate(p)
            bias = o["shadow_bias"] + DEPTH_EPS_REL * dr.abs(depth)
            ax, ay = self.proj.axes(face)
            l1 = sm.depth_slope_l1(n, l, ax, ay)
            res = self.proj.res
            if self.method == "shadow_map":
                bias += sm.bias_slope_scaled(l1, w, o["slope_bias"], 0.5)
                v = sm.lookup_nearest(self.depth, res, face, x, y, depth, bias, front)
            elif self.method == "pcf" or self.light_size <= 0 \
                    or isinstance(self.proj, sm.OrthoProjection):
                k = o["pcf_kernel"] if self.method == "pcf" else 1
                bias += sm.bias_slope_scaled(l1, w, o["slope_bias"], sm.reach_pcf(k))
                v = sm.lookup_pcf(self.depth, res, face, x, y, depth, bias, k, front)
            else:
                slope = sm.bias_slope_scaled(l1, w, o["slope_bias"], 1.0)
                v, _, _ = sm.lookup_pcss(self.depth, res, face, x, y, depth, bias, slope,
                                         self.light_size, self.d_near, self.proj.texel_angle,
                                         o["pcss_search"], o["pcss_samples"], front)
            v = dr.select(inside, v, 1.0)
            return dr.select(act, dr.select(front, v, 0.0), 1.0)


def _mesh_arrays(shape):
    """World-space vertex positions and faces of a mesh (its buffers: a
    rectangle, a mesh in 3.9.1, exposes no vertex_positions parameter)."""
    v = np.asarray(shape.vertex_positions_buffer(), dtype=np.float64).reshape(-1, 3)
    f = np.asarray(shape.faces_buffer(), dtype=np.int64).reshape(-1, 3)
    return v, f


def _shape_name(shape):
    return shape.id() or str(shape).split("[")[0]


class VolumeShadow(_Technique):
    """``volume``: exact hard shadows of closed meshes by depth-fail counting
    of the camera ray's crossings of their shadow volumes (Everitt &
    Kilgard 2002); other shapes by shadow rays (``volume_open``)."""
    cached = True

    @staticmethod
    def build_options(o, kind) -> tuple:
        return (None, o["spot_cube_angle"], None, o["volume_open"])

    def __init__(self, scene, geom, options, kind="volume"):
        super().__init__(scene, geom, options, kind)
        own = geom.get("shape_object")
        own_id = _shape_id(own) if own is not None else None
        directional = geom["kind"] == "directional"
        light = geom["direction"] if directional else geom["position"]
        bb = scene.bbox()
        lo, hi = _vec(bb.min), _vec(bb.max)
        diag = float(np.linalg.norm(hi - lo))
        if directional:
            distance = 2.0 * diag + 1.0
        else:
            distance = 2.0 * (float(np.linalg.norm(0.5 * (lo + hi) - light)) + diag) + 1.0
        casters, rest = [], []
        vol_v, vol_f, nv = [], [], 0
        for shape in scene.shapes():
            if own_id is not None and _shape_id(shape) == own_id:
                continue
            if shape.is_mesh():
                v, f = sv.weld(*_mesh_arrays(shape))
                if sv.is_closed(f):
                    vv, ff = sv.shadow_volume(v, f, light, directional, distance)
                    vol_v.append(vv)
                    vol_f.append(ff + nv)
                    nv += len(vv)
                    casters.append(shape)
                    continue
            rest.append(shape)
        self.casters, self.rest = casters, rest
        if rest:
            names = ", ".join(repr(_shape_name(s)) for s in rest)
            if options["volume_open"] == "error":
                raise ParameterError("%s: shadows = 'volume' needs closed meshes; %s %s not "
                                     "(open mesh or not a mesh); allowed: closed triangle "
                                     "meshes, or volume_open = 'raytrace'"
                                     % (PLUGIN, names, "is" if len(rest) == 1 else "are"))
            warnings.warn("%s: shadows = 'volume': %s cannot bound a shadow volume (open mesh "
                          "or not a mesh); %s ray-traced shadows instead"
                          % (PLUGIN, names, "it casts" if len(rest) == 1 else "they cast"),
                          OpenMeshWarning, stacklevel=3)
        self.volume_scene = None
        self.volume_faces = 0
        if vol_f:
            V = np.concatenate(vol_v).astype(np.float32)
            F = np.concatenate(vol_f).astype(np.uint32)
            mesh = mi.Mesh("shadow_volume", len(V), len(F), has_vertex_normals=False)
            params = mi.traverse(mesh)
            params["vertex_positions"] = mi.Float(V.ravel())
            params["faces"] = mi.UInt32(F.ravel())
            params.update()
            self.volume_scene = mi.load_dict({"type": "scene", "volume": mesh})
            self.volume_faces = len(F)
        skip = list(casters) + ([own] if own is not None else [])
        self.table = _skip_table(scene, skip) if (rest and skip) else None

    def count(self, si, active=True):
        """Depth-fail count per lane: crossings of the volume along the
        camera ray past si.p, +1 where the ray leaves it (the face's normal
        along the ray), -1 where it enters."""
        total = dr.zeros(mi.Int32, dr.width(si.p))
        if self.volume_scene is None:
            return total
        d = mi.Vector3f(-si.to_world(si.wi))
        scene = self.volume_scene

        # one symbolic loop (a single kernel): follow the ray through
        # every crossing, at most VOLUME_CROSSINGS_MAX
        def cond(o, total, act, i):
            return act

        def body(o, total, act, i):
            hit = scene.ray_intersect(mi.Ray3f(o, d), act)
            act &= hit.is_valid()
            step = dr.select(dr.dot(hit.n, d) > 0, 1, -1)
            total = dr.select(act, total + step, total)
            o = dr.select(act, hit.spawn_ray(d).o, o)
            i += 1
            act &= i < VOLUME_CROSSINGS_MAX
            return o, total, act, i

        _, total, _, _ = dr.while_loop(
            state=(mi.Point3f(si.p), total, mi.Bool(active), dr.zeros(mi.UInt32, dr.width(total))),
            cond=cond, body=body, labels=("o", "total", "act", "i"))
        return total

    def visibility(self, si, active=True):
        with dr.suspend_grad():
            act, l, n, cos = self._frame(si, active)
            front = act & (cos > 0)
            shadowed = self.count(si, front) != 0
            if self.rest:
                shadowed |= occluded_raytraced(self.scene, self.geom, si, front & ~shadowed,
                                               self.table)
            return dr.select(act, dr.select(front & ~shadowed, 1.0, 0.0), 1.0)


# --------------------------------------------------------------------------
#  Constructor and cache
# --------------------------------------------------------------------------

_CACHE = {}
#: Objects kept per cache (a bench sweeps resolutions: the oldest go).
CACHE_MAX = 16


#: The shadow techniques: adding one is a _Technique subclass and a line here
#: (deferred's ``shadows`` choices come from this table, in this order).
TECHNIQUES = {"raytraced": RayTracedShadow, "none": NoShadow, "shadow_map": ShadowMap,
              "pcf": ShadowMap, "pcss": ShadowMap, "volume": VolumeShadow}
KINDS = tuple(TECHNIQUES)


def _geometry_digest(scene) -> str:
    """Hash of every shape's vertex positions (meshes) or parameters."""
    h = hashlib.sha1()
    for shape in scene.shapes():
        h.update(str(_shape_id(shape)).encode())
        if shape.is_mesh():
            h.update(np.ascontiguousarray(np.asarray(shape.vertex_positions_buffer(),
                                                     dtype=np.float32)).tobytes())
        params = mi.traverse(shape)
        for key in sorted(params.keys()):
            if key.endswith("to_world") or key in ("center", "radius"):
                v = params[key]
                a = np.asarray(v.matrix if hasattr(v, "matrix") else v, dtype=np.float64)
                h.update(key.encode())
                h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _light_key(geom):
    """Hashable key of a light's geometry (values rounded to 1e-9)."""
    out = []
    for k, v in sorted(geom.items()):
        if k == "shape_object":
            out.append((k, id(v)))
        elif isinstance(v, str):
            out.append((k, v))
        else:
            out.append((k, tuple(np.round(np.atleast_1d(np.asarray(v, dtype=np.float64)),
                                          9).tolist())))
    return tuple(out)


def build_shadow(kind, scene, description, cache=None, **options):
    """The shadow technique ``kind`` (KINDS) for the light ``description``
    (plugins.emitters.describe) in ``scene``, built or taken from the cache.
    Returns an object with ``visibility(si, active=True) -> mi.Float``,
    ``precompute_s`` (0 on a cache hit) and ``build_s``.

    ``cache``: the dict to keep built maps and volumes in (default: this
    module's).  A long-lived caller passes its own, emptied when its scene
    changes: the cached objects hold their scene, and a module-wide cache
    kept every scene a process ever shadowed alive (after which Mitsuba's
    particle tracer on a new scene dispatched to an old scene's emitter)."""
    if cache is None:
        cache = _CACHE
    if kind not in TECHNIQUES:
        raise ParameterError("%s: parameter 'shadows' = %r is not allowed; choose one of: %s"
                             % (PLUGIN, kind, ", ".join(KINDS)))
    o = check_options(options)
    geom = light_geometry(description)
    cls = TECHNIQUES[kind]
    if not cls.cached:
        return cls(scene, geom, o, kind)
    # the build depends on the geometry, the light and the technique's build
    # options only; the lookup options are cheap and live on the object
    key = (kind, id(scene), _light_key(geom), _geometry_digest(scene)) \
        + cls.build_options(o, kind)
    cached = cache.get(key)
    if cached is not None:
        obj = cached
        obj.o = o
        obj.precompute_s = 0.0
        return obj
    t0 = time.perf_counter()
    obj = cls(scene, geom, o, kind)
    dr.sync_thread()
    obj.build_s = obj.precompute_s = time.perf_counter() - t0
    if len(cache) >= CACHE_MAX:
        cache.pop(next(iter(cache)))
    cache[key] = obj
    return obj


def clear_cache():
    """Forget every cached map and volume."""
    _CACHE.clear()


# --------------------------------------------------------------------------
#  Contact shadows
# --------------------------------------------------------------------------

class ContactShadows:
    """Screen-space contact shadows over the camera's depth buffer
    (shading.realtime.shadows.contact_shadow.contact_shadow): build once per frame (one ray
    per pixel centre), then ``visibility(si, description, active)``."""

    def __init__(self, scene, sensor=0, contact_length=0.1, contact_steps=16, thickness=0.05):
        from plugins.integrators import screen_space as ss
        from shading.realtime.screen_space.ao import gbuffer_to_view
        check_range(PLUGIN, "contact_length", contact_length, 1e-12, None)
        check_range(PLUGIN, "thickness", thickness, 1e-12, None)
        self.steps = check_int(PLUGIN, "contact_steps", contact_steps, 1)
        self.length, self.thickness = float(contact_length), float(thickness)
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        t0 = time.perf_counter()
        self.camera = ss.camera_from_sensor(sensor, PLUGIN)
        gb = ss.gbuffer(scene, sensor)
        with dr.suspend_grad():
            self.depth, self.normal = gbuffer_to_view(self.camera, gb.position, gb.normal,
                                                      gb.valid)
            self.valid = gb.valid
            dr.eval(self.depth, self.normal, self.valid)
        dr.sync_thread()
        self.precompute_s = time.perf_counter() - t0

    def visibility(self, si, description, active=True):
        from shading.realtime.shadows.contact_shadow import contact_shadow
        geom = light_geometry(description)
        with dr.suspend_grad():
            act = mi.Bool(active) & si.is_valid()
            l, dist = _to_light(geom, si.p)
            n = _camera_normal(si)
            length = dr.minimum(mi.Float(self.length), dist)
            v = contact_shadow(self.camera, self.depth, self.normal, self.valid,
                               mi.Point3f(si.p), l, length, self.steps, self.thickness)
            front = act & (dr.dot(n, l) > 0)
            return dr.select(act, dr.select(front, mi.Float(v), 0.0), 1.0)
