"""Cube maps (shading.realtime.ibl.cubemap): geometry, seamless lookups, the irradiance
map against closed forms, the split-sum prefiltered map against a scipy
quadrature of its integral.

Errors measured (llvm_ad_rgb, float32 texels) and bounded below:
irradiance_map at res 32 (quadrature n = 32 per hemisphere)
    at texel centres: L = 1: 1.4e-4 (4.5e-5 of pi), L = w_z: 1e-6,
                      L = max(w_z, 0): 4.9e-5;
    looked up at random directions (adds bilinear error ~ 1/res^2:
    0.032, 0.0078, 0.0020 at res 8, 16, 32): L = w_z: 2.0e-3, sky 1.9e-3.
"""
import math

import drjit as dr
import numpy as np
import pytest
from scipy import integrate
from scipy.special import eval_legendre

import drjit.llvm.ad as L
from shading.realtime.ibl import cubemap as cm

def rng(seed):
    """Each test's own generator (a module-level one made results depend on
    which tests ran before: test_irradiance_map_analytic[linear] failed
    alone)."""
    return np.random.default_rng(seed)


def arr(x):
    """numpy (N, 3) or (3, N) -> Array3f."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] != 3:
        x = x.T
    return L.Array3f(*(L.Float(c) for c in x))


def random_dirs(n=4000, seed=11):
    v = rng(seed).normal(size=(3, n))
    return v / np.linalg.norm(v, axis=0)


def smooth(o):
    return L.Array3f(1 + o.x + 0.5 * o.y * o.z, 2 + dr.sin(3 * o.y), dr.exp(o.z))


def sky(o):
    return L.Array3f(dr.maximum(o.z, 0.0))


def sky_irradiance(n_z, l_max=200):
    """E(n) = ∫ max(w_z, 0) max(n.w, 0) dw by Funk-Hecke: Σ_l (2l+1)/(4pi)
    c_l^2 P_l(n_z) with c_l = 2pi ∫_0^1 P_l(t) t dt by 300-point Gauss-Legendre
    (tail beyond l = 200 < 1e-8; spot-checked against scipy's dblquad)."""
    t, w = np.polynomial.legendre.leggauss(300)
    t, w = 0.5 * (t + 1), 0.5 * w
    E = np.zeros_like(np.asarray(n_z, dtype=np.float64))
    for l in range(l_max + 1):
        c = 2 * np.pi * np.sum(w * eval_legendre(l, t) * t)
        E = E + (2 * l + 1) / (4 * np.pi) * c * c * eval_legendre(l, n_z)
    return E


def test_sky_irradiance_reference():
    def f(phi, th, s, nz):
        return max(math.cos(th), 0) * max(s * math.sin(th) * math.cos(phi) + nz * math.cos(th), 0) * math.sin(th)
    for nz in (0.5, -0.5):
        ref = integrate.dblquad(f, 0, math.pi / 2, 0, 2 * math.pi, args=(math.sqrt(1 - nz * nz), nz))[0]
        assert abs(sky_irradiance(nz) - ref) < 1e-7
    np.testing.assert_allclose(sky_irradiance(np.array([1.0, 0.0, -1.0])), [2 * math.pi / 3, 2 / 3, 0], atol=1e-7)


# ---------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------

def test_texels_cover_the_sphere():
    """Solid angles sum to 4 pi (exact in float64; float32 as stored); every
    texel centre maps back to its own face and (s, t); each face's centre
    direction is its axis (OpenGL Table 8.19)."""
    for res in (1, 3, 32):
        assert abs(cm.texel_solid_angles_np(res).sum() - 4 * math.pi) < 1e-12
    d, omega = cm.CubeMap.directions(16, L)
    assert abs(dr.sum(omega)[0] - 4 * math.pi) < 1e-4
    assert np.abs(dr.norm(d).numpy() - 1).max() < 1e-6
    face, s, t = cm.face_coords(d)
    c, _ = cm.face_coords_np(16)
    tt, ss = np.meshgrid(c, c, indexing="ij")
    np.testing.assert_array_equal(np.array(face), np.repeat(np.arange(6), 256))
    np.testing.assert_allclose(np.array(s), np.tile(ss.reshape(-1), 6), atol=1e-6)
    np.testing.assert_allclose(np.array(t), np.tile(tt.reshape(-1), 6), atol=1e-6)
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    np.testing.assert_allclose(cm.texel_directions_np(1)[:, 0, 0], axes, atol=1e-12)
    # solid angle agrees with the Jacobian (1 + s^2 + t^2)^(-3/2) ds dt at a texel
    om = cm.texel_solid_angles_np(64)[0]
    np.testing.assert_allclose(om[0, 0], (2 / 64) ** 2 * (1 + 2 * (1 - 1 / 64) ** 2) ** -1.5, rtol=1e-3)


def test_face_table_is_the_documented_one():
    """The OpenGL Table 8.19 directions of the module docstring, texel by
    texel: face f, row i <-> t, column j <-> s."""
    table = [lambda s, t: (1, -t, -s), lambda s, t: (-1, -t, s), lambda s, t: (s, 1, t),
             lambda s, t: (s, -1, -t), lambda s, t: (s, -t, 1), lambda s, t: (-s, -t, -1)]
    res = 4
    c = 2 * (np.arange(res) + 0.5) / res - 1
    d = cm.texel_directions_np(res)
    for f, dir_of in enumerate(table):
        for i, t in enumerate(c):
            for j, s in enumerate(c):
                ref = np.array(dir_of(s, t), dtype=np.float64)
                np.testing.assert_allclose(d[f, i, j], ref / np.linalg.norm(ref), atol=1e-12)


def test_fis_lod_at_alpha_one():
    """At alpha = 1 (roughness 1) and n = v every reflected direction has
    density D/4 = 1/(4 pi), so the lod of N samples over a res^2 source is
    0.5 log2((4 pi / N) / (4 pi / (6 res^2))) = 0.5 log2(6 res^2 / N)."""
    from shading.models import microfacet
    l_local = arr(random_dirs(50) * np.array([[1], [1], [0]]) + np.array([[0], [0], [2]]))
    l_local = dr.normalize(l_local)
    pdf = microfacet.pdf_vndf_reflect_ggx(L.Array3f(0, 0, 1), l_local, 1.0, 1.0)
    np.testing.assert_allclose(np.array(pdf), 1 / (4 * np.pi), rtol=1e-5)
    lod = cm.fis_lod(pdf, 64, 4 * np.pi / (6 * 128 ** 2), lod_bias=0.0)
    np.testing.assert_allclose(np.array(lod), 0.5 * np.log2(6 * 128 ** 2 / 64), rtol=1e-5)


def test_lookup_at_texel_centres_returns_the_texel():
    tex = rng(12).random((6, 8, 8, 3))
    d, _ = cm.CubeMap.directions(8, L)
    got = np.array(cm.CubeMap(tex, L).lookup(d)).T.reshape(6, 8, 8, 3)
    assert np.abs(got - tex).max() < 1e-6


def edge_pairs(n=2000, eps=1e-4):
    """Points just either side of a cube edge: (inside face f, across the edge)."""
    F = cm.FACES
    g = rng(13)
    f, which, c = g.integers(0, 6, n), g.integers(0, 4, n), g.uniform(-1, 1, n)
    s = np.where(which == 0, 1.0, np.where(which == 1, -1.0, c))
    t = np.where(which == 2, 1.0, np.where(which == 3, -1.0, c))
    p = F[f, 0] + s[:, None] * F[f, 1] + t[:, None] * F[f, 2]
    out = (np.where(which[:, None] == 0, F[f, 1], 0) - np.where(which[:, None] == 1, F[f, 1], 0)
           + np.where(which[:, None] == 2, F[f, 2], 0) - np.where(which[:, None] == 3, F[f, 2], 0))
    return p - eps * out, p + eps * out


def texel_gradient(texels):
    return max(np.abs(np.diff(texels, axis=1)).max(), np.abs(np.diff(texels, axis=2)).max())


@pytest.mark.parametrize("res", [8, 32])
def test_seamless_across_edges_and_corners(res):
    """A smooth environment's cube map: lookups 1e-4 either side of an edge,
    and just inside each of the three faces at a corner, differ by < 10 % of
    the largest texel-to-texel difference (measured 5 % at edges, 4 % at
    corners; clamping to the face edge instead gives ~50 %)."""
    c = cm.CubeMap.from_radiance(smooth, res, L)
    grad = texel_gradient(c.texels)
    a, b = edge_pairs()
    assert (np.array(cm.face_coords(arr(a))[0]) != np.array(cm.face_coords(arr(b))[0])).all()
    jump = np.abs(np.array(c.lookup(arr(a))) - np.array(c.lookup(arr(b)))).max()
    assert jump < 0.1 * grad, (jump, grad)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    pts = []
    for k in range(3):
        p = corners.copy()
        p[:, k] *= 1 + 1e-4                        # just inside the face of axis k
        pts.append(p)
    v = np.array(c.lookup(arr(np.concatenate(pts)))).T.reshape(3, 8, 3)
    assert np.abs(v - v.mean(axis=0)).max() < 0.1 * grad


def test_cubemap_rejects_bad_shapes():
    with pytest.raises(ValueError):
        cm.CubeMap(np.zeros((6, 4, 5, 3)), L)


# ---------------------------------------------------------------------------
# Irradiance map
# ---------------------------------------------------------------------------

IRRADIANCE_CASES = {
    # name: (radiance, exact E(n) for numpy (3, N) normals, bound at texels, bound at
    # lookups).  The lookup bounds hold the 32^2 map's bilinear error at its worst:
    # measured over 400 k random directions 6.4e-3 (linear, 0.3 % of 2 pi / 3) and
    # 4.4e-3 (sky); a 4000-direction sample's maximum ranges 1.9e-3 .. 5.7e-3 with
    # the seed, so the test reads 100 k directions.
    "constant": (lambda o: L.Array3f(1.0) + 0 * o, lambda n: np.pi + 0 * n[2], 3e-4, 3e-4),
    "linear": (lambda o: L.Array3f(o.z), lambda n: 2 * np.pi / 3 * n[2], 1e-5, 7e-3),
    "sky": (sky, lambda n: sky_irradiance(n[2]), 1e-4, 5e-3),
}


#: Extra error of the default (cell-mean) radiance read against reading L
#: at the nodes, at n = N_IRRADIANCE: the cell mean's offset from its node,
#: measured 4.1e-4 for L = w_z, 1.1e-4 for the sky (relative ~2e-4).
CELL_MEAN_TOL = 6e-4


@pytest.mark.parametrize("name", sorted(IRRADIANCE_CASES))
def test_irradiance_map_analytic(name):
    """At the nodes (supersample=0) the quadrature is as exact as its
    degree; the default, cell-averaged read adds at most CELL_MEAN_TOL."""
    radiance, exact, tol_texel, tol_lookup = IRRADIANCE_CASES[name]
    n = cm.texel_directions_np(32).reshape(-1, 3).T
    v = random_dirs(100_000)
    for supersample, extra in ((0, 0.0), (cm.SUPERSAMPLE, CELL_MEAN_TOL)):
        im = cm.irradiance_map(radiance, 32, like=L, supersample=supersample)
        E = im.texels.reshape(-1, 3)
        assert np.abs(E - exact(n)[:, None]).max() < tol_texel + extra, supersample
        assert np.abs(np.array(im.lookup(arr(v))) - exact(v)).max() < tol_lookup + extra


def test_small_sun_keeps_its_power():
    """A disc of 2 degrees radius giving irradiance 1 at normal incidence
    (L = 1 / (pi sin^2 r), E(s) = 1 exactly at n = s): the cell-averaged
    read gives 1 within 3 % at random sun directions (measured 1.8 %),
    reading L at the nodes aliases it (measured errors of 50 % and more)."""
    import drjit as dr

    r = math.radians(2.0)
    l_sun = 1.0 / (math.pi * math.sin(r) ** 2)
    rs = np.random.default_rng(3)
    worst = {0: 0.0, cm.SUPERSAMPLE: 0.0}
    for _ in range(6):
        s = rs.normal(size=3)
        s /= np.linalg.norm(s)

        def radiance(o, s=s):
            c = o.x * s[0] + o.y * s[1] + o.z * s[2]
            return L.Array3f(dr.select(c >= math.cos(r), l_sun, 0.0))
        for supersample in worst:
            im = cm.irradiance_map(radiance, 8, like=L, supersample=supersample)
            e = float(im.lookup(L.Array3f(*(float(c) for c in s)))[0][0])
            worst[supersample] = max(worst[supersample], abs(e - 1.0))
    assert worst[cm.SUPERSAMPLE] < 0.03, worst
    assert worst[0] > 0.2, worst


def test_irradiance_map_resolution_limits_the_lookup():
    """The bilinear error falls as 1/res^2: res 8 is 4x5 - 4x20 worse than 32
    (measured 0.032 vs 0.0020 for L = w_z)."""
    v = random_dirs()
    errs = [np.abs(np.array(cm.irradiance_map(lambda o: L.Array3f(o.z), r, like=L).lookup(arr(v)))[0]
                   - 2 * np.pi / 3 * v[2]).max() for r in (8, 32)]
    assert 8 < errs[0] / errs[1] < 32 and errs[0] > 0.01


# ---------------------------------------------------------------------------
# Prefiltered map
# ---------------------------------------------------------------------------

def prefilter_reference(roughness):
    """Karis' split-sum prefilter integral at n = v = r = +z by scipy:
    P = ∫ L(l) (n.l) p(l) dl / ∫ (n.l) p(l) dl over n.l > 0, p(l) = D(h)/4,
    h = normalize(n + l) (theta_h = theta_l / 2), L = max(l_z, 0)."""
    a2 = max(roughness ** 2, 1e-4) ** 2

    def D(cos_h):
        return a2 / (np.pi * (cos_h * cos_h * (a2 - 1) + 1) ** 2)

    def f(th, k):
        return np.cos(th) ** k * D(np.cos(th / 2)) / 4 * np.sin(th)
    return (integrate.quad(f, 0, np.pi / 2, args=(2,))[0] / integrate.quad(f, 0, np.pi / 2, args=(1,))[0])


def test_prefilter_constant_is_constant():
    c = (0.7, 0.2, 1.5)
    p = cm.prefilter_map(lambda o: L.Array3f(*c) + 0 * o, 64, levels=6, samples=8, like=L)
    alphas = cm.level_alphas(6, 64)
    assert len(p.levels) == 6 and p.res == [cm.level_resolution(64, a) for a in alphas]
    assert p.res == [64, 64, 64, 48, 48, 48]      # ceil(5 / alpha), at most 64, at least 48
    for lv in p.levels:
        assert np.abs(lv - np.array(c)).max() < 1e-5
    v = random_dirs(100)
    got = np.array(p.lookup(arr(v), L.Float(rng(14).random(100))))
    assert np.abs(got - np.array(c)[:, None]).max() < 1e-5


def test_level_layout():
    """The mirror, then alphas geometric from 0.4 texels (2 / res rad) to 1
    at a ratio near LEVEL_ALPHA_RATIO: 22 levels at res 128, alpha_1 =
    0.00625; each level's face ceil(5 / alpha) texels, capped at res, at
    least 48 and 3/8 res."""
    assert cm.default_levels(128) == 22
    a = cm.level_alphas(22, 128)
    assert a[0] == pytest.approx(1e-4) and a[1] == pytest.approx(0.8 / 128) and a[-1] == 1.0
    ratios = a[2:] / a[1:-1]
    assert np.allclose(ratios, ratios[0]) and 1.25 < ratios[0] <= cm.LEVEL_ALPHA_RATIO
    assert [cm.level_resolution(128, x) for x in (1e-4, 0.02, 0.05, 0.1, 1.0)] == [128, 128, 100, 50, 48]
    # a finer map's rough levels are at least 3/8 of it
    assert [cm.level_resolution(256, x) for x in (1e-4, 0.05, 0.1, 1.0)] == [256, 100, 96, 96]
    assert [cm.level_resolution(32, x) for x in (1e-4, 1.0)] == [32, 32]


def test_prefilter_roughness_zero_is_the_mirror():
    """Level 0 is the source cube's box mip at res (the source itself when
    source_res = res); lookups at roughness 0 equal the radiance within the
    source's bilinear error (measured 8.7e-4 at res 64)."""
    p = cm.prefilter_map(smooth, 64, levels=4, samples=16, like=L)
    assert p.params["source_res"] == cm.SOURCE_RES_FACTOR * 64
    src = cm.CubeMap.from_radiance(smooth, p.params["source_res"], L, cm.SOURCE_SUPERSAMPLE)
    mips = cm.mip_chain(src.texels)
    assert np.abs(p.levels[0] - mips[int(math.log2(cm.SOURCE_RES_FACTOR))]).max() < 1e-6
    same = cm.prefilter_map(smooth, 64, levels=2, samples=4, source_res=64, like=L)
    src = cm.CubeMap.from_radiance(smooth, 64, L, cm.SOURCE_SUPERSAMPLE)
    assert np.abs(same.levels[0] - src.texels).max() < 1e-6
    v = random_dirs(2000)
    assert np.abs(np.array(p.lookup(arr(v), 0.0)) - np.array(smooth(arr(v)))).max() < 2e-3


def test_prefilter_interpolates_between_levels():
    """Between the mirror and level 1 a lookup is the quadratic in alpha^2
    through the mirror, levels 1 and 2 (halfway in alpha^2, t = 1/2: the
    Lagrange weights of the nodes 0, 1, tau); at roughness 1 the last
    level."""
    p = cm.prefilter_map(smooth, 16, levels=4, samples=16, like=L)
    v = arr(random_dirs(200))
    a = p.alphas
    np.testing.assert_allclose(p.roughness[1:], np.sqrt(a[1:]))
    got = np.array(p.lookup(v, math.sqrt(math.sqrt(0.5 * (a[0] ** 2 + a[1] ** 2)))))
    tau, t = (a[2] ** 2 - a[0] ** 2) / (a[1] ** 2 - a[0] ** 2), 0.5
    w = ((t - 1) * (t - tau) / tau, t * (t - tau) / (1 - tau), t * (t - 1) / (tau * (tau - 1)))
    want = sum(wk * np.array(p.level(k).lookup(v)) for k, wk in enumerate(w))
    assert np.abs(got - want).max() < 1e-5
    np.testing.assert_allclose(np.array(p.lookup(v, 1.0)), np.array(p.level(3).lookup(v)), atol=1e-6)


def _constant_levels(values, res=8):
    """A PrefilteredMap whose level k is the constant values[k] (grey)."""
    return cm.PrefilteredMap([np.full((6, res, res, 3), float(c)) for c in values], L)


def test_level_weights_reproduce_quadratics_and_lines():
    """Catmull-Rom in the level index (log alpha above level 1) is exact
    for a quadratic in the index from level 2 on (the rough end's missing
    level extrapolated by a quadratic), for a line between levels 1 and 2
    (the narrow end's, linearly), from the mirror to level 1 for a
    quadratic in alpha^2; with only two log-spaced levels it is linear; the
    weights sum to 1."""
    n = 9
    k = np.arange(n, dtype=float)
    pq = _constant_levels(2.0 + 0.3 * (k - 3.0) + 0.05 * (k - 3.0) ** 2)
    pl = _constant_levels(1.0 + 0.25 * k)
    alphas = pq.alphas
    d = arr(random_dirs(4))
    for x in np.linspace(1.0, n - 1.0, 41):
        r = math.sqrt(alphas[1] * (alphas[2] / alphas[1]) ** (x - 1.0))
        np.testing.assert_allclose(np.array(pl.lookup(d, r)), 1.0 + 0.25 * x, rtol=2e-5)
        if x >= 2.0:
            want = 2.0 + 0.3 * (x - 3.0) + 0.05 * (x - 3.0) ** 2
            np.testing.assert_allclose(np.array(pq.lookup(d, r)), want, rtol=2e-5)
    p3 = _constant_levels([0.0, 1.0, 3.0])
    a3 = p3.alphas
    alpha = math.sqrt(a3[1] * a3[2])                     # halfway in log alpha
    np.testing.assert_allclose(np.array(p3.lookup(d, math.sqrt(alpha))), 2.0, rtol=2e-5)
    # from the mirror to level 1: the quadratic in alpha^2 through the
    # mirror, levels 1 and 2
    def f(a2):
        x = a2 / alphas[1] ** 2
        return 1.0 + 0.8 * x - 0.1 * x * x
    pm = _constant_levels(f(alphas ** 2))
    for a in np.linspace(alphas[0], alphas[1], 9):
        r = math.sqrt(a)
        np.testing.assert_allclose(np.array(pm.lookup(d, r)), f(a * a), rtol=2e-5)
    for k0 in (0.0, 1.0, 4.0, 7.0):
        for tau in (None, pm._tau):
            w = cm.level_weights(L.Float(np.linspace(0, 1, 11)), L.Float(np.full(11, k0)), n,
                                 tau)
            np.testing.assert_allclose(sum(np.array(x) for x in w), 1.0, atol=1e-6)


def _sun_tail_reference(theta, alpha, sigma, L_s, sky_L):
    """P at angle theta from a Gaussian sun L_s exp(-t^2 / (2 sigma^2)) over a
    constant sky: sky_L + ∫ L_sun g dl / ∫ g dl, g = D(h) max(n.l, 0) / 4,
    by scipy: the sun's integral in its own polar coordinates (t, phi) out
    to 6 sigma, the denominator in theta_l (1-D)."""
    a2 = alpha * alpha

    def D(cos_h):
        return a2 / (np.pi * (cos_h * cos_h * (a2 - 1) + 1) ** 2)
    n = np.array([math.sin(theta), 0.0, math.cos(theta)])

    def g_of(l):
        cos_l = float(n @ l)
        if cos_l <= 0:
            return 0.0
        h = (n + l) / np.linalg.norm(n + l)
        return D(float(n @ h)) / 4 * cos_l

    def sun(t, ph):
        l = np.array([math.sin(t) * math.cos(ph), math.sin(t) * math.sin(ph), math.cos(t)])
        return L_s * math.exp(-t * t / (2 * sigma * sigma)) * g_of(l) * math.sin(t)
    num = integrate.dblquad(sun, 0, 2 * np.pi, 0, 6 * sigma, epsabs=0, epsrel=1e-7)[0]
    den = integrate.quad(lambda tl: D(math.cos(tl / 2)) / 4 * math.cos(tl) * 2 * np.pi
                         * math.sin(tl), 0, np.pi / 2, epsabs=0, epsrel=1e-10, limit=200,
                         points=[min(20 * alpha, 1.5)])[0]
    return sky_L + num / den


def test_prefilter_finds_a_small_suns_tails():
    """A Gaussian sun (sigma 2 degrees, 20000 x the sky) seen through GGX
    tails, at texel centres of levels alpha 0.0063 and 0.079, 10-30 degrees
    from the sun (where the sun's own radiance is below 1e-4 of the sky's,
    so the source cube's bilinear error on its flank, +8 % at 5 degrees,
    does not enter), against scipy (_sun_tail_reference): the sun through
    the tails is 0.1-30x the sky there.  With the environment samples of
    the bright excess the estimate converges: every texel within 4 % at
    1024 samples (measured: largest 1.3 %; at the default 64, 13 %: the
    texels 3 degrees past the excess's edge are the hard case); GGX samples
    alone (env_samples=False) are off by more than 10 % at 1024 samples
    (measured 16 %; 171 % at 64)."""
    sigma, L_s, sky_L = math.radians(2.0), 2.0e3, 0.1

    def sun_env(o):
        t = dr.acos(dr.minimum(dr.maximum(o.z, -1.0), 1.0))
        return L.Array3f(sky_L + L_s * dr.exp(-t * t / (2 * sigma * sigma)))
    p = cm.prefilter_map(sun_env, 128, levels=4, samples=1024, like=L)
    plain = cm.prefilter_map(sun_env, 128, levels=4, samples=1024, env_samples=False, like=L)
    errors, errors_plain = [], []
    for k in (1, 2):
        alpha, r = p.alphas[k], p.res[k]
        d = cm.texel_directions_np(r)[4]             # face +z: the sun at its centre
        th = np.degrees(np.arccos(np.clip(d[..., 2], -1, 1)))
        for want in (10.0, 15.0, 30.0):
            i, j = np.unravel_index(np.argmin(np.abs(th - want)), th.shape)
            ref = _sun_tail_reference(math.radians(th[i, j]), alpha, sigma, L_s, sky_L)
            errors.append(p.levels[k][4, i, j, 0] / ref - 1)
            errors_plain.append(plain.levels[k][4, i, j, 0] / ref - 1)
    worst, worst_plain = np.abs(errors).max(), np.abs(errors_plain).max()
    assert worst < 0.04 and worst_plain > 0.1, (np.round(errors, 4), np.round(errors_plain, 4))


@pytest.mark.parametrize("factor", [1, 2])
def test_prefilter_derivatives_are_the_frozen_estimators(factor):
    """prefilter_attached's derivatives (the custom adjoint: only the texels
    a lookup reads are computed again; the forward tangent: the prefilter of
    the tangent) against central differences of the prefilter itself with
    its sampling (excess split, environment samples) frozen, on an
    environment with a bright excess: the estimator is then linear in the
    texels, so the differences are exact up to float rounding.  With the
    source at res (the mirror is the source) and at 2 res (the mirror is
    its box mip)."""
    res = 16 * factor                                      # the source's resolution
    src = cm.CubeMap.from_radiance(smooth, res, L).texels.copy()
    src[4, 7:9, 7:9] *= 40.0                               # a bright patch: an excess
    flat = src.reshape(-1, 3)

    def cube(t):
        return L.Array3f(*(L.Float(c) for c in np.asarray(t, dtype=np.float32).T))
    p = cm.prefilter_map(cm.CubeMap(src, L).lookup, 16, levels=5, samples=16, source_res=res,
                         like=L)
    assert not p.sampler.empty
    # random lookups, and near-mirror ones around the patch (face +Z,
    # s = -0.5, t = -0.5: d = (s, -t, 1)), which read level 0 there
    near = np.array([-0.5, 0.5, 1.0])[:, None] + rng(7).uniform(-0.06, 0.06, (3, 100))
    d = np.concatenate([random_dirs(300, seed=4), near / np.linalg.norm(near, axis=0)], axis=1)
    rough = np.concatenate([rng(5).random(300), rng(8).uniform(0.0, 0.15, 100)])
    weights = rng(6).uniform(0.0, 1.0, (3, 400))

    def image(t):
        levels = [np.array(x) for x in cm._prefilter_levels(L, cube(t), p.params, p.sampler)]
        q = cm.PrefilteredMap([lv.T.reshape(6, r, r, 3) for lv, r in zip(levels, p.res)], L)
        return np.array(q.lookup(arr(d), L.Float(rough)), dtype=np.float64)
    x = cube(flat)
    dr.enable_grad(x)
    # prefilter_attached reads the radiance at SOURCE_SUPERSAMPLE^2 points a
    # source texel, texel by texel, and averages them: hand each point its
    # texel's value
    def texels_of(t):
        k2 = cm.SOURCE_SUPERSAMPLE ** 2
        # in bounds: o holds 6 res^2 k2 points, t 6 res^2 texels
        return lambda o: dr.gather(L.Array3f, t, dr.arange(L.UInt32, dr.width(o)) // k2)
    att = cm.prefilter_attached(p, texels_of(x), like=L)
    out = att.lookup(arr(d), L.Float(rough))
    dr.backward(dr.sum(dr.dot(out, L.Array3f(*(L.Float(w) for w in weights)))))
    grad = np.array(dr.grad(x)).T
    step = 0.5
    for texel, c in ((4 * res * res + 7 * res + 7, 0), (4 * res * res + 8 * res + 9, 1),
                     (2 * res * res + 3, 2)):
        up, down = flat.copy(), flat.copy()
        up[texel, c] += step
        down[texel, c] -= step
        cd = ((image(up) - image(down)) * weights).sum() / (2 * step)
        assert grad[texel, c] == pytest.approx(cd, rel=1e-3, abs=1e-4), (texel, c)
    # forward: the tangent along one texel, every lookup
    y = cube(flat)
    dr.enable_grad(y)
    att = cm.prefilter_attached(p, texels_of(y), like=L)
    out = att.lookup(arr(d), L.Float(rough))
    t = np.zeros_like(flat)
    t[4 * res * res + 7 * res + 7, 0] = 1.0
    dr.set_grad(y, cube(t))
    fw = np.array(dr.forward_to(out))
    up, down = flat.copy(), flat.copy()
    up[4 * res * res + 7 * res + 7, 0] += step
    down[4 * res * res + 7 * res + 7, 0] -= step
    np.testing.assert_allclose(fw, (image(up) - image(down)) / (2 * step), atol=2e-5)
    assert np.abs(fw).max() > 1e-3          # the tangent reaches the lookups


def test_prefilter_against_scipy_at_zenith():
    """Sky L = max(w_z, 0), n = +z, read at the levels' own roughness
    (levels 2-5 of 6: 0.225, 0.368, 0.553, 1; between levels a lookup adds
    the interpolation, which the bench's split-sum map measures); scipy's
    value at roughness 1 is 2/3 in closed form (D = 1/pi at alpha = 1).
    Plain importance sampling with 256 Hammersley samples (more on the
    rough levels) is within 0.5 %; the default filtered importance
    sampling with 64 samples reads blurred mips, which lowers a concave
    peak: bounded by 6 % and required to be low."""
    z = L.Array3f(0, 0, 1)
    rough = tuple(float(r) for r in cm.prefilter_map(sky, 32, levels=6, samples=1,
                                                     like=L).roughness[2:])
    ref = np.array([prefilter_reference(r) for r in rough])
    assert abs(ref[-1] - 2 / 3) < 1e-9
    plain = cm.prefilter_map(sky, 32, levels=6, samples=256, fis=False, like=L)
    got = np.array([plain.lookup(z, r)[0][0] for r in rough])
    assert np.abs(got / ref - 1).max() < 5e-3, got / ref
    fis = cm.prefilter_map(sky, 32, levels=6, samples=64, like=L)
    got = np.array([fis.lookup(z, r)[0][0] for r in rough])
    assert ((got / ref - 1) < 0).all() and ((got / ref - 1) > -0.06).all(), got / ref


def test_filtered_importance_sampling_does_not_alias():
    """A 4-degree sun (50) over a dim sky (0.1), GGX samples alone (no
    environment samples: FIS itself is under test): against a 2048-sample
    plain reference, 16 samples (more on the rough levels, their set
    rotated per texel above alpha 0.0625) without FIS miss or hit the sun
    texel by texel (relative RMS error 0.23 - 1.4 at levels 2 - 5, measured
    at res 32); with FIS 0.10 - 0.15, below 0.7 of it at every level."""
    sd = np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93])
    cos_r = math.cos(math.radians(4))

    def sun(o):
        return L.Array3f(0.1 + dr.select(o.x * sd[0] + o.y * sd[1] + o.z * sd[2] > cos_r, 50.0, 0.0))
    ref = cm.prefilter_map(sun, 32, levels=6, samples=2048, fis=False, env_samples=False,
                           like=L)

    def rel_rms(p):
        return np.array([np.sqrt(np.mean((p.levels[k] - ref.levels[k]) ** 2) / np.mean(ref.levels[k] ** 2))
                         for k in range(2, 6)])
    plain = rel_rms(cm.prefilter_map(sun, 32, levels=6, samples=16, fis=False,
                                     env_samples=False, like=L))
    fis = rel_rms(cm.prefilter_map(sun, 32, levels=6, samples=16, env_samples=False, like=L))
    assert (fis < 0.2).all() and (fis < 0.7 * plain).all(), (plain, fis)


