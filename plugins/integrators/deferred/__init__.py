"""``deferred``: shades the first visible surface from a G-buffer, the way
a real-time renderer does; see :mod:`plugins.integrators.deferred.integrator`
for what it computes, the parameter table and where each part lives.
"""
from plugins.integrators.deferred.area import AreaFallbackWarning  # noqa: F401 (documented)
from plugins.integrators.deferred.environment import environment_radiance  # noqa: F401
from plugins.integrators.deferred.frequency import ShadingFrequencyWarning  # noqa: F401
from plugins.integrators.deferred.integrator import DeferredIntegrator
from plugins.integrators.deferred.materials import MODEL_SUBSURFACE, material_model  # noqa: F401
from plugins.integrators.deferred.settings import DeferredSettings  # noqa: F401
from plugins.integrators.deferred.subsurface import curvature_gbuffer  # noqa: F401

PLUGINS = {"deferred": DeferredIntegrator}
