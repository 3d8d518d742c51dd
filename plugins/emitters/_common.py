"""Helpers shared by the emitter plugins: property reading (transforms,
vectors, positions, falloff), wavelength sampling, and ``PunctualLight``,
the body shared by ``point_light`` and ``spot_light``.

Not a plugin module (plugins.MODULES lists those); it
is re-imported with the plugin modules after a variant switch.
"""
from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.common import ParameterError, check_keys, check_range, get_float, get_texture
from shading.models import lights

#: Smallest radius of influence accepted: below it (the distance D2_MIN
#: guards) a light would light nothing at float32 resolution.
RADIUS_MIN = 1e-6

#: Declared ranges of the properties every punctual light (PunctualLight)
#: range-checks (None: unbounded); each light module's RANGES includes them.
PUNCTUAL_RANGES = {"intensity": (0.0, None), "radius": (RADIUS_MIN, None),
                   "epsilon": (0.0, None)}

#: Squared length under which a direction vector counts as zero.
DIRECTION_NORM2_MIN = 1e-20


def read_transform(plugin, props, name="to_world"):
    """``props[name]`` as a ScalarTransform4f (identity when absent)."""
    if name not in props:
        return mi.ScalarTransform4f()
    value = props.get(name)
    try:
        return mi.ScalarTransform4f(np.asarray(value.matrix, dtype=np.float64))
    except Exception:
        raise ParameterError("%s: parameter '%s' must be a transform, got %r"
                             % (plugin, name, value)) from None


def read_vector(plugin, props, name, default=None):
    """A 3-vector property (point or vector) as a numpy float64 array."""
    if name not in props:
        return None if default is None else np.asarray(default, dtype=np.float64)
    value = props.get(name)
    try:
        arr = np.asarray([float(value[i]) for i in range(3)], dtype=np.float64)
    except Exception:
        raise ParameterError("%s: parameter '%s' must be a 3-vector, got %r"
                             % (plugin, name, value)) from None
    check_range(plugin, name, arr)
    return arr


def check_direction(plugin, name, vec) -> np.ndarray:
    """Raise unless ``vec`` is a finite non-zero 3-vector; return it normalised."""
    vec = np.asarray(vec, dtype=np.float64)
    n2 = float(np.dot(vec, vec)) if np.all(np.isfinite(vec)) else float("nan")
    if not (n2 > DIRECTION_NORM2_MIN):
        raise ParameterError("%s: parameter '%s' = %s must be a finite non-zero vector"
                             % (plugin, name, np.array2string(vec, precision=4)))
    return vec / math.sqrt(n2)


def read_position(plugin, props) -> np.ndarray:
    """``position`` or the origin of ``to_world`` (not both)."""
    if "position" in props and "to_world" in props:
        raise ParameterError("%s: give either 'position' or 'to_world', not both" % plugin)
    if "position" in props:
        return read_vector(plugin, props, "position")
    tw = read_transform(plugin, props)
    return np.asarray(tw @ mi.ScalarPoint3f(0, 0, 0), dtype=np.float64)


def read_falloff(plugin, props):
    """(radius, epsilon) of a windowed falloff; radius inf when absent (or
    given as inf)."""
    radius = math.inf
    if "radius" in props:
        given = props.get("radius")
        if not (isinstance(given, (int, float)) and math.isinf(given) and given > 0):
            radius = get_float(plugin, props, "radius", 1.0, *PUNCTUAL_RANGES["radius"])
    epsilon = get_float(plugin, props, "epsilon", 0.0, *PUNCTUAL_RANGES["epsilon"])
    return radius, epsilon


def toward(p_light, p):
    """(unit direction from ``p`` toward the light at ``p_light``, distance),
    the squared distance guarded below at lights.D2_MIN."""
    v = p_light - p
    dist = dr.sqrt(dr.maximum(dr.squared_norm(v), lights.D2_MIN))
    return v / dist, dist


def punctual_value(intensity, profile, dist, radius, epsilon):
    """A punctual light's value at distance ``dist``: I * profile * the
    windowed falloff (shading.models.lights.falloff_windowed); the one
    formula of point_light, spot_light and deferred's light table
    (plugins.integrators.deferred.clustered)."""
    return intensity * (profile * lights.falloff_windowed(dist, radius, epsilon))


def dummy_si(it):
    """A surface interaction carrying only ``it``'s time and wavelengths, to
    evaluate a constant texture (intensity, irradiance)."""
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.time = it.time
    si.wavelengths = it.wavelengths
    return si


def sample_wavelengths_of(tex, si, sample, active):
    """Wavelengths and weight for a texture-valued emission (RGB: none, and
    the texture value as weight)."""
    if mi.is_spectral:
        return tex.sample_spectrum(si, mi.sample_shifted(sample), active)
    return tex.sample_spectrum(si, dr.zeros(type(si.wavelengths)), active)


