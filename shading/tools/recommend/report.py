"""The recommendation as text and JSON."""
from __future__ import annotations

import math

import numpy as np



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
    cov = result.get("coverage", 1.0)
    if cov is not None and cov < 1.0:
        lines.append("errors on the asset's own pixels (it covers %.0f %% of the frame); the "
                     "whole frame's in brackets" % (100.0 * cov))
    lines.append("   %-70s %9s %8s %9s" % ("candidate", "time (s)", "flip", "relmse"))
    for i, c in enumerate(result["candidates"][:top]):
        line = "%s %-70s %9.4f %8.4f %9.4g" % (
            "->" if i == 0 and result["integrator"] is not None else ("ok" if c["meets"] else "  "),
            c["label"][:70], c["time_s"], c["flip"] if c["flip"] is not None else math.nan,
            c["relmse"] if c["relmse"] is not None else math.nan)
        if cov is not None and cov < 1.0:
            line += "  [frame: flip %.4f, relmse %.4g]" % (
                c.get("flip_frame") if c.get("flip_frame") is not None else math.nan,
                c.get("relmse_frame") if c.get("relmse_frame") is not None else math.nan)
        lines.append(line)
    lines.append("%d candidates rendered (the full combination count is %d)%s" % (
        result["rendered"], result["full_combinations"],
        "; interrupted: what was measured is kept" if result["interrupted"] else ""))
    for kind, error in result.get("failed", []):
        lines.append("  %s could not render this scene: %s" % (kind, error))
    for p, f in result["parts"].items():
        lines.append("  %s: %s" % (p, f["source"]))
    if result.get("indirect"):
        lines.append("indirect light: %s" % result["indirect"])
    if result.get("denoised"):
        lines.append("denoised path tracing: %s" % result["denoised"])
    if result["materials"]:
        lines.append("per material, on its own pixels (%d extra renders, %d reused from the "
                     "search):" % (result.get("note_renders", 0),
                                   result.get("note_renders_reused", 0)))
    for c in result["materials"]:
        lines.append("  * " + c["text"])
    return "\n".join(lines)


#: Candidates the recommendation's page shows besides the chosen one: its
#: error-against-time front, at most this many.
HTML_FRONT = 6


def write_html(path: str, result: dict, ranked, reference, display) -> str:
    """``recommendation.html``: the reference against the chosen
    configuration and the candidates on the error-against-time front
    (shading.tools.viewer's comparator), the chosen one first."""
    import numpy as np
    from ..bench.metrics import front_sample
    from .. import viewer
    metric = result["metric"]
    seen = [c for c in ranked if c.get("image") is not None and np.isfinite(c[metric])]
    front = front_sample(seen, "time_s", metric, HTML_FRONT)
    chosen = [c for c in seen if result.get("integrator") is not None
              and c["label"] == (result.get("chosen_label") or "")]
    order = chosen + [c for c in front if c not in chosen]

    def stats(c):
        return {"FLIP": c["flip"], "relMSE": c["relmse"], "time": "%.4g s" % c["time_s"],
                "within tolerance": "yes" if c.get("meets") else "no"}
    comp = viewer.comparison(
        "%s: %s <= %g" % (result["scene"], metric, result["tolerance"]), reference,
        [(c["label"] + ("  [chosen]" if c in chosen else ""), c["image"], stats(c))
         for c in order],
        note="the chosen configuration and the candidates no other beats in both time and "
             "%s (%d of %d rendered)" % (metric, len(order), result["rendered"]),
        reference_label="reference (path_ref %s spp)" % result["reference"].get("spp", "?"),
        exposure=display.exposure, tonemap=display.tonemap)
    before = "<p>%s</p><pre>%s</pre>" % (
        "Chosen: <code>%s</code>" % result.get("chosen_label", "none"),
        format_table(result).replace("&", "&amp;").replace("<", "&lt;"))
    return viewer.write_page(path, "Recommendation: %s" % result["scene"], [comp],
                             before=before)
