"""The method registry: every method the bench measures, one entry each.

A *method* is a way to render a bench scene at a given *budget*: an
integrator (and, for material methods, a BSDF model for the scene's subject
material) plus the value of the method's knob (samples per pixel here; a
table or map resolution would be another knob).  Adding a method touches one
place: decorate its build function with :func:`method` (or, in another
module, its own :class:`Methods` table's ``method``, listed in
:mod:`.catalog`)::

    @method("path", family="path tracing", knob="spp",
            budgets=(1, 4, 16, 64, 256), quick_budgets=(1, 4, 16, 64))
    def _mitsuba_path(scene, d, budget):
        return with_integrator(d, {"type": "path", "max_depth": scene.max_depth}), budget

The build function gets the :class:`~shading.tools.bench.scenes.BenchScene`, a
fresh copy of its scene dict (at the bench resolution) and the budget, and
returns ``(scene_dict, spp)``.  ``requires`` names the plugins of this
project the method needs: a method whose plugins are not registered (not
written yet) is listed as missing, not run.

Material models (:data:`MATERIALS`) turn a scene's artist-level material
(``{"roughness": r, "base_color": c}``) into one BSDF dict per model, so
that single scattering, Kulla-Conty and the random walk see the same
material.  ``roughness`` maps to ``alpha = roughness**2`` (the usual
remapping, Burley 2012, "Physically-Based Shading at Disney", Sec. 5.4) for
the models that take alpha.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Tuple

#: Family names, as they appear in charts and in the report.
PATH_TRACING = "path tracing"
DIRECT = "direct lighting"
MULTISCATTER = "multiple scattering"
IBL = "image-based lighting"
AREA = "area lights"
SHADOWS = "shadows"
AO = "ambient occlusion"
FREQUENCY = "shading frequency"
SUBSURFACE = "subsurface"

#: Key of the subject BSDF in a scene dict: the material the multiple
#: scattering methods swap (see :mod:`shading.tools.bench.scenes`).
SUBJECT = "subject"


@dataclass(frozen=True)
class Method:
    """One registered method."""
    name: str
    family: str
    knob: str
    budgets: Tuple[int, ...]
    quick_budgets: Tuple[int, ...]
    build: Callable
    requires: Tuple[str, ...] = ()
    description: str = ""
    #: Material model (a :data:`MATERIALS` key) of a material method: only
    #: scenes with a subject material run it.
    material: Optional[str] = None
    #: Why the method cannot run on this machine (an optional package
    #: missing), or None: called when a run is planned.
    check: Optional[Callable[[], Optional[str]]] = None

    @property
    def needs_material(self) -> bool:
        return self.material is not None

    def budgets_for(self, mode: str) -> Tuple[int, ...]:
        """Budgets for run mode 'full', 'quick' or 'tiny'."""
        if mode == "full":
            return self.budgets
        if mode == "quick":
            return self.quick_budgets
        return self.quick_budgets[:2]


class Methods(dict):
    """A module's methods, name -> :class:`Method` in definition order;
    :meth:`method` is the decorator that adds one.  Each module that defines
    methods holds one table; :mod:`.catalog` lists the tables."""

    def method(self, name: str, family: str, knob: str, budgets, quick_budgets, requires=(),
               description: str = "", material: Optional[str] = None, check=None):
        """Decorator adding a build function to this table as a bench method."""
        def deco(fn):
            if name in self:
                raise ValueError("bench method %r registered twice" % name)
            self[name] = Method(name, family, knob, tuple(budgets), tuple(quick_budgets), fn,
                                tuple(requires), description or (fn.__doc__ or "").strip(),
                                material, check)
            return fn
        return deco


#: The methods of the families defined here (path tracing, direct lighting,
#: multiple scattering, the real-time parts); the whole-frame family's are
#: in :mod:`.whole_frame`, and :data:`.catalog.METHODS` has them all.
METHODS = Methods()
method = METHODS.method


# ------------------------------------------------------------ scene edits

def with_integrator(d: dict, integrator: dict) -> dict:
    """A copy of scene dict ``d`` with its integrator replaced."""
    d = dict(d)
    d["integrator"] = dict(integrator)
    return d


def with_subject(d: dict, bsdf: dict) -> dict:
    """A copy of scene dict ``d`` whose subject BSDF is ``bsdf``."""
    if SUBJECT not in d:
        raise KeyError("scene has no %r BSDF to replace" % SUBJECT)
    d = dict(d)
    bsdf = dict(bsdf)
    bsdf["id"] = SUBJECT
    d[SUBJECT] = bsdf
    return d


# ------------------------------------------------------------ material models

@dataclass(frozen=True)
class Material:
    """A BSDF model for a scene's subject material."""
    name: str
    build: Callable[[dict], dict]
    requires: Tuple[str, ...] = field(default_factory=tuple)


