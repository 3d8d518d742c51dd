"""Irradiance probes (shading.realtime.indirect.probes) against answers
derived here: a field whose probes agree returns their value whatever the
weights; trilinear interpolation reproduces a field linear in position; the
back-face and Chebyshev weights are their closed forms; a wall that the
moments record cuts the leaking probe out; the octahedral map inverts."""
import drjit.llvm.ad as L
import numpy as np
import pytest

from shading.realtime.ibl import sh
from shading.realtime.indirect import probes as P


def _uniform_sh(radiance_rgb, order=2):
    """SH irradiance coefficients of a uniform radiance L: E(n) = pi L."""
    c = np.zeros((sh.sh_count(order), 3))
    c[0] = np.asarray(radiance_rgb) * np.sqrt(4 * np.pi)       # L Y_00^-1 ... of a constant
    return sh.sh_irradiance_coeffs(c)


def _vec(a):
    a = np.asarray(a, dtype=np.float32)
    return L.Array3f(*(L.Float(a[:, i]) for i in range(3)))


def _unit(rng, n):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


GRID = P.ProbeGrid((-1.0, 0.0, -2.0), (1.0, 1.5, 2.0), (3, 2, 4))


def test_uniform_sh_is_pi_L():
    rng = np.random.default_rng(1)
    n = _unit(rng, 16)
    e = np.array(sh.sh_eval(_uniform_sh([1.0, 0.5, 0.25]), _vec(n)))
    np.testing.assert_allclose(e, np.pi * np.array([1.0, 0.5, 0.25])[:, None] * np.ones(16),
                               rtol=1e-5)


def test_grid_positions_and_spacing():
    """Probes at the cells' centres: by hand for a 3 x 2 x 4 division of
    [-1, 1] x [0, 1.5] x [-2, 2] (cells 2/3, 0.75, 1 wide)."""
    pos = GRID.positions()
    assert pos.shape == (24, 3)
    np.testing.assert_allclose(pos[0], (-2 / 3, 0.375, -1.5))
    np.testing.assert_allclose(pos[1], (0, 0.375, -1.5), atol=1e-12)  # x fastest
    np.testing.assert_allclose(pos[3], (-2 / 3, 1.125, -1.5))          # then y
    np.testing.assert_allclose(pos[6], (-2 / 3, 0.375, -0.5))          # then z
    np.testing.assert_allclose(pos[-1], (2 / 3, 1.125, 1.5))
    np.testing.assert_allclose(GRID.spacing(), (2 / 3, 0.75, 1.0))
    assert GRID.min_spacing() == pytest.approx(2 / 3)
    g = P.probe_grid((0, 0, 0), (2, 1, 0), spacing=0.5)
    assert g.counts == (4, 2, 1)
    np.testing.assert_allclose(g.positions()[[0, -1]], [(0.25, 0.25, 0), (1.75, 0.75, 0)])
    with pytest.raises(ValueError, match="counts or spacing"):
        P.probe_grid((0, 0, 0), (1, 1, 1))


def test_agreeing_probes_give_their_value_whatever_the_weights():
    rng = np.random.default_rng(2)
    coeffs = np.repeat(_uniform_sh([0.3, 0.6, 0.9])[None], GRID.count, axis=0)
    moments = np.zeros((GRID.count, 4, 4, 2))
    moments[..., 0] = rng.uniform(0.05, 2.0, moments.shape[:3])
    moments[..., 1] = moments[..., 0] ** 2 + rng.uniform(0, 0.1, moments.shape[:3])
    field = P.ProbeField(GRID, coeffs, moments, like=L)
    pts = rng.uniform((-1.2, -0.1, -2.1), (1.2, 1.6, 2.1), (64, 3))
    n = _unit(rng, 64)
    v = _unit(rng, 64)
    e = np.array(field.irradiance(_vec(pts), _vec(n), _vec(v)))
    np.testing.assert_allclose(e, np.pi * np.array([0.3, 0.6, 0.9])[:, None] * np.ones(64),
                               rtol=2e-5)


def test_trilinear_reproduces_a_linear_field():
    """Probe i holds a uniform radiance a.x_i + b: without the back-face
    and visibility weights (and no bias) E(p) = pi (a.p + b) inside the
    the probes' hull, the trilinear interpolation's exactness on linear
    functions."""
    rng = np.random.default_rng(3)
    a, b = np.array([0.2, -0.1, 0.05]), 0.6
    lum = GRID.positions() @ a + b
    coeffs = np.stack([_uniform_sh([x, x, x]) for x in lum])
    field = P.ProbeField(GRID, coeffs, like=L)
    pts = rng.uniform((-2 / 3, 0.375, -1.5), (2 / 3, 1.125, 1.5), (50, 3))
    e = np.array(field.irradiance(_vec(pts), _vec(_unit(rng, 50)), backface=False,
                                  normal_bias=0.0))
    np.testing.assert_allclose(e[0], np.pi * (pts @ a + b), rtol=1e-5, atol=1e-6)
    # the self-shadow bias moves the query point by (0.06 n + 0.24 v) s,
    # s = 2/3 the smallest spacing (Majercik et al. 2021): at most 0.2
    inner = rng.uniform((-0.45, 0.58, -1.25), (0.45, 0.92, 1.25), (40, 3))
    n, v = _unit(rng, 40), _unit(rng, 40)
    e = np.array(field.irradiance(_vec(inner), _vec(n), _vec(v), backface=False))
    q = inner + (P.NORMAL_BIAS * n + P.VIEW_BIAS * v) * GRID.min_spacing()
    np.testing.assert_allclose(e[0], np.pi * (q @ a + b), rtol=1e-5, atol=1e-6)
    # ...and at a probe itself, that probe's value
    e0 = np.array(field.irradiance(_vec(GRID.positions()[5:6]), _vec([[0, 0, 1]]),
                                   backface=False, normal_bias=0.0))
    assert e0[0, 0] == pytest.approx(np.pi * lum[5], rel=1e-5)


