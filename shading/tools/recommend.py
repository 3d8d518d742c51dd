"""``shading.recommend``: the cheapest configuration that renders a user's
scene within an error tolerance (model no more than the scene needs).

What it does, for one scene (a name of ``scenes``, an XML or glTF file, a
``mi.load_dict`` dict):

1. **Reference.**  A converged ``path_ref`` image at the scene's own
   ``max_depth`` (default 8), ``ref_spp`` samples in passes of
   :data:`REF_PASS_SPP` (seed :data:`REF_SEED`), with ``pbr``'s Kulla-Conty
   compensation switched on where the scene has rough metals (the most
   complete material model we have; the bench's rough-metal group puts it
   within FLIP 0.02 of the random walk).  Cached by content under
   ``~/.cache/shading/recommend``: the scene's source (file bytes, dict or
   builder name), the resolution, the spp, the integrator, the Mitsuba
   variant and the code version of
   :func:`shading.tools.bench.run.code_version` (:func:`reference_key`).
2. **Parts.**  Only the parts the scene has are varied: the environment
   (``ibl_diffuse``/``ibl_specular`` and their knobs) and ambient occlusion
   where it has an environment emitter, ``area`` where it has area lights,
   ``shadows`` where it has any light that casts them, ``multiscatter``
   where it has a ``pbr`` metal rougher than :data:`ROUGH_METAL_MIN`,
   ``sss`` (none | preintegrated | screen_space) where it has a
   ``subsurface`` material (identified as deferred does, by its attributes
   sss_sigma_t and albedo), the shading frequency where it has meshes, and
   the camera spp of ``deferred``.  Per part only the options on their
   family's Pareto front (time against error) are tried: read from the
   bench's ``benchmarks/results.csv`` when it holds that family, else the
   built-in orderings of :data:`BUILTIN_FRONTS` (each with its reason).
   The shading frequency's front is the family's mean per method over the
   bench's tessellations: ``deferred`` simulates ``flat`` and ``gouraud``
   per pixel, so in measured time they are slower than ``phong`` and no
   more accurate, dominated, and not rendered (the output says so, with
   the figures; a real-time renderer's would be cheaper).
3. **Search.**  ``path_ref``'s ladders run first; the fastest of their
   candidates within the tolerance bounds the rest (a deferred candidate
   slower than it is not stepped from).  ``deferred`` starts from the
   cheapest option of every part;
   each round measures one step up the front of each part (one part at a
   time) and keeps the step that lowers the error most, until a candidate
   meets the tolerance or no step gains :data:`MIN_GAIN`.  ``path_ref``
   runs a ladder of spp (doubling) per multiscatter setting, until the
   tolerance is met or the error stops falling (a biased model's floor);
   with subsurface materials one more ladder with their ``method`` =
   burley (the Christensen-Burley profile instead of the random walk).  A
   candidate the integrator cannot render (deferred on a light type it
   does not model) is kept as failed, with its one-line reason.
4. **Choice.**  The fastest measured candidate within the tolerance; with
   ``time_budget``, the most accurate candidate whose frame time fits.
5. **Per-material notes** (:func:`material_notes`).  The camera's rays are
   cast once (:func:`material_masks`: per shape, the covered fraction of
   each pixel; shapes sharing a BSDF are one material) and each feature's
   effect is measured on one material's pixels only (:func:`masked_error`):
   multiscatter switched for that material alone, deferred's environment
   method (split-sum / SH against Monte Carlo) and area method (LTC
   against Monte Carlo), and the subsurface method, each between the chosen
   configuration and the one with that feature changed, both against the
   reference.  Renders made during the search are reused; the others are
   counted (``note_renders``).

Each candidate is rendered once cold with its recorded ``seed`` (its
errors: relMSE and LDR-FLIP, :mod:`shading.tools.bench.metrics`) and
``repeats`` times warm (its time: the median, synchronised).  Re-rendering
``integrator`` at ``spp`` with that seed on the scene as recommended
(``scene_changes``) gives the same image, so the same errors.

Errors a user can fix raise :class:`RecommendError` (one line): a missing
scene, a bad tolerance, a tolerance no candidate reaches (naming the one
that came closest).  Ctrl-C during the search keeps what was measured.
"""
from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import os
import statistics
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import render
from .bench import metrics
from .bench import registry as reg

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: Default film width when no resolution is given (the height follows the
#: scene's aspect ratio): small, so that a recommendation on 2 cores takes
#: about a minute; errors are per pixel means, so they change little with
#: size, while the time ranking is that of a small frame.
DEFAULT_WIDTH = 128

#: Reference samples per pixel: at 128x128 the reference noise (relMSE of
#: 1 spp / 512 on cornell_pbr, ~5e-4) is 20x below the default relMSE
#: tolerance and its FLIP against a 4x longer render is ~0.01.
DEFAULT_REF_SPP = 512

#: Reference passes of this many spp (a progress tick each; the even and
#: odd passes are kept apart to measure the reference's own noise).
REF_PASS_SPP = 64

#: The reference keeps doubling its spp (up to :data:`MAX_REF_SPP`) while
#: the error between its even and odd halves exceeds this fraction of the
#: tolerance: a candidate's measured error is its own plus the reference's
#: noise, so a noisy reference would hide a candidate that meets the
#: tolerance (lights_showcase at 512 spp: FLIP 0.086 at 256 spp).
REF_NOISE_FRACTION = 0.5

#: Upper limit of the reference's spp (about 20 s at 128x96 on 2 cores).
MAX_REF_SPP = 4096

#: Base seed of the reference passes (never used by a candidate).
REF_SEED = 20_000

#: Seed of each candidate's measured image (its warm timing renders use
#: the following seeds).
CANDIDATE_SEED = 1

#: Default tolerances: the bench's (shading.tools.bench.metrics).
DEFAULT_TOL = metrics.DEFAULT_TOL

#: A pbr metal (metallic > 0) rougher than this gets its multiscatter
#: measured: the bench's rough-metal group (REPORT.md) shows single
#: scattering within FLIP 0.05 of the random walk at roughness 0.2 and not
#: at 0.35, so from above 0.2 the answer is measured, not assumed.
ROUGH_METAL_MIN = 0.2

#: A greedy step must lower the error by this fraction to count (below it
#: the difference is within the noise of one render).
MIN_GAIN = 0.02

#: path_ref ladder: spp doubling from 1 to this.
MAX_PATH_SPP = 256

#: The path_ref ladder stops when doubling the spp lowers the error by
#: less than this fraction (a biased model at its floor).
LADDER_MIN_GAIN = 0.05

#: Camera spp options of deferred (its primary hits: antialiasing).
DEFERRED_SPP = (1, 2, 4, 8)

#: Which deferred parameters each part owns (a front option from the bench
#: carries its method's other settings, e.g. area methods set shadows:
#: only the part's own keys are kept, so parts combine without conflict).
PART_KEYS = {
    "environment": ("ibl_diffuse", "ibl_specular", "sh_order", "irradiance_res",
                    "prefilter_res", "env_samples"),
    "area": ("area", "ltc_size", "area_samples"),
    "shadows": ("shadows", "shadow_map_res", "pcf_kernel"),
    "ao": ("ao", "ao_samples", "ao_slices", "ao_radius"),
    "sss": ("sss", "sss_taps", "sss_lut_size"),
    "frequency": ("shading",),
}

#: Bench family of each part (the subsurface part reads the bench's
#: "subsurface" family: deferred_sss_none / _preintegrated / _screen_space).
PART_FAMILY = {"environment": reg.IBL, "area": reg.AREA, "shadows": reg.SHADOWS,
               "ao": reg.AO, "sss": reg.SUBSURFACE, "frequency": reg.FREQUENCY}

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
}

#: Size of each built-in part's whole option space where the bench's
#: registry has no family for it.
BUILTIN_ALL_OPTIONS = {"sss": 3, "frequency": 3}