def test_source_texels_keep_a_small_discs_power():
    """The prefilter's source texels average SOURCE_SUPERSAMPLE^2 points:
    a disc sun 1.3 texels in radius (res 16, three places off the texel
    grid) keeps its power 2 pi (1 - cos rho) L within 5 % (measured 3.4 %),
    where texel centres alone (the former point samples) missed it by up
    to 11.5 %."""
    res = 16
    rho = 1.3 * 2.0 / res
    errs = {}
    for k in (1, cm.SOURCE_SUPERSAMPLE):
        worst = 0.0
        for c in ([0.31, 0.2, 0.93], [0.05, -0.6, 0.8], [0.7, 0.69, 0.18]):
            c = np.array(c) / np.linalg.norm(c)

            def disc(o, c=c):
                cos = o.x * float(c[0]) + o.y * float(c[1]) + o.z * float(c[2])
                return L.Array3f(dr.select(cos > math.cos(rho), 1.0, 0.0))
            t = np.array(cm.source_texels(disc, res, L, k), dtype=np.float64)[0]
            power = (t * cm.texel_solid_angles_np(res).reshape(-1)).sum()
            worst = max(worst, abs(power / (2 * np.pi * (1 - math.cos(rho))) - 1))
        errs[k] = worst
    assert errs[cm.SOURCE_SUPERSAMPLE] < 0.05 and errs[1] > 0.1, errs


