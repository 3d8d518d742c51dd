"""Failure maps of indirect light (issue 24): where irradiance probes leak.

Pure measurement, like :mod:`shading.tools.bench.realtime_maps`: one
function returning plain numbers, :func:`all_figures` to draw them and
:func:`report_section` for the bench report.  Deterministic (fixed seeds),
sized by run mode 'tiny' | 'quick' | 'full'.

The leak map (:func:`leak_map`): ``scenes.two_rooms`` without its doorway,
two closed rooms sharing a wall ``wall_thickness`` thick, the light in
one.  The truth in the unlit room is black: no path reaches it
(``path_ref`` renders exactly 0 there, checked by the map).  ``deferred``
with ``indirect_diffuse = probes`` interpolates probes across the wall: a
shading point of the dark room near the wall reads probes that stand in
the lit room.  Over probe spacing (rows) x wall thickness (columns), with
``probe_visibility`` = none (trilinear and back-face weights only) and
chebyshev (Majercik et al. 2019's distance-moment test): ``leak`` = the
dark room's mean radiance / the lit room's (the same configuration, the
mirrored camera), so 0 is no leak and 1 a wall the probes do not see.

The parallax map (:func:`parallax_map`): ``scenes.mirror_room``, a closed
Lambert room whose metal floor reflects its walls, lit by ``deferred``'s
reflection probe (``indirect_specular = probes``) captured at a point moved
from the room's centre toward a corner (rows: the fraction of the way)
over the floor's roughness (columns), box-projected and not
(``refl_probe_parallax``); ``error``: rel. L1 of the floor's indirect
specular light (the frame minus the frame without it) against mc's
(``indirect_specular = mc``, two renders averaged; ``noise``: their own
difference's rel. L1 / 2).  The room is the probe's box: the projected
lookup is right wherever the capture point is, the distant one only at
the centre and for rough floors.

The screen-space reflection map (:func:`ssr_map`): ``scenes.reflecting_floor``,
a mirror floor reflecting a Lambert wall and a thin panel standing before
it (``SSR_PANEL`` deep), the camera tilted down (columns: the wall's top
and then the panel's leave the screen) over ``ssr_thickness`` (rows: the
slab behind the depth buffer; the panel is thinner than the thick ones);
``error``: rel. L1 of the floor's indirect specular light against mc's,
with ``ssr_fallback`` = environment (what the screen alone gives: the
off-screen failure) and = probes (the reflection probe fills it).

The contact map (:func:`contact_map`): ``scenes.contact_room``, a cube
floating a gap over a floor in a closed room (columns: the gap), lit by
``deferred``'s irradiance probes at a spacing (rows); ``error``: rel. L1
of the indirect diffuse light (the frame minus the frame without it)
against mc's (``indirect_diffuse = mc``), over the image: probes coarser
than the gap cannot see the occlusion between the cube and the floor.

References (the techniques measured; the maps implement none of them):
Majercik, Guertin, Nowrouzezahrai & McGuire 2019, "Dynamic Diffuse Global
Illumination with Ray-Traced Irradiance Fields", JCGT 8(2), Sec. 4-5;
Lagarde & Zanuttini 2012, "Local Image-based Lighting With
Parallax-corrected Cubemaps", SIGGRAPH talk; McGuire & Mara 2014,
"Efficient GPU Screen-Space Ray Tracing", JCGT 3(4).
"""
from __future__ import annotations

import os
import time
from typing import Dict

import numpy as np

from .charts import DPI, figure_link, grid_axes, markdown_table

#: Rows: probe spacing (scene units; the rooms are 6 x 2.4 x 4).  Each
#: divides the 6 units across into an even number of cells, so probes
#: stand half a spacing either side of the wall (an odd number would put
#: one inside the wall, where it sees back faces and is switched off).
SPACINGS = {"full": (0.25, 0.5, 1.0, 1.5), "quick": (0.3, 0.6, 1.0), "tiny": (1.0,)}
#: Columns: the dividing wall's thickness.
THICKNESS = {"full": (0.02, 0.05, 0.1, 0.2, 0.5), "quick": (0.02, 0.1, 0.5),
             "tiny": (0.02, 0.5)}