def _alpha(m: dict) -> float:
    return float(m["roughness"]) ** 2


_HAS_MS: Dict[str, bool] = {}


def _pbr_has_multiscatter() -> bool:
    """Whether the pbr plugin accepts the ``multiscatter`` flag (once per variant)."""
    import mitsuba as mi
    if mi.variant() not in _HAS_MS:
        try:
            mi.load_dict({"type": "pbr", "multiscatter": False})
            _HAS_MS[mi.variant()] = True
        except Exception:  # unknown parameter (or no pbr plugin at all)
            _HAS_MS[mi.variant()] = False
    return _HAS_MS[mi.variant()]


MATERIALS: Dict[str, Material] = {
    # Mitsuba's GGX conductor, single scattering, F = specular_reflectance
    # (material 'none'): an independent reference for our single scattering.
    "roughconductor": Material("roughconductor", lambda m: {
        "type": "roughconductor", "distribution": "ggx", "alpha": _alpha(m),
        "material": "none", "specular_reflectance": {"type": "rgb", "value": list(m["base_color"])}}),
    # multiscatter=false said explicitly once the plugin has the flag, so a
    # change of its default cannot turn single scattering into Kulla-Conty.
    "pbr_single": Material("pbr_single", lambda m: dict({
        "type": "pbr", "roughness": float(m["roughness"]), "metallic": 1.0,
        "base_color": {"type": "rgb", "value": list(m["base_color"])}},
        **({"multiscatter": False} if _pbr_has_multiscatter() else {})), ("pbr",)),
    "pbr_kulla_conty": Material("pbr_kulla_conty", lambda m: {
        "type": "pbr", "roughness": float(m["roughness"]), "metallic": 1.0,
        "base_color": {"type": "rgb", "value": list(m["base_color"])},
        "multiscatter": True}, ("pbr",)),
    # Kulla-Conty with the colour factor tabulated from the random walk
    # (pbr's multiscatter_fresnel, height-correlated geometry: the default).
    "pbr_kulla_conty_tabulated": Material("pbr_kulla_conty_tabulated", lambda m: {
        "type": "pbr", "roughness": float(m["roughness"]), "metallic": 1.0,
        "base_color": {"type": "rgb", "value": list(m["base_color"])},
        "multiscatter": True, "multiscatter_fresnel": "tabulated"}, ("pbr",)),
    "ggx_random_walk": Material("ggx_random_walk", lambda m: {
        "type": "ggx_random_walk", "roughness": float(m["roughness"]),
        "f0": {"type": "rgb", "value": list(m["base_color"])}}, ("ggx_random_walk",)),
}


def material_dict(name: str, material: dict) -> dict:
    return MATERIALS[name].build(material)


# ------------------------------------------------------------ the methods

SPP_FULL = (1, 4, 16, 64, 256)
SPP_QUICK = (1, 4, 16, 64)


@method("path_ref", PATH_TRACING, "spp", SPP_FULL, SPP_QUICK, requires=("path_ref",))
def _path_ref(scene, d, budget):
    """The project's reference path tracer (Python, path replay), NEE + MIS."""
    return with_integrator(d, {"type": "path_ref", "max_depth": scene.max_depth}), budget


def denoiser_missing() -> Optional[str]:
    """Why the denoised methods cannot run here (pyoidn missing), or None."""
    from shading.tools import denoise
    return None if denoise.available() else \
        "the optional package pyoidn is not installed (%s)" % denoise.EXTRA


