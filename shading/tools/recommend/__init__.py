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
   burley (the Christensen-Burley profile instead of the random walk).
   Then denoised path tracing (``path_ref`` and Open Image Denoise with
   the albedo and normal images, the ``denoised`` integrator, its time
   counted whole) climbs its own ladder, where the optional denoiser is
   installed and the film has a box filter (a splatting filter defeats the
   denoiser); ``denoised`` in the result says which, in one sentence.  A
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

import json
import math
import os
import time
from typing import Optional

import numpy as np

from ... import progress as _progress
from .. import render
from ..bench import metrics
from . import search as _search
from .measuring import CANDIDATE_SEED, _render, coverage, measure, render_candidate  # noqa: F401
from .notes import NOTE_MIN_CHANGE, masked_error, material_masks, material_notes  # noqa: F401
from .parts import (BUILTIN_FRONTS, PARTS, Part, _deferred_label,  # noqa: F401
                    _deferred_settings, pareto_front, part_fronts, read_bench)
from .reference import (DEFAULT_REF_SPP, MAX_REF_SPP, REF_NOISE_FRACTION,  # noqa: F401
                        REF_PASS_SPP, REF_SEED, default_cache_dir, load_reference,
                        reference_key, reference_noise)
from .report import _json_safe, format_table  # noqa: F401
from .search import (MIN_GAIN, Candidate, Search, _ms_options, _rank,  # noqa: F401
                     _sss_methods, search_deferred, search_denoised, search_path)
from .source import DEFAULT_WIDTH, RecommendError, SceneSource, describe_scene  # noqa: F401

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))

#: Default tolerances: the bench's (shading.tools.bench.metrics).
DEFAULT_TOL = metrics.DEFAULT_TOL


def denoised_verdict(candidates, chosen, metric: str) -> str:
    """Denoised path tracing in one sentence: chosen, or how close it came
    and at what cost."""
    den = [c for c in candidates if c["integrator"].get("type") == "denoised"
           and np.isfinite(c[metric])]
    if not den:
        return "not measured"
    if chosen is not None and chosen["integrator"].get("type") == "denoised":
        return "chosen: %d spp of path_ref and Open Image Denoise (%.4f s, %s %.3g)" % (
            chosen["spp"], chosen["time_s"], metric, chosen[metric])
    best = min(den, key=lambda c: c[metric])
    return "tried up to %d spp: best %s %.3g in %.4f s" % (
        max(c["spp"] for c in den), metric, best[metric], best["time_s"])


def indirect_verdict(candidates, chosen, searched: bool, metric: str, tol: float) -> str:
    """Whether the scene needs indirect light, in one sentence, from the
    deferred candidates measured: the chosen one's indirect option, or the
    best error without indirect light against the best with it."""
    if not searched:
        return ("not in the reference: its max_depth (2 or less) has no bounce past the "
                "first hit")
    ok = [c for c in candidates if c["integrator"].get("type") == "deferred"
          and np.isfinite(c[metric])]

    def best(with_indirect):
        cs = [c for c in ok if (c["integrator"].get("indirect_diffuse", "none") != "none"
                                or c["integrator"].get("indirect_specular", "none") != "none")
              == with_indirect]
        return min(cs, key=lambda c: c[metric], default=None)
    if chosen is not None and chosen["integrator"].get("type") == "deferred":
        integ = chosen["integrator"]
        if integ.get("indirect_diffuse", "none") == "none" and \
                integ.get("indirect_specular", "none") == "none":
            return "not needed: deferred's direct light alone meets %s <= %g" % (metric, tol)
        return "needed: the choice adds it (indirect_diffuse = %s, indirect_specular = %s)" % (
            integ.get("indirect_diffuse", "none"), integ.get("indirect_specular", "none"))
    without, with_ = best(False), best(True)
    if without is None:
        return "not measured (no deferred candidate rendered)"
    if without[metric] <= tol:
        return "not needed: deferred's direct light alone meets %s <= %g (%s %.3g)" % (
            metric, tol, metric, without[metric])
    if with_ is None:
        return "needed: deferred's direct light alone is at %s %.3g" % (metric, without[metric])
    return ("needed: deferred's direct light alone is at %s %.3g, with indirect light %.3g "
            "(%s)" % (metric, without[metric], with_[metric],
                      "within the tolerance" if with_[metric] <= tol else
                      "still over the tolerance: path tracing is the answer"))