#: Image (width, height), camera rays per pixel, probe bake settings.
IMAGE = {"full": (64, 40), "quick": (48, 30), "tiny": (24, 15)}
SPP = {"full": 4, "quick": 2, "tiny": 1}
PROBE_SPP = {"full": 4, "quick": 2, "tiny": 1}
QUADRATURE = {"full": 4, "quick": 3, "tiny": 2}
VISIBILITY = ("none", "chebyshev")
SEED = 0

#: The parallax map: capture point offsets (fraction of the way from the
#: room's centre to the corner CORNER), floor roughness, image, mc spp.
OFFSETS = {"full": (0.0, 0.3, 0.6, 0.9), "quick": (0.0, 0.5, 0.9), "tiny": (0.0, 0.9)}
ROUGHNESS = {"full": (0.0, 0.1, 0.2, 0.4), "quick": (0.0, 0.2), "tiny": (0.0,)}
PX_IMAGE = {"full": (48, 36), "quick": (32, 24), "tiny": (24, 18)}
PX_MC_SPP = {"full": 512, "quick": 256, "tiny": 128}
CORNER = (0.9, 1.8, 0.9)
CENTRE = (0.0, 1.0, 0.0)

#: The SSR map: camera tilt (degrees down), ssr_thickness, the panel's
#: depth, image, mc spp, the fallback probe's resolution.
TILTS = {"full": (0.0, 5.0, 10.0, 15.0, 20.0), "quick": (0.0, 10.0, 20.0), "tiny": (0.0, 20.0)}
SSR_THICKNESS = {"full": (0.005, 0.02, 0.08, 0.3, 1.0), "quick": (0.01, 0.08, 0.5),
                 "tiny": (0.02, 0.5)}
SSR_PANEL = 0.05
SSR_IMAGE = {"full": (64, 48), "quick": (48, 36), "tiny": (24, 18)}
SSR_MC_SPP = {"full": 128, "quick": 64, "tiny": 16}
SSR_FALLBACK = ("environment", "probes")

#: The contact map: the cube's gap over the floor, probe spacing, image,
#: mc spp (twice, for its noise).
#: The spacings divide the 2-unit room into 8, 4, 2 and 1 cells, and the
#: gaps are such that no probe lies on the cube's faces (|x| = 0.3, y =
#: gap, gap + 0.6), where it would see half its sphere as back faces.
GAPS = {"full": (0.0, 0.05, 0.2, 0.3), "quick": (0.0, 0.1, 0.3), "tiny": (0.0, 0.3)}
CONTACT_SPACINGS = {"full": (0.25, 0.5, 1.0, 2.0), "quick": (0.25, 0.5, 1.0, 2.0),
                    "tiny": (0.5, 2.0)}
CONTACT_IMAGE = {"full": (48, 36), "quick": (32, 24), "tiny": (16, 12)}
CONTACT_MC_SPP = {"full": 512, "quick": 256, "tiny": 32}


def _mi():
    import mitsuba as mi
    return mi


def _render(d: dict, spp: int) -> np.ndarray:
    mi = _mi()
    return np.array(mi.render(mi.load_dict(d), spp=spp, seed=SEED), dtype=np.float64)


def leak_cell(spacing: float, thickness: float, visibility: str, mode: str) -> dict:
    """One cell: the dark and lit rooms' mean radiance by deferred with
    probes, and the bake's seconds."""
    import scenes
    w, h = IMAGE[mode]
    integ = {"type": "deferred", "indirect_diffuse": "probes",
             "probe_spacing": float(spacing), "probe_visibility": visibility,
             "probe_spp": PROBE_SPP[mode], "probe_quadrature": QUADRATURE[mode]}
    out = {}
    for camera in ("dark", "lit"):
        d = scenes.two_rooms(res=(w, h), spp=SPP[mode], wall_thickness=thickness,
                             doorway=False, camera=camera)
        d["integrator"] = integ
        mi = _mi()
        scene = mi.load_dict(d)
        img = np.array(mi.render(scene, spp=SPP[mode], seed=SEED), dtype=np.float64)
        out[camera] = float(img.mean())
        out["bake_s"] = float(scene.integrator().timings()["precompute"])
    out["leak"] = out["dark"] / out["lit"] if out["lit"] > 0 else float("nan")
    return out