def denoised(integrator: dict, aux: bool) -> dict:
    """The ``denoised`` integrator around ``integrator``."""
    return {"type": "denoised", "integrator": dict(integrator),
            "aux": "albedo_normal" if aux else "none"}


#: spp of the denoised path tracers (their point is few samples)
SPP_DENOISED = (1, 2, 4, 16, 64)
SPP_DENOISED_QUICK = (1, 4, 16)

for _aux in (False, True):
    def _path_ref_denoised(scene, d, budget, _aux=_aux):
        return with_integrator(d, denoised({"type": "path_ref", "max_depth": scene.max_depth},
                                           _aux)), budget
    method("path_ref_oidn" + ("_aux" if _aux else ""), PATH_TRACING, "spp", SPP_DENOISED,
           SPP_DENOISED_QUICK, requires=("path_ref", "denoised"), check=denoiser_missing,
           description="path_ref, then Open Image Denoise on the colour%s (time includes "
                       "%sthe denoiser)" % (
                           " with the first non-delta hit's albedo and normal" if _aux else
                           " alone", "the auxiliary images and " if _aux else ""))(
        _path_ref_denoised)


@method("path", PATH_TRACING, "spp", SPP_FULL, SPP_QUICK)
def _mitsuba_path(scene, d, budget):
    """Mitsuba's C++ path tracer, NEE + MIS (the speed yardstick)."""
    return with_integrator(d, {"type": "path", "max_depth": scene.max_depth}), budget


@method("direct", DIRECT, "spp", SPP_FULL, SPP_QUICK)
def _mitsuba_direct(scene, d, budget):
    """Mitsuba's C++ direct-lighting integrator: one bounce, no indirect light."""
    return with_integrator(d, {"type": "direct"}), budget


def _material_method(name: str, material: str, description: str):
    """Register a multiple-scattering-family method: ``path_ref`` with the
    subject material rendered by material model ``material``."""
    @method(name, MULTISCATTER, "spp", SPP_FULL, SPP_QUICK,
            requires=("path_ref",) + MATERIALS[material].requires,
            description=description, material=material)
    def build(scene, d, budget):
        d = with_subject(d, material_dict(material, scene.material))
        return with_integrator(d, {"type": "path_ref", "max_depth": scene.max_depth}), budget
    return build


_material_method("mitsuba_roughconductor", "roughconductor",
                 "Mitsuba's GGX roughconductor (single scattering) under path_ref")
_material_method("pbr_single", "pbr_single",
                 "our pbr BSDF, single scattering only (multiscatter=false)")
_material_method("pbr_kulla_conty", "pbr_kulla_conty",
                 "our pbr BSDF with the Kulla-Conty energy compensation (multiscatter=true)")
_material_method("pbr_kulla_conty_tabulated", "pbr_kulla_conty_tabulated",
                 "our pbr BSDF, Kulla-Conty with the colour factor tabulated from the random walk "
                 "(multiscatter=true, multiscatter_fresnel='tabulated')")
_material_method("ggx_random_walk", "ggx_random_walk",
                 "stochastic random walk on the GGX microsurface (multiple scattering reference)")


# ------------------------------------------------------------ image-based lighting

#: Camera rays per pixel of the deferred methods: the knob is the method's
#: own setting, and 4 stratified primary hits keep edge aliasing below the
#: approximations' errors (the reference is antialiased too).
DEFERRED_SPP = 4


def _direct_baseline(name: str, family: str):
    """Register path_ref at max_depth 2 (direct lighting) in ``family``: the
    Monte Carlo baseline the real-time approximations replace, and their
    truth when converged."""
    @method(name, family, "spp", SPP_FULL, SPP_QUICK, requires=("path_ref",),
            description="path_ref at max_depth 2 (direct lighting): the Monte Carlo "
                        "baseline the real-time approximations replace, and their truth "
                        "when converged")
    def build(scene, d, budget):
        return with_integrator(d, {"type": "path_ref", "max_depth": 2}), budget
    return build


_direct_baseline("path_ref_direct", IBL)


