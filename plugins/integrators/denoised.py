"""``denoised``: another integrator's render, then a learned denoiser
(shading.tools.denoise: Intel Open Image Denoise through the optional
package pyoidn; Mitsuba's OptiX denoiser on CUDA variants, untested).

The competitor a user would pick for a fast frame: a few path-traced
samples and a denoiser, timed whole, as a bench method and a ``recommend``
candidate.  Parameters:

- ``integrator`` (nested): what renders the noisy frame (default
  ``path_ref`` with max_depth 8);
- ``aux``: ``albedo_normal`` (default: the first non-delta hit's albedo
  and shading normal, shading.tools.denoise.features, at the render's spp)
  or ``none`` (the colour alone);
- ``quality``: OIDN's ``high`` (default), ``balanced`` or ``fast``.

The film must reconstruct with a box filter: a splatting filter (Mitsuba's
default Gaussian) correlates the noise of neighbouring pixels and the
denoiser leaves it (a ``DenoiseWarning`` says so once).  ``timings()``
gives the last frame's seconds: render, features, denoise.  Not
differentiable (the denoiser is a trained network outside Dr.Jit).
"""
from __future__ import annotations

import time
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np

from plugins.common import ParameterError, check_keys, get_choice

PLUGIN = "denoised"

AUX = ("albedo_normal", "none")


class DenoiseWarning(UserWarning):
    """The frame cannot be denoised well as set up (a splatting filter)."""


class DenoisedIntegrator(mi.SamplingIntegrator):
    __doc__ = __doc__

    ALLOWED = ("integrator", "aux", "quality")

    def __init__(self, props):
        from shading.tools import denoise as D
        super().__init__(mi.Properties())
        check_keys(PLUGIN, props, self.ALLOWED)
        if not D.available():
            raise ParameterError("%s: needs the optional package pyoidn (Intel Open Image "
                                 "Denoise): %s" % (PLUGIN, D.EXTRA))
        self.aux = get_choice(PLUGIN, props, "aux", "albedo_normal", AUX)
        self.quality = get_choice(PLUGIN, props, "quality", "high", D.QUALITIES)
        if "integrator" in props:
            inner = props["integrator"]
            if not isinstance(inner, mi.Integrator):
                raise ParameterError("%s: parameter 'integrator' must be a nested integrator, "
                                     "got %r" % (PLUGIN, inner))
        else:
            inner = mi.load_dict({"type": "path_ref", "max_depth": 8})
        self.inner = inner
        self._times = {"render": 0.0, "features": 0.0, "denoise": 0.0}
        self._warned = False

    def to_string(self):
        return "DenoisedIntegrator[aux=%s, quality=%s, integrator=%s]" % (
            self.aux, self.quality, self.inner)

    def aov_names(self):
        return []

    def timings(self) -> dict:
        """The last frame's seconds: render (the nested integrator, its
        precompute included), features (the auxiliary images), denoise;
        precompute (the nested integrator's, once per scene, as deferred
        reports it; 0 for a path tracer)."""
        inner = getattr(self.inner, "timings", None)
        pre = float(inner().get("precompute", 0.0)) if callable(inner) else 0.0
        return dict(self._times, precompute=pre)

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        from shading.tools import denoise as D
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        splats = D.splatting_filter(sensor.film())
        if splats and not self._warned:
            self._warned = True
            warnings.warn("%s: the film's pixel filter (%s) splats samples into neighbouring "
                          "pixels, which correlates their noise: the denoiser will leave most "
                          "of it; use a box filter (<rfilter type=\"box\"/>)"
                          % (PLUGIN, splats), DenoiseWarning,
                          stacklevel=2)
        spp = int(spp) or int(sensor.sampler().sample_count())
        t0 = time.perf_counter()
        with dr.suspend_grad():
            img = self.inner.render(scene, sensor, seed, spp, True, True)
            noisy = np.array(img, dtype=np.float32)
            t1 = time.perf_counter()
            albedo = normal = None
            if self.aux == "albedo_normal":
                albedo, normal = D.features(scene, spp=spp, seed=int(seed) + 0x9E37,
                                            sensor=sensor)
            t2 = time.perf_counter()
            out = D.denoise(noisy, albedo, normal, quality=self.quality)
            t3 = time.perf_counter()
        self._times = {"render": t1 - t0, "features": t2 - t1, "denoise": t3 - t2}
        return mi.TensorXf(out)

    def render_forward(self, scene, params, sensor=0, seed=0, spp=0):
        raise RuntimeError("%s: not differentiable (the denoiser is a trained network outside "
                           "Dr.Jit); fit with its nested integrator" % PLUGIN)

    def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
        self.render_forward(scene, params, sensor, seed, spp)


PLUGINS = {PLUGIN: DenoisedIntegrator}
