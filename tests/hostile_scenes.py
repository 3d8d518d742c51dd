"""Scenes written to break a renderer (issue 21, part 3).  Each must render
to a finite image, or stop with a one-line error, under every integrator
and every method of ``deferred`` (tests/lanes.py renders them;
tests/test_hostile_scenes.py judges).

Every builder takes ``res`` and returns a Mitsuba scene dict (its
integrator is replaced by the lane's).
"""
import numpy as np

NAN, INF = float("nan"), float("inf")


def _mi():
    import mitsuba as mi
    return mi


def _sensor(res, origin=(0, 1, 4), target=(0, 0, 0), fov=45.0, width=None, height=None):
    mi = _mi()
    return {"type": "perspective", "fov": fov,
            "to_world": mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target),
                                                       up=[0, 1, 0]),
            "sampler": {"type": "independent", "sample_count": 1},
            "film": {"type": "hdrfilm", "width": width or res, "height": height or res,
                     "rfilter": {"type": "box"}}}


def _floor(bsdf=None):
    mi = _mi()
    return {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(4).rotate([1, 0, 0], -90),
            "bsdf": bsdf or {"type": "lambert", "reflectance": {"type": "rgb", "value": 0.5}}}


def _pbr(base_color, metallic, roughness):
    return {"type": "pbr", "base_color": {"type": "rgb", "value": base_color},
            "metallic": metallic, "roughness": roughness}


def _sky(res=16):
    """A small sky-like environment bitmap (H, W, 3), all finite."""
    h, w = res, 2 * res
    v = np.linspace(0, 1, h)[:, None, None]
    return np.broadcast_to(0.2 + 0.8 * (1 - v), (h, w, 3)).astype(np.float32).copy()


def env_nan_texels(res=12):
    """An environment map with NaN and Inf texels (a broken HDR export)."""
    mi = _mi()
    img = _sky()
    img[3, 5] = NAN
    img[8, 20] = INF
    img[10, 2, 1] = -INF
    return {"type": "scene", "sensor": _sensor(res),
            "env": {"type": "envmap", "bitmap": mi.Bitmap(img)},
            "floor": _floor(),
            "ball": {"type": "sphere", "radius": 0.5, "center": [0, 0.5, 0],
                     "bsdf": _pbr([0.9, 0.6, 0.3], 1.0, 0.3)}}


def environment_only(res=12):
    """No shape at all: the camera sees only the environment."""
    mi = _mi()
    return {"type": "scene", "sensor": _sensor(res),
            "env": {"type": "envmap", "bitmap": mi.Bitmap(_sky())}}


def inside_sphere(res=12):
    """The camera inside a closed sphere, a point light inside with it, the
    environment outside."""
    mi = _mi()
    return {"type": "scene", "sensor": _sensor(res, origin=(0, 0, 0.5), target=(0, 0, -1)),
            "env": {"type": "envmap", "bitmap": mi.Bitmap(_sky())},
            "shell": {"type": "sphere", "radius": 2.0,
                      "bsdf": {"type": "twosided", "bsdf": _pbr([0.7, 0.7, 0.7], 0.0, 0.5)}},
            "lamp": {"type": "point_light", "position": [0, 0.5, 0],
                     "intensity": {"type": "rgb", "value": 2.0}}}


def no_emitter(res=12):
    """Shapes and materials, no light of any kind."""
    return {"type": "scene", "sensor": _sensor(res), "floor": _floor(),
            "ball": {"type": "sphere", "radius": 0.5, "center": [0, 0.5, 0],
                     "bsdf": _pbr([0.5, 0.5, 0.5], 0.0, 0.5)}}


