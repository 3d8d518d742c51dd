"""The parts of ``deferred`` a recommendation varies (environment, area,
shadows, ao, sss, shading frequency, indirect light): one :class:`Part` each (its deferred
parameters, its bench family, its built-in front), the options on each
part's Pareto front (:func:`part_fronts`, from the bench's results.csv or
the built-in orderings), and a configuration's deferred settings and label."""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..bench import metrics
from ..bench import catalog, registry as reg

class KnobError(ValueError):
    """A front option whose method has a knob the part does not own: it
    would be dropped from the settings, silently measuring another
    configuration than the one named."""


@dataclass(frozen=True)
class Part:
    """One part of ``deferred`` a recommendation varies: the deferred
    parameters it owns (a front option from the bench carries its method's
    other settings, e.g. area methods set shadows: only the part's own keys
    are kept, so parts combine without conflict), its bench family, its
    built-in front (:data:`BUILTIN_FRONTS`, read when results.csv lacks the
    family) and, without a registry family, the size of its option space."""
    name: str
    keys: Tuple[str, ...]
    family: str
    all_options: Optional[int] = None
    #: Knobs of this part's bench methods that another part owns (dropped
    #: here on purpose: the owner sets them).
    borrowed: Tuple[str, ...] = ()

    @property
    def builtin_front(self) -> tuple:
        return BUILTIN_FRONTS[self.name]

    def option(self, method: str, budget) -> dict:
        """The deferred settings of registry method ``method`` at
        ``budget``, restricted to this part's keys; the method's own knob
        must be one of them (:class:`KnobError` otherwise)."""
        if method == "none":
            return {"shadows": "none"}
        m = catalog.METHODS[method]
        d, _ = m.build(None, {}, budget)
        integ = d["integrator"]
        if m.knob in integ and m.knob not in self.keys + self.borrowed:
            raise KnobError("recommend: part %r does not own %s's knob %r (it owns %s)"
                            % (self.name, method, m.knob, ", ".join(self.keys)))
        return {k: v for k, v in integ.items() if k in self.keys}


#: The shading-frequency family's bench methods and the ``shading`` value
#: each measures (their budget is the tessellation of the bench's spheres,
#: a property of the bench's scene, not a knob of the user's: a method's
#: point on the family's front is its mean over all its budgets).
FREQUENCY_METHODS = {"deferred_phong_mesh": "phong", "deferred_gouraud": "gouraud",
                     "deferred_flat": "flat"}

#: Built-in fronts, cheapest first, as (registry method, budget), used
#: where results.csv lacks the family.  Reasons (figures from README.md's
#: deferred section, 2-core CPU):
#: - environment: sh / irradiance_map + split_sum cost the same frame
#:   (0.34-0.39x a path_ref 1-spp frame) at 7 % error; mc with 4..64
#:   samples is exact in expectation at 2.5-3.5x (16 samples).
#: - area: ltc is the cheapest (0.25-0.8x) and accurate to 2.7-13 %;
#:   representative_point costs more (0.4-1.1x) and is x2.7 too bright on
#:   glossy metals: dominated, not tried; mc (1.6-2.8x at 16) is exact.
#: - shadows: none is free; shadow maps are within 0.1-0.3 % of ray-traced
#:   shadows on punctual lights for a precompute and a lookup per light;
#:   pcss adds the penumbrae of area lights; raytraced is exact.  pcf costs
#:   pcss's taps with hard-light edges only blurred, and volume traces
#:   every non-closed shape anyway: both dominated.
#: - ao: none; gtao (0.027 mean error against path_ref's sky light on the
#:   floor test) dominates ssao (0.035, the same screen-space cost);
#:   raytraced equals path_ref within noise at 16 rays.
BUILTIN_FRONTS = {
    "environment": (("deferred_sh", 2), ("deferred_irradiance_map", 32),
                    ("deferred_mc", 4), ("deferred_mc", 16), ("deferred_mc", 64)),
    "area": (("deferred_ltc", 64), ("deferred_area_mc", 4), ("deferred_area_mc", 16),
             ("deferred_area_mc", 64)),
    "shadows": (("none", 0), ("deferred_shadow_map", 1024), ("deferred_pcss", 1024),
                ("deferred_shadows_raytraced", 16)),
    "ao": (("deferred_ao_none", 1), ("deferred_ao_gtao", 4), ("deferred_ao_raytraced", 16)),
    # sss (deferred's subsurface hook): none is free; preintegrated adds a
    # curvature G-buffer and a table lookup for punctual lights only;
    # screen_space a per-pixel image and a separable blur for every light
    # type.  None is dominated a priori: on tests/test_deferred_sss.py's
    # directional-light sphere their rel. L1 shape errors are 0.30, 0.19,
    # 0.24, but preintegrated equals none under area and environment light,
    # where screen_space still blurs; so all three are measured.
    "sss": ({"sss": "none"}, {"sss": "preintegrated"}, {"sss": "screen_space"}),
    # shading frequency: deferred simulates flat and gouraud per pixel (a
    # vertex is lit once for every pixel that needs it), so their frame is
    # never cheaper than phong's, which is also the per-pixel model path_ref
    # uses: both dominated (results.csv's family front, when it has one,
    # decides instead).
    "frequency": ({"shading": "phong"},),
    # indirect light (issue 24; the bench's whole-frame family at --quick,
    # cornell_pbr and interior, FLIP against the full reference): none
    # (0.41-0.45, direct light only: enough where the reference has no
    # bounce past the first hit or little indirect light, as under a sky);
    # irradiance probes, a quick bake (0.12-0.17) and a finer one; mc, the
    # exact complement (its noise: 0.10-0.16 at 4 spp); a 16^3 grid of
    # the default bake with screen-space reflections over the reflection
    # probe, the whole frame's best (cornell_pbr at 256^2, 1 spp: 0.059,
    # where path_ref needs about 29 spp for it).  The bakes are
    # static-scene data, timed apart (precompute_s), read back from the
    # user cache after the first.
    "indirect": ({"indirect_diffuse": "none"},
                 {"indirect_diffuse": "probes", "probe_spp": 2, "probe_quadrature": 4},
                 {"indirect_diffuse": "probes", "probe_spp": 8, "probe_quadrature": 6},
                 {"indirect_diffuse": "probes", "indirect_specular": "ssr",
                  "probe_grid": "16, 16, 16"},
                 {"indirect_diffuse": "mc", "indirect_specular": "mc"}),
}

