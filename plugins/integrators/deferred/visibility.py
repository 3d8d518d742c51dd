"""The visibility of lights in ``deferred``: the ``shadows`` technique of
each light (plugins.integrators.shadows: a shadow ray per sample for
``raytraced``, maps and volumes built once per render for the others) and
contact shadows, for one render.
"""
from __future__ import annotations

from plugins.emitters import describe as describe_emitter
from plugins.integrators import shadows as _shadows


class LightVisibility:
    """The shadow techniques of one render (maps and volumes kept for it
    only: held across renders they would hold the scene, see
    DeferredIntegrator._release) and its contact shadows (None without
    ``contact_shadows``, or without a sensor)."""

    def __init__(self, settings, scene, sensor=None):
        self.s = settings
        #: A shadow ray per light sample (the light loops test it themselves).
        self.raytraced = settings.shadows == "raytraced"
        self._objects = settings.shadows not in ("raytraced", "none")
        self._cache = {}
        self._of = {}           # id(emitter) -> its technique, this render's
        self.contact = None
        if settings.contact_shadows and sensor is not None:
            self.contact = _shadows.ContactShadows(scene, sensor, settings.contact_length,
                                                   settings.contact_steps,
                                                   settings.contact_thickness)

    def has_object(self, e) -> bool:
        """Whether light ``e`` gets a map or volume."""
        return self._objects and not e.is_environment()

    def shadow(self, scene, e):
        """The shadow technique of emitter ``e``, built once per render
        (and found again without reading the scene: the shading may run
        in a symbolic conditional, where no host read is allowed)."""
        if id(e) not in self._of:
            self._of[id(e)] = _shadows.build_shadow(self.s.shadows, scene, describe_emitter(e),
                                                    cache=self._cache, **self.s.shadow_options)
        return self._of[id(e)]

    def precompute(self, scene) -> float:
        """Build every light's map or volume (and the contact shadows'
        G-buffer); the seconds spent."""
        t = sum(self.shadow(scene, e).precompute_s for e in scene.emitters()
                if self.has_object(e))
        if self.contact is not None:
            t += self.contact.precompute_s
            self.contact.precompute_s = 0.0
        return t

    def occluded(self, scene, si, p, active):
        """The shadow ray of one sample toward the point ``p``."""
        return _shadows.occluded_toward(scene, si, p, active)

    def technique(self, scene, si, e, active, desc=None):
        """The product of light ``e``'s map or volume and contact shadows at
        ``si``, or None when neither applies (ray-traced shadows are cast
        where the light is sampled)."""
        vis = None
        if self._objects:
            vis = self.shadow(scene, e).visibility(si, active)
        if self.contact is not None:
            c = self.contact.visibility(si, desc or describe_emitter(e), active)
            vis = c if vis is None else vis * c
        return vis
