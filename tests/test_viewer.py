"""The HTML image comparator (shading/tools/viewer.py, issue 27), in a
real browser: headless Chromium (Debian's ``chromium``; .ci/run installs
it where it can, and these tests skip with a message where it is absent)
loads a page offline, its ``#selftest`` drives every view, and the test
reads what the canvas showed:

- the displayed sRGB of a pixel against shading.tools.imageio.tonemap of
  the image's linear value (the JavaScript display transform is a
  transcription of it; exposure, all three tone mappers);
- swapping B changes the right half and not the left; the split moved to
  the right edge shows A there; the FLIP layer shows matplotlib's magma
  colour of the FLIP error;
- no console error, and a screenshot that is not blank.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from shading.tools import viewer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium); "
                             "the viewer's browser tests need it")

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--hide-scrollbars"]


def chromium(url, tmp_path, *extra, timeout=120):
    """Run headless Chromium on ``url``: (stdout, stderr)."""
    prof = tmp_path / "profile"
    prof.mkdir(exist_ok=True)
    cmd = [CHROMIUM, *FLAGS, "--user-data-dir=%s" % prof, "--enable-logging=stderr", "--v=0",
           "--virtual-time-budget=20000", *extra, url]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return out.stdout, out.stderr


def console_errors(stderr):
    return [l for l in stderr.splitlines()
            if "CONSOLE" in l and ("Uncaught" in l or "Error" in l or ":ERROR:" in l)]


def images(h=24, w=32):
    """A reference (a gradient over a wide range, HDR on the right) and two
    variants."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    ref = np.stack([x / w * 4.0, y / h, 0.25 + 0 * x], axis=-1)
    brighter = ref * 1.5
    noisy = ref + np.random.default_rng(0).normal(0, 0.05, ref.shape)
    return ref, brighter, noisy


def selftest_page(tmp_path):
    ref, b1, b2 = images()
    comps = [viewer.comparison("gradient", ref, [("brighter", b1, {"FLIP": 0.1}),
                                                 ("noisy", b2, {"time": "3 ms"})]),
             viewer.comparison("second view", ref * 0.5, [("same", ref * 0.5, {})])]
    path = viewer.write_page(str(tmp_path / "page.html"), "viewer test", comps,
                             before="# intro\n\nSome **text** and a table:\n\n| a | b |\n|---|---|\n"
                                    "| 1 | 2 |\n", markdown=True)
    return path, comps, (ref, b1, b2)


def expected_display(rgb, exposure=0.0, operator="none"):
    from shading.tools import imageio
    return np.round(255 * imageio.tonemap(np.asarray(rgb, float)[None, None, :], exposure,
                                          operator)[0, 0]).astype(int)


def test_encode_round_trip_and_markdown():
    ref, _, _ = images()
    e = viewer.encode_image(ref)
    import base64
    import zlib
    back = np.frombuffer(zlib.decompress(base64.b64decode(e["rgb"])), "<f2").reshape(
        e["h"], e["w"], 3)
    np.testing.assert_allclose(back, ref, rtol=1e-3, atol=1e-4)
    big = np.ones((1100, 900, 3))
    assert viewer.encode_image(big)["w"] == 900 // 3      # factor 3: 1100 -> 366 <= 512
    with pytest.raises(ValueError, match="H x W x 3"):
        viewer.encode_image(np.ones((4, 4, 2)))
    h = viewer.markdown_to_html("## Title\n\ntext `code` **bold**\n\n![fig](figures/a.png)\n\n"
                                "| x | y |\n|---|---|\n| 1 | <2> |\n\n- one\n- two\n")
    assert "<h2>Title</h2>" in h and "<code>code</code>" in h and "<strong>bold</strong>" in h
    assert '<img alt="fig" src="figures/a.png">' in h and "<td>&lt;2&gt;</td>" in h
    assert h.count("<li>") == 2


@needs_browser
def test_comparator_in_headless_chromium(tmp_path):
    path, comps, (ref, b1, b2) = selftest_page(tmp_path)
    out, err = chromium("file://%s#selftest" % path, tmp_path, "--dump-dom")
    assert not console_errors(err), console_errors(err)
    m = re.search(r'<pre id="selftest">(.*?)</pre>', out, re.S)
    assert m, out[-2000:]
    res = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert res["errors"] == [], res["errors"]
    assert len(res["views"]) == 2
    v = res["views"][0]
    assert v["images"] == 3
    W, H = v["width"], v["height"]
    h, w = ref.shape[:2]
    # the probed canvas pixel (0.75 W, 0.5 H) and the image pixel it shows
    px = int(((int(0.75 * W) + 0.5) / W) * w)
    py = int(((int(0.5 * H) + 0.5) / H) * h)

    def f16(a):
        return a.astype(np.float16).astype(np.float64)
    # A = B = reference: the reference's pixel through the display transform
    assert np.abs(np.array(v["ref_right"]) - expected_display(f16(ref[py, px]))).max() <= 1
    # B = the last image ("noisy"): its pixel on the right
    assert np.abs(np.array(v["b_right"]) - expected_display(f16(b2[py, px]))).max() <= 1
    assert v["b_right"] != v["ref_right"] and v["left_unchanged"]
    assert v["split_right_shows_a"] and v["hover_left_shows_b"]
    # exposure +2 EV
    assert np.abs(np.array(v["exposed_right"]) - expected_display(f16(b2[py, px]), 2.0)).max() <= 1
    # the FLIP layer: magma of B's FLIP error at that pixel
    from matplotlib import colormaps
    from shading.tools.bench import metrics
    if metrics.flip_available():
        fl = metrics.flip_map(b2.astype(np.float32), ref.astype(np.float32))[py, px]
        want = np.round(np.array(colormaps["magma"](np.clip(fl, 0, 1))[:3]) * 255)
        assert np.abs(np.array(v["flip_right"]) - want).max() <= 1
    # the transcribed tone mappers against imageio.tonemap
    cols = [[0.18, 0.18, 0.18], [0.9, 0.5, 0.1], [4.0, 2.0, 1.0], [0.02, 0.0, 0.05]]
    for op, got in zip(["none", "neutral", "aces"], v["tonemap"]):
        for c, g in zip(cols, got):
            assert np.abs(np.array(g) - expected_display(c, 0.0, op)).max() <= 1, (op, c, g)
    assert v["zoomed"] == 4


@needs_browser
def test_screenshot_shows_the_images(tmp_path):
    path, _, _ = selftest_page(tmp_path)
    shot = tmp_path / "shot.png"
    _, err = chromium("file://%s" % path, tmp_path, "--screenshot=%s" % shot,
                      "--window-size=1000,900")
    assert shot.exists(), err[-2000:]
    from shading.tools import imageio
    img = imageio.read_png(str(shot))
    assert img.shape[0] >= 800
    # the canvas (dark stage, a bright gradient) is there: many distinct colours
    assert len(np.unique(np.round(img[..., :3] * 255).reshape(-1, 3), axis=0)) > 200


@needs_browser
def test_address_opens_a_view_in_a_state(tmp_path):
    """#view=K&b=..&split=..&layer=..: that view opens so (its data-state)."""
    path, _, _ = selftest_page(tmp_path)
    out, _ = chromium("file://%s#view=0&b=2&split=0.3&layer=flip" % path, tmp_path, "--dump-dom")
    states = [json.loads(s.replace("&quot;", '"'))
              for s in re.findall(r'data-state="([^"]*)"', out)]
    assert states[0] == {"a": 0, "b": 2, "split": 0.3, "layer": "flip", "zoom": 1}
    assert states[1]["b"] == 1 and states[1]["split"] == 0.5