#: Size of each built-in part's whole option space where the bench's
#: registry has no family for it.
#: The parts, in the order a scene's parts are listed.
PARTS = {p.name: p for p in (
    Part("environment", ("ibl_diffuse", "ibl_specular", "sh_order", "irradiance_res",
                         "prefilter_res", "env_samples"), reg.IBL),
    Part("area", ("area", "ltc_size", "area_samples"), reg.AREA),
    # raytraced shadows of area lights cast area_samples rays: the area part's
    Part("shadows", ("shadows", "shadow_map_res", "pcf_kernel"), reg.SHADOWS,
         borrowed=("area_samples",)),
    Part("ao", ("ao", "ao_samples", "ao_slices", "ao_radius", "specular_occlusion"), reg.AO),
    # the subsurface part reads the bench's "subsurface" family:
    # deferred_sss_none / _preintegrated / _screen_space
    Part("sss", ("sss", "sss_taps", "sss_lut_size"), reg.SUBSURFACE, all_options=3),
    Part("frequency", ("shading",), reg.FREQUENCY, all_options=3),
    # no bench family measures indirect options one by one: the built-in front
    Part("indirect", ("indirect_diffuse", "indirect_specular", "probe_spp",
                      "probe_quadrature"), "indirect", all_options=4),
)}


# ---------------------------------------------------------------------------
# Pareto fronts per part
# ---------------------------------------------------------------------------

#: The Pareto front (the bench's: shading.tools.bench.metrics).
pareto_front = metrics.pareto_front


def _option(part: str, method: str, budget) -> dict:
    """:meth:`Part.option` of the part named ``part``."""
    return PARTS[part].option(method, budget)


def read_bench(path: Optional[str]) -> List[dict]:
    """The rows of a bench results.csv ([] if there is none)."""
    if not path or not os.path.isfile(path):
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("time_s", "flip", "relmse"):
            try:
                r[k] = float(r[k])
            except (TypeError, ValueError):
                r[k] = math.nan
    return rows