def leak_map(mode: str = "quick", spacings=None, thicknesses=None) -> dict:
    """The leak over spacing x thickness for each probe_visibility
    (module docstring); ``truth_dark``: path_ref's dark room (0)."""
    import scenes
    spacings = tuple(spacings or SPACINGS[mode])
    thicknesses = tuple(thicknesses or THICKNESS[mode])
    w, h = IMAGE[mode]
    truth = _render(scenes.two_rooms(res=(w, h), spp=SPP[mode], doorway=False,
                                     wall_thickness=thicknesses[0], camera="dark"),
                    SPP[mode])
    m = {"name": "probe leak through a wall", "mode": mode, "spacings": spacings,
         "thickness": thicknesses, "image": (w, h), "spp": SPP[mode],
         "probe_spp": PROBE_SPP[mode], "quadrature": QUADRATURE[mode],
         "truth_dark": float(truth.max())}
    for vis in VISIBILITY:
        leak = np.zeros((len(spacings), len(thicknesses)))
        dark, lit, bake = np.zeros_like(leak), np.zeros_like(leak), np.zeros_like(leak)
        for i, s in enumerate(spacings):
            for j, t in enumerate(thicknesses):
                c = leak_cell(s, t, vis, mode)
                leak[i, j], dark[i, j], lit[i, j], bake[i, j] = (c["leak"], c["dark"],
                                                                 c["lit"], c["bake_s"])
        m[vis] = {"leak": leak, "dark": dark, "lit": lit, "bake_s": bake}
    return m


def _room(integ: dict, roughness: float, mode: str, spp: int, seed: int = SEED) -> np.ndarray:
    import scenes
    mi = _mi()
    d = scenes.mirror_room(res=PX_IMAGE[mode], roughness=roughness)
    d["integrator"] = integ
    return np.array(mi.render(mi.load_dict(d), spp=spp, seed=seed), dtype=np.float64)


def parallax_map(mode: str = "quick", offsets=None, roughness=None) -> dict:
    """The reflection probe's error over capture offset x floor roughness,
    box-projected and not (module docstring)."""
    offsets = tuple(offsets if offsets is not None else OFFSETS[mode])
    roughness = tuple(roughness if roughness is not None else ROUGHNESS[mode])
    base = {"type": "deferred", "area": "mc"}
    out = {"name": "reflection probe parallax", "mode": mode, "offsets": offsets,
           "roughness": roughness, "image": PX_IMAGE[mode], "mc_spp": PX_MC_SPP[mode]}
    err = {p: np.zeros((len(offsets), len(roughness))) for p in (True, False)}
    noise = np.zeros(len(roughness))
    for j, r in enumerate(roughness):
        direct = _room(base, r, mode, 16)
        mc = [_room(dict(base, indirect_specular="mc"), r, mode, PX_MC_SPP[mode], SEED + k)
              - direct for k in (1, 2)]
        ref = 0.5 * (mc[0] + mc[1])
        scale = max(float(np.abs(ref).sum()), 1e-12)
        noise[j] = 0.5 * float(np.abs(mc[0] - mc[1]).sum()) / scale
        for i, f in enumerate(offsets):
            c = ", ".join("%g" % (a + f * (b - a)) for a, b in zip(CENTRE, CORNER))
            for par in (True, False):
                img = _room(dict(base, indirect_specular="probes", refl_probe_center=c,
                                 refl_probe_parallax=par), r, mode, 16) - direct
                err[par][i, j] = float(np.abs(img - ref).sum()) / scale
    out["projected"], out["distant"], out["noise"] = err[True], err[False], noise
    return out


def ssr_map(mode: str = "quick", tilts=None, thicknesses=None) -> dict:
    """Screen-space reflections' error over thickness x camera tilt, alone
    and over the reflection probe (module docstring)."""
    import scenes
    mi = _mi()
    tilts = tuple(tilts if tilts is not None else TILTS[mode])
    thick = tuple(thicknesses if thicknesses is not None else SSR_THICKNESS[mode])
    res = SSR_IMAGE[mode]
    out = {"name": "screen-space reflections", "mode": mode, "tilts": tilts,
           "thickness": thick, "image": res, "mc_spp": SSR_MC_SPP[mode], "panel": SSR_PANEL}
    err = {f: np.zeros((len(thick), len(tilts))) for f in SSR_FALLBACK}
    onscreen = np.zeros(len(tilts))

    def render(integ, tilt, spp):
        d = scenes.reflecting_floor(res=res, tilt=tilt, panel_depth=SSR_PANEL)
        d["integrator"] = integ
        return np.array(mi.render(mi.load_dict(d), spp=spp, seed=SEED), dtype=np.float64)
    base = {"type": "deferred"}
    for j, tilt in enumerate(tilts):
        direct = render(base, tilt, 4)
        ref = render(dict(base, indirect_specular="mc"), tilt, SSR_MC_SPP[mode]) - direct
        scale = max(float(np.abs(ref).sum()), 1e-12)
        for i, t in enumerate(thick):
            for f in SSR_FALLBACK:
                img = render(dict(base, indirect_specular="ssr", ssr_fallback=f,
                                  ssr_thickness=float(t), refl_probe_res=16,
                                  refl_probe_spp=4), tilt, 4) - direct
                err[f][i, j] = float(np.abs(img - ref).sum()) / scale
                if f == "environment" and i == 0:
                    onscreen[j] = float(img.sum()) / max(float(ref.sum()), 1e-12)
    out.update({f: err[f] for f in SSR_FALLBACK})
    out["onscreen"] = onscreen
    return out


