"""``deferred``'s parameters: one table, one frozen settings object.

Every option of the integrator is one row of :data:`OPTIONS` (name, kind,
default, what is allowed, one line of meaning).  From it come the checks
(:meth:`DeferredSettings.from_props`: one-line errors naming the parameter,
the value and what is allowed), ``to_string``, the parameter table of the
plugin's docstring and the README's option table (:func:`markdown_table`;
:data:`REGENERATE` rewrites it, tests/test_deferred_settings.py checks
that it is current).  The shadow
techniques' options are the rows of ``plugins.integrators.shadows.OPTIONS``,
so each of them can be set from a scene.
"""
from __future__ import annotations

import dataclasses

from plugins.common import Option, options_table, read_options
from plugins.integrators import shadows as _shadows
from plugins.integrators.deferred import area as _area
from plugins.integrators.deferred import environment as _environment
from plugins.integrators.deferred import frequency as _frequency
from plugins.integrators.deferred import indirect as _indirect
from plugins.integrators.deferred import occlusion as _occlusion
from plugins.integrators.deferred import subsurface as _subsurface
from shading.realtime.ibl.sh import SH_WINDOWS
from shading.realtime.screen_space import sss_screen

PLUGIN = "deferred"

# The choices of every part come from its module's registry: adding a
# method is a class there and a line in that registry.
SHADOWS = _shadows.KINDS
IBL_DIFFUSE = tuple(_environment.DIFFUSE)
IBL_SPECULAR = tuple(_environment.SPECULAR)
AREA = tuple(_area.METHODS)
SHADING = tuple(_frequency.METHODS)
AO = tuple(_occlusion.METHODS)
SSS = tuple(_subsurface.METHODS)
INDIRECT_DIFFUSE = tuple(_indirect.METHODS)
INDIRECT_SPECULAR = tuple(_indirect.SPECULAR)

LTC_SIZE_MIN, LTC_SIZE_DEFAULT = _area.LTC_SIZE_MIN, _area.LTC_SIZE_DEFAULT

#: Highest SH band accepted: 81 coefficients; beyond, the clamped cosine's
#: coefficients are ~1e-3 of A_0 and the kernel only grows.
SH_ORDER_MAX = 8

#: Least prefilter_res accepted.
PREFILTER_RES_MIN = 8

#: Radius of ssao / gtao when ``ao_radius`` is -1 (unlimited makes no sense
#: on screen).
SCREEN_AO_RADIUS = 1.0

