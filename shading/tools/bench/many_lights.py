"""Many lights (issue 26): cost against light count, and error at equal
time, on ``scenes.light_hall`` (windowed point lights of varied colour and
radius; a point of the floor is reached by a few of them whatever their
number).

Per light count (1 ... 1024 in mode full):

- ``deferred`` with clustered culling (its default) and without
  (``light_culling = none``, up to 256 lights: one light's code per light
  in the kernel), one frame each, its relMSE against the reference;
- ``path_ref`` (max_depth 2, direct light, as the hall's deferred frame)
  with each ``light_sampler`` (uniform, power, bvh) on a ladder of spp,
  each render's warm time (median of the repeats) and relMSE (mean over
  the repeats, each of its own seed: one firefly of a glossy sphere
  under a point light can make a single render's); the relMSE *at equal
  time* is read
  on each sampler's error-against-time curve (log-log interpolation) at
  the time of the uniform sampler's budget spp (:data:`EQUAL_SPP`);
- the cost of one more sample, (t(PER_SAMPLE_SPP) - t(1 spp)) /
  (PER_SAMPLE_SPP - 1), the median over the repeats of differences of two
  renders made one after the other, the samplers interleaved: the frame's
  fixed cost (tracing a thousand Python emitters' calls) left out.

The reference is ``path_ref`` with the bvh sampler at REF_SPP (the
sampler is tested unbiased against Mitsuba's ``path`` in
tests/test_light_sampler.py).  Pure measurement: :func:`run_many_lights`,
:func:`all_figures`, :func:`report_section`; fixed seeds; sized by run
mode.
"""
from __future__ import annotations

import math
import statistics
import time
from typing import Dict

import numpy as np

from .charts import DPI, figure_link, markdown_table, single_figure

#: Per mode: image size, light counts, spp ladder, reference spp, repeats.
RES = {"full": (128, 96), "quick": (96, 72), "tiny": (32, 24)}
LIGHTS = {"full": (1, 4, 16, 64, 256, 1024), "quick": (1, 16, 256), "tiny": (1, 16)}
SPP = {"full": (1, 4, 16, 64), "quick": (1, 4, 16), "tiny": (1, 4)}
REF_SPP = {"full": 4096, "quick": 1024, "tiny": 64}
REPEATS = {"full": 5, "quick": 3, "tiny": 1}
#: Most lights the unculled deferred frame is measured at.
MAX_UNCULLED = 256
#: The uniform sampler's spp whose time sets the equal-time budget.
EQUAL_SPP = {"full": 16, "quick": 4, "tiny": 4}
#: The spp of the cost of one more sample, (t(this) - t(1)) / (this - 1),
#: each difference of two renders made one after the other, the samplers
#: interleaved (a thousand Python emitters' calls traced every frame make
#: a uniform frame's fixed cost jitter by more than 64 samples cost).
PER_SAMPLE_SPP = {"full": 256, "quick": 64, "tiny": 4}

SAMPLERS = ("uniform", "power", "bvh")


def _timed(fn, repeats):
    """(median warm seconds, the results) of ``fn(k)`` for k = 0 ...
    repeats - 1 (after one warm-up call)."""
    import drjit as dr
    fn(0)
    out, imgs = [], []
    for k in range(max(repeats, 1)):
        t0 = time.perf_counter()
        img = fn(k)
        dr.eval(img)
        dr.sync_thread()
        out.append(time.perf_counter() - t0)
        imgs.append(np.array(img))
    return statistics.median(out), imgs


def _per_sample(scene, spp, repeats):
    """sampler -> seconds of one more sample at ``spp`` (module docstring)."""
    import drjit as dr
    import mitsuba as mi
    integs = {s: mi.load_dict({"type": "path_ref", "max_depth": 2, "light_sampler": s})
              for s in SAMPLERS}

    def t(integ, n, seed):
        t0 = time.perf_counter()
        dr.eval(mi.render(scene, integrator=integ, spp=n, seed=seed))
        dr.sync_thread()
        return time.perf_counter() - t0
    for integ in integs.values():
        t(integ, 1, 0), t(integ, spp, 0)
    diffs = {s: [] for s in SAMPLERS}
    for k in range(max(repeats, 1)):
        for s, integ in integs.items():
            a = t(integ, 1, 500 + k)
            diffs[s].append((t(integ, spp, 500 + k) - a) / max(spp - 1, 1))
    return {s: statistics.median(v) for s, v in diffs.items()}