def contact_map(mode: str = "quick", spacings=None, gaps=None) -> dict:
    """The irradiance probes' error near a contact over spacing x gap
    (module docstring)."""
    import scenes
    mi = _mi()
    spacings = tuple(spacings if spacings is not None else CONTACT_SPACINGS[mode])
    gaps = tuple(gaps if gaps is not None else GAPS[mode])
    res = CONTACT_IMAGE[mode]
    out = {"name": "probe contact occlusion", "mode": mode, "spacings": spacings,
           "gaps": gaps, "image": res, "mc_spp": CONTACT_MC_SPP[mode],
           "probe_spp": PROBE_SPP[mode], "quadrature": QUADRATURE[mode]}
    err = np.zeros((len(spacings), len(gaps)))
    noise = np.zeros(len(gaps))

    def render(integ, gap, spp, seed=SEED):
        d = scenes.contact_room(res=res, gap=gap)
        d["integrator"] = integ
        return np.array(mi.render(mi.load_dict(d), spp=spp, seed=seed), dtype=np.float64)
    base = {"type": "deferred"}
    for j, gap in enumerate(gaps):
        direct = render(base, gap, 4)
        mc = [render(dict(base, indirect_diffuse="mc"), gap, CONTACT_MC_SPP[mode], SEED + k)
              - render(base, gap, CONTACT_MC_SPP[mode], SEED + k) for k in (1, 2)]
        ref = 0.5 * (mc[0] + mc[1])
        scale = max(float(np.abs(ref).sum()), 1e-12)
        noise[j] = 0.5 * float(np.abs(mc[0] - mc[1]).sum()) / scale
        for i, sp in enumerate(spacings):
            img = render(dict(base, indirect_diffuse="probes", probe_spacing=float(sp),
                              probe_spp=PROBE_SPP[mode], probe_quadrature=QUADRATURE[mode]),
                         gap, 4) - direct
            err[i, j] = float(np.abs(img - ref).sum()) / scale
    out["error"], out["noise"] = err, noise
    return out


def run_indirect_maps(mode: str = "quick", progress: bool = True) -> dict:
    """Every indirect-light map at ``mode``: the probes' leak, the
    reflection probe's parallax, the screen-space reflections' failures,
    the probes' missing contact occlusion."""
    out = {"mode": mode, "seconds": {}}
    for key, what, fn in (("leak", "probe leak, spacing x wall thickness", leak_map),
                          ("parallax", "reflection probe, capture offset x roughness",
                           parallax_map),
                          ("ssr", "screen-space reflections, thickness x camera tilt",
                           ssr_map),
                          ("contact", "probe contact occlusion, spacing x gap",
                           contact_map)):
        if progress:
            print("indirect maps: %s" % what, flush=True)
        t0 = time.perf_counter()
        out[key] = fn(mode)
        out["seconds"][key] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------ figures