OPTIONS = (
    Option("shading", "choice", "phong", "shading frequency: per pixel, at the triangle's "
           "vertices (interpolated) or once per triangle", choices=SHADING),
    Option("shadows", "choice", "raytraced", "visibility of punctual and area lights "
           "(ray-traced; shadow maps with nearest, PCF or PCSS lookups; shadow volumes of "
           "closed meshes)", choices=SHADOWS),
    *_shadows.OPTIONS,
    Option("light_culling", "choice", "clustered", "punctual lights with a finite radius "
           "shaded only in the screen-tile x depth-slice clusters their window reaches "
           "(Olsson et al. 2012; exact: the window is 0 past the radius), or every light "
           "everywhere", choices=("clustered", "none")),
    Option("cluster_tile", "int", 16, "clustered culling: tile side in pixels", lo=1),
    Option("cluster_slices", "int", 16, "clustered culling: depth slices (exponential)",
           lo=1),
    Option("contact_shadows", "bool", False, "multiply screen-space contact shadows in"),
    Option("contact_length", "float", 0.1, "contact march length (scene units)", lo=0.0,
           lo_open=True),
    Option("contact_steps", "int", 16, "contact march steps", lo=1),
    Option("contact_thickness", "float", 0.05, "contact depth-buffer thickness", lo=0.0,
           lo_open=True),
    Option("area", "choice", "ltc", "area lights: linearly transformed cosines with our "
           "fitted table, representative points, or Monte Carlo", choices=AREA),
    Option("ltc_size", "int", LTC_SIZE_DEFAULT, "LTC table nodes per axis (the committed "
           "64^2 table resampled)", lo=LTC_SIZE_MIN, hi=LTC_SIZE_DEFAULT),
    Option("area_samples", "int", 16, "samples per hit per area light (mc, Phong specular, "
           "shadow fractions)", lo=1),
    Option("ao", "choice", "none", "ambient occlusion of the approximated environment and "
           "the ambient term (never of lights)", choices=AO),
    Option("ao_radius", "float", -1.0, "occluder distance (raytraced) / radius (ssao, gtao; "
           "-1 means 1 there)", lo=0.0, lo_open=True, special=(-1.0,),
           allowed="-1 (unlimited) or > 0"),
    Option("specular_occlusion", "choice", "ao", "what the ambient occlusion does to the "
           "environment's specular: the AO itself, Lagarde & de Rousiers 2014's fit from AO, "
           "n.v and roughness, or nothing", choices=("ao", "lagarde", "none")),
    Option("ao_samples", "int", 16, "rays per hit (raytraced), samples (ssao)", lo=1),
    Option("ao_slices", "int", 4, "gtao slices per pixel", lo=1),
    Option("ao_steps", "int", 8, "gtao horizon steps per slice side", lo=1),
    Option("ao_thickness", "float", -1.0, "ssao / gtao thickness heuristic", lo=0.0,
           lo_open=True, special=(-1.0,), allowed="-1 (unlimited) or > 0"),
    Option("ibl_diffuse", "choice", "sh", "diffuse lighting by the environment",
           choices=IBL_DIFFUSE),
    Option("ibl_specular", "choice", "split_sum", "specular lighting by the environment",
           choices=IBL_SPECULAR),
    Option("env_samples", "int", 64, "samples per hit of the mc methods", lo=1),
    Option("indirect_diffuse", "choice", "none", "indirect diffuse light (paths with one "
           "more surface bounce, through the diffuse lobes): none, irradiance probes baked "
           "by path_ref, or path_ref's own estimator (mc)", choices=INDIRECT_DIFFUSE),
    Option("indirect_specular", "choice", "none", "indirect glossy and specular light "
           "(paths with one more surface bounce, through those lobes): none, a box-projected "
           "reflection probe baked by path_ref, screen-space reflections (ssr) or "
           "path_ref's own estimator (mc)", choices=INDIRECT_SPECULAR),
    Option("indirect_max_depth", "int", -1, "probes' bake and mc: path_ref's max_depth "
           "from the shading point", lo=2, special=(-1,),
           allowed="-1 (unbounded, Russian roulette) or >= 2"),
    Option("probe_spacing", "float", -1.0, "probes: size of the grid's cells over the "
           "scene's bounds, a probe at each cell's centre (scene units)", lo=0.0, lo_open=True, special=(-1.0,),
           allowed="-1 (auto: %d probes along the longest axis) or > 0"
           % _indirect.AUTO_PROBES),
    Option("probe_grid", "numbers", None, "probes: nx, ny, nz cells over the box, a probe "
           "at each one's centre, instead of probe_spacing", count=3, integer=True, lo=1),
    Option("probe_box", "numbers", None, "probes: the grid's box x0, y0, z0, x1, y1, z1, "
           "also the reflection probe's proxy (None: the scene's bounds)", count=6),
    Option("probe_sh_order", "int", 2, "probes: highest SH band of each probe", lo=1,
           hi=SH_ORDER_MAX),
    Option("probe_spp", "int", 16, "probes: path_ref paths per baking ray", lo=1),
    Option("probe_quadrature", "int", 8, "probes: sphere quadrature nodes per hemisphere "
           "(8 n^2 rays a probe)", lo=1),
    Option("refl_probe_res", "int", 32, "reflection probe: face resolution of its capture "
           "and of its prefiltered level 0", lo=PREFILTER_RES_MIN),
    Option("refl_probe_spp", "int", 16, "reflection probe: path_ref paths per capture texel",
           lo=1),
    Option("refl_probe_center", "numbers", None, "reflection probe: the capture point x, y, "
           "z (None: the centre of probe_box, the proxy its lookups are projected on)",
           count=3),
    Option("refl_probe_boxes", "numbers", None, "reflection probes: one probe per box x0, y0, "
           "z0, x1, y1, z1 (6 numbers a box), captured at its centre, projected on it and "
           "blended by it as its influence volume (None: one probe over probe_box)",
           count=6, repeat=True),
    Option("refl_probe_blend", "float", -1.0, "reflection probes: distance inside a box over "
           "which its weight ramps up where boxes overlap (scene units)", lo=0.0,
           special=(-1.0,), allowed="-1 (a tenth of the smallest box side) or >= 0"),
    Option("refl_probe_parallax", "bool", True, "reflection probe: project the lookups on "
           "the box proxy (false: read it as a distant environment)"),
    Option("ssr_fallback", "choice", "probes", "ssr: where the march misses, the "
           "reflection probe (baked as for probes) or nothing beyond the environment's IBL",
           choices=_indirect.SSR_FALLBACKS),
    Option("ssr_max_distance", "float", -1.0, "ssr: length of the marched ray (scene "
           "units)", lo=0.0, lo_open=True, special=(-1.0,),
           allowed="-1 (the scene's diameter) or > 0"),
    Option("ssr_thickness", "float", -1.0, "ssr: depth of the slab behind the depth "
           "buffer a ray hits (scene units)", lo=0.0, lo_open=True, special=(-1.0,),
           allowed="-1 (%g of the scene's diameter) or > 0" % _indirect.SSR_THICKNESS),
    Option("ssr_steps", "int", 64, "ssr: most samples along the marched ray (at least a "
           "pixel apart)", lo=1),
    Option("ssr_refine", "int", 4, "ssr: bisections of a hit", lo=0),
    Option("ssr_max_roughness", "float", 0.5, "ssr: roughness above which the reflection "
           "hands over to the fallback (faded from 0.8 of it)", lo=0.0, lo_open=True),
    Option("ssr_edge_fade", "float", 0.1, "ssr: fade of the hits over this fraction of the "
           "screen at its borders", lo=0.0, hi=0.5),
    Option("probe_visibility", "choice", "chebyshev", "probes: the distance-moment test "
           "against leaks (Majercik et al. 2019), or none", choices=_indirect.VISIBILITY),
    Option("ambient", "rgb", (0.0, 0.0, 0.0), "constant radiance times the diffuse albedo "
           "(the seed's \"Total Phong\" ambient term)"),
    Option("sh_order", "int", 2, "highest SH band (2: the 9 coefficients of Ramamoorthi & "
           "Hanrahan 2001)", lo=0, hi=SH_ORDER_MAX),
    Option("sh_window", "choice", "none", "window of the SH irradiance's bands against "
           "ringing (Sloan 2008): none, hanning or lanczos, width sh_order + 1",
           choices=SH_WINDOWS),
    Option("irradiance_res", "int", 32, "irradiance cube map face resolution", lo=2),
    Option("prefilter_res", "int", 128, "prefiltered map face resolution (level 0)",
           lo=PREFILTER_RES_MIN),
    Option("prefilter_samples", "int", 64, "GGX samples per prefiltered texel", lo=1),
    Option("hide_emitters", "bool", False, "camera rays see neither the environment nor "
           "area lights (they pass through)"),
    Option("sss", "choice", "none", "subsurface materials", choices=SSS),
    Option("sss_taps", "int", sss_screen.N_TAPS_AUTO, "screen_space: taps of the separable "
           "kernel per pass; 0: chosen per image from the kernel's width in pixels",
           lo=1, hi=sss_screen.N_TAPS_MAX, odd=True, special=(sss_screen.N_TAPS_AUTO,),
           allowed="odd integer in [1, %d], or 0 (auto: from the kernel's width in pixels)"
           % sss_screen.N_TAPS_MAX),
    Option("sss_lut_size", "int", sss_screen.LUT_SIZE_MAX, "preintegrated: table nodes N "
           "along curvature, 2 N + 1 along N.L (resampled)", lo=sss_screen.LUT_SIZE_MIN,
           hi=sss_screen.LUT_SIZE_MAX),
)