def test_env_samples_reach_the_bilinear_spread_of_a_one_texel_sun():
    """The environment samples' estimate of ∫ L_x (the excess as lookups
    read it, bilinear across the seams) equals that integral by uniform
    sphere sampling (independent, its own standard error) for a sun one
    texel wide at a face's edge: drawn on the excess's texels alone they
    missed the part of its tent that falls in the texels around it."""
    res = 16
    src = np.full((6, res, res, 3), 0.2)
    src[4, 0, 5] = 300.0                               # face 4's top row: by the edge
    es = cm.EnvSampler(src, L)
    _, excess = es.split(cm._texels_dr(src, L))
    cube = cm.CubeMap(np.array(excess, dtype=np.float64).T.reshape(6, res, res, 3), L)
    # the reference: a midpoint rule on a 512^2 grid a face, in solid angle
    M = 512
    c = (np.arange(M) + 0.5) * (2.0 / M) - 1.0
    tt, ss = np.meshgrid(c, c, indexing="ij")
    jac = (2.0 / M) ** 2 * (1.0 + ss * ss + tt * tt) ** -1.5
    ref = 0.0
    for f in range(6):
        dd = cm.FACES[f, 0] + ss[..., None] * cm.FACES[f, 1] + tt[..., None] * cm.FACES[f, 2]
        dd = (dd / np.linalg.norm(dd, axis=-1, keepdims=True)).reshape(-1, 3)
        ref += (np.array(cube.lookup(arr(dd)))[0] * jac.reshape(-1)).sum()
    n = 1 << 20
    u = rng(21).random((3, n)).astype(np.float32)
    d, p = es.sample(L.Float(u[0]), L.Float(u[1]), L.Float(u[2]))
    x = np.array(cube.lookup(d))[0] / np.maximum(np.array(p), 1e-30)
    est, est_se = x.mean(), x.std() / math.sqrt(n)
    assert abs(est - ref) < 4 * est_se + 1e-3 * ref, (est, ref, est_se)
    assert est_se < 0.01 * ref


