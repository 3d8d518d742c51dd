"""The light table: the seed's ``point_light`` and ``spot_light`` of
constant intensity as rows of Dr.Jit arrays (position, RGB intensity,
windowed radius, epsilon, spot axis and cone), read per lane by row index
instead of calling each light through Mitsuba's emitter pointer: a virtual
call over a thousand Python emitters traces each of them every frame.
Shared by ``deferred``'s clustered culling (plugins.integrators.deferred.
clustered) and ``path_ref``'s own light choice (plugins.integrators.
light_sampler); both evaluate a row with the lights' own formula
(plugins.emitters._common.punctual_value)."""
from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.integrators._common import first_float


def vec3(v):
    return [first_float(v[i]) for i in range(3)]


def table_entry(e):
    """The light table's row of emitter ``e`` (a ``point_light`` or
    ``spot_light`` of constant intensity: position, RGB intensity, radius,
    epsilon, and the spot's unit axis and cone cosines), or None for any
    other light (it is shaded through its own ``sample_direction``)."""
    if mi.is_spectral or not all(hasattr(e, a) for a in ("position", "radius", "epsilon",
                                                          "intensity", "profile")):
        return None
    tex = e.intensity
    if not isinstance(tex, mi.Texture) or tex.is_spatially_varying():
        return None
    rgb = np.array(tex.eval(dr.zeros(mi.SurfaceInteraction3f, 1)), dtype=np.float64).ravel()
    row = {"position": vec3(e.position), "rgb": [float(x) for x in rgb[:3]],
           "radius": float(e.radius), "epsilon": float(e.epsilon), "spot": False,
           "axis": [0.0, 0.0, 1.0], "cos_o": -1.0, "cos_i": -1.0}
    if hasattr(e, "cos_theta_o"):
        row.update(spot=True, axis=vec3(e.axis()), cos_o=first_float(e.cos_theta_o),
                   cos_i=first_float(e.cos_theta_i))
    elif type(e).profile is not _point_profile():
        return None                      # a punctual subclass with a profile of its own
    return row


def _point_profile():
    from plugins.emitters._common import PunctualLight
    return PunctualLight.profile


class LightTable:
    """Rows of :func:`table_entry` as Dr.Jit arrays, gathered per lane by
    row index (no call through the emitter)."""

    def __init__(self, rows):
        cols = {k: np.array([r[k] for r in rows], dtype=np.float64) for k in rows[0]}
        self.position = mi.Point3f(*cols["position"].T)
        self.rgb = mi.Color3f(*cols["rgb"].T)
        self.radius = mi.Float(cols["radius"])
        self.epsilon = mi.Float(cols["epsilon"])
        self.spot = mi.Bool(cols["spot"].astype(bool))
        self.axis = mi.Vector3f(*cols["axis"].T)
        self.cos_o, self.cos_i = mi.Float(cols["cos_o"]), mi.Float(cols["cos_i"])

    def sample(self, si, row, active):
        """(direction toward the light, its position, I * profile * falloff,
        distance) of table row ``row`` (UInt32 per lane) at ``si``: the
        light's own formula (plugins.emitters._common.punctual_value)."""
        from plugins.emitters._common import punctual_value, toward
        from shading.models import lights
        # in bounds: row < the table's length (callers hold table rows)
        g = lambda T, a: dr.gather(T, a, row, active)    # noqa: E731
        p = g(mi.Point3f, self.position)
        d, dist = toward(p, si.p)
        spot = g(mi.Bool, self.spot)
        profile = dr.select(spot, lights.spot_factor(g(mi.Float, self.cos_o),
                                                     g(mi.Float, self.cos_i),
                                                     dr.dot(-d, g(mi.Vector3f, self.axis))),
                            1.0)
        value = punctual_value(mi.Spectrum(g(mi.Color3f, self.rgb)), profile, dist,
                               g(mi.Float, self.radius), g(mi.Float, self.epsilon))
        return d, p, dr.select(active, value, 0.0), dist