def _deferred_method(name: str, knob: str, budgets, quick_budgets, settings: dict,
                     description: str, family: str = IBL):
    """Register a ``deferred`` method of ``family`` (image-based lighting
    by default): ``deferred`` with ``settings`` and its knob ``knob`` set
    to the budget."""
    @method(name, family, knob, budgets, quick_budgets, requires=("deferred",),
            description=description)
    def build(scene, d, budget):
        return with_integrator(d, dict({"type": "deferred"}, **settings,
                                       **{knob: int(budget)})), DEFERRED_SPP
    return build


_deferred_method("deferred_sh", "sh_order", (1, 2, 3, 4), (1, 2, 4),
                 {"ibl_diffuse": "sh", "ibl_specular": "split_sum"},
                 "deferred: diffuse by spherical harmonics (Ramamoorthi & Hanrahan 2001) "
                 "of order sh_order, specular by split-sum at its defaults")
_deferred_method("deferred_irradiance_map", "irradiance_res", (4, 8, 16, 32, 64), (4, 16, 64),
                 {"ibl_diffuse": "irradiance_map", "ibl_specular": "split_sum"},
                 "deferred: diffuse by an irradiance cube map of irradiance_res^2 per face, "
                 "specular by split-sum at its defaults")
_deferred_method("deferred_split_sum", "prefilter_res", (16, 32, 64, 128), (16, 64, 128),
                 {"ibl_diffuse": "sh", "ibl_specular": "split_sum"},
                 "deferred: specular by split-sum (Karis 2013) with a prefiltered cube map of "
                 "prefilter_res^2 per face at level 0, diffuse by order-2 SH")
_deferred_method("deferred_mc", "env_samples", (4, 16, 64, 256), (4, 16, 64),
                 {"ibl_diffuse": "mc", "ibl_specular": "mc"},
                 "deferred: the environment by Monte Carlo with env_samples per hit "
                 "(emitter and BSDF sampling, MIS), the baseline inside deferred")


# ------------------------------------------------------------ area lights

_direct_baseline("path_ref_area", AREA)
_deferred_method("deferred_ltc", "ltc_size", (8, 16, 32, 64), (8, 32, 64),
                 {"area": "ltc", "shadows": "raytraced", "area_samples": 16},
                 "deferred: area lights by linearly transformed cosines (Heitz et al. 2016) "
                 "with our fitted table resampled to ltc_size^2 nodes; shadows by the fraction "
                 "of 16 shadow rays per hit that reach the light", family=AREA)
_deferred_method("deferred_representative_point", "area_samples", (4, 16, 64), (4, 16),
                 {"area": "representative_point", "shadows": "raytraced"},
                 "deferred: area lights by representative points (Karis 2013; Lagarde & de "
                 "Rousiers 2014) with exact diffuse form factors; shadows by the fraction of "
                 "area_samples shadow rays per hit that reach the light", family=AREA)
_deferred_method("deferred_area_mc", "area_samples", (1, 4, 16, 64, 256), (1, 4, 16, 64),
                 {"area": "mc", "shadows": "raytraced"},
                 "deferred: area lights by Monte Carlo, area_samples light samples per hit "
                 "(the light's own sampling, exact BSDF, shadow rays)", family=AREA)


# ------------------------------------------------------------ shadows

_direct_baseline("path_ref_shadows", SHADOWS)
_deferred_method("deferred_shadows_raytraced", "area_samples", (4, 16, 64), (4, 16),
                 {"shadows": "raytraced"},
                 "deferred: ray-traced shadows (a shadow ray per punctual light; for area "
                 "lights the fraction of area_samples rays that reach it)", family=SHADOWS)
_deferred_method("deferred_shadow_map", "shadow_map_res", (128, 256, 512, 1024, 2048, 4096),
                 (128, 512, 1024), {"shadows": "shadow_map"},
                 "deferred: shadow maps (nearest texel, slope-scaled bias at the derived acne "
                 "threshold) of shadow_map_res^2 texels per face, built in the frame time",
                 family=SHADOWS)
_deferred_method("deferred_pcf", "pcf_kernel", (1, 3, 5, 7), (1, 3, 5),
                 {"shadows": "pcf", "shadow_map_res": 1024},
                 "deferred: percentage-closer filtering over pcf_kernel^2 texels of a 1024^2 map",
                 family=SHADOWS)