#: The names of the shadow techniques' options (handed to _shadows.build_shadow).
SHADOW_OPTION_NAMES = tuple(o.name for o in _shadows.OPTIONS)


def _make_class():
    fields = [(o.name, object, dataclasses.field(default=o.default)) for o in OPTIONS]
    return dataclasses.make_dataclass("DeferredSettings", fields, frozen=True,
                                      namespace={"__module__": __name__})


class DeferredSettings(_make_class()):
    """Every option of ``deferred``, checked, as one frozen value (equal
    settings compare and hash equal)."""

    @classmethod
    def from_props(cls, props) -> "DeferredSettings":
        """The settings of a Mitsuba Properties (unknown names and bad values
        are one-line ParameterErrors)."""
        values = read_options(PLUGIN, props, OPTIONS)
        for name in ("probe_box", "refl_probe_boxes"):
            boxes = values[name]
            if boxes is None:
                continue
            for k in range(0, len(boxes), 6):
                box = boxes[k:k + 6]
                if not all(box[i] <= box[i + 3] for i in range(3)):
                    from plugins.common import ParameterError
                    raise ParameterError("%s: parameter '%s' = %r needs x0 <= x1, y0 <= y1 "
                                         "and z0 <= z1 in each box"
                                         % (PLUGIN, name, ", ".join("%g" % v for v in boxes)))
        if values["ao"] in ("ssao", "gtao") and values["ao_radius"] == -1.0:
            values["ao_radius"] = SCREEN_AO_RADIUS   # the screen-space methods need a radius
        return cls(**values)

    @property
    def shadow_options(self) -> dict:
        """The shadow techniques' options (plugins.integrators.shadows)."""
        return {name: getattr(self, name) for name in SHADOW_OPTION_NAMES}

    def to_string(self) -> str:
        return "DeferredIntegrator[%s]" % ", ".join(
            "%s=%s" % (o.name, list(getattr(self, o.name)) if o.kind == "rgb"
                       else getattr(self, o.name)) for o in OPTIONS)