def test_env_samples_follow_the_bilinear_excess_inside_a_texel():
    """The environment sampler draws inside each quadrant of a texel in
    proportion to the excess's bilinear patch there, so a sample's weight
    L_x / pdf is the same wherever it lands up to the solid angle's
    Jacobian over a quadrant and the table's rounding: on a grey sun of
    2 x 2 texels beside a face's edge and one texel at a cube corner
    (res 32), its relative spread over 2^18 samples is < 3 % (drawn
    uniformly inside a texel it follows the ramps of the bilinear tent:
    ~50 %).  The density :meth:`EnvSampler.pdf` gives a sampled direction
    is the one :meth:`EnvSampler.sample` returned (up to the seams'
    rounding), it integrates to 1 over the sphere, and the weights' mean
    is the excess's integral (512^2 midpoint rule a face)."""
    res = 32
    src = np.full((6, res, res, 3), 0.2)
    src[4, 0:2, 10:12] = 300.0                     # by face 4's top edge
    src[0, 0, 0] = 150.0                           # a cube corner
    es = cm.EnvSampler(src, L)
    _, excess = es.split(cm._texels_dr(src, L))
    cube = cm.CubeMap(np.array(excess, dtype=np.float64).T.reshape(6, res, res, 3), L)
    n = 1 << 18
    u = rng(22).random((3, n)).astype(np.float32)
    d, p = es.sample(L.Float(u[0]), L.Float(u[1]), L.Float(u[2]))
    w = np.array(cube.lookup(d))[0] / np.array(p)
    assert w.std() / w.mean() < 0.03, w.std() / w.mean()
    again = np.array(es.pdf(d))
    assert np.mean(np.abs(again / np.array(p) - 1) > 1e-4) < 1e-4
    M = 512
    c = (np.arange(M) + 0.5) * (2.0 / M) - 1.0
    tt, ss = np.meshgrid(c, c, indexing="ij")
    jac = (2.0 / M) ** 2 * (1.0 + ss * ss + tt * tt) ** -1.5
    total, ref = 0.0, 0.0
    for f in range(6):
        dd = cm.FACES[f, 0] + ss[..., None] * cm.FACES[f, 1] + tt[..., None] * cm.FACES[f, 2]
        dd = (dd / np.linalg.norm(dd, axis=-1, keepdims=True)).reshape(-1, 3)
        total += (np.array(es.pdf(arr(dd))) * jac.reshape(-1)).sum()
        ref += (np.array(cube.lookup(arr(dd)))[0] * jac.reshape(-1)).sum()
    assert abs(total - 1.0) < 1e-3, total
    # the weights' mean is the excess's integral (the density is the true one)
    assert abs(w.mean() - ref) < 4 * w.std() / math.sqrt(n) + 1e-3 * ref, (w.mean(), ref)