_deferred_method("deferred_pcss", "shadow_map_res", (256, 1024, 2048), (256, 1024),
                 {"shadows": "pcss"},
                 "deferred: percentage-closer soft shadows (Fernando 2005) from shadow_map_res^2 "
                 "maps; hard (one bilinear tap) for punctual lights", family=SHADOWS)


@method("deferred_volume", SHADOWS, "spp", (1, 4, 16), (1, 4), requires=("deferred",),
        description="deferred: exact shadow volumes of closed meshes (silhouette extrusion, "
                    "depth-fail counting); other shapes ray-traced; the knob is the camera spp")
def _deferred_volume(scene, d, budget):
    return with_integrator(d, {"type": "deferred", "shadows": "volume"}), int(budget)


# ------------------------------------------------------------ ambient occlusion

_direct_baseline("path_ref_ao", AO)
_deferred_method("deferred_ao_none", "ao_samples", (1,), (1,),
                 {"ao": "none"},
                 "deferred: split-sum / SH environment without any occlusion (the baseline "
                 "the AO methods improve on; its knob, the AO part's own, is unused)",
                 family=AO)
_deferred_method("deferred_ao_raytraced", "ao_samples", (4, 16, 64), (4, 16),
                 {"ao": "raytraced"},
                 "deferred: ray-traced ambient occlusion, ao_samples cosine rays per pixel, "
                 "multiplying the SH / split-sum environment", family=AO)
_deferred_method("deferred_ao_ssao", "ao_samples", (8, 16, 32), (8, 16),
                 {"ao": "ssao", "ao_radius": 1.0},
                 "deferred: SSAO (normal-oriented hemisphere samples against the depth buffer, "
                 "radius 1) multiplying the environment", family=AO)
_deferred_method("deferred_ao_gtao", "ao_slices", (2, 4, 8), (2, 4),
                 {"ao": "gtao", "ao_radius": 1.0},
                 "deferred: GTAO (Jimenez et al. 2016), ao_slices slices of 8 steps, radius 1, "
                 "multiplying the environment", family=AO)
_deferred_method("deferred_ao_raytraced_so", "ao_samples", (4, 16, 64), (4, 16),
                 {"ao": "raytraced", "specular_occlusion": "lagarde"},
                 "deferred: ray-traced ambient occlusion on the diffuse environment, its "
                 "specular occluded by Lagarde & de Rousiers 2014's fit (from AO, n.v, "
                 "roughness) instead of the AO", family=AO)
_deferred_method("deferred_ao_gtao_so", "ao_slices", (2, 4, 8), (2, 4),
                 {"ao": "gtao", "ao_radius": 1.0, "specular_occlusion": "lagarde"},
                 "deferred: GTAO, its specular occluded by Lagarde & de Rousiers 2014's fit",
                 family=AO)


# ------------------------------------------------------------ shading frequency

def _tessellated(d: dict, subdivisions: int) -> dict:
    """A copy of scene dict ``d`` with every analytic sphere replaced by an
    icosphere of ``subdivisions`` levels (the frequency family's knob)."""
    import scenes
    d = dict(d)
    for key, value in list(d.items()):
        if isinstance(value, dict) and value.get("type") == "sphere" and "bsdf" in value:
            d[key] = scenes.icosphere(value.get("center", [0, 0, 0]),
                                      float(value.get("radius", 1.0)), value["bsdf"],
                                      int(subdivisions))
    return d


_direct_baseline("path_ref_frequency", FREQUENCY)


def _frequency_method(name: str, shading: str, description: str):
    @method(name, FREQUENCY, "subdivisions", (1, 2, 3, 4), (1, 2, 3), requires=("deferred",),
            description=description)
    def build(scene, d, budget):
        d = _tessellated(d, budget)
        return with_integrator(d, {"type": "deferred", "shading": shading}), DEFERRED_SPP
    return build


_frequency_method("deferred_flat", "flat",
                  "deferred, flat shading (one colour per triangle) of the spheres tessellated "
                  "into icospheres of `subdivisions` levels")
_frequency_method("deferred_gouraud", "gouraud",
                  "deferred, Gouraud shading (vertex colours interpolated) of the tessellated "
                  "spheres")
