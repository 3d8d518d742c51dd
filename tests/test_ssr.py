"""Screen-space reflections (shading.realtime.screen_space.ssr and
``deferred``'s ``indirect_specular`` = ssr).  References: distances to a
plane by hand; the failure modes a depth buffer has by construction
(thickness, off-screen, back faces); and, in a render, ``mc`` (path_ref
past the first hit) on a mirror floor that reflects a Lambert wall the
camera sees."""
import drjit as dr
import mitsuba as mi
import numpy as np
import pytest


def _camera(res=(64, 48), orthographic=False, half=2.0, height=10.0):
    from shading.realtime.screen_space.screen import ScreenCamera
    if orthographic:        # at z = height looking down -z (view x = -world x)
        return ScreenCamera(rotation=((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
                            translation=(0.0, 0.0, height), scale=(half, half, 1.0),
                            orthographic=True, tan_half_fov_x=0.0, film_size=res)
    return ScreenCamera(rotation=((1, 0, 0), (0, 1, 0), (0, 0, 1)), translation=(0, 0, 0),
                        scale=(1, 1, 1), orthographic=False, tan_half_fov_x=0.5,
                        film_size=res)


def _points(rows):
    a = np.asarray(rows, dtype=np.float64)
    return [mi.Float(a[:, i]) for i in range(3)]


def _plane_buffers(cam, depth_value=5.0):
    """The G-buffer of a plane facing the camera at view depth 5."""
    W, H = cam.size
    n = W * H
    depth = mi.Float(np.full(n, depth_value))
    normal = mi.Vector3f(mi.Float(np.zeros(n)), mi.Float(np.zeros(n)), mi.Float(-np.ones(n)))
    return depth, normal, mi.Bool(np.ones(n, dtype=bool))


def test_distance_to_a_plane_by_hand():
    """Rays from view depth 2 toward the plane at depth 5 hit it at
    t = 3 / d_z (the view frame is the world frame here), refined to a
    small fraction of the stride."""
    from shading.realtime.screen_space.ssr import trace
    cam = _camera()
    depth, normal, valid = _plane_buffers(cam)
    dirs = np.array([[0.0, 0.0, 1.0], [0.2, 0.1, 1.0], [-0.3, 0.2, 1.0], [0.1, -0.25, 0.8]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    p = mi.Point3f(*_points(np.tile([0.1, -0.1, 2.0], (len(dirs), 1))))
    d = mi.Vector3f(*_points(dirs))
    r = trace(cam, depth, normal, valid, p, d, 10.0, steps=64, thickness=0.5, refine=12)
    assert np.all(np.array(r.hit))
    np.testing.assert_allclose(np.array(r.distance), 3.0 / dirs[:, 2], rtol=2e-3)


def test_a_ray_never_hits_the_plane_it_leaves():
    """A ray leaving the plane toward the camera side meets nothing (the
    tangent-plane reconstruction: no self-hit at grazing angles)."""
    from shading.realtime.screen_space.ssr import trace
    cam = _camera()
    depth, normal, valid = _plane_buffers(cam)
    n = 16
    ang = np.linspace(0.02, 1.5, n)                    # from grazing to steep
    dirs = np.stack([np.cos(ang), 0.3 * np.cos(ang), -np.sin(ang)], axis=1)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    xs = np.linspace(-1.5, 1.5, n)
    p = mi.Point3f(*_points(np.stack([xs, 0.2 * xs, np.full(n, 5.0)], axis=1)))
    r = trace(cam, depth, normal, valid, p, mi.Vector3f(*_points(dirs)), 20.0, thickness=0.5)
    assert not np.any(np.array(r.hit))


def _floor_and_plate(res=64, half=2.0, height=10.0, plate_height=2.0):
    """Seen from above (orthographic): a floor (z = 0) and a plate floating
    at ``plate_height`` over 0.2 < x < 1.2."""
    cam = _camera((res, res), orthographic=True, half=half, height=height)
    idx = np.arange(res * res)
    q = cam.unproject(mi.Float(idx % res + 0.5), mi.Float(idx // res + 0.5),
                      mi.Float(np.full(res * res, height)))
    wx = -np.asarray(q[0])
    top = np.where((wx > 0.2) & (wx < 1.2), plate_height, 0.0)
    depth = mi.Float(height - top)
    zero = np.zeros(res * res)
    normal = mi.Vector3f(mi.Float(zero), mi.Float(zero), mi.Float(zero - 1.0))
    return cam, depth, normal, mi.Bool(np.ones(res * res, dtype=bool))


@pytest.mark.parametrize("thickness, hits", [(0.3, False), (5.0, True)])
def test_thickness_decides_a_ray_passing_under_a_plate(thickness, hits):
    """A ray from height 1 descending gently toward +x passes under the
    plate (2 above the floor) and would meet the floor off the screen:
    behind the plate's depth by about 1, more than a thin thickness, it
    goes on and leaves the screen; a thick slab stops it where it passes
    under the plate's edge (the depth buffer cannot tell a thin plate
    from a block)."""
    from shading.realtime.screen_space.ssr import trace
    cam, depth, normal, valid = _floor_and_plate()
    p = mi.Point3f(0.0, 0.0, 1.0)
    d = dr.normalize(mi.Vector3f(1.0, 0.0, -0.2))
    r = trace(cam, depth, normal, valid, p, d, 10.0, thickness=thickness, refine=8)
    assert bool(r.hit[0]) == hits
    assert bool(r.left[0]) == (not hits)
    if hits:            # under the plate's edge x = 0.2
        assert float(r.distance[0]) == pytest.approx(0.2 * np.sqrt(1.04), abs=0.02)


def test_a_surface_met_from_behind_is_no_hit():
    """A ray descending onto the floor hits it; one rising from below the
    floor (the buffer holds the floor's top) is rejected."""
    from shading.realtime.screen_space.ssr import trace
    cam, depth, normal, valid = _floor_and_plate(plate_height=0.0)
    p = mi.Point3f(mi.Float([-1.0, -1.0]), mi.Float([0.0, 0.0]), mi.Float([1.0, -1.0]))
    d = mi.Vector3f(mi.Float([0.3, 0.3]), mi.Float([0.0, 0.0]), mi.Float([-1.0, 1.0]))
    r = trace(cam, depth, normal, valid, p, dr.normalize(d), 5.0, thickness=5.0)
    assert list(np.array(r.hit)) == [True, False]
    assert float(r.distance[0]) == pytest.approx(np.sqrt(1.0 + 0.09), rel=1e-2)


def test_fades():
    from shading.realtime.screen_space.ssr import edge_fade, roughness_fade
    np.testing.assert_allclose(np.array(edge_fade(mi.Float([0.0, 5.0, 50.0]),
                                                  mi.Float([50.0, 50.0, 50.0]), (100, 100),
                                                  0.1)), [0.0, 0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(np.array(roughness_fade(mi.Float([0.1, 0.45, 0.5, 0.9]), 0.5)),
                               [1.0, 0.5, 0.0, 0.0], atol=1e-6)


# ------------------------------------------------------------ in deferred ---

def _wall_scene(integrator, roughness=0.0, res=(40, 30)):
    """A mirror-like metal floor reflecting a Lambert wall that stands
    behind it, lit by a point light; the camera sees both, so every
    reflection the floor shows is on the screen."""
    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 50,
                   "to_world": T().look_at([0, 0.7, 3], [0, 0.4, -1], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res[0], "height": res[1],
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 4}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(3),
                  "bsdf": {"type": "pbr", "base_color": 0.9, "metallic": 1.0,
                           "roughness": roughness}},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 1, -1]).scale([3, 1, 1]),
                 "bsdf": {"type": "lambert", "reflectance": 0.7}},
        "light": {"type": "point", "position": [0.5, 1.6, 0.5], "intensity": 3.0}})


def test_ssr_of_a_mirror_floor_is_the_path_traced_reflection():
    """On the floor's pixels away from the screen's edge fade, the
    reflection ssr reads equals mc's (path_ref past the first hit) pixel by
    pixel: measured median ratio 1.001, quartiles 0.997 / 1.004 (the wall
    is Lambert: the frame's colour is what it sends to the floor too)."""
    base = {"type": "deferred"}
    direct = np.array(mi.render(_wall_scene(base), spp=4, seed=1))
    ssr = np.array(mi.render(_wall_scene(dict(base, indirect_specular="ssr",
                                              ssr_fallback="environment")),
                             spp=4, seed=1)) - direct
    mc = np.array(mi.render(_wall_scene(dict(base, indirect_specular="mc")), spp=16,
                            seed=1)) - direct
    floor = (slice(21, None), slice(4, -4))           # below the wall, inside the fade
    m = mc[floor].mean(axis=2)
    ratio = ssr[floor].mean(axis=2)[m > 0.05] / m[m > 0.05]
    assert ratio.size > 200
    q25, q50, q75 = np.percentile(ratio, [25, 50, 75])
    assert abs(q50 - 1.0) < 0.01 and q25 > 0.98 and q75 < 1.02, (q25, q50, q75)


def test_ssr_does_not_count_an_emitter_twice():
    """A black wall that emits: its reflection in the floor is direct light
    (the area term's); ssr, reading the frame's colour without the
    emitters' own emission, adds nothing (counting it would add about the
    wall's radiance, 1, times the floor's Fresnel).  Away from the floor's
    contact with the wall: there a reflected ray meets the wall in a pixel
    whose centre sees the floor, and reads the floor's colour (the depth
    buffer's resolution; measured 0.07-0.22 in the two rows next to it)."""
    T = mi.ScalarTransform4f

    def wall(extra):
        integ = dict({"type": "deferred"}, **extra)
        return mi.load_dict({
            "type": "scene", "integrator": integ,
            "sensor": {"type": "perspective", "fov": 50,
                       "to_world": T().look_at([0, 0.7, 3], [0, 0.4, -1], [0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 20, "height": 15,
                                "rfilter": {"type": "box"}}},
            "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(3),
                      "bsdf": {"type": "pbr", "base_color": 0.9, "metallic": 1.0,
                               "roughness": 0.0}},
            "wall": {"type": "rectangle", "to_world": T().translate([0, 1, -1]).scale([3, 1, 1]),
                     "bsdf": {"type": "lambert", "reflectance": 0.0},
                     "emitter": {"type": "area_light", "radiance": 1.0}}})
    direct = np.array(mi.render(wall({}), spp=4, seed=1))
    ssr = np.array(mi.render(wall({"indirect_specular": "ssr",
                                   "ssr_fallback": "environment"}), spp=4, seed=1))
    assert direct[10:].mean() > 0.2, "the floor must reflect the wall for the test to tell"
    assert np.abs(ssr - direct)[11:].max() < 1e-5
