"""The indirect-light failure map (shading.tools.bench.indirect_maps) in
'tiny' mode: it runs, its figure and report section are written, and what
the physics fixes:

- two closed rooms: the unlit one is black in truth (path_ref renders 0);
- probes 1 apart straddle a 0.02-thick wall: without visibility the
  dark room reads the lit room's probes (leak 0.035 of the lit room's
  brightness measured); Majercik et al.'s Chebyshev test on the probes'
  distance moments cuts it (0.0024 measured, 15x less); a 0.5-thick wall
  leaks less than a 0.02 one with either setting;
- a mirror floor in a Lambert room that is the reflection probe's box:
  the box-projected lookup is right wherever the probe was captured (rel.
  L1 against mc 0.20 at the centre, 0.28 near a corner, mostly mc's own
  noise 0.12 at 'tiny'), the distant one is not even at the centre (0.53:
  the floor seen is far from it);
- screen-space reflections of a mirror floor: with the whole reflected
  wall on the screen they give most of mc's reflection (0.83 of it
  measured at 'tiny'), with the camera tilted down 20 deg a small part
  (0.21); the reflection probe behind them fills the rest (rel. L1 0.84
  -> 0.54);
- one irradiance probe in a room 2 wide misses the indirect light's
  variation that probes 0.5 apart catch (rel. L1 against mc 0.17 and
  0.26 at gaps 0 and 0.3, against 0.11 and 0.12 measured; mc's own noise
  0.07)."""
from __future__ import annotations

import os

import numpy as np
import pytest

from shading.tools.bench import indirect_maps


@pytest.fixture(scope="module")
def maps():
    return indirect_maps.run_indirect_maps("tiny", progress=False)


def test_tiny_map_runs_and_is_finite(maps, tmp_path):
    m = maps["leak"]
    shape = (len(indirect_maps.SPACINGS["tiny"]), len(indirect_maps.THICKNESS["tiny"]))
    for vis in indirect_maps.VISIBILITY:
        for q in ("leak", "dark", "lit", "bake_s"):
            g = np.asarray(m[vis][q])
            assert g.shape == shape and np.all(np.isfinite(g)) and np.all(g >= 0), (vis, q, g)
        assert np.all(m[vis]["lit"] > 0.05)
    figs = indirect_maps.all_figures(maps, str(tmp_path))
    assert len(figs) == 4 and all(os.path.getsize(p) > 1000 for p in figs.values())
    text = indirect_maps.report_section(maps, str(tmp_path))
    assert "probe leak" in text and "parallax" in text and "nan" not in text.lower()
    assert "screen-space reflections" in text and "contact" in text
    for key, shape in (("ssr", ("thickness", "tilts")), ("contact", ("spacings", "gaps"))):
        m = maps[key]
        for grid in ([m[f] for f in indirect_maps.SSR_FALLBACK] if key == "ssr"
                     else [m["error"]]):
            assert grid.shape == tuple(len(m[a]) for a in shape)
            assert np.all(np.isfinite(grid)) and np.all(grid >= 0)
    p = maps["parallax"]
    for key in ("projected", "distant"):
        assert p[key].shape == (len(p["offsets"]), len(p["roughness"]))
        assert np.all(np.isfinite(p[key]))


def test_the_dark_room_is_black_in_truth(maps):
    assert maps["leak"]["truth_dark"] == 0.0


def test_chebyshev_cuts_the_leak_through_a_thin_wall(maps):
    m = maps["leak"]
    thin = indirect_maps.THICKNESS["tiny"].index(0.02)
    none, cheb = m["none"]["leak"][0, thin], m["chebyshev"]["leak"][0, thin]
    assert none > 0.02, "the setting must leak without visibility for the test to tell"
    assert cheb < 0.25 * none, (cheb, none)
    for vis in indirect_maps.VISIBILITY:
        assert m[vis]["leak"][0, -1] < m[vis]["leak"][0, thin], vis


def test_box_projection_fixes_the_parallax(maps):
    p = maps["parallax"]
    assert np.all(p["projected"] < 0.35), p["projected"]
    assert np.all(p["distant"] > 1.5 * p["projected"]), (p["distant"], p["projected"])


def test_ssr_fails_off_screen_and_the_probe_fills_in(maps):
    q = maps["ssr"]
    assert q["onscreen"][0] > 0.75, q["onscreen"]
    assert q["onscreen"][-1] < 0.3, q["onscreen"]
    assert np.all(q["probes"][:, -1] < 0.75 * q["environment"][:, -1]), q


def test_coarse_probes_miss_the_contact(maps):
    c = maps["contact"]
    fine, coarse = indirect_maps.CONTACT_SPACINGS["tiny"]
    assert c["spacings"] == (fine, coarse)
    assert np.all(c["error"][1] > 1.3 * c["error"][0]), c["error"]
