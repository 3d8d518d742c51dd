"""``REPORT.html`` beside ``REPORT.md`` (issue 27): one self-contained page
(shading.tools.viewer: no server, no network; the report's figures are
the PNGs beside it) with, per scene, the full reference against the
methods on that scene's error-against-time front in an image comparator
(slider or hover, the FLIP map, exposure, zoom), then the whole report.

The images are not kept while the bench measures (hundreds of them); the
front's points are rendered again here at their measured seed (the first
warm repeat's), at most :data:`POINTS` per scene, evenly along the front.
"""
from __future__ import annotations

import os
import time
from typing import List, Optional

import numpy as np

#: Points of a scene's front shown (with its reference).
POINTS = 5


def front_rows(rows: List[dict], metric: str, points: int = POINTS) -> List[dict]:
    """The rows on the error-against-time front (``metric``), at most
    ``points`` of them evenly along it, fastest first."""
    from .metrics import front_sample
    return front_sample(rows, "time_s", metric, points)


def comparisons(results: dict, progress: bool = False) -> List[dict]:
    """The page's comparisons, one per scene of ``results``."""
    from .. import render, viewer
    from . import catalog
    from .work import _sync_render
    meta = results["meta"]
    mode = meta["mode"]
    display = meta.get("display") or {}
    out = []
    for name in meta["scenes"]:
        ref = (results.get("images_full") or {}).get(name)
        if ref is None:
            ref = results["images"].get(name)
        rows = [r for r in results["rows"] if r["scene"] == name]
        if ref is None or not rows:
            continue
        metric = "flip_full" if all(np.isfinite(r["flip_full"]) for r in rows) else "relmse_full"
        try:
            scene = catalog.scenes_for(mode, names=[name],
                                       environment=meta.get("environment"))[0]
        except KeyError:
            continue
        images = []
        for r in front_rows(rows, metric):
            if progress:
                print("REPORT.html: %s %s %s=%s" % (name, r["method"], r["knob"], r["budget"]),
                      flush=True)
            method = catalog.METHODS[r["method"]]
            d, spp = method.build(scene, scene.build(mode), r["budget"])
            img = np.array(_sync_render(render.load_scene(d), spp, seed=2), dtype=np.float32)
            images.append(("%s %s=%s" % (r["method"], r["knob"], r["budget"]), img, {
                "FLIP": r["flip_full"], "relMSE": r["relmse_full"],
                "time": "%.4g s" % r["time_s"]}))
        out.append(viewer.comparison(
            name, ref, images,
            note="%s; the methods on its front of %s against time (%d of %d points)"
                 % (meta["scenes"][name].get("description", ""), metric, len(images),
                    len(rows)),
            reference_label="reference (full depth)",
            exposure=float(display.get("exposure", 0.0)),
            tonemap=display.get("tonemap", "none")))
    return out


def write(results: dict, out_dir: str, report_md: Optional[str] = None,
          progress: bool = False) -> str:
    """REPORT.html in ``out_dir`` (the Markdown report ``report_md``, by
    default out_dir/REPORT.md, after the comparisons)."""
    from .. import viewer
    t0 = time.perf_counter()
    comps = comparisons(results, progress)
    md = ""
    path_md = report_md or os.path.join(out_dir, "REPORT.md")
    if os.path.isfile(path_md):
        with open(path_md, encoding="utf-8") as f:
            md = f.read()
        md = "\n".join(md.splitlines()[1:]) if md.startswith("# ") else md
    before = ("Each scene's converged reference against the methods on its front (no "
              "other point both faster and more accurate): drag the slider, pick A and B, "
              "show B's FLIP map, change the exposure, zoom with the wheel and pan with "
              "shift-drag. The full report (the charts, the failure maps, every "
              "measurement) follows the images. Rendered for this page in %.1f s."
              % (time.perf_counter() - t0))
    return viewer.write_page(os.path.join(out_dir, "REPORT.html"), "Speed against accuracy",
                             comps, before="<p>%s</p>" % before,
                             after=viewer.markdown_to_html(md))