def at_time(curve, t):
    """log-log interpolation of an error-against-time curve (list of
    (seconds, error), any order) at time ``t``; beyond its ends, the
    nearest segment's slope."""
    pts = sorted((float(a), float(b)) for a, b in curve if a > 0 and b > 0)
    if not pts:
        return float("nan")
    if len(pts) == 1:
        return pts[0][1]
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    lt = math.log(t)
    i = int(np.clip(np.searchsorted(x, lt) - 1, 0, len(x) - 2))
    dx = x[i + 1] - x[i]
    if abs(dx) < 1e-12:
        return float(math.exp(y[i]))
    return float(math.exp(y[i] + (lt - x[i]) * (y[i + 1] - y[i]) / dx))


def run_many_lights(mode: str = "quick", progress: bool = True) -> dict:
    """Every light count at ``mode``: {'counts': {n: {'deferred':
    {'time_s', 'relmse'}, 'unculled': ..., 'equal': max |culled -
    unculled| / max, 'path_ref': {sampler: {'spp': {s: {'time_s',
    'relmse'}}, 'per_sample_s', 'relmse_equal'}}, 'budget_s'}}, ...}."""
    import mitsuba as mi
    import scenes
    from . import metrics
    w, h = RES[mode]
    out = {"mode": mode, "res": [w, h], "lights": list(LIGHTS[mode]), "spp": list(SPP[mode]),
           "ref_spp": REF_SPP[mode], "equal_spp": EQUAL_SPP[mode],
           "per_sample_spp": PER_SAMPLE_SPP[mode], "counts": {}, "seconds": 0.0}
    t0 = time.perf_counter()
    reps = REPEATS[mode]
    for n in LIGHTS[mode]:
        if progress:
            print("many lights: %d light%s" % (n, "" if n == 1 else "s"), flush=True)
        scene = mi.load_dict(scenes.light_hall(res=(w, h), lights=n))
        bvh = mi.load_dict({"type": "path_ref", "max_depth": 2, "light_sampler": "bvh"})
        ref = np.array(mi.render(scene, integrator=bvh, spp=REF_SPP[mode], seed=7))
        cell = {"path_ref": {}}
        for key, opts in (("deferred", {}), ("unculled", {"light_culling": "none"})):
            if key == "unculled" and n > MAX_UNCULLED:
                continue
            integ = mi.load_dict(dict({"type": "deferred", "shadows": "raytraced"}, **opts))
            t, imgs = _timed(lambda k: mi.render(scene, integrator=integ, spp=1, seed=1), reps)
            cell[key] = {"time_s": t, "relmse": float(metrics.relmse(imgs[-1], ref))}
            cell.setdefault("images", {})[key] = imgs[-1]
        if "unculled" in cell:
            a, b = cell["images"]["deferred"], cell["images"]["unculled"]
            cell["equal"] = float(np.abs(a - b).max() / max(float(b.max()), 1e-9))
        cell.pop("images", None)
        for s in SAMPLERS:
            integ = mi.load_dict({"type": "path_ref", "max_depth": 2, "light_sampler": s})
            curve = {}
            for spp in SPP[mode]:
                t, imgs = _timed(lambda k: mi.render(scene, integrator=integ, spp=spp,
                                                     seed=100 + 1000 * k + spp), reps)
                curve[spp] = {"time_s": t, "relmse": float(np.mean(
                    [metrics.relmse(img, ref) for img in imgs]))}
            cell["path_ref"][s] = {"spp": curve}
        for s, per in _per_sample(scene, PER_SAMPLE_SPP[mode], reps).items():
            cell["path_ref"][s]["per_sample_s"] = per
        budget = cell["path_ref"]["uniform"]["spp"][EQUAL_SPP[mode]]["time_s"]
        cell["budget_s"] = budget
        for s in SAMPLERS:
            c = cell["path_ref"][s]
            c["relmse_equal"] = at_time([(v["time_s"], v["relmse"]) for v in c["spp"].values()],
                                        budget)
        out["counts"][n] = cell
    out["seconds"] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------ figures
