"""The bench runner: references, timed renders, errors, results files.

For each scene it loads (or renders and caches) a converged reference with
``path_ref``, then renders each applicable registered method at each of its
budgets.  Per (scene, method, budget):

- ``first_s``: the first render after loading the scene (kernel tracing and
  compilation, or a hit in Dr.Jit's on-disk kernel cache, plus the render);
- ``time_s``: the median of ``repeats`` warm renders, each timed from the
  call to ``mi.render`` to ``dr.sync_thread()`` (the LLVM backend launches
  asynchronously: without the sync one times nothing);
- ``compile_s`` = max(0, first_s - time_s);
- ``relmse`` and ``flip``: mean over the warm renders (each with its own
  seed) of the error against the scene's reference (:mod:`.metrics`): its
  family's truth, ``path_ref`` at ``max_depth`` 2 for the direct-lighting
  approximations;
- ``relmse_full`` and ``flip_full``: the same against the *full* reference,
  the converged ``path_ref`` image at :data:`FULL_DEPTH` (the error a user
  sees).  A scene whose own reference is already full depth has one
  reference: there the full columns equal ``relmse`` and ``flip``.

The reference cache is keyed by scene, resolution, reference spp, the
reference scene dict (its integrator's ``max_depth`` included: the family
and full references of a scene are two entries), the Mitsuba variant that
renders it and a hash of the code (``plugins/``, ``scenes/`` and
``shading/`` sources other than the tools and the CLI, the renderer of
:mod:`shading.tools.render` included, plus the Mitsuba and Dr.Jit
versions): change a BSDF and its references are rendered again.  Scenes are
loaded, and references accumulated in passes, by :mod:`shading.tools.render`.

The work is a list of cells (references, family and full, first), run in this process or on a
Ray cluster by :mod:`.executors`; each row records the ``host`` and Mitsuba
``variant`` that measured it.
"""
from __future__ import annotations

import csv
import glob
import hashlib
import json
import os
import platform
import statistics
import time
from typing import Callable, Dict, List, Optional

import numpy as np

from .. import render
from . import metrics
from .registry import METHODS, Method, material_dict, material_error, registered_plugins, \
    unavailable, with_integrator, with_subject
from .scenes import BenchScene, scenes_for
from . import whole_frame  # registers the whole-frame family

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

#: Warm repeats per (scene, method, budget), by run mode.
REPEATS = {"full": 3, "quick": 3, "tiny": 1}

#: Reference renders are accumulated in passes of at most this many spp
#: (a progress tick each, and a fresh seed per pass).
REF_PASS_SPP = 256

#: Base seed of the reference renders (pass i: render.pass_seed(REF_SEED, i)).
REF_SEED = 10_000

#: Columns of results.csv, in order.
COLUMNS = ("scene", "method", "family", "knob", "budget", "spp", "time_s", "time_min",
           "time_max", "compile_s", "precompute_s", "first_s", "relmse", "relmse_sd", "flip", "flip_sd",
           "relmse_full", "flip_full", "nonfinite", "repeats", "width", "height", "host",
           "variant")

#: Columns of results.csv that :func:`read_results` reads back as text (the
#: others are numbers).
TEXT_COLUMNS = ("scene", "method", "family", "knob", "host", "variant")

#: Path depth of the full reference: the converged image with indirect light
#: (the depth of the path tracing family's scenes).  A scene may set its own
#: (attribute ``full_max_depth``).
FULL_DEPTH = 8


def full_depth(scene: BenchScene) -> int:
    """The ``max_depth`` of ``scene``'s full reference."""
    return int(getattr(scene, "full_max_depth", None) or max(FULL_DEPTH, scene.max_depth))


def needs_full_reference(scene: BenchScene) -> bool:
    """Whether ``scene``'s own reference is shallower than its full one
    (path_ref at max_depth 2 for the direct-lighting families): then it has
    a second, full-depth reference."""
    return scene.max_depth < full_depth(scene)


def scene_families(scene: BenchScene) -> tuple:
    """The families that run on ``scene``: its own, and those that add
    themselves to existing scenes (the whole-frame configurations,
    :data:`.whole_frame.SCENES`)."""
    extra = (whole_frame.WHOLE_FRAME,) if scene.name in whole_frame.SCENES else ()
    return tuple(scene.families) + tuple(f for f in extra if f not in scene.families)


