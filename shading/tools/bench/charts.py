"""Error-against-time charts of the bench (matplotlib, Agg backend).

- :func:`scene_chart`: per scene, relMSE and FLIP against warm time on
  log-log axes, one curve per method (one point per budget), the Pareto front
  over all methods marked (a point is on the front when no other point is
  both faster and more accurate).
- :func:`family_chart`: per family, one panel per scene that family ran on,
  each with its Pareto front (against the family's reference by default).
- :func:`whole_frame_chart`: the whole-frame configurations
  (:mod:`.whole_frame`), per scene relMSE and FLIP against the *full*
  reference and time, with the Pareto front.
- :func:`convergence_chart`: ``path_ref`` against Mitsuba's ``path``, error
  against seconds, and the time ratio per spp: does ours keep pace?

Figures are small PNGs (about 80 dpi): they are committed.
"""
from __future__ import annotations

import os
from collections import defaultdict
from typing import Dict, Iterable, List, Optional, Sequence

import numpy as np

from .. import plots
from .metrics import pareto_front  # noqa: F401 (charts draw it; tests read it here)

#: Figure resolution: small committed PNGs.
DPI = 80

METRICS = (("relmse", "relMSE"), ("flip", "FLIP (LDR)"))

#: The same metrics against the full-depth reference (``relmse_full``,
#: ``flip_full``).
FULL_METRICS = (("relmse_full", "relMSE vs full reference"),
                ("flip_full", "FLIP vs full reference"))

#: Axis label of every metric column.
LABELS = dict(METRICS + FULL_METRICS)


def figure_link(figures: dict, name: str, out_dir: str) -> str:
    """The Markdown image line of figure ``name`` (``figures``: name ->
    path), its path relative to the report's ``out_dir``; "" when the
    figure was not written."""
    p = figures.get(name)
    return "![%s](%s)\n" % (name, os.path.relpath(p, out_dir).replace(os.sep, "/")) if p else ""


def section(name: str, figures: dict, out_dir: str) -> List[str]:
    """A report subsection's opening lines: its heading and its figure."""
    return ["### %s\n" % name, figure_link(figures, name, out_dir)]


def single_figure(maps: dict, fig_dir: str, name: str, filename: str, chart,
                  ready: bool) -> Dict[str, str]:
    """``all_figures`` of a failure-map module with one chart: ``chart(maps,
    path)`` written as ``filename`` in ``fig_dir`` under ``name`` where
    ``ready`` (the maps hold what it draws); stored in maps['figures']."""
    os.makedirs(fig_dir, exist_ok=True)
    out = {name: chart(maps, os.path.join(fig_dir, filename))} if ready else {}
    maps["figures"] = out
    return out