@_progress.follows_argument
def recommend(scene=None, flip: Optional[float] = None, relmse: Optional[float] = None,
              time_budget: Optional[float] = None, resolution=None,
              ref_spp: int = DEFAULT_REF_SPP, out: Optional[str] = None,
              progress: bool = True, cache_dir=None, bench_results: Optional[str] = None,
              repeats: int = 2, variant: Optional[str] = None,
              feature_checks: bool = True, max_ref_spp: Optional[int] = None,
              environment: Optional[str] = None, exposure: float = 0.0,
              tonemap: str = "none") -> dict:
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
    family, :data:`BUILTIN_FRONTS`).  ``environment``: an EXR/HDR lighting
    a glTF asset.  ``exposure`` (stops) and ``tonemap``
    (:mod:`shading.tools.tonemap`): how the user views the frame; FLIP
    judges the images so shown (default: a clip at exposure 0, the bench's
    display, which its fronts were measured under).  Raises
    :class:`RecommendError` with one line."""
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
    try:
        display = metrics.Display(float(exposure), tonemap)
    except (TypeError, ValueError) as e:
        raise RecommendError(str(e)) from None
    if metric == "flip" and not metrics.flip_available():
        raise RecommendError("flip tolerance needs the flip-evaluator package; "
                             "use relmse or pip install flip-evaluator")
    import shading
    if variant is not None or not mi.variant():
        shading.set_variant(variant or "llvm_ad_rgb")
    else:
        shading.register()
    try:
        source = SceneSource(scene, resolution, environment)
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
    if has["max_depth"] > 2:            # the reference has bounces past the first hit
        parts.append("indirect")
    sss_methods = _sss_methods(source)
    rows = read_bench(bench_results if bench_results is not None
                      else os.path.join(ROOT, "benchmarks", "results.csv"))
    fronts = part_fronts(parts, rows, metric)
    cache = default_cache_dir() if cache_dir is None else (cache_dir or None)
    ref_integ = _search.path_integrator(has["max_depth"], base)

    full = 1
    for p in parts:
        full *= fronts[p]["all_options"]
    full *= len(_search.DEFERRED_SPP) * max(1, len(ms_opts))
    full += int(math.log2(_search.MAX_PATH_SPP) + 1) * (max(1, len(ms_opts))
                                                        + len(sss_methods) - 1)

    bar = tqdm(total=None, desc="reference", unit="render", disable=not progress,
               dynamic_ncols=True)
    interrupted = False
    try:
        ref_scene = source.load(ms_ref) if ms_ref is not None else base
        weights = coverage(ref_scene)       # None: the scene fills the frame
        reference, ref_info = load_reference(
            source, ref_scene, ref_integ, int(ref_spp), ms_ref, cache, tick=bar.update,
            noise_target={metric: REF_NOISE_FRACTION * float(tol)},
            max_ref_spp=max_ref_spp if max_ref_spp is not None else MAX_REF_SPP,
            weights=weights, display=display)
        S = Search(source, reference, metric, float(tol), time_budget, int(repeats), bar,
                   has["max_depth"], weights, display)
        S.scenes[(None if ms_ref is None else frozenset(ms_ref), None)] = ref_scene
        try:
            # path_ref first: the fastest of its candidates within tolerance
            # bounds the deferred search (Search.bound)
            search_path(S, ms_opts, sss_methods)
            search_denoised(S, ms_opts)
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
                               "first_s", "precompute_s", "flip", "relmse", "flip_frame",
                               "relmse_frame", "meets", "seed")}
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
        "chosen_label": chosen["label"] if ok else None,
        "spp": chosen["spp"] if ok else None,
        "time_s": chosen["time_s"] if ok else None,
        "flip": chosen["flip"] if ok else None,
        "relmse": chosen["relmse"] if ok else None,
        "flip_frame": chosen["flip_frame"] if ok else None,
        "relmse_frame": chosen["relmse_frame"] if ok else None,
        "coverage": 1.0 if weights is None else float(weights.mean()),
        "environment": source.environment,
        "display": {"exposure": display.exposure, "tonemap": display.tonemap},
        "scene_changes": changes,
        "seed": chosen["seed"] if ok else None,
        "reference": ref_info,
        "candidates": [public(c) for c in ranked],
        "rendered": len(ranked),
        "full_combinations": full,
        "failed": sorted({(c["label"].split(" ")[0], c["error"]) for c in ranked
                          if c.get("error")}),
        "parts": {p: {"options": f["options"], "source": f["source"]} for p, f in fronts.items()},
        "indirect": indirect_verdict(ranked, chosen if ok else None, "indirect" in parts,
                                     metric, float(tol)),
        "denoised": S.denoised_note or denoised_verdict(ranked, chosen if ok else None, metric),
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
        if ranked:
            from .report import write_html
            result["html"] = write_html(os.path.join(out, "recommendation.html"), result,
                                        ranked, reference, display)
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