_frequency_method("deferred_phong_mesh", "phong",
                  "deferred, per-pixel shading of the tessellated spheres (interpolated "
                  "normals): the geometric error of the tessellation alone")


# ------------------------------------------------------------ subsurface

def with_sss_method(d: dict, sss_method: str) -> dict:
    """A copy of scene dict ``d`` whose ``subsurface`` BSDFs (top-level
    entries, and those nested in shapes) all have ``method`` = sss_method."""
    def fix(v):
        if isinstance(v, dict) and v.get("type") == "subsurface":
            return dict(v, method=sss_method)
        if isinstance(v, dict) and isinstance(v.get("bsdf"), dict):
            return dict(v, bsdf=fix(v["bsdf"]))
        return v
    return {k: fix(v) for k, v in d.items()}


def _sss_path_method(name: str, sss_method: str, description: str):
    @method(name, SUBSURFACE, "spp", SPP_FULL, SPP_QUICK, requires=("path_ref", "subsurface"),
            description=description)
    def build(scene, d, budget):
        d = with_sss_method(d, sss_method)
        return with_integrator(d, {"type": "path_ref", "max_depth": scene.max_depth}), budget
    return build


_sss_path_method("path_ref_sss_walk", "random_walk",
                 "path_ref with the subsurface media's volumetric random walk (the reference's "
                 "own estimator, at the scene's max_depth; the truth when converged)")
_sss_path_method("path_ref_sss_burley", "burley",
                 "path_ref with the Christensen-Burley (2015) diffusion profile sampled by probe "
                 "rays (King et al. 2013) in place of the walk")
_deferred_method("deferred_sss_screen_space", "sss_taps", (3, 5, 9, 17, 33, 65, 129), (5, 17, 65),
                 {"sss": "screen_space"},
                 "deferred: separable screen-space subsurface blur (Jimenez et al. 2015) of the "
                 "diffuse irradiance, the projected Burley kernel with sss_taps taps per pass",
                 family=SUBSURFACE)
_deferred_method("deferred_sss_preintegrated", "sss_lut_size", (2, 4, 8, 16, 32, 64),
                 (4, 16, 64), {"sss": "preintegrated"},
                 "deferred: pre-integrated skin (Penner & Borshukov 2011) for punctual lights, "
                 "the table resampled to sss_lut_size x (2 sss_lut_size + 1) nodes (64: the "
                 "committed one)", family=SUBSURFACE)
_deferred_method("deferred_sss_none", "sss_taps", (17,), (17,), {"sss": "none"},
                 "deferred: the subsurface material as Lambert of its albedo (the baseline the "
                 "real-time methods improve on; the knob is unused)", family=SUBSURFACE)


# ------------------------------------------------------------ availability

_PLUGINS: Dict[str, set] = {}


def registered_plugins() -> set:
    """Names of this project's plugins that exist (for the current variant;
    looked up once per variant)."""
    import mitsuba as mi
    if mi.variant() not in _PLUGINS:
        from plugins import plugin_classes
        _PLUGINS[mi.variant()] = set(plugin_classes())
    return _PLUGINS[mi.variant()]


def unavailable(m: Method, plugins: set, material: Optional[dict] = None) -> Optional[str]:
    """Why method ``m`` cannot run now (None when it can): a plugin it
    requires is not registered, or its material model rejects the material
    (e.g. a flag the plugin does not have yet)."""
    lacking = [r for r in m.requires if r not in plugins]
    if lacking:
        return "plugin%s %s not written yet" % ("s" if len(lacking) > 1 else "", ", ".join(lacking))
    if m.check is not None:
        why = m.check()
        if why:
            return why
    if m.material and material is not None:
        return material_error(m.material, material)
    return None


def material_error(name: str, material: dict) -> Optional[str]:
    """None if material model ``name`` loads for ``material``, else why not."""
    import mitsuba as mi
    lacking = [r for r in MATERIALS[name].requires if r not in registered_plugins()]
    if lacking:
        return "plugin %s not written yet" % ", ".join(lacking)
    try:
        mi.load_dict(material_dict(name, material))
    except Exception as e:  # Mitsuba wraps the plugin's ParameterError
        msg = str(e).strip().splitlines()[-1]
        return "material model %s does not load: %s" % (name, msg[:160])
    return None