class RecommendError(ValueError):
    """A recommendation that cannot be made as asked; one line."""

    def __init__(self, message: str, result: Optional[dict] = None):
        super().__init__(message)
        self.result = result


# ---------------------------------------------------------------------------
# The scene: its source, rebuilt with pbr's multiscatter switched
# ---------------------------------------------------------------------------

def _copy(d):
    """A copy of a scene dict's nesting (dicts and lists); leaves (Mitsuba
    transforms, which do not pickle) shared."""
    if isinstance(d, dict):
        return {k: _copy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_copy(v) for v in d]
    return d


def _number(v) -> Optional[float]:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    if isinstance(v, dict) and isinstance(v.get("value"), (int, float)):
        return float(v["value"])
    return None


def _xml_value(el, defaults, cast):
    """``cast`` of an XML element's ``value``, a ``$name`` read from the
    file's ``<default>``s; None where it does not parse."""
    v = el.get("value", "")
    v = defaults.get(v[1:], v) if v.startswith("$") else v
    try:
        return cast(v)
    except ValueError:
        return None


@dataclass
class PbrMaterial:
    """One pbr BSDF of the scene (in the order of its source)."""
    label: str
    metallic: Optional[float]
    roughness: Optional[float]

    @property
    def rough_metal(self) -> bool:
        # unknown (textured) values are measured rather than assumed
        m_ok = self.metallic is None or self.metallic > 0.0
        r_ok = self.roughness is None or self.roughness > ROUGH_METAL_MIN
        return m_ok and r_ok


@dataclass
class SubsurfaceMaterial:
    """One ``subsurface`` BSDF of the scene's source (in source order)."""
    label: str
    method: str          # path_ref's transport inside: random_walk | burley


class SceneSource:
    """What the user named, able to load it again with ``pbr``'s
    ``multiscatter`` set per material and ``subsurface``'s ``method`` set
    for every subsurface material (structural options: the scene is
    rebuilt).  ``ms`` is None (as declared), or a set of material indices
    with multiscatter on (every other pbr off); ``sss_method`` None (as
    declared) or a :data:`plugins.bsdfs.subsurface.METHODS` name."""

    def __init__(self, spec, resolution: Optional[Tuple[int, int]] = None):
        import mitsuba as mi
        self.spec = spec
        self.kind, self.dict, self.xml = None, None, None
        if spec is None:
            spec = self.spec = render._scenes_module().DEFAULT_SCENE
        if isinstance(spec, mi.Scene):
            self.kind = "scene"
        elif isinstance(spec, dict):
            self.kind, self.dict = "dict", _copy(spec)
        elif render.is_scene_file(spec):
            path = str(spec)
            if not os.path.isfile(path):
                raise RecommendError("scene file not found: %s" % path)
            if render.is_gltf(path):
                self.kind = "gltf"
            else:
                self.kind = "xml"
                try:
                    self.xml = ET.parse(path)
                except ET.ParseError as e:
                    raise RecommendError("cannot parse scene %s: %s" % (path, e)) from None
        elif isinstance(spec, str):
            names = render.scene_names()
            if spec not in names:
                raise RecommendError("no scene file or scene named %r (scenes: %s)"
                                     % (spec, ", ".join(names)))
            self.kind = "builder"
        else:
            raise RecommendError("a scene is a name, an XML or glTF path or a dict, got %s"
                                 % type(spec).__name__)
        probe = self.load(None, resolution)
        if resolution is None:
            w, h = probe.sensors()[0].film().size()
            resolution = (DEFAULT_WIDTH, max(1, int(round(DEFAULT_WIDTH * h / w))))
        self.resolution = render.check_resolution(resolution)
        self.materials = self._materials()
        self.subsurface = self._subsurface_materials()

    # -- content key of the reference cache
    def content_key(self) -> Optional[str]:
        if self.kind == "scene":
            return None
        if self.kind in ("xml", "gltf"):
            with open(str(self.spec), "rb") as f:
                return "%s:%s" % (self.kind, hashlib.sha256(f.read()).hexdigest())
        if self.kind == "dict":
            return "dict:" + hashlib.sha256(repr(self.dict).encode()).hexdigest()
        return "builder:" + self.spec

    # -- the pbr materials, in source order
    def _pbr_nodes_dict(self, d: dict, kind: str = "pbr"):
        out = []

        def walk(node, path):
            if isinstance(node, dict):
                if node.get("type") == kind:
                    out.append((node, node.get("id") or ".".join(path) or kind))
                for k, v in node.items():
                    walk(v, path + [str(k)])
        walk(d, [])
        return out

    def _pbr_nodes_xml(self, root, kind: str = "pbr"):
        parents = {c: p for p in root.iter() for c in p}
        out = []
        for el in root.iter("bsdf"):
            if el.get("type") != kind:
                continue
            label, p = el.get("id"), parents.get(el)
            while label is None and p is not None:
                label, p = (p.get("id") if p.tag == "shape" else None), parents.get(p)
            out.append((el, label or "%s_%d" % (kind, len(out))))
        return out

    def _subsurface_materials(self) -> List[SubsurfaceMaterial]:
        """The subsurface BSDFs of the source (a loaded mi.Scene: none
        switchable, so none listed; glTF has no subsurface material)."""
        if self.kind == "xml":
            out = []
            for el, label in self._pbr_nodes_xml(self.xml.getroot(), "subsurface"):
                m = [c.get("value") for c in el if c.get("name") == "method"]
                out.append(SubsurfaceMaterial(label, m[0] if m else "random_walk"))
            return out
        if self.kind in ("dict", "builder"):
            d = self._source_dict(self.resolution)
            return [SubsurfaceMaterial(label, str(n.get("method", "random_walk")))
                    for n, label in self._pbr_nodes_dict(d, "subsurface")]
        return []

    def declared_max_depth(self) -> Optional[int]:
        """The max_depth the source's integrator declares (XML or dict), for
        integrators that do not expose it on the loaded object (Mitsuba's
        own path)."""
        if self.kind == "xml":
            defaults = render.xml_defaults(str(self.spec))
            for integ in self.xml.getroot().iter("integrator"):
                for c in integ:
                    if c.get("name") == "max_depth":
                        return _xml_value(c, defaults, int)
        if self.kind == "dict":
            integ = self.dict.get("integrator")
            if isinstance(integ, dict) and isinstance(integ.get("max_depth"), int):
                return int(integ["max_depth"])
        return None

    def _source_dict(self, resolution):
        import inspect
        if self.kind == "dict":
            return _copy(self.dict)
        if self.kind == "gltf":
            from . import gltf
            try:
                return gltf.load_gltf(str(self.spec), resolution=resolution)
            except gltf.GltfError as e:
                raise RecommendError(str(e)) from None
        builder = render._scenes_module().builder(self.spec)
        kw = {"res": tuple(resolution)} if (resolution is not None and "res" in
                                            inspect.signature(builder).parameters) else {}
        return builder(**kw)

    def _materials(self) -> List[PbrMaterial]:
        if self.kind == "scene":
            return []
        if self.kind == "xml":
            defaults = render.xml_defaults(str(self.spec))

            def value(el, name):
                for c in el:
                    if c.get("name") == name and c.tag == "float":
                        return _xml_value(c, defaults, float)
                return 0.0 if name == "metallic" else 0.5  # pbr's defaults
            return [PbrMaterial(label, value(el, "metallic"), value(el, "roughness"))
                    for el, label in self._pbr_nodes_xml(self.xml.getroot())]
        d = self._source_dict(self.resolution)
        return [PbrMaterial(label, _number(n.get("metallic", 0.0)),
                            _number(n.get("roughness", 0.5)))
                for n, label in self._pbr_nodes_dict(d)]

    def load(self, ms=None, resolution=None, sss_method: Optional[str] = None):
        """The ``mi.Scene`` at ``resolution`` (default: the source's),
        multiscatter on for the pbr materials of index in ``ms``, every
        subsurface material's ``method`` set to ``sss_method``."""
        import mitsuba as mi
        resolution = resolution or getattr(self, "resolution", None)
        if self.kind == "scene":
            return render.set_film_and_sampler(self.spec, resolution)
        if self.kind == "xml":
            if ms is None and sss_method is None:
                return render.load_scene(str(self.spec), resolution=resolution)
            tree = copy.deepcopy(self.xml)
            if ms is not None:
                for i, (el, _) in enumerate(self._pbr_nodes_xml(tree.getroot())):
                    for c in [c for c in el if c.get("name") == "multiscatter"]:
                        el.remove(c)
                    ET.SubElement(el, "boolean", name="multiscatter",
                                  value="true" if i in ms else "false")
            if sss_method is not None:
                for el, _ in self._pbr_nodes_xml(tree.getroot(), "subsurface"):
                    for c in [c for c in el if c.get("name") == "method"]:
                        el.remove(c)
                    ET.SubElement(el, "string", name="method", value=sss_method)
            folder = os.path.dirname(os.path.abspath(str(self.spec)))
            resolver = mi.Thread.thread().file_resolver()
            if folder not in [str(p) for p in resolver]:
                resolver.prepend(folder)
            with tempfile.TemporaryDirectory() as tmp:
                path = os.path.join(tmp, os.path.basename(str(self.spec)))
                tree.write(path)
                return render.load_scene(path, resolution=resolution)
        d = self._source_dict(resolution)
        if ms is not None:
            for i, (node, _) in enumerate(self._pbr_nodes_dict(d)):
                node["multiscatter"] = i in ms
        if sss_method is not None:
            for node, _ in self._pbr_nodes_dict(d, "subsurface"):
                node["method"] = sss_method
        return render.load_scene(d, resolution=resolution)