def _log_panels(panels, xt, yt, xlabel, ylabel, suptitle, path, floor) -> str:
    """One heat-map panel per (title, grid) of ``panels``, log10 colour on a
    shared scale (values below ``floor`` shown at it), each cell annotated;
    rows ``yt``, columns ``xt``."""
    from .. import plots
    plt = plots.pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(len(panels) * (0.6 * len(xt) + 2.2),
                                                      0.4 * len(yt) + 1.7), dpi=DPI)
    lo = max(floor, min(float(np.nanmin(g)) for _, g in panels))
    hi = max(float(np.nanmax(g)) for _, g in panels)
    for ax, (title, g) in zip(np.atleast_1d(axes), panels):
        im = ax.imshow(np.log10(np.maximum(g, floor)), cmap="magma", aspect="auto",
                       origin="lower", vmin=np.log10(lo), vmax=np.log10(max(hi, lo * 1.01)))
        for (i, j), v in np.ndenumerate(g):
            ax.text(j, i, "%.3f" % v, ha="center", va="center", fontsize=5, color="c")
        grid_axes(ax, fig, im, xt, yt, xlabel, ylabel, title, title_size=6)
    fig.suptitle(suptitle, fontsize=7)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def heatmap_leak(m: dict, path: str) -> str:
    """One panel per probe_visibility: the leak, rows spacing, columns thickness."""
    return _log_panels(
        [("probe_visibility = %s: dark room / lit room (log10 colour)" % vis, m[vis]["leak"])
         for vis in VISIBILITY],
        ["%g" % t for t in m["thickness"]], ["%g" % s for s in m["spacings"]],
        "wall thickness", "probe spacing",
        "%s (truth: 0; %d x %d px, bake %d x %d^2 rays x %d paths a probe)"
        % (m["name"], m["image"][0], m["image"][1], 8, m["quadrature"], m["probe_spp"]),
        path, 1e-4)


def heatmap_parallax(m: dict, path: str) -> str:
    """Two panels (box-projected, distant): rel. L1 against mc, rows capture
    offset, columns roughness."""
    return _log_panels(
        [("%s lookup: rel. L1 vs mc (log10 colour)" % key, m[key])
         for key in ("projected", "distant")],
        ["%g" % r for r in m["roughness"]], ["%g" % o for o in m["offsets"]],
        "floor roughness", "capture point: fraction of the way to the corner",
        "%s (mc noise %s)" % (m["name"], ", ".join("%.3f" % n for n in m["noise"])),
        path, 1e-3)


def heatmap_ssr(m: dict, path: str) -> str:
    """One panel per ssr_fallback: rel. L1 against mc, rows thickness,
    columns camera tilt."""
    return _log_panels(
        [("ssr_fallback = %s: rel. L1 vs mc (log10 colour)" % f, m[f]) for f in SSR_FALLBACK],
        ["%g" % t for t in m["tilts"]], ["%g" % t for t in m["thickness"]],
        "camera tilt down (deg)", "ssr_thickness",
        "%s (%d x %d px; panel %g deep; on-screen share of the reflection: %s)"
        % (m["name"], m["image"][0], m["image"][1], m["panel"],
           ", ".join("%.2f" % v for v in m["onscreen"])), path, 1e-2)


def heatmap_contact(m: dict, path: str) -> str:
    """Rel. L1 of the probes' indirect diffuse against mc, rows spacing,
    columns gap."""
    return _log_panels(
        [("indirect_diffuse = probes: rel. L1 vs mc (log10 colour)", m["error"])],
        ["%g" % g for g in m["gaps"]], ["%g" % s for s in m["spacings"]],
        "gap between cube and floor", "probe spacing",
        "%s (%d x %d px; mc noise %s)" % (m["name"], m["image"][0], m["image"][1],
                                         ", ".join("%.3f" % n for n in m["noise"])),
        path, 1e-2)


def all_figures(maps: dict, fig_dir: str) -> Dict[str, str]:
    """PNG per map in ``fig_dir`` (indirect_*.png); stored in maps['figures']."""
    os.makedirs(fig_dir, exist_ok=True)
    out = {}
    m = maps.get("leak")
    if m:
        out[m["name"]] = heatmap_leak(m, os.path.join(fig_dir, "indirect_leak.png"))
    m = maps.get("parallax")
    if m:
        out[m["name"]] = heatmap_parallax(m, os.path.join(fig_dir, "indirect_parallax.png"))
    m = maps.get("ssr")
    if m:
        out[m["name"]] = heatmap_ssr(m, os.path.join(fig_dir, "indirect_ssr.png"))
    m = maps.get("contact")
    if m:
        out[m["name"]] = heatmap_contact(m, os.path.join(fig_dir, "indirect_contact.png"))
    maps["figures"] = out
    return out