def zero_wavelengths():
    """Zero wavelengths of the variant's type (RGB variants carry none)."""
    return dr.zeros(type(dr.zeros(mi.SurfaceInteraction3f).wavelengths))


def scalar_point(p) -> mi.ScalarPoint3f:
    """First lane of a JIT point, as a scalar point (for bbox())."""
    return mi.ScalarPoint3f(float(p.x[0]), float(p.y[0]), float(p.z[0]))


# ---------------------------------------------------------------------------
#  Punctual lights (point and spot)
# ---------------------------------------------------------------------------

class PunctualLight(mi.Emitter):
    """Shared body of ``point_light`` and ``spot_light``: a delta position
    with intensity I, a windowed falloff and an angular profile
    :meth:`profile` (1 for the point light)."""

    plugin = "point_light"
    allowed = ("position", "to_world", "intensity", "radius", "epsilon",
               "sampling_weight")

    def __init__(self, props):
        super().__init__(props)
        check_keys(self.plugin, props, self.allowed)
        self.intensity = get_texture(self.plugin, props, "intensity", 1.0,
                                     *PUNCTUAL_RANGES["intensity"],
                                     unbounded=True)
        self.radius, self.epsilon = read_falloff(self.plugin, props)
        self.m_flags = mi.EmitterFlags.DeltaPosition
        #: bumped by every parameter change (deferred's light table keeps
        #: copies of the values: plugins.integrators.deferred.clustered)
        self.version = 0

    # -- hooks --------------------------------------------------------------
    def profile(self, w_emit):
        """Angular factor for the unit direction ``w_emit`` from the light
        toward the lit point (world space)."""
        return mi.Float(1.0)

    # -- evaluation ---------------------------------------------------------
    def _direct(self, it, active):
        """(DirectionSample3f, I * profile * falloff) toward the light."""
        p = mi.Point3f(self.position)
        d, dist = toward(p, it.p)
        ds = mi.DirectionSample3f(
            p=p, n=mi.Normal3f(0.0), uv=mi.Point2f(0.0), time=it.time,
            pdf=mi.Float(1.0), delta=mi.Bool(True), d=d, dist=dist,
            emitter=mi.EmitterPtr(self))
        value = punctual_value(self.intensity.eval(dummy_si(it), active), self.profile(-d),
                               dist, self.radius, self.epsilon)
        return ds, dr.select(active, value, 0.0)

    def sample_direction(self, it, sample, active=True):
        return self._direct(it, active)

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)  # a delta light: no density in solid angle

    def eval_direction(self, it, ds, active=True):
        # Same value as the sample weight (pdf 1), so that an integrator that
        # re-evaluates a detached sample (prb-style) gets the right gradient.
        return self._direct(it, active)[1]

    def eval(self, si, active=True):
        return mi.Spectrum(0.0)  # cannot be hit by a ray

    def sample_position(self, time, sample, active=True):
        ps = dr.zeros(mi.PositionSample3f)
        ps.p = mi.Point3f(self.position)
        ps.time = time
        ps.pdf = mi.Float(1.0)
        ps.delta = mi.Bool(True)
        return ps, mi.Float(1.0)

    def pdf_position(self, ps, active=True):
        return mi.Float(0.0)

    def sample_wavelengths(self, si, sample, active=True):
        return sample_wavelengths_of(self.intensity, si, sample, active)

    def pdf_wavelengths(self, wavelengths, active=True):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wavelengths = wavelengths
        return self.intensity.pdf_spectrum(si, active)

    def _sample_emit_direction(self, sample):
        """(world direction, pdf) of an emitted ray; uniform sphere here."""
        return mi.warp.square_to_uniform_sphere(sample), mi.Float(dr.inv_four_pi)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        p = mi.Point3f(self.position)
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.time = time
        si.p = p
        wavelengths, wav_weight = self.sample_wavelengths(si, sample1, active)
        d, pdf = self._sample_emit_direction(sample3)
        weight = wav_weight * (self.profile(d) / pdf)
        return mi.Ray3f(p, d, time, wavelengths), dr.select(active, weight, 0.0)

    def bbox(self):
        p = scalar_point(self.position)
        return mi.ScalarBoundingBox3f(p, p)

    def describe(self):
        """This light for an integrator that shades without sampling: see
        ``plugins.emitters.describe``."""
        d = {"type": "point", "emitter": self, "position": mi.Point3f(self.position),
             "radius": self.radius, "epsilon": self.epsilon,
             "sampling_weight": float(self.sampling_weight())}
        d.update(emission_description("intensity", self.intensity))
        return d

    # -- parameters ---------------------------------------------------------
    def traverse(self, callback):
        # Mitsuba's Emitter.traverse exposes the C++ sampling_weight, which
        # the scene's emitter distribution is rebuilt from on update().
        mi.Emitter.traverse(self, callback)
        callback.put("intensity", self.intensity, mi.ParamFlags.Differentiable)
        callback.put("position", self.position, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=[]):
        # The C++ base applies an updated sampling_weight (the scene then
        # rebuilds its emitter distribution).
        mi.Emitter.parameters_changed(self, keys)
        self.version = getattr(self, "version", 0) + 1

    def to_string(self):
        return ("%s[position=%s, intensity=%s, radius=%g, epsilon=%g]"
                % (self.plugin, self.position, self.intensity, self.radius, self.epsilon))