def part_fronts(parts: Sequence[str], rows: List[dict], metric: str) -> Dict[str, dict]:
    """Per part, the options to try (cheapest first) and where they came
    from: the Pareto front of the family's deferred methods in ``rows``
    (time and error averaged over the family's scenes per method and
    budget), else :data:`BUILTIN_FRONTS`."""
    out = {}
    for part in parts:
        fam = PARTS[part].family
        cells: Dict[Tuple[str, str], list] = {}
        for r in rows:
            if r.get("family") != fam or not str(r.get("method", "")).startswith("deferred"):
                continue
            if r["method"] not in catalog.METHODS or not np.isfinite(r[metric]):
                continue
            if part == "frequency":
                if r["method"] not in FREQUENCY_METHODS:
                    continue
                cells.setdefault((r["method"], "0"), []).append(r)
            else:
                cells.setdefault((r["method"], r["budget"]), []).append(r)
        dominated = []
        if cells:
            points = [(float(np.mean([r["time_s"] for r in rs])),
                       float(np.mean([r[metric] for r in rs])), key)
                      for key, rs in cells.items()]
            front = pareto_front(points)
            on_front = {key for _, _, key in front}
            dominated = [{"method": m, "budget": b, "time_s": t, metric: e}
                         for t, e, (m, b) in sorted(points, key=lambda p: p[0])
                         if (m, b) not in on_front]
            options = [(m, int(float(b))) for _, _, (m, b) in front]
            if part == "shadows":
                options = [("none", 0)] + options
            source = "Pareto front of %s in results.csv (%d of %d measured options)" % (
                fam, len(front), len(points))
            total = len(points) + (1 if part == "shadows" else 0)
            if part == "frequency":
                total = len(FREQUENCY_METHODS)
                source += "; tried: %s; dominated (slower and no more accurate, mean over " \
                    "the bench's tessellations): %s" % (
                        ", ".join("%s (%.3g s, %s %.3g)" % (FREQUENCY_METHODS[m], t, metric, e)
                                  for t, e, (m, _) in front),
                        ", ".join("%s (%.3g s, %s %.3g)" % (FREQUENCY_METHODS[d["method"]],
                                                           d["time_s"], metric, d[metric])
                                  for d in dominated) or "none")
        else:
            options = list(PARTS[part].builtin_front)
            source = "built-in ordering (results.csv has no %s rows)" % fam
            total = PARTS[part].all_options or (
                sum(len(m.budgets) for m in catalog.METHODS.values()
                    if m.family == fam and m.name.startswith("deferred"))
                + (1 if part == "shadows" else 0))
            if part == "frequency":
                source += "; tried: phong only; flat and gouraud dominated (deferred " \
                    "simulates them per pixel: never cheaper than phong, less accurate)"
        if part == "frequency":
            source += ". Measured time here is deferred's: a real-time renderer's flat " \
                "or gouraud pass would be cheaper"
        settings, seen = [], set()
        for opt in options:
            if isinstance(opt, dict):        # a built-in option of deferred settings
                s = dict(opt)
            elif part == "frequency" and opt[0] in FREQUENCY_METHODS:
                s = {"shading": FREQUENCY_METHODS[opt[0]]}
            else:
                s = _option(part, *opt)
            if repr(sorted(s.items())) not in seen:
                seen.add(repr(sorted(s.items())))
                settings.append(s)
        out[part] = {"options": settings, "source": source, "all_options": total,
                     "dominated": dominated}
    return out


def _method_text(part: str, opt: dict) -> str:
    """A part's option in words (``split_sum``, ``mc 16 samples``...)."""
    if part == "environment":
        d, sp = opt.get("ibl_diffuse", "sh"), opt.get("ibl_specular", "split_sum")
        if d == sp == "mc":
            return "Monte Carlo (%s samples)" % opt.get("env_samples", 64)
        return "%s + %s" % (d, sp)
    if part == "area":
        if opt.get("area") == "mc":
            return "Monte Carlo (%s samples)" % opt.get("area_samples", 16)
        return str(opt.get("area", "ltc"))
    if part == "indirect":
        d = opt.get("indirect_diffuse", "none")
        if d == "probes":
            return "irradiance probes (%s paths x 8 x %s^2 rays a probe)" % (
                opt.get("probe_spp", 16), opt.get("probe_quadrature", 8))
        if d == "mc" or opt.get("indirect_specular") == "mc":
            return "path_ref past the first hit (mc)"
        return "none (direct light only)"
    return ",".join(str(v) for v in opt.values())


def _is_exact(part: str, opt: dict) -> bool:
    if part == "environment":
        return opt.get("ibl_diffuse") == "mc" and opt.get("ibl_specular") == "mc"
    return opt.get("area") == "mc"


def _deferred_settings(config: dict) -> dict:
    settings = {"type": "deferred"}
    for p, opt in config.items():
        if p not in ("spp", "multiscatter"):
            settings.update(opt)
    return settings


def _deferred_label(config: dict) -> str:
    parts = []
    for part, s in config.items():
        if part in ("spp", "multiscatter") or (part == "frequency" and s == {"shading": "phong"}):
            continue   # phong, the default shading frequency, is not named
        parts.append("%s=%s" % (part, ",".join("%s" % v for v in s.values())))
    return "deferred " + " ".join(parts + ["spp=%d" % config["spp"]]
                                  + (["ms=%s" % config["multiscatter"]]
                                     if "multiscatter" in config else []))
