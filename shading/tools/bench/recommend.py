"""Model no more than a scene needs: the method choice, from the measured table.

Given a scene and an error tolerance (on relMSE or FLIP), :func:`cheapest`
lists the registered methods that reach the tolerance at some measured
budget, each at its cheapest such budget, fastest first.  A method whose
error never falls below the tolerance is biased for that scene (direct
lighting misses indirect light; single scattering misses the energy of
multiple bounces) or needs a larger budget than measured.

:func:`cheapest_by_family` is the report's per-family table: per family
and scene, the cheapest measured (method, budget) within the tolerance
against the family's reference, and the cheapest within it against the
full converged reference (columns ``<metric>_full``), computed from the
rows of results.csv (:func:`shading.tools.bench.run.read_results`).

:func:`switch_off_rules` reads a group of scenes that differ in one
parameter (the rough-metal spheres, by roughness) and states up to which
value a cheaper model is enough, e.g. "Kulla-Conty changes nothing visible
below roughness X: switch it off there".

:func:`equal_time` gives each method's error at one common time (log-log
interpolation between measured budgets): the headline figure.
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional

import numpy as np

from .metrics import DEFAULT_TOL  # noqa: F401 (the one table of default tolerances)

#: (cheaper method, costlier method, what the costlier one adds): the pairs
#: :func:`switch_off_rules` judges.
SWITCH_PAIRS = (
    ("pbr_single", "pbr_kulla_conty", "Kulla-Conty"),
    ("pbr_single", "ggx_random_walk", "multiple scattering (the random walk)"),
    ("pbr_kulla_conty", "pbr_kulla_conty_tabulated", "the tabulated colour factor"),
    ("direct", "path", "indirect light (path tracing)"),
)


def _rows(rows, scene, method=None):
    return sorted((r for r in rows if r["scene"] == scene and (method is None or r["method"] == method)),
                  key=lambda r: r["time_s"])


def cheapest(rows: List[dict], scene: str, tol: float, metric: str = "flip") -> dict:
    """``{"reached": [...], "not_reached": [...]}``: per method, the fastest
    measured budget whose error is <= ``tol`` (reached, fastest first), or
    its best error (not reached)."""
    reached, not_reached = [], []
    for m in sorted({r["method"] for r in rows if r["scene"] == scene}):
        rs = _rows(rows, scene, m)
        ok = [r for r in rs if np.isfinite(r[metric]) and r[metric] <= tol]
        if ok:
            r = ok[0]
            reached.append({"method": m, "budget": r["budget"], "knob": r["knob"],
                            "time_s": r["time_s"], "error": r[metric]})
        else:
            best = min(rs, key=lambda r: r[metric] if np.isfinite(r[metric]) else math.inf)
            not_reached.append({"method": m, "best_error": best[metric], "budget": best["budget"],
                                "knob": best["knob"], "time_s": best["time_s"]})
    reached.sort(key=lambda d: d["time_s"])
    return {"scene": scene, "metric": metric, "tol": tol, "reached": reached,
            "not_reached": not_reached}


def _finite(v) -> bool:
    try:
        return v is not None and bool(np.isfinite(float(v)))
    except (TypeError, ValueError):
        return False


def cheapest_point(rows: List[dict], column: str, tol: float) -> Optional[dict]:
    """The fastest row of ``rows`` whose ``column`` is <= ``tol`` (ties in
    time: the lower error) as ``{"reached": True, "method", "knob",
    "budget", "time_s", "error"}``; when none is, the row of lowest error
    with ``"reached": False`` (the closest); None when no row has a finite
    ``column``."""
    rs = [r for r in rows if _finite(r.get(column)) and _finite(r.get("time_s"))]
    if not rs:
        return None
    ok = [r for r in rs if float(r[column]) <= tol]
    r = min(ok, key=lambda r: (float(r["time_s"]), float(r[column]))) if ok else \
        min(rs, key=lambda r: (float(r[column]), float(r["time_s"])))
    return {"reached": bool(ok), "method": r["method"], "knob": r["knob"],
            "budget": r["budget"], "time_s": float(r["time_s"]), "error": float(r[column])}


def cheapest_by_family(rows: List[dict], tol: float = DEFAULT_TOL["flip"],
                       metric: str = "flip") -> List[dict]:
    """Per family and scene (sorted), the cheapest method within ``tol``:
    ``{"family", "scene", "metric", "tol", "own", "full"}``, ``own`` the
    :func:`cheapest_point` of ``metric`` (against the family's reference),
    ``full`` that of ``metric + "_full"`` (against the full reference; None
    for rows without the column)."""
    if metric not in DEFAULT_TOL:
        raise ValueError("metric must be one of %s, got %r" % (", ".join(DEFAULT_TOL), metric))
    out = []
    for fam in sorted({r["family"] for r in rows}):
        fam_rows = [r for r in rows if r["family"] == fam]
        for scene in sorted({r["scene"] for r in fam_rows}):
            rs = [r for r in fam_rows if r["scene"] == scene]
            out.append({"family": fam, "scene": scene, "metric": metric, "tol": tol,
                        "own": cheapest_point(rs, metric, tol),
                        "full": cheapest_point(rs, metric + "_full", tol)})
    return out


def equal_time(rows: List[dict], scene: str, metric: str = "relmse",
               t: Optional[float] = None) -> dict:
    """Each method's error at time ``t`` (default: the longest time every
    method on the scene reached), interpolated linearly in log-log between
    the two measured budgets around ``t``; ``None`` outside a method's
    measured range (no extrapolation)."""
    methods = sorted({r["method"] for r in rows if r["scene"] == scene})
    if not methods:
        return {"t": None, "errors": {}}
    if t is None:
        t = min(max(r["time_s"] for r in _rows(rows, scene, m)) for m in methods)
    out = {}
    for m in methods:
        rs = [r for r in _rows(rows, scene, m) if r[metric] > 0 and np.isfinite(r[metric])]
        ts = np.log([r["time_s"] for r in rs])
        es = np.log([r[metric] for r in rs])
        if not len(rs) or math.log(t) < ts[0] - 1e-9 or math.log(t) > ts[-1] + 1e-9:
            out[m] = None
        else:
            out[m] = float(np.exp(np.interp(math.log(t), ts, es)))
    return {"t": t, "errors": out}


def switch_off_rules(rows: List[dict], scenes_meta: Dict[str, dict], tol: float,
                     metric: str = "flip") -> List[str]:
    """Plain sentences: for each group of scenes that differ in one
    parameter and each pair of :data:`SWITCH_PAIRS` measured there, up to
    which parameter value the cheaper method alone reaches the tolerance."""
    groups: Dict[str, list] = {}
    for name, meta in scenes_meta.items():
        if meta.get("group") and meta.get("param"):
            groups.setdefault(meta["group"], []).append((meta["param"][1], meta["param"][0], name))
    sentences = []
    for group, members in sorted(groups.items()):
        members.sort()
        for cheap, costly, what in SWITCH_PAIRS:
            measured = [(v, p, s) for v, p, s in members
                        if _rows(rows, s, cheap) and _rows(rows, s, costly)]
            if not measured:
                continue
            param = measured[0][1]
            enough = []
            for v, _, s in measured:
                errs = [r[metric] for r in _rows(rows, s, cheap) if np.isfinite(r[metric])]
                enough.append(bool(errs) and min(errs) <= tol)
            # the largest value up to which the cheap model is enough everywhere
            upto = None
            for (v, _, _), ok in zip(measured, enough):
                if not ok:
                    break
                upto = v
            values = ", ".join("%g" % v for v, _, _ in measured)
            if upto is None:
                sentences.append(
                    "%s: %s is needed at every measured %s (%s): %s alone does not reach "
                    "%s <= %g." % (group, what, param, values, cheap, metric, tol))
            elif all(enough):
                sentences.append(
                    "%s: %s changes nothing visible at any measured %s (%s, up to %g): "
                    "%s alone reaches %s <= %g; switch it off." % (
                        group, what, param, values, upto, cheap, metric, tol))
            else:
                nxt_v, _, nxt_s = measured[enough.index(False)]
                costly_errs = [r[metric] for r in _rows(rows, nxt_s, costly)
                               if np.isfinite(r[metric])]
                costly_ok = bool(costly_errs) and min(costly_errs) <= tol
                sentences.append(
                    "%s: %s changes nothing visible up to %s %g (%s alone reaches %s <= %g); "
                    "switch it off there; at %s %g and above it is needed%s." % (
                        group, what, param, upto, cheap, metric, tol, param, nxt_v,
                        "" if costly_ok else " (and %s does not reach the tolerance there "
                        "either: min %s %.3g)" % (costly, metric, min(costly_errs or [math.inf]))))
    return sentences


def format_cheapest(c: dict) -> str:
    lines = ["%s, %s <= %g:" % (c["scene"], c["metric"], c["tol"])]
    for i, d in enumerate(c["reached"]):
        lines.append("  %s %-24s %s=%-5s %8.4f s  (%s %.3g)" % (
            "->" if i == 0 else "  ", d["method"], d["knob"], d["budget"], d["time_s"],
            c["metric"], d["error"]))
    for d in c["not_reached"]:
        lines.append("     %-24s never (best %s %.3g at %s=%s, %.4f s)" % (
            d["method"], c["metric"], d["best_error"], d["knob"], d["budget"], d["time_s"]))
    return "\n".join(lines)


def recommendation_text(rows: List[dict], scenes_meta: Dict[str, dict], tol: float,
                        metric: str = "flip") -> str:
    """The recommendation printed with the bench and written to the report."""
    parts = [format_cheapest(cheapest(rows, s, tol, metric))
             for s in sorted({r["scene"] for r in rows})]
    rules = switch_off_rules(rows, scenes_meta, tol, metric)
    if rules:
        parts.append("\n".join("* " + r for r in rules))
    return "\n\n".join(parts)