# ---------------------------------------------------------------------------
#  Light descriptions (describe()): for integrators that shade without
#  sampling (a G-buffer renderer), in world space, read without plugin classes
# ---------------------------------------------------------------------------

def emission_description(name, tex):
    """``{name: Color3f or None, 'constant': bool, 'texture': tex}``: the
    texture's RGB value (attached: gradients reach the parameter) when it is
    not spatially varying, else None and the texture itself to evaluate."""
    constant = not tex.is_spatially_varying()
    value = None
    if constant:
        value = mi.Color3f(tex.eval(dr.zeros(mi.SurfaceInteraction3f)))
    return {name: value, "constant": constant, "texture": tex}


#: Relative tolerance of the shape-kind tests below (float32 positions).
SHAPE_TOL = 1e-3
#: Stratified samples of the shape's surface used to recognise it.
SHAPE_SAMPLES = 16


def _matrix(transform) -> np.ndarray:
    """A (JIT or scalar) 4x4 transform as a float64 numpy matrix."""
    return np.asarray(transform.matrix, dtype=np.float64).reshape(4, 4)


def shape_description(shape) -> dict:
    """What an area light's shape is, found from its geometry, not its class
    name: ``{'shape': 'rectangle' | 'disk' | 'sphere' | 'mesh' | 'other',
    'shape_object', 'area', 'to_world', ...}`` plus, in world space,
    rectangle: ``center``, ``axes`` (the two half-extent vectors, to_world
    * +x and +y), ``normal``; disk: the same and ``radius`` (|axes[0]|, a
    circle when both axes have equal length); sphere: ``center``,
    ``radius``.  Meshes and other shapes give ``bbox`` only.

    The test: surface points sampled on the shape, mapped back by the inverse
    of the shape's ``to_world`` (in mi.traverse for rectangle, disk, sphere
    and cylinder, never for a loaded mesh), lie on the unit sphere, in the
    unit disk, or in the unit square reaching past the disk, and the
    surface area matches that shape's area under to_world.  (In Mitsuba
    3.9.1 a rectangle is a two-triangle mesh, disk and sphere are not.)"""
    area = float(dr.sum(shape.surface_area())[0] if dr.width(shape.surface_area()) else 0.0)
    bbox = shape.bbox()
    out = {"shape": "mesh" if shape.is_mesh() else "other", "shape_object": shape,
           "area": area, "to_world": None, "bbox": bbox}
    params = mi.traverse(shape)
    if "to_world" not in params:
        return out
    m = _matrix(params["to_world"])
    n = SHAPE_SAMPLES
    g = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(g, g, indexing="ij")
    ps = shape.sample_position(0.0, mi.Point2f(mi.Float(u.ravel()), mi.Float(v.ravel())))
    p = np.stack([np.asarray(ps.p[i], dtype=np.float64) for i in range(3)], axis=1)
    local = (np.linalg.inv(m) @ np.c_[p, np.ones(len(p))].T).T[:, :3]
    center = m[:3, 3]
    ax, ay = m[:3, 0], m[:3, 1]
    r2 = np.sum(local[:, :2] ** 2, axis=1)
    planar = np.all(np.abs(local[:, 2]) < SHAPE_TOL)
    cross = float(np.linalg.norm(np.cross(ax, ay)))

    def close(a, b):
        return abs(a - b) <= SHAPE_TOL * max(abs(b), 1e-12)

    out["to_world"] = mi.ScalarTransform4f(m)
    normal = np.cross(ax, ay) / max(cross, 1e-30)
    if planar and np.all(r2 <= 1 + SHAPE_TOL) and not shape.is_mesh() \
            and close(area, np.pi * cross):
        out.update(shape="disk", center=center, axes=(ax, ay), normal=normal,
                   radius=float(np.linalg.norm(ax)))
    elif planar and np.all(np.abs(local[:, :2]) <= 1 + SHAPE_TOL) and np.any(r2 > 1) \
            and close(area, 4.0 * cross):
        out.update(shape="rectangle", center=center, axes=(ax, ay), normal=normal)
    elif np.all(np.abs(np.linalg.norm(local, axis=1) - 1) < SHAPE_TOL) \
            and close(area, 4 * np.pi * float(np.dot(ax, ax))):
        out.update(shape="sphere", center=center, radius=float(np.linalg.norm(ax)))
    return out