def default_cache_dir() -> str:
    return os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")),
                        "shading", "bench")


def code_version() -> str:
    """Hash of the sources that change what a render produces."""
    import drjit as dr
    import mitsuba as mi
    h = hashlib.sha256()
    h.update(("mitsuba %s drjit %s" % (mi.__version__, dr.__version__)).encode())
    files = []
    for sub in ("plugins", "scenes", "shading"):
        files += glob.glob(os.path.join(ROOT, sub, "**", "*.py"), recursive=True)
        files += glob.glob(os.path.join(ROOT, sub, "**", "*.xml"), recursive=True)
    tools, cli = os.path.join(ROOT, "shading", "tools"), os.path.join(ROOT, "shading", "cli")
    keep = os.path.join(tools, "render.py")
    for path in sorted(files):
        if path.startswith((tools, cli)) and path != keep:
            continue
        h.update(os.path.relpath(path, ROOT).encode())
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


def _sync_render(scene, spp: int, seed: int) -> np.ndarray:
    import drjit as dr
    import mitsuba as mi
    img = mi.render(scene, spp=int(spp), seed=int(seed))
    dr.eval(img)
    dr.sync_thread()
    return img


# ------------------------------------------------------------ references

def reference_dict(scene: BenchScene, mode: str, plugins: set, full: bool = False):
    """The reference scene dict and a description of what renders it.
    ``path_ref`` when it exists (else Mitsuba's ``path``, flagged as a
    fallback); the scene's reference material when its plugin exists (else
    the scene's own BSDF, flagged).  ``full``: at :func:`full_depth`
    instead of the scene's ``max_depth``."""
    d = scene.build(mode)
    notes = []
    integ = "path_ref" if "path_ref" in plugins else "path"
    if integ != "path_ref":
        notes.append("path_ref missing: Mitsuba path used")
    if scene.reference_material:
        why = material_error(scene.reference_material, scene.material)
        if why is None:
            d = with_subject(d, material_dict(scene.reference_material, scene.material))
            material = scene.reference_material
        else:
            material = "roughconductor"
            notes.append("%s (%s): roughconductor (single scattering) used instead"
                         % (scene.reference_material, why))
    else:
        material = None
    depth = full_depth(scene) if full else scene.max_depth
    d = with_integrator(d, {"type": integ, "max_depth": depth})
    return d, {"integrator": integ, "material": material, "fallback": "; ".join(notes),
               "max_depth": depth, "full": bool(full)}


def reference_key(scene: BenchScene, res, d: dict, version: str, variant: str) -> str:
    """The cache key of a reference: scene, resolution and spp, the scene
    dict it renders (integrator and depth included), the code version and
    the Mitsuba variant (``llvm_ad_rgb`` and ``cuda_ad_rgb`` images differ in
    their last bits)."""
    return hashlib.sha256(repr((scene.name, res, repr(d), version, variant)).encode()
                          ).hexdigest()[:20]