def degenerate_geometry(res=12):
    """Zero-area triangles (repeated and collinear vertices) in a mesh, and
    an area light of area 1e-16."""
    mi = _mi()
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0],
                  [-1, 0, 0], [-1, 0, 1], [0, 0, 1]], dtype=np.float32)
    F = np.array([[0, 1, 2], [3, 4, 5], [0, 0, 0], [6, 7, 8], [0, 1, 3]], dtype=np.uint32)
    mesh = mi.Mesh("degenerate", V.shape[0], F.shape[0], has_vertex_normals=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(V.ravel())
    params["faces"] = mi.UInt32(F.ravel())
    params.update()
    T = mi.ScalarTransform4f
    return {"type": "scene", "sensor": _sensor(res), "floor": _floor(),
            "mesh": mesh,
            "tiny_light": {"type": "rectangle",
                           "to_world": T().translate([0, 1.5, 0]).rotate([1, 0, 0], 90)
                           .scale(5e-9),
                           "emitter": {"type": "area_light",
                                       "radiance": {"type": "rgb", "value": 10.0}}},
            "tiny_disk": {"type": "disk",
                          "to_world": T().translate([1, 1.5, 0]).rotate([1, 0, 0], 90)
                          .scale(5e-9),
                          "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 1.0}}}}


def light_in_surface_plane(res=12):
    """A directional light travelling exactly in the floor's plane (and a
    spot light whose axis lies in it)."""
    return {"type": "scene", "sensor": _sensor(res), "floor": _floor(),
            "sun": {"type": "directional_light", "direction": [1, 0, 0],
                    "irradiance": {"type": "rgb", "value": 3.0}},
            "mitsuba_sun": {"type": "directional", "direction": [0, 0, -1],
                            "irradiance": {"type": "rgb", "value": 1.0}},
            "spot": {"type": "spot_light", "position": [-2, 0, 0], "target": [1, 0, 0],
                     "intensity": {"type": "rgb", "value": 5.0}}}


def material_extremes(res=12):
    """Roughness 0 and 1, metallic 0 and 1, albedo (base colour,
    reflectance) 0 and 1, Phong exponents 0 and huge, a subsurface albedo
    of 0 and 1, under a point light and an environment."""
    mi = _mi()
    balls = {}
    k = 0
    for rough in (0.0, 1.0):
        for metal in (0.0, 1.0):
            for albedo in (0.0, 1.0):
                balls["pbr_%d" % k] = {"type": "sphere", "radius": 0.2,
                                       "center": [-1.5 + 0.45 * k, 0.2, 0],
                                       "bsdf": _pbr([albedo] * 3, metal, rough)}
                k += 1
    for i, albedo in enumerate((0.0, 1.0)):
        balls["lambert_%d" % i] = {"type": "sphere", "radius": 0.2, "center": [-1.5 + 0.45 * i,
                                                                                0.2, 0.8],
                                   "bsdf": {"type": "lambert",
                                            "reflectance": {"type": "rgb", "value": albedo}}}
        balls["sss_%d" % i] = {"type": "sphere", "radius": 0.2,
                               "center": [0.5 + 0.45 * i, 0.2, 0.8],
                               "bsdf": {"type": "subsurface",
                                        "albedo": {"type": "rgb", "value": albedo},
                                        "mfp": {"type": "rgb", "value": 0.1}}}
    for i, (lobe, n) in enumerate((("phong", 0.0), ("blinn_phong", 1e6))):
        balls[lobe] = {"type": "sphere", "radius": 0.2, "center": [-0.5 + 0.45 * i, 0.2, -0.8],
                       "bsdf": {"type": lobe, "exponent": n}}
    return dict({"type": "scene", "sensor": _sensor(res), "floor": _floor(),
                 "env": {"type": "envmap", "bitmap": mi.Bitmap(_sky())},
                 "lamp": {"type": "point_light", "position": [0, 2, 1],
                          "intensity": {"type": "rgb", "value": 5.0}}}, **balls)


def film_1x1(res=12):
    """A 1 x 1 film (``res`` is ignored)."""
    d = no_emitter(res)
    d["sensor"] = _sensor(1, width=1, height=1)
    d["lamp"] = {"type": "point_light", "position": [0, 2, 1],
                 "intensity": {"type": "rgb", "value": 5.0}}
    return d


def huge_radiance(res=12):
    """Radiance and intensity of 1e30 (finite in float32, whose range ends
    at 3.4e38)."""
    mi = _mi()
    T = mi.ScalarTransform4f
    return {"type": "scene", "sensor": _sensor(res), "floor": _floor(),
            "ball": {"type": "sphere", "radius": 0.5, "center": [0, 0.5, 0],
                     "bsdf": _pbr([0.9, 0.6, 0.3], 1.0, 0.3)},
            "panel": {"type": "rectangle",
                      "to_world": T().translate([0, 2, 0]).rotate([1, 0, 0], 90).scale(0.3),
                      "emitter": {"type": "area_light",
                                  "radiance": {"type": "rgb", "value": 1e30}}},
            "lamp": {"type": "point_light", "position": [1, 1, 1],
                     "intensity": {"type": "rgb", "value": 1e30}},
            "env": {"type": "envmap", "bitmap": mi.Bitmap(_sky() * 1e30)}}


BUILDERS = {f.__name__: f for f in (env_nan_texels, environment_only, inside_sphere, no_emitter,
                                    degenerate_geometry, light_in_surface_plane,
                                    material_extremes, film_1x1, huge_radiance)}