def docstring_table() -> str:
    """The parameter table of the plugin's docstring (reStructuredText)."""
    return options_table(OPTIONS)


def markdown_table() -> str:
    """The README's option table of ``deferred`` (Markdown)."""
    from plugins.common import _default_text
    lines = ["| name | default | allowed | meaning |", "|---|---|---|---|"]
    for o in OPTIONS:
        lines.append("| `%s` | %s | %s | %s |" % (o.name, _default_text(o), o.rule(), o.doc))
    return "\n".join(lines)


#: The markers around the generated table in the README.
README_BEGIN = "<!-- deferred options: generated by plugins/integrators/deferred/settings.py -->"
README_END = "<!-- end of deferred options -->"


#: The command that rewrites the README's table.
REGENERATE = ('.venv/bin/python -c "import shading; shading.set_variant(); from '
              'plugins.integrators.deferred.settings import update_readme; '
              'update_readme(\'README.md\')"')


def update_readme(path: str) -> bool:
    """Rewrite the table between the README's markers; True if it changed."""
    text = open(path, encoding="utf-8").read()
    head, sep, rest = text.partition(README_BEGIN)
    _, sep2, tail = rest.partition(README_END)
    if not sep or not sep2:
        raise ValueError("%s has no %r ... %r block" % (path, README_BEGIN, README_END))
    new = head + README_BEGIN + "\n" + markdown_table() + "\n" + README_END + tail
    if new != text:
        open(path, "w", encoding="utf-8").write(new)
    return new != text