def load_reference(scene: BenchScene, mode: str, cache_dir: Optional[str], plugins: set,
                   version: str, tick: Callable[[int], None] = lambda n: None,
                   full: bool = False, variant: Optional[str] = None):
    """The reference image of ``scene`` (numpy HxWx3) and its metadata,
    from the cache when present.  ``full``: the full-depth reference
    (:func:`full_depth`); ``variant``: the Mitsuba variant rendering it
    (default: the current one), part of the cache key."""
    import mitsuba as mi
    res = scene.resolutions[mode]
    d, info = reference_dict(scene, mode, plugins, full=full)
    passes = max(1, -(-res.ref_spp // REF_PASS_SPP))
    variant = variant or mi.variant()
    key = reference_key(scene, res, d, version, variant)
    path = os.path.join(cache_dir, "%s%s-%dx%d-%d-%s.npy" % (
        scene.name, "-full" if full else "", res.width, res.height, res.ref_spp, key)) \
        if cache_dir else None
    info.update(spp=res.ref_spp, width=res.width, height=res.height, key=key, variant=variant)
    if path and os.path.exists(path):
        meta_path = path[:-4] + ".json"
        with open(meta_path) as f:
            info.update(json.load(f), cached=True)
        tick(passes)
        return np.load(path), info
    loaded = render.load_scene(d)
    t0 = time.perf_counter()
    image = render.render_passes(loaded, res.ref_spp, passes, seed=REF_SEED,
                                 progress=lambda n: tick(1))["image"]
    info.update(render_s=time.perf_counter() - t0, cached=False)
    if path:
        os.makedirs(cache_dir, exist_ok=True)
        np.save(path, image)
        with open(path[:-4] + ".json", "w") as f:
            json.dump({k: v for k, v in info.items() if k != "cached"}, f)
    return image, info


# ------------------------------------------------------------ one measurement

def measure(scene_dict: dict, spp: int, reference: np.ndarray, repeats: int,
            seed0: int = 1, full_reference: Optional[np.ndarray] = None) -> dict:
    """Render ``scene_dict`` once cold and ``repeats`` times warm; times and
    errors against ``reference`` and against ``full_reference`` (None: the
    reference is the full one, the full errors are the same numbers)."""
    scene = render.load_scene(scene_dict)
    t0 = time.perf_counter()
    _sync_render(scene, spp, seed=seed0)
    first = time.perf_counter() - t0
    # an integrator that precomputes (deferred's environment maps) reports it
    # apart; the warm renders below reuse its cache, so time_s is frame time
    timings = getattr(scene.integrator(), "timings", None)
    precompute = float(timings()["precompute"]) if callable(timings) else 0.0
    times, rel, fl, rel_full, fl_full, nonfinite = [], [], [], [], [], 0
    for r in range(repeats):
        t0 = time.perf_counter()
        img = _sync_render(scene, spp, seed=seed0 + 1 + r)
        times.append(time.perf_counter() - t0)
        a = np.array(img, dtype=np.float32)
        nonfinite += int(np.sum(~np.isfinite(a)))
        rel.append(metrics.relmse(a, reference))
        fl.append(metrics.flip(a, reference))
        if full_reference is not None:
            rel_full.append(metrics.relmse(a, full_reference))
            fl_full.append(metrics.flip(a, full_reference))
    warm = statistics.median(times)
    if full_reference is None:
        rel_full, fl_full = rel, fl
    return {
        "spp": int(spp), "time_s": warm, "time_min": min(times), "time_max": max(times),
        "first_s": first, "compile_s": max(0.0, first - warm - precompute),
        "precompute_s": precompute,
        "relmse": float(np.mean(rel)), "relmse_sd": float(np.std(rel)),
        "flip": float(np.mean(fl)), "flip_sd": float(np.std(fl)),
        "relmse_full": float(np.mean(rel_full)), "flip_full": float(np.mean(fl_full)),
        "nonfinite": nonfinite, "repeats": repeats,
    }


def paired_ratio(dict_a: dict, dict_b: dict, spp: int, pairs: int, seed0: int = 100) -> dict:
    """Warm time of A over B, measured interleaved (A B A B ...), the median
    of the pair ratios: the machine's speed drifts between and within
    processes, so only side-by-side ratios are compared (PLATFORM.md)."""
    a, b = render.load_scene(dict_a), render.load_scene(dict_b)
    _sync_render(a, spp, seed0)  # warm both
    _sync_render(b, spp, seed0)
    ratios, ta, tb = [], [], []
    for i in range(pairs):
        t0 = time.perf_counter()
        _sync_render(a, spp, seed0 + 1 + i)
        t1 = time.perf_counter()
        _sync_render(b, spp, seed0 + 1 + i)
        t2 = time.perf_counter()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
        ratios.append((t1 - t0) / (t2 - t1))
    return {"spp": int(spp), "ratio": statistics.median(ratios), "a_s": statistics.median(ta),
            "b_s": statistics.median(tb), "pairs": pairs}


#: The interleaved speed comparison of the report: (ours, baseline).
PAIRED = ("path_ref", "path")


# ------------------------------------------------------------ the run

def plan(mode: str, scene_names=None, method_names=None, plugins: Optional[set] = None):
    """Which scenes and (scene, method, budget) tasks a run has, and which
    registered methods cannot run (missing plugins)."""
    plugins = registered_plugins() if plugins is None else plugins
    scenes = scenes_for(mode, scene_names)
    if method_names:
        unknown = [m for m in method_names if m not in METHODS]
        if unknown:
            raise KeyError("unknown bench method(s) %s; known: %s"
                           % (", ".join(unknown), ", ".join(METHODS)))
    methods: List[Method] = [m for m in METHODS.values()
                             if not method_names or m.name in method_names]
    material = next((s.material for s in scenes if s.material is not None), None)
    missing = {}
    for m in methods:
        why = unavailable(m, plugins, material)
        if why:
            missing[m.name] = why
    tasks = []
    for s in scenes:
        for m in methods:
            if m.name in missing or m.family not in scene_families(s):
                continue
            if m.needs_material and s.material is None:
                continue
            tasks += [(s, m, b) for b in m.budgets_for(mode)]
    return scenes, tasks, missing, plugins


def measure_cell(scene: BenchScene, method: Method, budget, mode: str,
                 reference: np.ndarray, repeats: int,
                 full_reference: Optional[np.ndarray] = None) -> dict:
    """The results.csv row of one (scene, method, budget) point: builds a
    fresh scene dict and :func:`measure` s it against the scene's reference
    and its full reference (None: the same image); host and variant are
    added by :func:`shading.tools.bench.executors.run_cell`."""
    d, spp = method.build(scene, scene.build(mode), budget)  # a fresh dict each time
    res = scene.resolutions[mode]
    row = {"scene": scene.name, "method": method.name, "family": method.family,
           "knob": method.knob, "budget": budget, "width": res.width, "height": res.height}
    row.update(measure(d, spp, reference, repeats, full_reference=full_reference))
    return row


def pair_cell(scene: BenchScene, budget, mode: str, repeats: int) -> dict:
    """One interleaved comparison of :data:`PAIRED` on ``scene`` at ``budget``."""
    da, spp = METHODS[PAIRED[0]].build(scene, scene.build(mode), budget)
    db, _ = METHODS[PAIRED[1]].build(scene, scene.build(mode), budget)
    return dict(paired_ratio(da, db, spp, max(3, repeats)), scene=scene.name,
                a=PAIRED[0], b=PAIRED[1])


def run_bench(mode: str = "quick", cache_dir: Optional[str] = None, scene_names=None,
              method_names=None, repeats: Optional[int] = None, progress: bool = True,
              executor: str = "local", address: Optional[str] = None,
              retries: Optional[int] = None, gpu: bool = False,
              cpus_per_cell: float = 1) -> dict:
    """Run the bench; returns ``{"meta": ..., "rows": [...], "references": ...}``.

    ``executor``: ``"local"`` (this process) or ``"ray"`` (the Ray cluster at
    ``address``; None starts a local one), see :mod:`.executors`;
    ``retries`` of a failed cell (default
    :data:`~.executors.DEFAULT_RETRIES`); ``gpu``: every cell asks for a GPU
    and renders with ``cuda_ad_rgb``; ``cpus_per_cell``: Ray's ``num_cpus``
    of a cell."""
    import mitsuba as mi
    from tqdm import tqdm

    from . import executors as ex

    if mode not in REPEATS:
        raise ValueError("mode must be one of %s" % ", ".join(REPEATS))
    if executor not in ex.EXECUTORS:
        raise ValueError("executor must be one of %s, got %r" % (", ".join(ex.EXECUTORS),
                                                                 executor))
    retries = ex.DEFAULT_RETRIES if retries is None else int(retries)
    if retries < 0:
        raise ValueError("retries must be >= 0, got %d" % retries)
    repeats = REPEATS[mode] if repeats is None else int(repeats)
    scenes, tasks, missing, plugins = plan(mode, scene_names, method_names)
    version = code_version()
    ref_ticks = sum(max(1, -(-s.resolutions[mode].ref_spp // REF_PASS_SPP))
                    * (2 if needs_full_reference(s) else 1) for s in scenes)
    names = {(t[0].name, t[1].name) for t in tasks}
    pair_tasks = [(s, m, b) for s, m, b in tasks
                  if m.name == PAIRED[1] and (s.name, PAIRED[0]) in names]
    cells = ex.make_cells(scenes, tasks, pair_tasks, gpu=gpu)
    ctx = ex.Context(mode=mode, repeats=repeats, cache_dir=cache_dir,
                     plugins=frozenset(plugins), version=version,
                     variant=mi.variant() or "llvm_ad_rgb", fail=ex.fail_hook_from_env())
    bar = tqdm(total=ref_ticks + len(tasks) + len(pair_tasks), desc="bench", unit="step",
               disable=not progress, dynamic_ncols=True)

    def describe(cell):
        if cell.kind == ex.REFERENCE:
            bar.set_description("reference %s" % cell.scene.name)
        elif cell.kind == ex.FULL_REFERENCE:
            bar.set_description("full reference %s" % cell.scene.name)
        elif cell.kind == ex.PAIR:
            bar.set_description("%s %s/%s interleaved spp=%s"
                                % ((cell.scene.name,) + PAIRED + (cell.budget,)))
        else:
            bar.set_description("%s %s %s=%s" % (cell.scene.name, cell.method.name,
                                                 cell.method.knob, cell.budget))

    t_start = time.perf_counter()
    try:
        if executor == "ray":
            out = ex.run_ray(cells, ctx, address=address, retries=retries,
                             cpus_per_cell=cpus_per_cell, tick=bar.update, describe=describe)
        else:
            out = ex.run_local(cells, ctx, retries=retries, tick=bar.update, describe=describe)
    finally:
        bar.close()
    refs, references, rows, pairs = {}, {}, [], []
    refs_full, references_full = {}, {}
    for cell, r in zip(cells, out):
        if cell.kind == ex.REFERENCE:
            refs[cell.scene.name], references[cell.scene.name] = r["image"], r["info"]
        elif cell.kind == ex.FULL_REFERENCE:
            refs_full[cell.scene.name], references_full[cell.scene.name] = r["image"], r["info"]
        elif cell.kind == ex.MEASURE:
            rows.append(r)
        else:
            pairs.append(r)
    meta = {
        "mode": mode, "repeats": repeats, "code_version": version,
        "variant": mi.variant(), "mitsuba": mi.__version__,
        "executor": executor, "hosts": sorted({r["host"] for r in rows}),
        "variants": sorted({r["variant"] for r in rows}),
        "machine": "%s, %s, %d cores" % (platform.platform(terse=True), platform.machine(),
                                        os.cpu_count() or 0),
        "flip": "LDR-FLIP on clipped sRGB images (flip-evaluator), 67 ppd"
                if metrics.flip_available() else "flip-evaluator not installed: flip = NaN",
        "relmse_eps": metrics.RELMSE_EPS,
        "total_s": time.perf_counter() - t_start,
        "methods": {m.name: {"family": m.family, "knob": m.knob, "description": m.description,
                             "requires": list(m.requires)} for m in METHODS.values()},
        "missing": missing,
        "scenes": {s.name: {"description": s.description, "families": list(scene_families(s)),
                            "group": s.group, "param": list(s.param) if s.param else None,
                            "full_reference": "own" if s.name not in references_full
                            else "max_depth %d" % full_depth(s)}
                   for s in scenes},
    }
    return {"meta": meta, "rows": rows, "references": references, "images": refs,
            "references_full": references_full, "images_full": refs_full, "pairs": pairs}


def write_results(results: dict, out_dir: str) -> Dict[str, str]:
    """``results.csv`` (one row per scene, method and budget) and
    ``results.json`` (rows + run metadata + references) in ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    csv_path = os.path.join(out_dir, "results.csv")
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in results["rows"]:
            w.writerow({k: ("%.6g" % v if isinstance(v, float) else v) for k, v in row.items()})
    json_path = os.path.join(out_dir, "results.json")
    with open(json_path, "w") as f:
        json.dump({k: results.get(k) for k in ("meta", "rows", "references",
                                                 "references_full", "pairs")}, f, indent=1)
    return {"csv": csv_path, "json": json_path}


def _number(text: str):
    """A results.csv cell as a number: int when it is one, else float
    ("" -> NaN: a column an older run did not write)."""
    if text is None or text == "":
        return float("nan")
    try:
        return int(text)
    except ValueError:
        return float(text)


def read_results(path: str) -> List[dict]:
    """The rows of a ``results.csv`` (``path``: the file or the folder
    holding it), numbers as numbers (:data:`TEXT_COLUMNS` stay text): what
    the report's tables are computed from."""
    if os.path.isdir(path):
        path = os.path.join(path, "results.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: (v if k in TEXT_COLUMNS else _number(v)) for k, v in r.items()} for r in rows]


def read_results_json(out_dir: str) -> dict:
    """``results.json`` of ``out_dir``: rows, run metadata and references."""
    with open(os.path.join(out_dir, "results.json")) as f:
        return json.load(f)