def describe_scene(scene, declared_depth: Optional[int] = None) -> dict:
    """Which parts of the lighting the loaded ``scene`` has, how many of
    its (non-emitting) shapes are meshes (the shading frequency acts on
    them only) and how many are ``subsurface`` (identified as deferred
    does, by the attributes sss_sigma_t and albedo); its integrator's
    max_depth (else ``declared_depth``, else 8)."""
    env = area = punctual = 0
    for e in scene.emitters():
        if e.is_environment():
            env += 1
        elif e.get_shape() is not None:
            area += 1
        else:
            punctual += 1
    meshes = sum(1 for s in scene.shapes() if s.is_mesh() and not s.is_emitter())
    from plugins.bsdfs import describe as describe_material
    subsurface = sum(1 for s in scene.shapes()
                     if describe_material(s.bsdf())["model"] == "subsurface")
    integ = scene.integrator()
    depth = getattr(integ, "max_depth", None)
    if not (isinstance(depth, int) and depth > 0):
        depth = declared_depth if declared_depth and declared_depth > 0 else 8
    return {"environment": env, "area_lights": area, "punctual_lights": punctual,
            "meshes": meshes, "subsurface_shapes": subsurface, "max_depth": int(depth)}


# ---------------------------------------------------------------------------
# Pareto fronts per part
# ---------------------------------------------------------------------------

#: The Pareto front (the bench's: shading.tools.bench.metrics).
pareto_front = metrics.pareto_front