def test_backface_and_chebyshev_closed_forms():
    n = _vec([[0, 0, 1]] * 3)
    d = _vec([[0, 0, 1], [1, 0, 0], [0, 0, -1]])
    np.testing.assert_allclose(np.array(P.backface_weight(d, n)), [1.2, 0.45, 0.2], rtol=1e-6)
    r, mean = L.Float([0.5, 1.0, 2.0, 3.0]), L.Float(1.0)
    mean2 = L.Float(1.0 + 0.25)                     # sigma^2 = 0.25
    c = np.array(P.chebyshev_visibility(r, mean, mean2))
    want = [1.0, 1.0, (0.25 / (0.25 + 1.0)) ** 3, (0.25 / (0.25 + 4.0)) ** 3]
    np.testing.assert_allclose(c, want, rtol=1e-6)
    # no variance: everything past the mean is hidden
    assert np.array(P.chebyshev_visibility(L.Float(1.5), L.Float(1.0), L.Float(1.0)))[0] == 0
    np.testing.assert_allclose(np.array(P.crush(L.Float([0.1, 0.5]))), [0.1 ** 3 / 0.04, 0.5])


def test_a_recorded_wall_cuts_the_leaking_probe():
    """Two probes 1 apart on x, the left one bright (behind a wall at x =
    0.2 that its moments record: every direction toward +x hits at
    0.2 / d.x), the right one dark; a floor point at x = 0.4 facing +y.
    Without the test the bright probe leaks in by its trilinear weight:
    E = pi (0.6 x 1 + 0.4 x 0.1) (both back-face weights are 0.45); with
    it, it is hidden (its distance to the biased point exceeds the wall's,
    no variance) and the point gets the dark probe's pi x 0.1."""
    grid = P.ProbeGrid((-0.5, 0, 0), (1.5, 0, 0), (2, 1, 1))     # probes at x = 0, 1
    np.testing.assert_allclose(grid.positions(), [(0, 0, 0), (1, 0, 0)])
    bright, dark = _uniform_sh([1, 1, 1]), _uniform_sh([0.1, 0.1, 0.1])
    res = 8
    dirs = P.octahedral_texel_directions(res)
    mom = np.zeros((2, res, res, 2))
    wall = np.where(dirs[..., 0] > 1e-3, 0.2 / np.maximum(dirs[..., 0], 1e-3), 10.0)
    mom[0, ..., 0], mom[0, ..., 1] = wall, wall ** 2
    mom[1, ..., 0], mom[1, ..., 1] = 10.0, 100.0          # the right probe sees far
    field = P.ProbeField(grid, np.stack([bright, dark]), mom, like=L)
    p, n = _vec([[0.4, 0, 0]]), _vec([[0, 1, 0]])
    leak = np.array(field.irradiance(p, n, visibility=False))[0, 0]
    cut = np.array(field.irradiance(p, n, visibility=True))[0, 0]
    assert leak == pytest.approx(np.pi * (0.6 + 0.4 * 0.1), rel=1e-4)
    assert cut == pytest.approx(0.1 * np.pi, rel=1e-3)


def test_a_point_every_probe_hides_gets_their_mean_not_black():
    """Both probes record a surface 0.01 away in every direction (no
    variance): the point at x = 0.4 is hidden from both.  Their weights
    are floored alike (Majercik et al. 2019's shader), so it gets the
    trilinear mean pi (0.6 x 1 + 0.4 x 0.1), not 0."""
    grid = P.ProbeGrid((-0.5, 0, 0), (1.5, 0, 0), (2, 1, 1))
    res = 4
    mom = np.zeros((2, res, res, 2))
    mom[..., 0], mom[..., 1] = 0.01, 0.01 ** 2
    field = P.ProbeField(grid, np.stack([_uniform_sh([1, 1, 1]), _uniform_sh([0.1] * 3)]),
                         mom, like=L)
    e = np.array(field.irradiance(_vec([[0.4, 0, 0]]), _vec([[0, 1, 0]])))[0, 0]
    assert e == pytest.approx(np.pi * (0.6 + 0.4 * 0.1), rel=1e-4)


