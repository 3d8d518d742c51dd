"""The denoising failure map (shading.tools.bench.denoise_maps).

``samples_worth`` against a closed form: on a raw curve FLIP = c / sqrt(spp)
(the Monte Carlo rate) the log-log interpolation is exact, so a denoised
FLIP of c / sqrt(k) is worth exactly k samples, inside the curve and
extrapolated past its ends.  The map itself in 'tiny' mode (where pyoidn
is installed): every case and spp measured, the figure and report
written; its figures' accuracy is the full and quick runs' business.
"""
import os

import numpy as np
import pytest

from shading.tools import denoise as D
from shading.tools.bench import denoise_maps as M


def test_samples_worth_on_the_monte_carlo_rate():
    raw = {s: 0.3 / np.sqrt(s) for s in (1, 2, 4, 8, 16)}
    for k in (1.0, 3.0, 7.5, 16.0, 40.0, 0.5):
        assert M.samples_worth(0.3 / np.sqrt(k), raw) == pytest.approx(k, rel=1e-9)
    # capped at 64 x the curve's last spp; a noisy curve is made monotone
    assert M.samples_worth(1e-6, raw) == pytest.approx(64 * 16)
    bumpy = dict(raw)
    bumpy[8] = 0.2                          # 8 spp worse than 4: ignored
    assert M.samples_worth(0.3 / np.sqrt(4), bumpy) == pytest.approx(4, rel=1e-9)
    # between 8 and 16 spp the curve runs from 4 spp's 0.15 (8 spp's worse
    # value dropped) to 16 spp's 0.075: slope -1, so FLIP 0.1 is worth 12
    assert M.samples_worth(0.1, bumpy) == pytest.approx(12.0, rel=1e-9)


def test_every_case_builds():
    import mitsuba as mi
    for case in M.CASES:
        scene = mi.load_dict(M.case_scene(case, 8))
        assert scene.sensors()[0].film().rfilter().is_box_filter(), case
    with pytest.raises(KeyError, match="unknown case"):
        M.case_scene("smoke", 8)


@pytest.mark.skipif(not D.available(), reason="pyoidn (Open Image Denoise) is not installed")
def test_tiny_map_figure_and_report(tmp_path):
    maps = M.run_denoise_maps("tiny", progress=False)
    assert list(maps["cases"]) == list(M.CASES)
    for case, c in maps["cases"].items():
        assert set(c["raw"]) == set(M.RAW_SPP["tiny"])
        for key in ("colour", "aux"):
            for s in M.SPP["tiny"]:
                cell = c["denoised"][key][s]
                assert np.isfinite(cell["flip"]) and cell["worth"] > 0 and cell["time_s"] > 0
    figs = M.all_figures(maps, str(tmp_path / "figures"))
    assert os.path.getsize(figs["denoising"]) > 5000
    text = M.report_section(maps, str(tmp_path))
    assert "## Where denoising fails" in text and "figures/denoise_worth.png" in text
    assert text.count("| glossy reflections |") == 2


def test_report_without_the_denoiser(monkeypatch):
    monkeypatch.setattr(D, "available", lambda: False)
    maps = M.run_denoise_maps("tiny", progress=False)
    assert maps["skipped"].startswith("pyoidn is not installed")
    assert M.all_figures(maps, "/nonexistent-not-written") == {}
    assert "Not measured: pyoidn" in M.report_section(maps, ".")