def chart(maps: dict, path: str) -> str:
    """Two panels against the light count (log-log): frame time of each
    method, and relMSE at equal time (path_ref's samplers at the budget;
    the deferred frame at its own time)."""
    from .. import plots
    plt = plots.pyplot()
    counts = sorted(maps["counts"])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8.4, 3.3), dpi=DPI)
    c = maps["counts"]
    ax1.plot(counts, [c[n]["deferred"]["time_s"] * 1e3 for n in counts], "o-",
             label="deferred, clustered")
    un = [n for n in counts if "unculled" in c[n]]
    if un:
        ax1.plot(un, [c[n]["unculled"]["time_s"] * 1e3 for n in un], "s--",
                 label="deferred, unculled")
    first = maps["spp"][0]
    for s, style in zip(SAMPLERS, ("^-", "v-", "D-")):
        ax1.plot(counts, [c[n]["path_ref"][s]["spp"][first]["time_s"] * 1e3 for n in counts],
                 style, label="path_ref %s, %d spp" % (s, first), alpha=0.8)
        ax2.plot(counts, [c[n]["path_ref"][s]["relmse_equal"] for n in counts], style,
                 label="path_ref %s" % s)
    ax2.plot(counts, [c[n]["deferred"]["relmse"] for n in counts], "o-",
             label="deferred (own time)")
    for ax in (ax1, ax2):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("lights")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    ax1.set_ylabel("frame ms")
    ax1.set_title("cost against light count", fontsize=8)
    ax2.set_ylabel("relMSE")
    ax2.set_title("error at equal time (uniform's %d spp)" % maps["equal_spp"], fontsize=8)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def all_figures(maps: dict, fig_dir: str) -> Dict[str, str]:
    """many_lights.png in ``fig_dir``; stored in maps['figures']."""
    return single_figure(maps, fig_dir, "many lights", "many_lights.png", chart, bool(maps.get("counts")))


# ------------------------------------------------------------ report
def _ratio(a, b, fmt):
    """a / b, or '-' where either is not a positive number (a sample's
    cost below the timing noise)."""
    return fmt % (a / b) if a > 0 and b > 0 and math.isfinite(a / b) else "-"


def report_section(maps: dict, out_dir: str) -> str:
    c = maps["counts"]
    counts = sorted(c)
    w, h = maps["res"]
    L = ["## Many lights\n",
         "Mode %s. Produced by `shading.tools.bench.many_lights` on `scenes.light_hall` at "
         "%dx%d: `deferred` (ray-traced shadows) with clustered culling and without, one "
         "frame; `path_ref` max_depth 2 with each `light_sampler` at %s spp (relMSE: the mean "
         "over the timing repeats, each of its own seed). relMSE against "
         "path_ref (bvh) at %d spp; path_ref's error at equal time is read on its "
         "error-against-time curve at the time of the uniform sampler's %d spp; one more "
         "sample's cost is (t(%d spp) - t(1 spp)) / %d, the median of differences of "
         "renders made one after the other (the samplers interleaved), the frame's fixed "
         "cost left out.\n"
         % (maps["mode"], w, h, ", ".join(str(s) for s in maps["spp"]), maps["ref_spp"],
            maps["equal_spp"], maps["per_sample_spp"], maps["per_sample_spp"] - 1),
         figure_link(maps.get("figures", {}), "many lights", out_dir)]
    base = c[counts[0]]["deferred"]["time_s"]
    rows = []
    for n in counts:
        x = c[n]
        pr = x["path_ref"]
        u = pr["uniform"]
        rows.append(("%d" % n, [
            "%.1f ms (x%.2f)" % (x["deferred"]["time_s"] * 1e3, x["deferred"]["time_s"] / base),
            ("%.1f ms" % (x["unculled"]["time_s"] * 1e3)) if "unculled" in x else "-",
            ("%.0e" % x["equal"]) if "equal" in x else "-",
            "%.3g" % x["deferred"]["relmse"],
            " / ".join("%.3g" % pr[s]["relmse_equal"] for s in SAMPLERS),
            _ratio(pr["bvh"]["relmse_equal"], u["relmse_equal"], "%.3f"),
            " / ".join("%.2f" % (pr[s]["per_sample_s"] * 1e3) for s in SAMPLERS),
            _ratio(pr["bvh"]["per_sample_s"], u["per_sample_s"], "%.2f")]))
    L += markdown_table("lights", [
        "deferred clustered (x 1 light)", "unculled", "culled vs unculled (max diff / max)",
        "deferred relMSE", "path_ref relMSE at equal time (uniform / power / bvh)",
        "bvh / uniform relMSE", "ms per sample (uniform / power / bvh)",
        "bvh / uniform per sample"], rows)
    L.append("")
    return "\n".join(L)