# ------------------------------------------------------------ report
def _pair_table(corner, rows, columns, a, b):
    """A map's table whose cells are two grids side by side, "a / b"."""
    return markdown_table(corner, ["%g" % c for c in columns], [
        ("%g" % r, ["%.3f / %.3f" % (a[i, j], b[i, j]) for j in range(len(columns))])
        for i, r in enumerate(rows)])


def report_section(maps: dict, out_dir: str) -> str:
    figs = maps.get("figures", {})
    m = maps.get("leak")
    L = ["## Indirect-light failure maps\n",
         "Mode %s. Produced by `shading.tools.bench.indirect_maps`.\n" % maps["mode"]]
    if not m:
        return "\n".join(L)
    L.append("### %s\n" % m["name"])
    L.append(figure_link(figs, m["name"], out_dir))
    L.append("`scenes.two_rooms` without its doorway: the light in one room, the other black "
             "in truth (path_ref's largest pixel there: %g). `deferred` with "
             "`indirect_diffuse = probes` (%d camera rays a pixel; the bake %d x %d^2 rays x %d "
             "paths a probe); cells: the dark room's mean radiance over the lit room's "
             "(mirrored camera, same settings), so 0 is no leak.\n"
             % (m["truth_dark"], m["spp"], 8, m["quadrature"], m["probe_spp"]))
    for vis in VISIBILITY:
        L.append("**probe_visibility = %s**\n" % vis)
        L += markdown_table("spacing \\ thickness", ["%g" % t for t in m["thickness"]], [
            ("%g" % s, ["%.4f" % m[vis]["leak"][i, j] for j in range(len(m["thickness"]))])
            for i, s in enumerate(m["spacings"])])
        L.append("")
    bake = m[VISIBILITY[-1]]["bake_s"]
    L.append("Bake time per cell (chebyshev): %.2f-%.2f s.\n" % (float(bake.min()),
                                                                 float(bake.max())))
    p = maps.get("parallax")
    if p:
        L.append("### %s\n" % p["name"])
        L.append(figure_link(figs, p["name"], out_dir))
        L.append("`scenes.mirror_room` (%d x %d px): the floor's indirect specular light from "
                 "the reflection probe captured between the room's centre and a corner, "
                 "against mc (%d spp, twice; its noise: %s). Cells: box-projected / distant "
                 "lookup rel. L1.\n" % (p["image"][0], p["image"][1], p["mc_spp"],
                                         ", ".join("%.3f" % n for n in p["noise"])))
        L += _pair_table("offset \\ roughness", p["offsets"], p["roughness"], p["projected"],
                         p["distant"])
        L.append("")
    q = maps.get("ssr")
    if q:
        L.append("### %s\n" % q["name"])
        L.append(figure_link(figs, q["name"], out_dir))
        L.append("`scenes.reflecting_floor` (%d x %d px): a mirror floor reflecting a wall and "
                 "a panel %g deep floating before it; the floor's indirect specular light by "
                 "`indirect_specular = ssr` against mc (%d spp), as the camera tilts down "
                 "(columns; the share of mc's reflection the screen alone gives: %s) over "
                 "`ssr_thickness` (rows). Cells: rel. L1 with `ssr_fallback` = environment / "
                 "probes.\n" % (q["image"][0], q["image"][1], q["panel"], q["mc_spp"],
                                 ", ".join("%.2f" % v for v in q["onscreen"])))
        L += _pair_table("thickness \\ tilt", q["thickness"], q["tilts"], q["environment"],
                         q["probes"])
        L.append("")
    c = maps.get("contact")
    if c:
        L.append("### %s\n" % c["name"])
        L.append(figure_link(figs, c["name"], out_dir))
        L.append("`scenes.contact_room` (%d x %d px): a cube floating a gap (columns) over "
                 "the floor of a closed room; the indirect diffuse light by irradiance probes "
                 "at a spacing (rows; bake %d x %d^2 rays x %d paths a probe) against mc "
                 "(%d spp, twice; its noise: %s). Cells: rel. L1.\n"
                 % (c["image"][0], c["image"][1], 8, c["quadrature"], c["probe_spp"],
                    c["mc_spp"], ", ".join("%.3f" % n for n in c["noise"])))
        L += markdown_table("spacing \\ gap", ["%g" % g for g in c["gaps"]], [
            ("%g" % sp, ["%.3f" % c["error"][i, j] for j in range(len(c["gaps"]))])
            for i, sp in enumerate(c["spacings"])])
        L.append("")
    return "\n".join(L)