def test_octahedral_map_round_trip():
    rng = np.random.default_rng(4)
    d = _unit(rng, 2000)
    e = P.octahedral_encode(_vec(d))
    ee = np.array(e)
    assert np.all(np.abs(ee) <= 1.0 + 1e-6)
    back = np.array(P.octahedral_decode(e)).T
    np.testing.assert_allclose(back, d, atol=2e-6)
    t = P.octahedral_texel_directions(4).reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0)


def test_hostile_points_normals_and_fields():
    coeffs = np.repeat(_uniform_sh([1, 1, 1])[None], GRID.count, axis=0)
    moments = np.ones((GRID.count, 2, 2, 2))
    field = P.ProbeField(GRID, coeffs, moments, like=L)
    bad = [[np.nan, 0, 0], [np.inf, 0, 0], [-np.inf, 1, 1], [1e30, -1e30, 0], [0, 0, 0]]
    out = np.array(field.irradiance(_vec(bad), _vec(bad), _vec(bad)))
    assert np.all(np.isfinite(out))
    with pytest.raises(ValueError, match="shape"):
        P.ProbeField(GRID, coeffs[:3], like=L)
    with pytest.raises(ValueError, match="counts"):
        P.ProbeGrid((0, 0, 0), (1, 1, 1), (0, 1, 1))
    with pytest.raises(ValueError, match="hi"):
        P.ProbeGrid((0, 0, 0), (-1, 1, 1), (2, 2, 2))


def test_bake_projects_a_linear_radiance_exactly():
    """trace gives L(w) = a + b.w at every probe (a degree-1 spherical
    polynomial, which the quadrature integrates exactly): the baked field's
    irradiance is the closed form E(n) = pi a + (2 pi / 3) b.n."""
    a, b = 0.7, np.array([0.2, -0.3, 0.1])
    grid = P.ProbeGrid((0, 0, 0), (1, 1, 1), (2, 2, 2))

    def trace(o, d):
        lin = a + b[0] * d.x + b[1] * d.y + b[2] * d.z
        return L.Array3f(lin, lin, lin), L.Float(1.0) + 0.0 * d.x
    field = P.bake(grid, trace, order=2, quadrature=6, moment_res=0, like=L)
    rng = np.random.default_rng(5)
    n = _unit(rng, 32)
    e = np.array(field.irradiance(_vec(rng.uniform(0, 1, (32, 3))), _vec(n)))
    np.testing.assert_allclose(e[0], np.pi * a + 2 * np.pi / 3 * (n @ b), rtol=1e-5)


def test_bake_moments_see_a_plane():
    """A plane at height h above each probe (distance h / w_z upward, far
    below): the moment texel looking straight up holds a mean close to h
    (the cosine-power lobe averages h / cos over a few degrees) and a
    small variance; the texel looking down holds the far distance."""
    h, far = 0.5, 100.0
    grid = P.ProbeGrid((0, 0, 0), (0, 0, 0), (1, 1, 1))

    def trace(o, d):
        up = d.z > 1e-3
        t = dr_select(up, h / dr_select(up, d.z, 1.0), far)
        return L.Array3f(0.0), t
    field = P.bake(grid, trace, order=1, quadrature=16, moment_res=8, like=L)
    up_mean, up_mean2 = np.array(field._moments(L.UInt32(0), _vec([[0, 0, 1]]), True))
    down_mean, _ = np.array(field._moments(L.UInt32(0), _vec([[0, 0, -1]]), True))
    # the lookup at the pole is the mean of the 4 texels around it (the pole
    # is their common corner); each texel's lobe average of h / cos by an
    # independent midpoint rule in (theta, phi) about its centre
    c4 = P.octahedral_texel_directions(8)[3:5, 3:5].reshape(-1, 3)
    th = (np.arange(600) + 0.5) / 600 * np.radians(70)
    ph = (np.arange(1200) + 0.5) / 1200 * 2 * np.pi
    T, F = np.meshgrid(th, ph, indexing="ij")
    want = []
    for c in c4:
        # directions about c: a frame with c as its axis
        t1 = np.cross(c, [1.0, 0, 0]); t1 /= np.linalg.norm(t1)
        t2 = np.cross(c, t1)
        w = (np.sin(T)[..., None] * (np.cos(F)[..., None] * t1 + np.sin(F)[..., None] * t2)
             + np.cos(T)[..., None] * c)
        lobe = np.cos(T) ** P.MOMENT_LOBE_POWER * np.sin(T)
        t = np.where(w[..., 2] > 1e-3, h / np.maximum(w[..., 2], 1e-3), far)
        want.append((lobe * t).sum() / lobe.sum())
    assert up_mean[0] == pytest.approx(np.mean(want), rel=2e-3)
    assert up_mean2[0] - up_mean[0] ** 2 < 0.01 * h * h
    assert down_mean[0] == pytest.approx(far, rel=1e-4)


def dr_select(c, a, b):
    import drjit as dr
    return dr.select(c, a, b)