def _option(part: str, method: str, budget) -> dict:
    """The deferred settings of registry method ``method`` at ``budget``,
    restricted to the part's own keys."""
    if method == "none":
        return {"shadows": "none"}
    d, _ = reg.METHODS[method].build(None, {}, budget)
    integ = d["integrator"]
    return {k: v for k, v in integ.items() if k in PART_KEYS[part]}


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
        fam = PART_FAMILY[part]
        cells: Dict[Tuple[str, str], list] = {}
        for r in rows:
            if r.get("family") != fam or not str(r.get("method", "")).startswith("deferred"):
                continue
            if r["method"] not in reg.METHODS or not np.isfinite(r[metric]):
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
            options = list(BUILTIN_FRONTS[part])
            source = "built-in ordering (results.csv has no %s rows)" % fam
            total = BUILTIN_ALL_OPTIONS.get(part) or (
                sum(len(m.budgets) for m in reg.METHODS.values()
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


# ---------------------------------------------------------------------------
# Measuring one candidate
# ---------------------------------------------------------------------------

def _render(scene, integrator, spp: int, seed: int) -> np.ndarray:
    import drjit as dr
    import mitsuba as mi
    img = mi.render(scene, integrator=integrator, spp=int(spp), seed=int(seed))
    dr.eval(img)
    dr.sync_thread()
    return np.array(img, dtype=np.float32)


def render_candidate(scene, integrator_dict: dict, spp: int, seed: int = CANDIDATE_SEED):
    """The image a candidate gives (the recommended configuration re-rendered)."""
    import mitsuba as mi
    return _render(scene, mi.load_dict(dict(integrator_dict)), spp, seed)


def measure(scene, integrator_dict: dict, spp: int, reference: np.ndarray,
            repeats: int = 2, seed: int = CANDIDATE_SEED) -> dict:
    """Errors of the image at ``seed`` and the median warm time of
    ``repeats`` renders (seeds after ``seed``)."""
    import mitsuba as mi
    integ = mi.load_dict(dict(integrator_dict))
    t0 = time.perf_counter()
    img = _render(scene, integ, spp, seed)
    first = time.perf_counter() - t0
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        _render(scene, integ, spp, seed + 1 + r)
        times.append(time.perf_counter() - t0)
    timings = getattr(integ, "timings", None)
    return {"time_s": statistics.median(times) if times else first, "first_s": first,
            "precompute_s": float(timings()["precompute"]) if callable(timings) else 0.0,
            "flip": metrics.flip(img, reference), "relmse": metrics.relmse(img, reference),
            "seed": int(seed), "image": img}


# ---------------------------------------------------------------------------
# The reference
# ---------------------------------------------------------------------------

def default_cache_dir() -> str:
    return os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")),
                        "shading", "recommend")


def reference_noise(even: np.ndarray, odd: np.ndarray) -> dict:
    """FLIP and relMSE between the means of the reference's even and odd
    passes: two independent renders of half its samples each, whose
    difference is the reference's own noise (an upper estimate: each
    half has twice the variance of the whole)."""
    return {"flip": metrics.flip(even, odd), "relmse": metrics.relmse(even, odd)}


def reference_key(content: str, resolution: Tuple[int, int], integrator_dict: dict, ms,
                  variant: str, version: str) -> str:
    """The reference cache's key: the scene's content, the resolution, the
    reference integrator, the multiscatter switch, the Mitsuba variant (a
    cuda or scalar variant's float order and sampler differ from llvm's)
    and the code version (:func:`shading.tools.bench.run.code_version`)."""
    return hashlib.sha256(repr((content, tuple(resolution), sorted(integrator_dict.items()),
                                sorted(ms) if ms else None, str(variant), version)).encode()
                          ).hexdigest()[:20]


def load_reference(source: SceneSource, scene, integrator_dict: dict, ref_spp: int, ms,
                   cache_dir, tick=lambda n: None, noise_target: Optional[dict] = None,
                   max_ref_spp: Optional[int] = None):
    """The reference image (numpy) and how it was rendered.

    At least ``ref_spp`` samples in passes of :data:`REF_PASS_SPP`; while
    the noise between its even and odd passes (:func:`reference_noise`)
    exceeds ``noise_target`` ({metric: value}) the spp doubles, up to
    ``max_ref_spp``.  The cache keeps the pass sums, so a later call with
    a stricter target renders only the passes it adds."""
    import mitsuba as mi
    from .bench.run import code_version
    w, h = source.resolution
    max_ref_spp = max(int(ref_spp), int(max_ref_spp or ref_spp))
    info = {"integrator": dict(integrator_dict), "width": w, "height": h,
            "seed": REF_SEED, "pass_spp": REF_PASS_SPP,
            "multiscatter": "on for every pbr material" if ms else "as declared"}
    content = source.content_key()
    path = None
    info["variant"] = mi.variant()
    if content and cache_dir:
        key = reference_key(content, (w, h), integrator_dict, ms, mi.variant(), code_version())
        path = os.path.join(cache_dir, "%s-%dx%d.npz" % (key, w, h))
        info["key"] = key
    sums, passes, render_s, cached = [None, None], 0, 0.0, False
    if path and os.path.exists(path):
        z = np.load(path)
        sums, passes = [z["even"], z["odd"]], int(z["passes"])
        render_s, cached = float(z["render_s"]), True
    integ = None
    want = max(2, -(-int(ref_spp) // REF_PASS_SPP))
    limit = max(want, -(-max_ref_spp // REF_PASS_SPP))

    def noisy():
        if noise_target is None or passes < 2:
            return passes < 2
        n = reference_noise(sums[0] / -(-passes // 2), sums[1] / (passes // 2))
        return any(n[m] > v for m, v in noise_target.items())

    added = 0
    t0 = time.perf_counter()
    while passes < want or (noisy() and passes < limit):
        target = max(want, min(limit, 2 * passes)) if passes >= want else want
        while passes < target:
            if integ is None:
                integ = mi.load_dict(dict(integrator_dict))
            img = _render(scene, integ, REF_PASS_SPP, render.pass_seed(REF_SEED, passes))
            img = img[:, :, :3].astype(np.float64)
            k = passes % 2
            sums[k] = img if sums[k] is None else sums[k] + img
            passes += 1
            added += 1
            tick(1)
    render_s += time.perf_counter() - t0
    if added and path:
        os.makedirs(cache_dir, exist_ok=True)
        np.savez(path, even=sums[0], odd=sums[1], passes=passes, render_s=render_s)
    n_even, n_odd = -(-passes // 2), passes // 2
    image = ((sums[0] + sums[1]) / passes).astype(np.float32)
    noise = reference_noise(sums[0] / n_even, sums[1] / n_odd)
    info.update(spp=passes * REF_PASS_SPP, passes=passes, render_s=render_s,
                cached=cached and not added, passes_added=added,
                noise_flip=noise["flip"], noise_relmse=noise["relmse"],
                converged=not noisy() if noise_target else None,
                noise_target=noise_target)
    return image, info


# ---------------------------------------------------------------------------
# The search
# ---------------------------------------------------------------------------

@dataclass
class Search:
    source: SceneSource
    reference: np.ndarray
    metric: str
    tol: float
    time_budget: Optional[float]
    repeats: int
    bar: object
    max_depth: int
    scenes: Dict[object, object] = field(default_factory=dict)
    candidates: List[dict] = field(default_factory=list)
    #: renders made for the per-material notes only (errors, no timing)
    extras: List[dict] = field(default_factory=list)

    def scene(self, ms, sss_method: Optional[str] = None):
        key = (None if ms is None else frozenset(ms), sss_method)
        if key not in self.scenes:
            self.scenes[key] = self.source.load(ms, sss_method=sss_method)
        return self.scenes[key]

    def meets(self, c: dict) -> bool:
        return bool(np.isfinite(c[self.metric]) and c[self.metric] <= self.tol)

    def fits(self, c: dict) -> bool:
        return self.time_budget is None or c["time_s"] <= self.time_budget

    def done(self, c: dict) -> bool:
        """Whether the search along this line can stop at ``c``."""
        if self.time_budget is not None:
            return not self.fits(c)
        return self.meets(c)

    def _measure(self, ms, sss_method, integrator, spp, repeats, seed) -> dict:
        try:
            return measure(self.scene(ms, sss_method), integrator, spp, self.reference,
                           repeats, seed)
        except (RuntimeError, TypeError, ValueError) as e:
            # an integrator that cannot render this scene (e.g. deferred on
            # a light type it does not model): kept as a failed candidate
            return {"time_s": math.inf, "first_s": math.inf, "precompute_s": 0.0,
                    "flip": math.inf, "relmse": math.inf, "seed": int(seed), "image": None,
                    "error": _root_cause(e)}

    def _record(self, label, integrator, spp, ms_label, ms, config, sss_method, repeats,
                seed) -> dict:
        """One configuration rendered and measured: its settings and errors."""
        m = self._measure(ms, sss_method, integrator, spp, repeats, seed)
        return dict(label=label, integrator=dict(integrator), spp=int(spp),
                    multiscatter=ms_label, ms=ms, config=config, sss_method=sss_method, **m)

    def bound(self) -> Optional[float]:
        """The frame time of the fastest candidate within the tolerance so
        far (None with a time budget or before one is found): a candidate
        slower than it cannot be chosen."""
        if self.time_budget is not None:
            return None
        times = [c["time_s"] for c in self.candidates if c["meets"]]
        return min(times) if times else None

    def find(self, label: str) -> Optional[dict]:
        """A candidate or note render already made under ``label``."""
        for c in self.candidates + self.extras:
            if c["label"] == label:
                return c
        return None

    def run(self, label: str, integrator: dict, spp: int, ms_label: str, ms, config=None,
            sss_method: Optional[str] = None):
        for c in self.candidates:  # a configuration is rendered once
            if c["label"] == label:
                return c
        self.bar.set_description(label[:60])
        c = self._record(label, integrator, spp, ms_label, ms, config, sss_method,
                         self.repeats, CANDIDATE_SEED)
        c["meets"] = self.meets(c)
        self.candidates.append(c)
        self.bar.update(1)
        return c

    def extra(self, label: str, integrator: dict, spp: int, ms_label: str, ms, config=None,
              sss_method: Optional[str] = None, seed: int = CANDIDATE_SEED):
        """A render for the notes (reused if made already): its image and
        errors, no warm timing; counted in ``extras``."""
        c = self.find(label)
        if c is not None:
            return c
        self.bar.set_description(("note " + label)[:60])
        c = self._record(label, integrator, spp, ms_label, ms, config, sss_method, 0, seed)
        self.extras.append(c)
        self.bar.update(1)
        return c


def _root_cause(e: BaseException) -> str:
    """The innermost cause of ``e`` (Dr.Jit wraps a plugin's error in its
    own), on one line."""
    while e.__cause__ is not None:
        e = e.__cause__
    return render.one_line(e)


def _ms_options(source: SceneSource) -> List[Tuple[str, object]]:
    """(label, ms set) per multiscatter setting to try; [] if not varied."""
    n = len(source.materials)
    if not any(m.rough_metal for m in source.materials) or source.kind == "scene":
        return []
    return [("off", set()), ("on", set(range(n)))]


def _deferred_label(config: dict) -> str:
    parts = []
    for part, s in config.items():
        if part in ("spp", "multiscatter") or (part == "frequency" and s == {"shading": "phong"}):
            continue   # phong, the default shading frequency, is not named
        parts.append("%s=%s" % (part, ",".join("%s" % v for v in s.values())))
    return "deferred " + " ".join(parts + ["spp=%d" % config["spp"]]
                                  + (["ms=%s" % config["multiscatter"]]
                                     if "multiscatter" in config else []))


def search_deferred(S: Search, fronts: Dict[str, dict], ms_opts) -> None:
    """Greedy: from the cheapest option of every part, one part a step up
    its front per round (the other parts kept), keeping the step that
    lowers the error most by at least :data:`MIN_GAIN`; a part whose step
    gains nothing is probed one option further the next round, until every
    part's front is exhausted or a candidate meets the tolerance (with a
    time budget: until every step is over it)."""
    axes = {p: f["options"] for p, f in fronts.items()}
    axes["spp"] = list(DEFERRED_SPP)
    if ms_opts:
        axes["multiscatter"] = ms_opts
    index = {p: 0 for p in axes}

    def measure_at(idx):
        config = {p: axes[p][i][0] if p == "multiscatter" else axes[p][i]
                  for p, i in idx.items()}
        ms = axes["multiscatter"][idx["multiscatter"]] if "multiscatter" in idx else (None, None)
        return S.run(_deferred_label(config), _deferred_settings(config), config["spp"],
                     ms[0] or "as declared", ms[1], config)

    def beaten(c):
        # slower than a candidate already within tolerance (path_ref's ladder
        # runs first): it cannot be chosen, nor can any step up from it (the
        # options of a front are ordered by cost)
        bound = getattr(S, "bound", lambda: None)()
        return bound is not None and c["time_s"] >= bound

    current = measure_at(index)
    if current.get("error"):
        return          # deferred cannot render this scene: nothing to step from
    # per part, how far up its front the next probe looks: a part whose next
    # option gains nothing (a plateau of near-equal options on the front)
    # looks one further the next round instead of being given up
    reach = {p: 1 for p in axes}
    blocked = set()     # parts whose next option is already beaten
    while not S.done(current) and not beaten(current):
        steps = []
        for p in axes:
            if p not in blocked and index[p] + reach[p] < len(axes[p]):
                idx = dict(index, **{p: index[p] + reach[p]})
                steps.append((p, idx, measure_at(idx)))
        if not steps:
            return
        if S.time_budget is None and any(S.meets(c) for _, _, c in steps):
            return
        blocked |= {p for p, _, c in steps if beaten(c)}
        gaining = [(p, i, c) for p, i, c in steps if S.fits(c) and not beaten(c)
                   and c[S.metric] < current[S.metric] * (1.0 - MIN_GAIN)]
        if not gaining:
            for p, _, _ in steps:
                reach[p] += 1
            continue
        p, idx, best = min(gaining, key=lambda pic: (pic[2][S.metric], pic[2]["time_s"]))
        index, current = idx, best
        reach = {q: 1 for q in axes}


def _sss_methods(source: SceneSource) -> List[Optional[str]]:
    """path_ref's subsurface transport per ladder: as declared (None), and
    the Christensen-Burley profile for every subsurface material where one
    of them declares the random walk (the profile is a model, the walk the
    reference's transport: its error is measured, not assumed)."""
    if any(m.method != "burley" for m in source.subsurface):
        return [None, "burley"]
    return [None]


def _path_label(spp: int, ms_label: str, sss_method: Optional[str]) -> str:
    return "path_ref spp=%d ms=%s%s" % (spp, ms_label,
                                         " sss=%s" % sss_method if sss_method else "")


def search_path(S: Search, ms_opts, sss_methods=(None,)) -> None:
    """path_ref at doubling spp per multiscatter setting; where the scene
    has subsurface materials, one more ladder with ``method = burley``
    (at the reference's multiscatter setting)."""
    integ = {"type": "path_ref", "max_depth": S.max_depth}
    ladders = [(ms_label, ms, None) for ms_label, ms in (ms_opts or [("as declared", None)])]
    ref_ms = ladders[-1]
    ladders += [(ref_ms[0], ref_ms[1], m) for m in sss_methods if m is not None]
    for ms_label, ms, sss_method in ladders:
        prev, spp = None, 1
        while spp <= MAX_PATH_SPP:
            c = S.run(_path_label(spp, ms_label, sss_method), integ, spp, ms_label, ms,
                      sss_method=sss_method)
            if c.get("error") or S.done(c):
                break
            if prev is not None and not c[S.metric] < prev[S.metric] * (1 - LADDER_MIN_GAIN):
                break
            prev, spp = c, spp * 2


def _rank(S: Search) -> List[dict]:
    def key(c):
        if S.time_budget is not None:
            return (not S.fits(c), c[S.metric] if np.isfinite(c[S.metric]) else math.inf)
        return (not c["meets"], c["time_s"] if c["meets"] else c[S.metric])
    return sorted(S.candidates, key=key)


# ---------------------------------------------------------------------------
# Per-material notes: each feature measured on one material's pixels
# ---------------------------------------------------------------------------

#: Camera rays per pixel side of the material masks (4 x 4 stratified
#: positions: a pixel's weight for a material is the fraction of its
#: footprint that material covers, as the box-filtered image mixes them).
MASK_SUBSAMPLES = 4

#: A material covering less than this many pixels (summed weights) gets no
#: note: its mean error would be that of one or two pixels.
MASK_MIN_PIXELS = 4.0


def _user_id(name: str) -> bool:
    return bool(name) and name != "bsdf" and not name.startswith("_unnamed")


def material_masks(scene, subsamples: int = MASK_SUBSAMPLES):
    """Per shape and per material (shapes sharing one BSDF), the fraction of
    each pixel's footprint it covers, by ray casting the camera's rays
    (``subsamples``^2 stratified positions per pixel, the film's own
    mapping of ``sensor.sample_ray``) and comparing ``si.shape`` with each
    shape.  Returns ``(shape_weights, materials)``: a list of (H, W) arrays
    in ``scene.shapes()`` order, and a list of dicts (label, model, shapes,
    weight, pixels, and pbr's mean metallic and roughness on its hits);
    emitting shapes and materials below :data:`MASK_MIN_PIXELS` are left
    out of the materials."""
    import drjit as dr
    import mitsuba as mi
    from plugins.bsdfs import describe as describe_material
    sensor = scene.sensors()[0]
    w, h = (int(v) for v in sensor.film().crop_size())
    n = int(subsamples)
    idx = dr.arange(mi.UInt32, w * h * n * n)
    pix, sub = idx // (n * n), idx % (n * n)
    u = (mi.Float(pix % w) + (mi.Float(sub % n) + 0.5) / n) / w
    v = (mi.Float(pix // w) + (mi.Float(sub // n) + 0.5) / n) / h
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(u, v), mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    valid = si.is_valid()
    shapes = list(scene.shapes())
    weights, hits = [], []
    for sh in shapes:
        hit = valid & (si.shape == mi.ShapePtr(sh))
        hits.append(hit)
        weights.append(np.array(mi.Float(hit), dtype=np.float64).reshape(h, w, n * n).mean(-1))
    groups: Dict[int, dict] = {}
    bsdfs = [sh.bsdf() for sh in shapes]      # held, so that id() stays unique
    for j, (sh, b) in enumerate(zip(shapes, bsdfs)):
        if b is None or sh.is_emitter():
            continue
        g = groups.setdefault(id(b), {"bsdf": b, "shapes": [], "index": []})
        g["shapes"].append(sh.id() or "shape%d" % j)
        g["index"].append(j)
    out, labels = [], set()
    for g in groups.values():
        b = g["bsdf"]
        weight = sum(weights[j] for j in g["index"])
        if weight.sum() < MASK_MIN_PIXELS:
            continue
        model = describe_material(b)["model"]
        if model == "other":
            model = b.class_name() if hasattr(b, "class_name") else type(b).__name__
        label = b.id() if _user_id(b.id()) else "+".join(g["shapes"])
        while label in labels:
            label += "'"
        labels.add(label)
        m = {"label": label, "model": model, "shapes": g["shapes"], "index": g["index"],
             "weight": weight, "pixels": float(weight.sum())}
        if model == "pbr":
            hit = hits[g["index"][0]]
            for j in g["index"][1:]:
                hit = hit | hits[j]
            mask = np.array(hit, dtype=bool)
            for attr in ("metallic", "roughness"):
                try:
                    val = np.array(b.eval_attribute_1(attr, si, hit), dtype=np.float64)
                    m[attr] = round(float(val[mask].mean()), 3) if mask.any() else None
                except Exception:     # textured or unreadable: not named
                    m[attr] = None
        out.append(m)
    return weights, out


def _error_map(metric: str, image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-pixel error whose mean is :func:`metrics.flip` (FLIP's error
    map) or :func:`metrics.relmse` (the mean over channels of
    (x - r)^2 / (r^2 + eps)); inf where the image is not finite."""
    x = np.asarray(image, dtype=np.float64)[:, :, :3]
    r = np.asarray(reference, dtype=np.float64)[:, :, :3]
    if metric == "flip":
        import flip_evaluator as fl
        ref = np.ascontiguousarray(metrics.to_ldr_srgb(r))
        test = np.ascontiguousarray(metrics.to_ldr_srgb(x))
        err, _, _ = fl.evaluate(ref, test, "LDR", inputsRGB=True, applyMagma=False,
                                computeMeanError=True)
        err = np.asarray(err, dtype=np.float64)
        return err.reshape(err.shape[0], err.shape[1], -1)[:, :, 0]
    e = ((x - r) ** 2 / (r * r + metrics.RELMSE_EPS)).mean(-1)
    return np.where(np.all(np.isfinite(x), -1), e, np.inf)


def masked_error(metric: str, image: np.ndarray, reference: np.ndarray,
                 weight: np.ndarray) -> float:
    """``metric`` on the pixels of ``weight`` (the weighted mean of its
    error map; FLIP is evaluated on the whole image, so a material's
    neighbours enter through FLIP's filters as a viewer sees them)."""
    e = _error_map(metric, image, reference)
    return float(np.sum(e * weight) / max(float(np.sum(weight)), 1e-12))


def _ms_text(m: dict) -> str:
    bits = ["%s %s" % (k, m[k]) for k in ("metallic", "roughness") if m.get(k) is not None]
    return "%s (%s%s)" % (m["label"], m["model"], ", " + ", ".join(bits) if bits else "")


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


#: A feature's change of a material's error counts in a note when it
#: exceeds this fraction of the tolerance (and MIN_GAIN of the error): a
#: smaller one is within the two renders' noise difference and invisible.
NOTE_MIN_CHANGE = 0.1


def _changes(worse: float, better: float, tol: float) -> bool:
    """Whether ``better`` is lower than ``worse`` by a change that counts."""
    return better < worse * (1.0 - MIN_GAIN) and worse - better > NOTE_MIN_CHANGE * tol


#: Samples of the Monte Carlo alternative a note prefers when none was
#: rendered in the search (the built-in fronts' middle rung).
NOTE_MC_SAMPLES = 16


def _alternative(S: Search, part: str, chosen_opt: dict, options: List[dict],
                 config: dict) -> Optional[dict]:
    """The option of ``part`` a note compares with: Monte Carlo where the
    chosen one approximates (one already rendered with the rest of the
    configuration if any, the most samples first), else the part's
    cheapest approximation."""
    exact = _is_exact(part, chosen_opt)
    alts = [o for o in options if _is_exact(part, o) != exact and o != chosen_opt]
    if not alts:   # the front dropped them (dominated on the bench): the built-in ones
        alts = [o for o in (_option(part, *mb) for mb in BUILTIN_FRONTS[part])
                if _is_exact(part, o) != exact]
    if not alts:
        return None
    if exact:
        return alts[0]
    rendered = [o for o in alts if S.find(_deferred_label(dict(config, **{part: o})))]
    if rendered:
        return rendered[-1]
    key = "env_samples" if part == "environment" else "area_samples"
    return min(alts, key=lambda o: abs(math.log(max(1, o.get(key, NOTE_MC_SAMPLES))
                                                / NOTE_MC_SAMPLES)))


def _structural(bsdf):
    """The structural options a rebuilt scene switches: pbr's config
    (multiscatter) and subsurface's method (None elsewhere)."""
    if bsdf is None:
        return None
    from plugins.bsdfs import describe as describe_material
    d = describe_material(bsdf)
    return (repr(d.get("config")), d.get("method"))


def material_notes(S: Search, chosen: dict, fronts: Dict[str, dict]) -> Tuple[List[dict], dict]:
    """Per material (shapes sharing a BSDF, seen by the camera), which model
    features the scene needs, each measured on that material's pixels only
    (:func:`material_masks`, :func:`masked_error`):

    - ``multiscatter`` (pbr rough metals): the chosen configuration against
      the same one with that material's multiscatter switched (its mask:
      the shapes whose BSDF the switch changed);
    - ``environment`` / ``area`` (deferred): the chosen method against
      Monte Carlo (or, when Monte Carlo was chosen, the cheapest
      approximation), the rest of the configuration kept;
    - ``sss`` (subsurface materials): deferred's other ``sss`` methods, or
      path_ref's other subsurface transport (walk / Burley profile).

    Each render that the search made already is reused (same label, same
    seed); the others are rendered once at the chosen seed, without timing.
    Returns (notes, {"renders": extra renders, "reused": reused ones})."""
    metric, tol = S.metric, S.tol
    scene = S.scene(chosen.get("ms"), chosen.get("sss_method"))
    shape_w, mats = material_masks(scene)
    ref = S.reference
    notes = []
    n_before = len(S.extras)
    reused = set()

    def get(label, *a, **k):
        c = S.find(label)
        if c is not None:
            if c is not chosen:
                reused.add(label)
            return c
        return S.extra(label, *a, seed=chosen["seed"], **k)

    def get_deferred(cfg):
        """dbase's deferred configuration with ``cfg``'s options."""
        return get(_deferred_label(cfg), _deferred_settings(cfg), dbase["spp"],
                   dbase["multiscatter"], dbase.get("ms"), cfg)

    def err(c, weight):
        if c.get("image") is None:      # a failed render
            return math.inf
        return masked_error(metric, c["image"], ref, weight)

    e_chosen = {m["label"]: err(chosen, m["weight"]) for m in mats}

    # -- multiscatter, per rough-metal pbr material of the source
    if chosen["multiscatter"] in ("on", "off"):
        n = len(S.source.materials)
        on = chosen["multiscatter"] == "on"
        base_str = [_structural(sh.bsdf()) for sh in scene.shapes()]
        for i, pm in enumerate(S.source.materials):
            if not pm.rough_metal:
                continue
            ms = set(range(n)) - {i} if on else {i}
            alt_scene = S.scene(ms, chosen.get("sss_method"))
            changed = [j for j, sh in enumerate(alt_scene.shapes())
                       if j < len(base_str) and _structural(sh.bsdf()) != base_str[j]]
            weight = sum((shape_w[j] for j in changed), np.zeros_like(shape_w[0])) \
                if shape_w else None
            if weight is None or weight.sum() < MASK_MIN_PIXELS:
                continue
            S.bar.set_description("note multiscatter %s" % pm.label)
            c = get("%s [multiscatter %s on %s]" % (chosen["label"], "off" if on else "on",
                                                     pm.label),
                    chosen["integrator"], chosen["spp"], chosen["multiscatter"], ms,
                    chosen.get("config"), sss_method=chosen.get("sss_method"))
            if c.get("error"):
                continue
            e_c, e_s = err(chosen, weight), err(c, weight)
            diff = masked_error(metric, c["image"], chosen["image"], weight)
            if on:
                keep = e_s > tol and _changes(e_s, e_c, tol)
                text = ("%s (metallic %s, roughness %s): multiscatter changes %s on its pixels "
                        "by %.3g (%.3g with it, %.3g without): %s" % (
                            pm.label, pm.metallic, pm.roughness, metric, e_s - e_c, e_c, e_s,
                            "keep it" if keep else "drop it (within tolerance without)"
                            if e_s <= tol else "drop it (no gain)"))
            else:
                keep = e_c > tol and _changes(e_c, e_s, tol)
                text = ("%s (metallic %s, roughness %s): multiscatter would change %s on its "
                        "pixels by %+.3g (%.3g without, %.3g with): %s" % (
                            pm.label, pm.metallic, pm.roughness, metric, e_s - e_c, e_c, e_s,
                            "needs it (over the tolerance without)" if keep else
                            "not needed (single scattering is within tolerance)"
                            if e_c <= tol else "not needed (it does not lower the error)"))
            notes.append({"material": pm.label, "metallic": pm.metallic,
                          "roughness": pm.roughness, "feature": "multiscatter", "keep": keep,
                          "chosen": "on" if on else "off", "error_chosen": e_c,
                          "error_switched": e_s, "delta": e_s - e_c, "difference": diff,
                          "pixels": float(weight.sum()), "text": text})

    # -- deferred's environment and area methods, per material: of the chosen
    # configuration, or (path_ref chosen) of deferred's most accurate one
    deferred = chosen["integrator"].get("type") == "deferred" and chosen.get("config")
    dbase = chosen if deferred else min(
        (c for c in S.candidates if c["integrator"].get("type") == "deferred"
         and np.isfinite(c[metric])), key=lambda c: c[metric], default=None)
    e_base = e_chosen if dbase is chosen else (
        {m["label"]: err(dbase, m["weight"]) for m in mats} if dbase is not None else {})
    prefix = "" if dbase is chosen else "deferred's most accurate candidate: "
    for part in ("environment", "area"):
        if dbase is None or part not in (dbase.get("config") or {}):
            continue
        opt = dbase["config"][part]
        alt = _alternative(S, part, opt, fronts[part]["options"], dbase["config"])
        if alt is None:
            continue
        c = get_deferred(dict(dbase["config"], **{part: alt}))
        if c.get("error"):
            continue
        exact = _is_exact(part, opt)
        for m in mats:
            e_c, e_a = e_base[m["label"]], err(c, m["weight"])
            diff = masked_error(metric, c["image"], dbase["image"], m["weight"])
            approx_err, exact_err = (e_a, e_c) if exact else (e_c, e_a)
            approx_txt, exact_txt = ((_method_text(part, alt), _method_text(part, opt))
                                     if exact else (_method_text(part, opt),
                                                    _method_text(part, alt)))
            needs = approx_err > tol and _changes(approx_err, exact_err, tol)
            if not needs and approx_err <= tol:
                verdict = "%s is within tolerance" % approx_txt
            elif not needs:
                verdict = ("over the tolerance with either (the error is elsewhere: other "
                           "parts, indirect light)")
            else:
                verdict = "needs %s" % exact_txt
            text = ("%s%s: %s %s: %s %.3g on its pixels, %s %.3g (the two differ by %.3g): %s" % (
                prefix, _ms_text(m), part, "light" if part == "area" else "lighting", approx_txt,
                approx_err, exact_txt, exact_err, diff, verdict))
            notes.append({"material": m["label"], "model": m["model"],
                          "metallic": m.get("metallic"), "roughness": m.get("roughness"),
                          "feature": part, "of": "chosen" if dbase is chosen else dbase["label"],
                          "chosen": _method_text(part, opt),
                          "switched": _method_text(part, alt), "keep": bool(exact and needs),
                          "needs_exact": bool(needs), "error_chosen": e_c,
                          "error_switched": e_a, "delta": e_a - e_c, "difference": diff,
                          "pixels": m["pixels"], "text": text})

    # -- subsurface: deferred's sss methods / path_ref's transport
    sss_mats = [m for m in mats if m["model"] == "subsurface"]
    groups = []                   # (prefix, base candidate, [(name, candidate)])
    if sss_mats and dbase is not None and "sss" in (dbase.get("config") or {}):
        variants = []
        for o in fronts["sss"]["options"]:
            c = dbase if o == dbase["config"]["sss"] else get_deferred(
                dict(dbase["config"], sss=o))
            knobs = ", ".join("%s %s" % (k, v) for k, v in o.items()
                              if k != "sss" and not (o["sss"] == "none" and k == "sss_taps"))
            variants.append(("sss=%s%s" % (o["sss"], " (%s)" % knobs if knobs else ""), c))
        groups.append((prefix, dbase, variants))
    if sss_mats and chosen["integrator"].get("type") == "path_ref":
        declared, variants = chosen.get("sss_method"), []
        for method in ([None] + [x for x in _sss_methods(S.source) if x]):
            label = _path_label(chosen["spp"], chosen["multiscatter"], method)
            c = chosen if method == declared else get(
                label, chosen["integrator"], chosen["spp"], chosen["multiscatter"],
                chosen.get("ms"), chosen.get("config"), sss_method=method)
            variants.append(("method %s" % (method or "as declared"), c))
        groups.append(("", chosen, variants))
    for pre, base, variants in groups:
        for m in sss_mats:
            errs = [(name, err(c, m["weight"]), c is base) for name, c in variants
                    if not c.get("error")]
            mine = [e for e in errs if e[2]]
            if not mine:
                continue
            mine = mine[0]
            best = min(errs, key=lambda e: e[1])
            verdict = ("%s is within tolerance on its pixels" % mine[0] if mine[1] <= tol
                       else "over the tolerance on its pixels")
            if _changes(mine[1], best[1], tol):
                verdict += "; %s is more accurate here" % best[0]
            text = "%s%s: subsurface %s: %s" % (
                pre, _ms_text(m), ", ".join("%s %s %.3g%s" % (name, metric, e, " (chosen)"
                                                              if ch else "")
                                            for name, e, ch in errs), verdict)
            notes.append({"material": m["label"], "model": m["model"], "feature": "sss",
                          "of": "chosen" if base is chosen else base["label"],
                          "chosen": mine[0], "errors": {name: e for name, e, _ in errs},
                          "keep": mine[1] <= tol, "error_chosen": mine[1],
                          "pixels": m["pixels"], "text": text})
    used = {"renders": len(S.extras) - n_before, "reused": len(reused)}
    used["materials"] = [{"material": m["label"], "model": m["model"], "pixels": m["pixels"],
                          "shapes": m["shapes"], metric: e_chosen[m["label"]]} for m in mats]
    return notes, used


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return _json_safe(v.item())
    return v


def recommend(scene=None, flip: Optional[float] = None, relmse: Optional[float] = None,
              time_budget: Optional[float] = None, resolution=None,
              ref_spp: int = DEFAULT_REF_SPP, out: Optional[str] = None,
              progress: bool = True, cache_dir=None, bench_results: Optional[str] = None,
              repeats: int = 2, variant: Optional[str] = None,
              feature_checks: bool = True, max_ref_spp: Optional[int] = None) -> dict:
    """Measure candidate configurations of ``scene`` against a converged
    ``path_ref`` reference and return the recommendation (the dict written
    to ``out/recommendation.json`` when ``out`` is given).

    ``flip`` or ``relmse``: the tolerance (one of them; default FLIP 0.05).
    ``ref_spp``: the reference's least spp; it doubles up to ``max_ref_spp``
    (default :data:`MAX_REF_SPP`) while its own noise exceeds
    :data:`REF_NOISE_FRACTION` of the tolerance.
    ``time_budget`` (s per frame): pick the most accurate candidate within
    it instead.  ``resolution`` (W, H): default :data:`DEFAULT_WIDTH` wide at
    the scene's aspect.  ``cache_dir``: reference cache (None: the default
    under ~/.cache; False: none).  ``bench_results``: the bench's
    results.csv (default ``benchmarks/results.csv``; where it lacks a
    family, :data:`BUILTIN_FRONTS`).  Raises :class:`RecommendError` with
    one line."""
    import mitsuba as mi
    from tqdm import tqdm

    if flip is not None and relmse is not None:
        raise RecommendError("give one tolerance, flip or relmse, not both")
    metric = "relmse" if relmse is not None else "flip"
    tol = relmse if relmse is not None else (flip if flip is not None else DEFAULT_TOL["flip"])
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise RecommendError("%s tolerance must be a number > 0, got %r" % (metric, tol))
    if metric == "flip" and tol > 1:
        raise RecommendError("flip tolerance must be in (0, 1] (FLIP's range), got %g" % tol)
    if time_budget is not None and not (time_budget > 0):
        raise RecommendError("time_budget must be > 0 seconds, got %r" % (time_budget,))
    if int(ref_spp) < 1:
        raise RecommendError("ref_spp must be >= 1, got %r" % (ref_spp,))
    if max_ref_spp is not None and int(max_ref_spp) < 1:
        raise RecommendError("max_ref_spp must be >= 1, got %r" % (max_ref_spp,))
    if metric == "flip" and not metrics.flip_available():
        raise RecommendError("flip tolerance needs the flip-evaluator package; "
                             "use relmse or pip install flip-evaluator")
    import shading
    if variant is not None or not mi.variant():
        shading.set_variant(variant or "llvm_ad_rgb")
    else:
        shading.register()
    try:
        source = SceneSource(scene, resolution)
    except render.SceneError as e:
        raise RecommendError(str(e)) from None

    t_start = time.perf_counter()
    ms_opts = _ms_options(source)
    ms_ref = ms_opts[-1][1] if ms_opts else None
    base = source.load(None)
    has = describe_scene(base, source.declared_max_depth())
    parts = []
    if has["environment"]:
        parts += ["environment", "ao"]
    if has["area_lights"]:
        parts.append("area")
    if has["area_lights"] or has["punctual_lights"]:
        parts.append("shadows")
    if has["subsurface_shapes"]:
        parts.append("sss")
    if has["meshes"]:
        parts.append("frequency")
    sss_methods = _sss_methods(source)
    rows = read_bench(bench_results if bench_results is not None
                      else os.path.join(ROOT, "benchmarks", "results.csv"))
    fronts = part_fronts(parts, rows, metric)
    cache = default_cache_dir() if cache_dir is None else (cache_dir or None)
    ref_integ = {"type": "path_ref", "max_depth": has["max_depth"]}

    full = 1
    for p in parts:
        full *= fronts[p]["all_options"]
    full *= len(DEFERRED_SPP) * max(1, len(ms_opts))
    full += int(math.log2(MAX_PATH_SPP) + 1) * (max(1, len(ms_opts)) + len(sss_methods) - 1)

    bar = tqdm(total=None, desc="reference", unit="render", disable=not progress,
               dynamic_ncols=True)
    interrupted = False
    try:
        ref_scene = source.load(ms_ref) if ms_ref is not None else base
        reference, ref_info = load_reference(
            source, ref_scene, ref_integ, int(ref_spp), ms_ref, cache, tick=bar.update,
            noise_target={metric: REF_NOISE_FRACTION * float(tol)},
            max_ref_spp=max_ref_spp if max_ref_spp is not None else MAX_REF_SPP)
        S = Search(source, reference, metric, float(tol), time_budget, int(repeats), bar,
                   has["max_depth"])
        S.scenes[(None if ms_ref is None else frozenset(ms_ref), None)] = ref_scene
        try:
            # path_ref first: the fastest of its candidates within tolerance
            # bounds the deferred search (Search.bound)
            search_path(S, ms_opts, sss_methods)
            search_deferred(S, fronts, ms_opts)
        except KeyboardInterrupt:
            interrupted = True
        ranked = _rank(S)
        chosen = ranked[0] if ranked else None
        ok = chosen is not None and (S.fits(chosen) if time_budget is not None
                                     else chosen["meets"])
        checks, note_info = [], {"renders": 0, "reused": 0, "materials": []}
        if ok and feature_checks and not interrupted:
            try:
                checks, note_info = material_notes(S, chosen, fronts)
            except KeyboardInterrupt:
                interrupted = True
    finally:
        bar.close()

    def public(c):
        d = {k: c[k] for k in ("label", "integrator", "spp", "multiscatter", "time_s",
                               "first_s", "precompute_s", "flip", "relmse", "meets", "seed")}
        if c.get("sss_method"):
            d["sss_method"] = c["sss_method"]
        if c.get("error"):
            d["error"] = c["error"]
        return d

    changes = {}
    if ok and chosen["multiscatter"] in ("on", "off"):
        changes["multiscatter"] = chosen["multiscatter"]
    if ok and chosen.get("sss_method"):
        changes["subsurface_method"] = chosen["sss_method"]

    result = {
        "scene": render.scene_label(source.spec) if source.kind != "dict" else "scene",
        "metric": metric, "tolerance": float(tol), "time_budget": time_budget,
        "integrator": chosen["integrator"] if ok else None,
        "spp": chosen["spp"] if ok else None,
        "time_s": chosen["time_s"] if ok else None,
        "flip": chosen["flip"] if ok else None,
        "relmse": chosen["relmse"] if ok else None,
        "scene_changes": changes,
        "seed": chosen["seed"] if ok else None,
        "reference": ref_info,
        "candidates": [public(c) for c in ranked],
        "rendered": len(ranked),
        "full_combinations": full,
        "failed": sorted({(c["label"].split(" ")[0], c["error"]) for c in ranked
                          if c.get("error")}),
        "parts": {p: {"options": f["options"], "source": f["source"]} for p, f in fronts.items()},
        "scene_parts": has,
        "materials": checks,
        "material_masks": note_info["materials"],
        "note_renders": note_info["renders"],
        "note_renders_reused": note_info["reused"],
        "resolution": list(source.resolution),
        "interrupted": interrupted,
        "total_s": time.perf_counter() - t_start,
    }
    result = _json_safe(result)
    if out:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, "recommendation.json"), "w") as f:
            json.dump(result, f, indent=1)
    if not ok:
        if not ranked:
            raise RecommendError("interrupted before any candidate was measured", result)
        best = min(ranked, key=lambda c: c[metric] if np.isfinite(c[metric]) else math.inf)
        if time_budget is not None:
            fastest = min(ranked, key=lambda c: c["time_s"])
            raise RecommendError("no candidate fits time_budget %g s; fastest: %s (%.4f s, "
                                 "%s %.3g)" % (time_budget, fastest["label"], fastest["time_s"],
                                               metric, fastest[metric]), result)
        noise = ref_info.get("noise_" + metric)
        hint = ("; the reference's own noise (%s %.3g at %d spp) is above half the tolerance: "
                "raise max_ref_spp or loosen the tolerance" % (metric, noise, ref_info["spp"])
                if ref_info.get("converged") is False else "")
        raise RecommendError("no candidate reaches %s <= %g (%d rendered%s); closest: %s "
                             "(%s %.3g, %.4f s)%s" % (metric, tol, len(ranked),
                                                      ", interrupted" if interrupted else "",
                                                      best["label"], metric, best[metric],
                                                      best["time_s"], hint), result)
    return result


def format_table(result: dict, top: int = 8) -> str:
    """The short table printed by the command."""
    m = result["metric"]
    ref = result["reference"]
    lines = ["%s: %s <= %g%s, %dx%d, reference path_ref %d spp%s (its own noise: flip %.3g, "
             "relmse %.3g)" % (
                 result["scene"], m, result["tolerance"],
                 "" if result["time_budget"] is None else ", time budget %g s"
                 % result["time_budget"], result["resolution"][0], result["resolution"][1],
                 ref["spp"], " cached" if ref.get("cached") else "",
                 ref.get("noise_flip") or math.nan, ref.get("noise_relmse") or math.nan)]
    lines.append("   %-70s %9s %8s %9s" % ("candidate", "time (s)", "flip", "relmse"))
    for i, c in enumerate(result["candidates"][:top]):
        lines.append("%s %-70s %9.4f %8.4f %9.4g" % (
            "->" if i == 0 and result["integrator"] is not None else ("ok" if c["meets"] else "  "),
            c["label"][:70], c["time_s"], c["flip"] if c["flip"] is not None else math.nan,
            c["relmse"] if c["relmse"] is not None else math.nan))
    lines.append("%d candidates rendered (the full combination count is %d)%s" % (
        result["rendered"], result["full_combinations"],
        "; interrupted: what was measured is kept" if result["interrupted"] else ""))
    for kind, error in result.get("failed", []):
        lines.append("  %s could not render this scene: %s" % (kind, error))
    for p, f in result["parts"].items():
        lines.append("  %s: %s" % (p, f["source"]))
    if result["materials"]:
        lines.append("per material, on its own pixels (%d extra renders, %d reused from the "
                     "search):" % (result.get("note_renders", 0),
                                   result.get("note_renders_reused", 0)))
    for c in result["materials"]:
        lines.append("  * " + c["text"])
    return "\n".join(lines)