def markdown_table(corner: str, columns: Sequence[str], rows) -> List[str]:
    """The Markdown lines of a map's table: a header (``corner``, then
    ``columns``), the separator, one line per ``(label, cells)`` of ``rows``."""
    lines = ["| %s | " % corner + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    return lines + ["| %s | " % label + " | ".join(cells) + " |" for label, cells in rows]


def grid_axes(ax, fig, im, xt: Sequence[str], yt: Sequence[str], xlabel: str, ylabel: str,
              title: str, tick=6, label=6, title_size=7, xtick=None, rotation=0, cbar=None):
    """Label a heatmap panel ``im`` (row 0 at the bottom): tick labels
    ``xt`` / ``yt`` (strings), axis labels, title and a colour bar
    (labelled ``cbar`` when given); fonts in points."""
    ax.set_xticks(range(len(xt)))
    ax.set_xticklabels(xt, fontsize=tick if xtick is None else xtick, rotation=rotation)
    ax.set_yticks(range(len(yt)))
    ax.set_yticklabels(yt, fontsize=tick)
    ax.set_xlabel(xlabel, fontsize=label)
    ax.set_ylabel(ylabel, fontsize=label)
    ax.set_title(title, fontsize=title_size)
    cb = fig.colorbar(im, ax=ax, fraction=0.05)
    cb.ax.tick_params(labelsize=5)
    if cbar is not None:
        cb.set_label(cbar, fontsize=6)
    return cb


def by_method(rows: Iterable[dict]) -> Dict[str, List[dict]]:
    out = defaultdict(list)
    for r in rows:
        out[r["method"]].append(r)
    for v in out.values():
        v.sort(key=lambda r: r["budget"])
    return dict(out)


def _styles(names: Sequence[str]) -> Dict[str, dict]:
    markers = "osD^vP*Xh<>"
    cmap = plots.pyplot().get_cmap("tab10")
    return {n: {"color": cmap(i % 10), "marker": markers[i % len(markers)]}
            for i, n in enumerate(sorted(names))}


def _panel(ax, rows: List[dict], metric: str, label: str, styles, pareto: bool = True,
           annotate: bool = True):
    groups = by_method(rows)
    for name, rs in groups.items():
        t = [r["time_s"] for r in rs]
        e = [max(r[metric], 1e-12) for r in rs]
        ax.plot(t, e, label=name, lw=1.2, ms=4, **styles[name])
        if annotate:
            for r, ti, ei in zip(rs, t, e):
                ax.annotate(str(r["budget"]), (ti, ei), fontsize=5, xytext=(2, 2),
                            textcoords="offset points", color=styles[name]["color"])
    if pareto:
        front = pareto_front([(r["time_s"], r[metric]) for r in rows])
        if front:
            ft, fe = zip(*front)
            ax.step(ft, fe, where="post", color="k", lw=0.8, ls="--", alpha=0.6,
                    label="Pareto front")
            ax.scatter(ft, fe, s=40, facecolors="none", edgecolors="k", lw=0.8, zorder=5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("warm time (s)", fontsize=7)
    ax.set_ylabel(label, fontsize=7)
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: minor labels overlap
    ax.tick_params(which="both", labelsize=6)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)


def scene_chart(rows: List[dict], scene: str, path: str) -> str:
    """Error against time for every method on one scene (both metrics)."""
    plt = plots.pyplot()
    rows = [r for r in rows if r["scene"] == scene]
    styles = _styles({r["method"] for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 3.0), dpi=DPI)
    for ax, (metric, label) in zip(axes, METRICS):
        _panel(ax, rows, metric, label, styles)
    axes[0].legend(fontsize=6, loc="best")
    fig.suptitle("%s: error against time (labels: budget)" % scene, fontsize=8)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def family_chart(rows: List[dict], family: str, path: str, metric: str = "relmse") -> str:
    """One panel per scene the family ran on, the family's methods only."""
    plt = plots.pyplot()
    rows = [r for r in rows if r["family"] == family]
    scenes = sorted({r["scene"] for r in rows})
    styles = _styles({r["method"] for r in rows})
    n = max(1, len(scenes))
    cols = min(n, 4)
    nrows = -(-n // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(2.4 * cols + 0.6, 2.3 * nrows + 0.4),
                             dpi=DPI, squeeze=False)
    label = LABELS[metric]
    for ax, scene in zip(axes.flat, scenes):
        _panel(ax, [r for r in rows if r["scene"] == scene], metric, label, styles,
               pareto=True, annotate=False)
        ax.set_title(scene, fontsize=7)
    for ax in list(axes.flat)[len(scenes):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=6, loc="lower center", ncol=min(4, len(labels)),
               frameon=False)
    fig.suptitle("family '%s': %s against time" % (family, label), fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return plots.save(fig, path, DPI)


def whole_frame_chart(rows: List[dict], path: str, family: Optional[str] = None) -> str:
    """The whole-frame configurations: one row of panels per scene, relMSE
    and FLIP against the full reference over warm time, budgets labelled,
    each panel with the Pareto front of all configurations."""
    from .whole_frame import WHOLE_FRAME
    family = family or WHOLE_FRAME
    plt = plots.pyplot()
    rows = [r for r in rows if r["family"] == family]
    scenes = sorted({r["scene"] for r in rows})
    styles = _styles({r["method"] for r in rows})
    n = max(1, len(scenes))
    fig, axes = plt.subplots(n, 2, figsize=(7.5, 2.7 * n + 0.5), dpi=DPI, squeeze=False)
    for row_axes, scene in zip(axes, scenes):
        rs = [r for r in rows if r["scene"] == scene]
        for ax, (metric, label) in zip(row_axes, FULL_METRICS):
            _panel(ax, rs, metric, label, styles)
            ax.set_title(scene, fontsize=7)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=6, loc="lower center", ncol=min(4, len(labels)),
               frameon=False)
    fig.suptitle("whole frame: error against the full reference and time (labels: budget)",
                 fontsize=8)
    fig.tight_layout(rect=(0, 0.1 / n + 0.04, 1, 1))
    return plots.save(fig, path, DPI)


def convergence_chart(rows: List[dict], scene: str, path: str,
                      methods=("path_ref", "path"), pairs=None) -> str:
    """Error against seconds for ``methods`` on ``scene``, and the time of
    each relative to the last one at equal spp (the interleaved ``pairs``
    measurements of the runner when given)."""
    plt = plots.pyplot()
    rows = [r for r in rows if r["scene"] == scene and r["method"] in methods]
    groups = by_method(rows)
    styles = _styles(list(groups))
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 3.0), dpi=DPI)
    _panel(axes[0], rows, "relmse", "relMSE", styles, pareto=False)
    # Ideal Monte Carlo convergence (error ~ 1/time) through the first point
    # of the baseline, for reference.
    base = groups.get(methods[-1])
    if base:
        t0, e0 = base[0]["time_s"], base[0]["relmse"]
        ts = np.array([t0, max(r["time_s"] for r in rows)])
        axes[0].plot(ts, e0 * t0 / ts, color="0.6", lw=0.8, ls=":", label="∝ 1/time")
    axes[0].legend(fontsize=6)
    axes[0].set_title("error against seconds", fontsize=7)
    pairs = [p for p in (pairs or []) if p["scene"] == scene]
    if pairs:
        s, q = zip(*sorted((p["spp"], p["ratio"]) for p in pairs))
        axes[1].plot(s, q, label="%s / %s, interleaved" % (pairs[0]["a"], pairs[0]["b"]),
                     lw=1.2, ms=4, **styles[pairs[0]["a"]])
        axes[1].axhline(1.0, color="0.5", lw=0.6)
        axes[1].set_xscale("log", base=2)
        axes[1].set_xlabel("spp", fontsize=7)
        axes[1].set_ylabel("warm time ratio", fontsize=7)
        axes[1].tick_params(labelsize=6)
        axes[1].grid(True, lw=0.3, alpha=0.5)
        axes[1].legend(fontsize=6)
        axes[1].set_title("time ratio at equal spp (median of A B pairs)", fontsize=7)
    elif base:
        spp_time = {r["spp"]: r["time_s"] for r in base}
        for name, rs in groups.items():
            pts = [(r["spp"], r["time_s"] / spp_time[r["spp"]]) for r in rs
                   if r["spp"] in spp_time]
            if pts:
                s, q = zip(*pts)
                axes[1].plot(s, q, label=name, lw=1.2, ms=4, **styles[name])
        axes[1].axhline(1.0, color="0.5", lw=0.6)
        axes[1].set_xscale("log", base=2)
        axes[1].set_xlabel("spp", fontsize=7)
        axes[1].set_ylabel("time / %s time" % methods[-1], fontsize=7)
        axes[1].tick_params(labelsize=6)
        axes[1].grid(True, lw=0.3, alpha=0.5)
        axes[1].set_title("warm time ratio at equal spp", fontsize=7)
    fig.suptitle("%s: %s" % (scene, " vs ".join(methods)), fontsize=8)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def all_charts(rows: List[dict], fig_dir: str, pairs=None) -> Dict[str, str]:
    """Every bench chart into ``fig_dir``; returns ``{name: path}``."""
    out = {}
    for scene in sorted({r["scene"] for r in rows}):
        out["scene:" + scene] = scene_chart(rows, scene, os.path.join(fig_dir, "scene_%s.png" % scene))
    from .whole_frame import WHOLE_FRAME
    for fam in sorted({r["family"] for r in rows}):
        slug = fam.replace(" ", "_")
        path = os.path.join(fig_dir, "family_%s.png" % slug)
        out["family:" + fam] = whole_frame_chart(rows, path, fam) if fam == WHOLE_FRAME \
            else family_chart(rows, fam, path)
    for scene in sorted({r["scene"] for r in rows}):
        names = {r["method"] for r in rows if r["scene"] == scene}
        if {"path_ref", "path"} <= names:
            out["convergence:" + scene] = convergence_chart(
                rows, scene, os.path.join(fig_dir, "convergence_%s.png" % scene), pairs=pairs)
    return out
