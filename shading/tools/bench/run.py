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

The work is a list of cells (references, family and full, first), each done
by :mod:`.work`, run in this process or on a Ray cluster by
:mod:`.executors`; each row records the ``host`` and Mitsuba ``variant`` that
measured it.  The methods and scenes are those of :mod:`.catalog`.
"""
from __future__ import annotations

import csv
import json
import os
import platform
import time
from typing import Dict, List, Optional

from ... import progress as _progress
from . import executors as ex
from . import metrics
from .catalog import METHODS, scene_families, scenes_for
from .registry import Method, registered_plugins, unavailable
# What one cell does (work) and what a scene's references are (scenes), named
# here too: they are the runner's vocabulary (bench_run.full_depth, ...).
from .scenes import FULL_DEPTH, full_depth, needs_full_reference  # noqa: F401
from .work import (PAIRED, REF_PASS_SPP, REF_SEED, REPEATS, code_version,  # noqa: F401
                   default_cache_dir, load_reference, measure, measure_cell, pair_cell,
                   paired_ratio, reference_dict, reference_key)

#: Columns of results.csv, in order.
COLUMNS = ("scene", "method", "family", "knob", "budget", "spp", "time_s", "time_min",
           "time_max", "compile_s", "precompute_s", "first_s", "relmse", "relmse_sd", "flip", "flip_sd",
           "relmse_full", "flip_full", "nonfinite", "repeats", "width", "height", "host",
           "variant")

#: Columns of results.csv that :func:`read_results` reads back as text (the
#: others are numbers).
TEXT_COLUMNS = ("scene", "method", "family", "knob", "host", "variant")

# ------------------------------------------------------------ the run

def plan(mode: str, scene_names=None, method_names=None, plugins: Optional[set] = None,
         environment: Optional[str] = None):
    """Which scenes and (scene, method, budget) tasks a run has, and which
    registered methods cannot run (missing plugins).  ``environment``
    lights the glTF scenes named."""
    plugins = registered_plugins() if plugins is None else plugins
    scenes = scenes_for(mode, scene_names, environment)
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






@_progress.follows_argument
def run_bench(mode: str = "quick", cache_dir: Optional[str] = None, scene_names=None,
              method_names=None, repeats: Optional[int] = None, progress: bool = True,
              executor: str = "local", address: Optional[str] = None,
              retries: Optional[int] = None, gpu: bool = False,
              cpus_per_cell: float = 1, environment: Optional[str] = None,
              display: Optional[metrics.Display] = None) -> dict:
    """Run the bench; returns ``{"meta": ..., "rows": [...], "references": ...}``.

    ``executor``: ``"local"`` (this process) or ``"ray"`` (the Ray cluster at
    ``address``; None starts a local one), see :mod:`.executors`;
    ``retries`` of a failed cell (default
    :data:`~.executors.DEFAULT_RETRIES`); ``gpu``: every cell asks for a GPU
    and renders with ``cuda_ad_rgb``; ``cpus_per_cell``: Ray's ``num_cpus``
    of a cell.  ``environment`` (EXR/HDR) lights the glTF scenes named;
    ``display`` (:class:`~.metrics.Display`): how the rows' FLIP sees the
    images (None: the bench's clip at exposure 0)."""
    import mitsuba as mi
    from tqdm import tqdm

    if mode not in REPEATS:
        raise ValueError("mode must be one of %s" % ", ".join(REPEATS))
    if executor not in ex.EXECUTORS:
        raise ValueError("executor must be one of %s, got %r" % (", ".join(ex.EXECUTORS),
                                                                 executor))
    retries = ex.DEFAULT_RETRIES if retries is None else int(retries)
    if retries < 0:
        raise ValueError("retries must be >= 0, got %d" % retries)
    repeats = REPEATS[mode] if repeats is None else int(repeats)
    scenes, tasks, missing, plugins = plan(mode, scene_names, method_names,
                                           environment=environment)
    version = code_version()
    ref_ticks = sum(max(1, -(-s.resolutions[mode].ref_spp // REF_PASS_SPP))
                    * (2 if needs_full_reference(s) else 1) for s in scenes)
    names = {(t[0].name, t[1].name) for t in tasks}
    pair_tasks = [(s, m, b) for s, m, b in tasks
                  if m.name == PAIRED[1] and (s.name, PAIRED[0]) in names]
    cells = ex.make_cells(scenes, tasks, pair_tasks, gpu=gpu)
    ctx = ex.Context(mode=mode, repeats=repeats, cache_dir=cache_dir,
                     plugins=frozenset(plugins), version=version,
                     variant=mi.variant() or "llvm_ad_rgb", fail=ex.fail_hook_from_env(),
                     display=display)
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
        "environment": environment,
        "display": {"exposure": (display or metrics.RAW).exposure,
                    "tonemap": (display or metrics.RAW).tonemap},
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
