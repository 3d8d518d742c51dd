"""The project's scenes, as Mitsuba 3 XML files and as Python dict builders.

Every scene exists twice and both describe the same thing:

- ``scenes/<name>.xml``: a Mitsuba 3 scene file (version 3.0.0) whose
  ``<default>`` parameters are ``spp``, ``resx``, ``resy``, ``max_depth``
  and the scene's own material/light parameters (the same names as the
  builder's arguments);
- ``scenes.<name>(...)``: a function returning the dict for
  ``mi.load_dict``, with those parameters as arguments.

Scenes (all use this project's plugins: ``path_ref`` as integrator,
``pbr``/``lambert`` BSDFs, ``area_light``/``point_light``/``spot_light``/
``directional_light`` emitters; ``sky`` uses Mitsuba's ``envmap`` with a
baked sky):

=================  ========================================================
``cornell_pbr``    Cornell box, a metal and a plastic ``pbr`` sphere, area
                   light on the ceiling (the default scene)
``material_grid``  3 x 5 ``pbr`` spheres: metallic (rows) x roughness
                   (columns), lit by an area light and a directional light
``lights_showcase`` point, spot and area lights on a floor with objects
``sky``            spheres on a floor lit by an HDR sky (``sky.exr``, baked
                   from Mitsuba's ``sunsky`` by ``scenes/bake_sky.py``)
``multiscatter``   2 x 5 rough spheres (metal row, dielectric row) at
                   roughness 0.2 to 1, rendered with single scattering, with
                   Kulla-Conty or with the random walk (``mode``)
``ibl_grid``       2 x 5 ``pbr`` spheres (metallic 1 / 0 x roughness 0.05 to
                   1) with no floor, lit by an environment map only (the
                   sky, or ``sun_env.exr``, see ``make_sun_env.py``)
``grazing_floor``  a glossy ``pbr`` floor seen toward the horizon under an
                   environment map (where split-sum's n = v = r fails)
``area_lights``    five metal ``pbr`` spheres on a glossy floor lit only by a
                   rectangle, a disk and a sphere ``area_light``
``subsurface``     skin, marble, wax and a thin leaf (``subsurface``) on a
                   floor, back-lit by a directional light: path_ref's walk
                   or Burley (``method``), or ``deferred``'s ``sss`` methods
``fit_sphere``     dict only (:data:`DICT_ONLY`): a ``pbr`` sphere under a
                   patchy environment from 1 to 4 views, the scene of the
                   fitting tests and notebook
``two_rooms``      dict only: two rooms, a thin wall between them with a
                   doorway (or none), a light in one, a glossy floor in the
                   other (indirect light, probes' leaks)
``mirror_room``    dict only: a closed Lambert room with a metal floor
                   (reflection probes: the room is their box proxy)
``reflecting_floor`` dict only: a metal floor reflecting a Lambert wall and a
                   thin panel standing before it, the camera tilted down by
                   a chosen angle (screen-space reflections' failures)
``contact_room``   dict only: a closed Lambert room, a cube floating a chosen
                   gap over its floor (probes' missing contact occlusion)
=================  ========================================================

The builders need a Mitsuba variant to be set (they build transforms).
"""
from __future__ import annotations

import os
from typing import Callable, Dict, Sequence, Tuple, Union

#: Directory holding the XML files and assets.
DIR = os.path.dirname(os.path.abspath(__file__))

#: The scene ``python -m shading render`` renders when given none.
DEFAULT_SCENE = "cornell_pbr"

#: The baked environment map used by ``sky`` (see bake_sky.py).
SKY_EXR = os.path.join(DIR, "sky.exr")

#: The high-contrast environment (a small bright sun over a dim gradient)
#: written by make_sun_env.py, where the IBL approximations break.
SUN_EXR = os.path.join(DIR, "sun_env.exr")

#: The neutral studio environment (grey dome and backdrop, three soft boxes)
#: written by make_studio_env.py: what lights a glTF asset without lights.
STUDIO_EXR = os.path.join(DIR, "studio.exr")

#: Plugins of this project the scenes use (tests skip while one is missing).
PLUGINS_USED = {
    "cornell_pbr": ("path_ref", "pbr", "lambert", "area_light"),
    "material_grid": ("path_ref", "pbr", "lambert", "area_light", "directional_light"),
    "lights_showcase": ("path_ref", "pbr", "lambert", "area_light", "point_light",
                        "spot_light"),
    "sky": ("path_ref", "pbr", "lambert"),
    "multiscatter": ("path_ref", "pbr", "ggx_random_walk", "lambert", "area_light"),
    "ibl_grid": ("path_ref", "pbr"),
    "grazing_floor": ("path_ref", "pbr"),
    "area_lights": ("path_ref", "pbr", "area_light"),
    "subsurface": ("path_ref", "lambert", "subsurface", "directional_light"),
}

Color = Union[float, Sequence[float]]
Resolution = Union[int, Tuple[int, int]]


# ---------------------------------------------------------------------------
# Helpers shared by the builders
# ---------------------------------------------------------------------------

def _mi():
    import mitsuba as mi
    if mi.variant() is None:
        raise RuntimeError("scene builders need a Mitsuba variant: call "
                           "shading.set_variant() first")
    return mi


def resolution(res: Resolution) -> Tuple[int, int]:
    """``res`` as (width, height): an int N is N x N."""
    if isinstance(res, (int,)) and not isinstance(res, bool):
        w = h = int(res)
    else:
        w, h = (int(v) for v in res)
    if w < 1 or h < 1:
        raise ValueError("resolution must be positive, got %r" % (res,))
    return w, h


def _rgb(value: Color) -> dict:
    if isinstance(value, (int, float)):
        value = [float(value)] * 3
    value = [float(v) for v in value]
    if len(value) != 3:
        raise ValueError("a colour has 3 components, got %r" % (value,))
    return {"type": "rgb", "value": value}


def _integrator(max_depth: int, rr_depth: int = 5, hide_emitters: bool = False) -> dict:
    return {"type": "path_ref", "max_depth": int(max_depth), "rr_depth": int(rr_depth),
            "hide_emitters": bool(hide_emitters)}


def _sensor(origin, target, up, fov: float, res: Resolution, spp: int) -> dict:
    mi = _mi()
    w, h = resolution(res)
    return {
        "type": "perspective",
        "fov": float(fov),
        "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=target, up=up),
        "sampler": {"type": "independent", "sample_count": int(spp)},
        "film": {"type": "hdrfilm", "width": w, "height": h},
    }


def _pbr(base_color: Color, metallic: float, roughness: float, **extra) -> dict:
    d = {"type": "pbr", "base_color": _rgb(base_color), "metallic": float(metallic),
         "roughness": float(roughness)}
    d.update(extra)
    return d


def _lambert(reflectance: Color) -> dict:
    return {"type": "lambert", "reflectance": _rgb(reflectance)}


def _ref(name: str) -> dict:
    return {"type": "ref", "id": name}


def _envmap(filename: str, scale: float) -> dict:
    """Mitsuba's ``envmap`` reading an equirectangular EXR, scaled."""
    return {"type": "envmap", "filename": str(filename), "scale": float(scale)}


def _sphere(center, radius: float, bsdf: dict) -> dict:
    return {"type": "sphere", "center": [float(c) for c in center],
            "radius": float(radius), "bsdf": bsdf}


def icosphere_mesh(subdivisions: int = 2):
    """Vertices (unit sphere, also the vertex normals) and faces of an
    icosphere: the icosahedron with each triangle split into 4
    ``subdivisions`` times (10 4^k + 2 vertices, 20 4^k faces), the new
    vertices pushed onto the sphere.  numpy float64 / int arrays, faces
    wound counter-clockwise seen from outside."""
    import numpy as np
    k = int(subdivisions)
    if k < 0 or k > 6:
        raise ValueError("icosphere: subdivisions = %r must be an integer in [0, 6]"
                         % (subdivisions,))
    t = (1.0 + 5.0 ** 0.5) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
             (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(v, dtype=np.float64) / np.linalg.norm(v) for v in verts]
    for _ in range(k):
        cache, new_faces = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new_faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new_faces
    return np.array(verts), np.array(faces, dtype=np.int64)


def icosphere(center, radius: float, bsdf: dict, subdivisions: int = 2) -> dict:
    """A tessellated sphere (:func:`icosphere_mesh`, smooth vertex normals)
    as a scene-dict entry: a PLY file of the unit icosphere (written once
    per subdivision level to a cache directory) under a to_world that
    scales and moves it.  For comparing shading frequencies (``deferred``'s
    ``shading``) on a curved surface: Mitsuba's analytic ``sphere`` has no
    vertices."""
    import tempfile
    mi = _mi()
    path = os.path.join(tempfile.gettempdir(), "shading-icosphere-%d-%s.ply"
                        % (int(subdivisions), mi.variant()))
    if not os.path.isfile(path):
        v, f = icosphere_mesh(subdivisions)
        mesh = mi.Mesh("icosphere", len(v), len(f), has_vertex_normals=True)
        params = mi.traverse(mesh)
        params["vertex_positions"] = mi.Float(v.astype("float32").ravel())
        params["vertex_normals"] = mi.Float(v.astype("float32").ravel())
        params["faces"] = mi.UInt32(f.astype("uint32").ravel())
        params.update()
        tmp = path + ".%d.tmp.ply" % os.getpid()
        mesh.write_ply(tmp)
        os.replace(tmp, path)
    T = mi.ScalarTransform4f
    return {"type": "ply", "filename": path, "bsdf": bsdf,
            "to_world": T().translate([float(c) for c in center]).scale(float(radius))}


# ---------------------------------------------------------------------------
# cornell_pbr
# ---------------------------------------------------------------------------

def cornell_pbr(res: Resolution = 256, spp: int = 64, max_depth: int = 8,
                metal_color: Color = (0.95, 0.64, 0.37), metal_roughness: float = 0.25,
                plastic_color: Color = (0.1, 0.25, 0.7), plastic_roughness: float = 0.4,
                light_radiance: Color = (17.0, 12.0, 4.0)) -> dict:
    """Cornell box ([-1, 1]^3, open towards the camera at z = +3.9) with a
    metallic and a dielectric ``pbr`` sphere and a 0.5 x 0.5 ``area_light``
    just below the ceiling.  Same scene as ``cornell_pbr.xml``."""
    mi = _mi()
    T = mi.ScalarTransform4f
    white, red, green = 0.75, (0.63, 0.065, 0.05), (0.14, 0.45, 0.091)
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 0, 3.9], [0, 0, 0], [0, 1, 0], 39.3, res, spp),
        "white": _lambert(white),
        "black": _lambert(0.0),
        "floor": {"type": "rectangle", "bsdf": _ref("white"),
                  "to_world": T().translate([0, -1, 0]).rotate([1, 0, 0], -90)},
        "ceiling": {"type": "rectangle", "bsdf": _ref("white"),
                    "to_world": T().translate([0, 1, 0]).rotate([1, 0, 0], 90)},
        "back": {"type": "rectangle", "bsdf": _ref("white"),
                 "to_world": T().translate([0, 0, -1])},
        "left": {"type": "rectangle", "bsdf": _lambert(red),
                 "to_world": T().translate([-1, 0, 0]).rotate([0, 1, 0], 90)},
        "right": {"type": "rectangle", "bsdf": _lambert(green),
                  "to_world": T().translate([1, 0, 0]).rotate([0, 1, 0], -90)},
        "light": {"type": "rectangle",
                  "to_world": T().translate([0, 0.99, 0]).rotate([1, 0, 0], 90).scale(0.25),
                  "bsdf": _ref("black"),
                  "emitter": {"type": "area_light", "radiance": _rgb(light_radiance)}},
        "metal_sphere": _sphere([-0.42, -0.65, -0.3], 0.35,
                                _pbr(metal_color, 1.0, metal_roughness)),
        "plastic_sphere": _sphere([0.45, -0.65, 0.25], 0.35,
                                  _pbr(plastic_color, 0.0, plastic_roughness)),
    }


# ---------------------------------------------------------------------------
# material_grid
# ---------------------------------------------------------------------------

#: Rows (bottom to top) and columns (left to right) of the material grid.
GRID_METALLIC = (0.0, 0.5, 1.0)
GRID_ROUGHNESS = (0.05, 0.25, 0.5, 0.75, 1.0)


def material_grid(res: Resolution = (320, 200), spp: int = 64, max_depth: int = 8,
                  base_color: Color = (0.9, 0.45, 0.2),
                  light_radiance: Color = (6.0, 6.0, 6.0),
                  sun_irradiance: Color = (1.5, 1.5, 1.5)) -> dict:
    """A 3 x 5 grid of ``pbr`` spheres (radius 0.4, spacing 1) of one base
    colour: metallic 0, 0.5, 1 from the bottom row up, roughness 0.05 to 1
    from left to right (``GRID_METALLIC``, ``GRID_ROUGHNESS``), before a
    backdrop, lit by a large area light and a directional light.  Sphere
    ``i`` of row ``j`` has id ``sphere_<j>_<i>``.  Same scene as
    ``material_grid.xml``."""
    mi = _mi()
    T = mi.ScalarTransform4f
    scene = {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 1.4, 7], [0, 1.4, 0], [0, 1, 0], 45, res, spp),
        "floor": {"type": "rectangle", "bsdf": _lambert(0.5),
                  "to_world": T().rotate([1, 0, 0], -90).scale(8)},
        "backdrop": {"type": "rectangle", "bsdf": _lambert(0.5),
                     "to_world": T().translate([0, 4, -1.5]).scale(8)},
        "light": {"type": "rectangle",
                  "to_world": T().look_at(origin=[0, 5, 5], target=[0, 1.4, 0],
                                          up=[0, 1, 0]).scale(1.5),
                  "bsdf": _lambert(0.0),
                  "emitter": {"type": "area_light", "radiance": _rgb(light_radiance)}},
        "sun": {"type": "directional_light", "direction": [-0.5, -1.0, -0.6],
                "irradiance": _rgb(sun_irradiance)},
    }
    for j, metallic in enumerate(GRID_METALLIC):
        for i, roughness in enumerate(GRID_ROUGHNESS):
            scene["sphere_%d_%d" % (j, i)] = _sphere(
                [i - 2.0, 0.4 + j, 0.0], 0.4, _pbr(base_color, metallic, roughness))
    return scene


# ---------------------------------------------------------------------------
# lights_showcase
# ---------------------------------------------------------------------------

def lights_showcase(res: Resolution = (320, 240), spp: int = 64, max_depth: int = 8,
                    point_intensity: Color = (24.0, 18.0, 12.0), point_radius: float = 8.0,
                    spot_intensity: Color = (20.0, 24.0, 30.0),
                    spot_inner_angle: float = 15.0, spot_outer_angle: float = 25.0,
                    area_radiance: Color = (4.0, 12.0, 6.0)) -> dict:
    """A floor and a back wall with two ``pbr`` spheres and a box, lit by a
    warm ``point_light`` (windowed falloff, radius ``point_radius``) on the
    left, a cool ``spot_light`` from above aimed at the middle, and a green
    rectangular ``area_light`` on the right.  Same scene as
    ``lights_showcase.xml``."""
    mi = _mi()
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 2.5, 6], [0, 0.6, 0], [0, 1, 0], 50, res, spp),
        "floor": {"type": "rectangle", "bsdf": _lambert(0.6),
                  "to_world": T().rotate([1, 0, 0], -90).scale(6)},
        "wall": {"type": "rectangle", "bsdf": _lambert(0.6),
                 "to_world": T().translate([0, 3, -2.5]).scale(6)},
        "red_sphere": _sphere([-1.5, 0.5, 0], 0.5, _pbr((0.8, 0.1, 0.1), 0.0, 0.3)),
        "metal_sphere": _sphere([0, 0.5, 0], 0.5, _pbr((0.9, 0.9, 0.9), 1.0, 0.2)),
        "box": {"type": "cube", "bsdf": _lambert(0.7),
                "to_world": T().translate([1.5, 0.45, 0]).rotate([0, 1, 0], 30).scale(0.45)},
        "point": {"type": "point_light", "position": [-1.5, 2.0, 1.0],
                  "intensity": _rgb(point_intensity), "radius": float(point_radius)},
        "spot": {"type": "spot_light", "position": [0.0, 3.0, 1.0], "target": [0.0, 0.0, 0.0],
                 "intensity": _rgb(spot_intensity), "inner_angle": float(spot_inner_angle),
                 "outer_angle": float(spot_outer_angle)},
        "area": {"type": "rectangle",
                 "to_world": T().look_at(origin=[2.8, 1.5, 1.0], target=[1.0, 0.5, 0.0],
                                         up=[0, 1, 0]).scale(0.4),
                 "bsdf": _lambert(0.0),
                 "emitter": {"type": "area_light", "radiance": _rgb(area_radiance)}},
    }


# ---------------------------------------------------------------------------
# sky
# ---------------------------------------------------------------------------

def sky(res: Resolution = (320, 180), spp: int = 64, max_depth: int = 8,
        sky_scale: float = 1.0, envmap: str = SKY_EXR) -> dict:
    """Three ``pbr`` spheres (gold metal, rough white, glossy red) on a
    ``lambert`` disk, lit only by an HDR sky: Mitsuba's ``envmap`` reading
    ``envmap`` (default ``sky.exr``, baked from ``sunsky`` by
    ``bake_sky.py``), scaled by ``sky_scale``.  Same scene as ``sky.xml``."""
    mi = _mi()
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 1.2, 5], [0, 0.5, 0], [0, 1, 0], 45, res, spp),
        "ground": {"type": "disk", "bsdf": _lambert(0.5),
                   "to_world": T().rotate([1, 0, 0], -90).scale(40)},
        "gold_sphere": _sphere([-1.2, 0.5, 0], 0.5, _pbr((1.0, 0.71, 0.29), 1.0, 0.2)),
        "white_sphere": _sphere([0, 0.5, 0], 0.5, _pbr((0.8, 0.8, 0.8), 0.0, 0.6)),
        "red_sphere": _sphere([1.2, 0.5, 0], 0.5, _pbr((0.7, 0.05, 0.05), 0.0, 0.1)),
        "environment": _envmap(envmap, sky_scale),
    }


# ---------------------------------------------------------------------------
# multiscatter
# ---------------------------------------------------------------------------

#: Roughness of the spheres of each row of ``multiscatter``, left to right.
MS_ROUGHNESS = (0.2, 0.4, 0.6, 0.8, 1.0)

#: The three ways ``multiscatter`` renders its spheres.
MS_MODES = ("single", "kulla_conty", "random_walk")


def _ms_bsdfs(metal_color: Color, dielectric_color: Color) -> dict:
    """Every BSDF of ``multiscatter``, for all three modes, by id
    ``<row>_<mode>_<i>`` (the scene file defines them all too; a sphere
    refers to the one of its mode)."""
    out = {}
    for mode in MS_MODES:
        for i, r in enumerate(MS_ROUGHNESS):
            if mode == "random_walk":
                metal = {"type": "ggx_random_walk", "roughness": float(r),
                         "f0": _rgb(metal_color)}
            else:
                metal = _pbr(metal_color, 1.0, r, multiscatter=(mode == "kulla_conty"))
            # No random-walk dielectric exists: its row is Kulla-Conty there.
            dielectric = _pbr(dielectric_color, 0.0, r, multiscatter=(mode != "single"))
            out["metal_%s_%d" % (mode, i)] = metal
            out["dielectric_%s_%d" % (mode, i)] = dielectric
    return out


def multiscatter(res: Resolution = (320, 140), spp: int = 64, max_depth: int = 8,
                 mode: str = "kulla_conty", metal_color: Color = (1.0, 0.71, 0.29),
                 dielectric_color: Color = (0.8, 0.8, 0.8),
                 env_radiance: Color = (0.5, 0.5, 0.5),
                 light_radiance: Color = (6.0, 6.0, 6.0)) -> dict:
    """Two rows of five spheres (radius 0.4, spacing 1) at roughness
    ``MS_ROUGHNESS`` (0.2 to 1, left to right): metal (``metal_color`` as
    F0, top row, ids ``metal_<i>``) and dielectric (``dielectric_color``,
    F0 0.04, bottom row, ids ``dielectric_<i>``), floating in a constant
    environment (Mitsuba's ``constant``) and lit by a rectangular
    ``area_light`` above and in front.  ``mode``:

    - ``single``: ``pbr`` with ``multiscatter`` false (single-scattering GGX);
    - ``kulla_conty``: ``pbr`` with ``multiscatter`` true;
    - ``random_walk``: the metal row is ``ggx_random_walk`` (Heitz et al.
      2016) with ``f0`` = ``metal_color`` - the reference.  There is no
      random-walk dielectric: the dielectric row stays Kulla-Conty, so only
      the metal row has a ground truth (benchmarks/bench_multiscatter.py
      compares that row).

    Every BSDF of all modes is defined (ids ``<row>_<mode>_<i>``) and the
    spheres refer to those of ``mode``, so that ``multiscatter.xml`` selects
    them with ``$mode`` in the same way.  Same scene as
    ``multiscatter.xml``."""
    if mode not in MS_MODES:
        raise ValueError("multiscatter: mode must be one of %s, got %r"
                         % (", ".join(MS_MODES), mode))
    mi = _mi()
    T = mi.ScalarTransform4f
    scene = {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 0.9, 8.0], [0, 0.9, 0], [0, 1, 0], 36, res, spp),
    }
    scene.update(_ms_bsdfs(metal_color, dielectric_color))
    scene["light"] = {"type": "rectangle",
                      "to_world": T().look_at(origin=[-1.5, 4.0, 4.0], target=[0, 0.9, 0],
                                              up=[0, 1, 0]).scale(1.0),
                      "bsdf": _lambert(0.0),
                      "emitter": {"type": "area_light", "radiance": _rgb(light_radiance)}}
    scene["environment"] = {"type": "constant", "radiance": _rgb(env_radiance)}
    for i, _ in enumerate(MS_ROUGHNESS):
        scene["metal_%d" % i] = _sphere([i - 2.0, 1.4, 0.0], 0.4,
                                        _ref("metal_%s_%d" % (mode, i)))
        scene["dielectric_%d" % i] = _sphere([i - 2.0, 0.4, 0.0], 0.4,
                                             _ref("dielectric_%s_%d" % (mode, i)))
    return scene


# ---------------------------------------------------------------------------
# fit_sphere (dict only)
# ---------------------------------------------------------------------------

#: Bright patches of :func:`patch_envmap`: (u, v, radiance) centres in the
#: equirectangular map, each a box of half-size PATCH_HALF_SIZE.
ENV_PATCHES = ((0.2, 0.3, 8.0), (0.55, 0.25, 5.0), (0.8, 0.4, 6.0))
PATCH_HALF_SIZE = (0.06, 0.08)
#: Sky (upper half) and ground (lower half) radiance of the environment.
ENV_SKY = (0.3, 0.35, 0.45)
ENV_GROUND = (0.05, 0.05, 0.05)

#: Camera positions of :func:`fit_sphere` (looking at the origin), in order.
FIT_SPHERE_VIEWS = ((0.0, 0.0, 4.0), (3.0, 1.0, 2.5), (-3.0, 0.5, 2.5), (0.0, 1.0, -4.0))


def patch_envmap(width: int = 64, height: int = 32):
    """An equirectangular environment (numpy, H x W x 3): blue-grey sky over
    a dark ground with three bright rectangular patches.  Their sharp edges
    seen in reflection make roughness visible (blur), their white colour
    against a tinted reflection makes metallic visible, the sky lights the
    diffuse part; the three are then identifiable from two views."""
    import numpy as np

    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    img = np.empty((height, width, 3), np.float32)
    img[:] = ENV_GROUND
    img[v < 0.5] = ENV_SKY
    for cu, cv, radiance in ENV_PATCHES:
        box = (np.abs(u[None, :] - cu) < PATCH_HALF_SIZE[0]) & \
              (np.abs(v[:, None] - cv) < PATCH_HALF_SIZE[1])
        img[box] = radiance
    return img


def fit_sphere(base_color: Color = (0.7, 0.3, 0.2), roughness: float = 0.35,
               metallic: float = 0.6, *, res: Resolution = 32, views: int = 2,
               max_depth: int = 2, bsdf: str = "pbr", integrator: str = "path_ref",
               base_color_texture=None) -> dict:
    """The fitting scene, where base colour, roughness and metallic are
    identifiable: a unit sphere of BSDF ``bsdf`` (``pbr``; Mitsuba's
    ``principled`` has the same parameter names) lit by
    :func:`patch_envmap`, seen by ``views`` cameras (the first of
    :data:`FIT_SPHERE_VIEWS`, ids ``view0``, ``view1``, ...), ``res``
    pixels each, box filter.  ``base_color_texture`` (H, W, 3) replaces the
    constant base colour by a raw bitmap (key
    ``sphere.bsdf.base_color.data``).  Keys of the material:
    ``sphere.bsdf.{base_color,roughness,metallic}.value``.  Dict only: its
    environment is computed and its number of sensors varies, which an XML
    file cannot express."""
    import numpy as np

    mi = _mi()
    if not 1 <= views <= len(FIT_SPHERE_VIEWS):
        raise ValueError("fit_sphere: views must be in [1, %d], got %d"
                         % (len(FIT_SPHERE_VIEWS), views))
    w, h = resolution(res)
    if base_color_texture is not None:
        base = {"type": "bitmap", "raw": True,
                "bitmap": mi.Bitmap(np.ascontiguousarray(base_color_texture, np.float32))}
    else:
        base = {"type": "rgb", "value": [float(c) for c in np.broadcast_to(base_color, 3)]}
    scene = {
        "type": "scene",
        "integrator": {"type": integrator, "max_depth": int(max_depth)},
        "sphere": {"type": "sphere",
                   "bsdf": {"type": bsdf, "base_color": base,
                            "roughness": float(roughness), "metallic": float(metallic)}},
        "env": {"type": "envmap", "bitmap": mi.Bitmap(patch_envmap())},
    }
    T = mi.ScalarTransform4f
    for i, origin in enumerate(FIT_SPHERE_VIEWS[:views]):
        scene["view%d" % i] = {
            "type": "perspective", "fov": 33.0,
            "to_world": T().look_at(origin=origin, target=(0, 0, 0), up=(0, 1, 0)),
            "film": {"type": "hdrfilm", "width": w, "height": h,
                     "rfilter": {"type": "box"}},
            "sampler": {"type": "independent"},
        }
    return scene


# ---------------------------------------------------------------------------
# two_rooms: an interior for indirect light
# ---------------------------------------------------------------------------

#: The two rooms' shell: x in [-ROOMS_HALF_X, ROOMS_HALF_X] (the lit room
#: at x < 0, the dark one at x > 0), y in [0, ROOMS_HEIGHT], z in
#: [-ROOMS_HALF_Z, ROOMS_HALF_Z]; the doorway in the dividing wall (x = 0)
#: spans |z| <= DOOR_HALF_WIDTH, y <= DOOR_HEIGHT.
ROOMS_HALF_X, ROOMS_HEIGHT, ROOMS_HALF_Z = 3.0, 2.4, 2.0
DOOR_HALF_WIDTH, DOOR_HEIGHT = 0.5, 2.0

#: Cameras of two_rooms: (origin, target, fov).  "dark": in the unlit room
#: toward the doorway and the glossy floor; "lit": its mirror image in the
#: lit room (x -> -x).
TWO_ROOMS_CAMERAS = {"dark": ((2.7, 1.3, 1.7), (0.0, 0.9, -0.2), 65.0),
                     "lit": ((-2.7, 1.3, 1.7), (0.0, 0.9, -0.2), 65.0)}


def two_rooms(res: Resolution = (320, 200), spp: int = 64, max_depth: int = 8,
              wall_thickness: float = 0.05, doorway: bool = True,
              floor_roughness: float = 0.15, camera: str = "dark",
              light_radiance: Color = (14.0, 12.0, 9.0)) -> dict:
    """Two closed rooms side by side (:data:`ROOMS_HALF_X` ...) divided by a
    wall ``wall_thickness`` thick at x = 0, with a doorway through it
    (``doorway``) or none.  A 1 x 1 ``area_light`` under the ceiling of
    the room at x < 0 is the only light: the other room is lit through the
    doorway alone (indirect light: every path into it bounces at least
    once off the lit room or the doorway's sides; with no doorway it is
    black).  The dark room's floor is a glossy dielectric ``pbr``
    (``floor_roughness``), the rest Lambert; the dark room's far wall is
    terracotta.  ``camera``: a key of :data:`TWO_ROOMS_CAMERAS`.  Every
    surface faces into the rooms (one-sided materials: a probe outside
    or inside the wall sees back faces).  Dict only: the doorway changes
    the number of shapes."""
    mi = _mi()
    T = mi.ScalarTransform4f
    if camera not in TWO_ROOMS_CAMERAS:
        raise ValueError("two_rooms: camera must be one of %s, got %r"
                         % (", ".join(TWO_ROOMS_CAMERAS), camera))
    t = float(wall_thickness)
    if not 0.0 < t < ROOMS_HALF_X:
        raise ValueError("two_rooms: wall_thickness must be in (0, %g), got %r"
                         % (ROOMS_HALF_X, wall_thickness))
    X, H, Z = ROOMS_HALF_X, ROOMS_HEIGHT, ROOMS_HALF_Z
    origin, target, fov = TWO_ROOMS_CAMERAS[camera]

    def rect(centre, rotation, half):
        axis, angle = rotation
        return {"type": "rectangle",
                "to_world": T().translate(list(centre)).rotate(axis, angle).scale(
                    [half[0], half[1], 1.0])}

    def box(lo, hi, bsdf):
        c = [(a + b) / 2 for a, b in zip(lo, hi)]
        h = [(b - a) / 2 for a, b in zip(lo, hi)]
        return {"type": "cube", "to_world": T().translate(c).scale(h), "bsdf": bsdf}

    wall = _lambert(0.7)
    d = {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor(list(origin), list(target), [0, 1, 0], fov, res, spp),
        "wall": wall,
        "floor_lit": dict(rect((-X / 2, 0, 0), ([1, 0, 0], -90), (X / 2, Z)),
                          bsdf=_lambert(0.6)),
        "floor_dark": dict(rect((X / 2, 0, 0), ([1, 0, 0], -90), (X / 2, Z)),
                           bsdf=_pbr(0.35, 0.0, floor_roughness)),
        "ceiling": dict(rect((0, H, 0), ([1, 0, 0], 90), (X, Z)), bsdf=_ref("wall")),
        "end_lit": dict(rect((-X, H / 2, 0), ([0, 1, 0], 90), (Z, H / 2)), bsdf=_ref("wall")),
        "end_dark": dict(rect((X, H / 2, 0), ([0, 1, 0], -90), (Z, H / 2)),
                         bsdf=_lambert((0.62, 0.33, 0.22))),
        "side_back": dict(rect((0, H / 2, -Z), ([0, 1, 0], 0), (X, H / 2)), bsdf=_ref("wall")),
        "side_front": dict(rect((0, H / 2, Z), ([0, 1, 0], 180), (X, H / 2)),
                           bsdf=_ref("wall")),
        "light": dict(rect((-X / 2, H - 0.01, 0), ([1, 0, 0], 90), (0.5, 0.5)),
                      bsdf=_lambert(0.0),
                      emitter={"type": "area_light", "radiance": _rgb(light_radiance)}),
    }
    if doorway:
        d["divider_back"] = box((-t / 2, 0, -Z), (t / 2, H, -DOOR_HALF_WIDTH), _ref("wall"))
        d["divider_front"] = box((-t / 2, 0, DOOR_HALF_WIDTH), (t / 2, H, Z), _ref("wall"))
        d["lintel"] = box((-t / 2, DOOR_HEIGHT, -DOOR_HALF_WIDTH),
                          (t / 2, H, DOOR_HALF_WIDTH), _ref("wall"))
    else:
        d["divider"] = box((-t / 2, 0, -Z), (t / 2, H, Z), _ref("wall"))
    return d


def mirror_room(res: Resolution = (48, 36), spp: int = 16, max_depth: int = 8,
                roughness: float = 0.0, base_color: Color = 0.9) -> dict:
    """A closed box room [-1, 1] x [0, 2] x [-1, 1] of coloured Lambert
    walls (red left, green right, blue front, white back and ceiling), a
    metal ``pbr`` floor of ``roughness``, a 0.6 x 0.6 ``area_light`` under
    the ceiling; the camera looks down at the floor, whose reflections show
    walls far from the room's centre.  The room is its own box proxy, so a
    box-projected reflection probe is exact there for a mirror floor (the
    walls are Lambert).  Dict only (a test and failure-map scene)."""
    mi = _mi()
    T = mi.ScalarTransform4f
    sensor = _sensor([0.0, 1.5, 0.9], [0, 0, -0.5], [0, 1, 0], 60.0, res, spp)
    sensor["film"]["rfilter"] = {"type": "box"}
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": sensor,
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90),
                  "bsdf": _pbr(base_color, 1.0, roughness)},
        "ceiling": {"type": "rectangle", "to_world": T().translate([0, 2, 0]).rotate(
            [1, 0, 0], 90), "bsdf": _lambert(0.8)},
        "back": {"type": "rectangle", "to_world": T().translate([0, 1, -1]),
                 "bsdf": _lambert(0.8)},
        "front": {"type": "rectangle", "to_world": T().translate([0, 1, 1]).rotate(
            [0, 1, 0], 180), "bsdf": _lambert((0.2, 0.3, 0.8))},
        "left": {"type": "rectangle", "to_world": T().translate([-1, 1, 0]).rotate(
            [0, 1, 0], 90), "bsdf": _lambert((0.8, 0.2, 0.1))},
        "right": {"type": "rectangle", "to_world": T().translate([1, 1, 0]).rotate(
            [0, 1, 0], -90), "bsdf": _lambert((0.1, 0.7, 0.2))},
        "light": {"type": "rectangle", "to_world": T().translate([0, 1.99, 0]).rotate(
            [1, 0, 0], 90).scale(0.3), "bsdf": _lambert(0.0),
                  "emitter": {"type": "area_light", "radiance": _rgb(15.0)}},
    }


def light_hall(res: Resolution = (128, 96), spp: int = 16, max_depth: int = 2,
               lights: int = 16, seed: int = 0, size: float = 40.0,
               reach: float = 0.75) -> dict:
    """A hall lit by ``lights`` windowed ``point_light``s (issue 26's
    many-lights scene): a rough grey ``pbr`` floor (size x size, y = 0)
    with a 6 x 6 grid of Lambert pillars (boxes 0.6 wide, 3 high) and
    three metal spheres, the lights on a jittered grid at 0.4-2.5 above
    the floor and 0.3 or more from every pillar and sphere, of varied
    colour and radius: each radius is ``reach`` to
    2 ``reach`` times the grid spacing (size / sqrt(lights)), so a point
    of the floor is reached by a few lights whatever their number, and the
    intensity scales with the spacing squared (the floor's brightness stays
    the same); 16 lights by default (the tests render every scene under
    every shadow technique), 256-1024 for benchmarks/bench_many_lights.py.
    Seeded (``seed``).  The camera stands at one end, above the
    floor, looking down the hall.  Dict only."""
    import math
    import numpy as np
    mi = _mi()
    T = mi.ScalarTransform4f
    n = int(lights)
    if n < 1:
        raise ValueError("light_hall: lights must be at least 1, got %r" % (lights,))
    rng = np.random.default_rng(int(seed))
    half = 0.5 * float(size)
    sensor = _sensor([0.0, 3.0, half * 0.95], [0.0, 0.5, -half * 0.3], [0, 1, 0], 60.0, res, spp)
    sensor["film"]["rfilter"] = {"type": "box"}
    d = {"type": "scene", "integrator": _integrator(max_depth), "sensor": sensor,
         "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(half),
                   "bsdf": _pbr(0.5, 0.0, 0.6)}}
    for i, x in enumerate(np.linspace(-0.7 * half, 0.7 * half, 6)):
        for j, z in enumerate(np.linspace(-0.7 * half, 0.7 * half, 6)):
            d["pillar_%d_%d" % (i, j)] = {"type": "cube", "bsdf": _lambert(0.6),
                                          "to_world": T().translate([float(x), 1.5, float(z)])
                                          .scale([0.3, 1.5, 0.3])}
    for k, x in enumerate((-4.0, 0.0, 4.0)):
        d["sphere_%d" % k] = {"type": "sphere", "center": [x, 1.0, 4.0 * k - 8.0], "radius": 1.0,
                              "bsdf": _pbr((0.95, 0.75, 0.45), 1.0, 0.25)}
    side = max(int(math.ceil(math.sqrt(n))), 1)
    spacing = float(size) / side
    cells = rng.permutation(side * side)[:n]
    pillars = np.array([(float(x), float(z)) for x in np.linspace(-0.7 * half, 0.7 * half, 6)
                        for z in np.linspace(-0.7 * half, 0.7 * half, 6)])
    balls = np.array([(x, 1.0, 4.0 * k - 8.0) for k, x in enumerate((-4.0, 0.0, 4.0))])
    for k, c in enumerate(cells):
        gx, gz = divmod(int(c), side)
        # a light at least 0.3 from every pillar and sphere (its inverse-square
        # peak on a surface it touched would be a firefly of any sampler)
        for _ in range(100):
            x = -half + (gx + rng.uniform(0.2, 0.8)) * spacing
            z = -half + (gz + rng.uniform(0.2, 0.8)) * spacing
            y = float(rng.uniform(0.4, 2.5))
            gap = np.maximum(np.abs(pillars - (x, z)) - 0.3, 0.0)
            clear = np.min(np.hypot(gap[:, 0], gap[:, 1])) >= 0.3 and \
                np.min(np.linalg.norm(balls - (x, y, z), axis=1)) >= 1.3
            if clear:
                break
        colour = rng.uniform(0.3, 1.0, 3)
        d["light_%d" % k] = {"type": "point_light", "position": [float(x), y, float(z)],
                             "radius": float(rng.uniform(1.0, 2.0) * reach * spacing),
                             "intensity": _rgb(list(colour * 2.0 * spacing ** 2))}
    return d


def reflecting_floor(res: Resolution = (64, 48), spp: int = 16, max_depth: int = 8,
                     roughness: float = 0.0, tilt: float = 0.0,
                     panel_depth: float = 0.05) -> dict:
    """A metal ``pbr`` floor (y = 0, of ``roughness``) before a Lambert wall
    (z = -1, up to y = 1.2), a thin red Lambert panel (1.6 wide, 0.4 high,
    ``panel_depth`` deep) floating 0.35 over the floor 0.5 before the wall,
    lit by a point light; no environment.  The camera at (0, 0.7, 3) looks at
    the wall's foot raised by 0.4 and tilted down by ``tilt`` degrees: at 0
    the whole wall is on screen, so every reflection the floor shows is;
    tilted, the wall's top and then the panel's leave the screen (the
    off-screen failure of screen-space reflections).  The floor's
    reflections that pass under the panel meet the wall where the camera
    sees the panel: in the depth buffer they pass behind it (the
    thickness failure: a thick slab takes them for the panel, a thin one
    loses them).  Dict only (a failure-map scene)."""
    import math
    mi = _mi()
    T = mi.ScalarTransform4f
    if not 0.0 < float(panel_depth) < 0.5:
        raise ValueError("reflecting_floor: panel_depth must be in (0, 0.5), got %r"
                         % (panel_depth,))
    origin = [0.0, 0.7, 3.0]
    pitch = math.atan2(0.4 - 0.7, 3.0 - (-1.0)) - math.radians(float(tilt))
    target = [0.0, 0.7 + math.sin(pitch) * 4.0, 3.0 - math.cos(pitch) * 4.0]
    sensor = _sensor(origin, target, [0, 1, 0], 50.0, res, spp)
    sensor["film"]["rfilter"] = {"type": "box"}
    dz = float(panel_depth)
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": sensor,
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(3),
                  "bsdf": _pbr(0.9, 1.0, roughness)},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 0.6, -1]).scale(
            [3, 0.6, 1]), "bsdf": _lambert(0.7)},
        "panel": {"type": "cube", "to_world": T().translate([0.2, 0.55, -0.5]).scale(
            [0.8, 0.2, dz / 2]), "bsdf": _lambert((0.8, 0.15, 0.1))},
        "light": {"type": "point", "position": [-0.6, 0.25, 1.2], "intensity": _rgb(2.0)},
    }


def contact_room(res: Resolution = (48, 36), spp: int = 16, max_depth: int = 8,
                 gap: float = 0.0) -> dict:
    """A closed Lambert room [-1, 1] x [0, 2] x [-1, 1] (albedo 0.7, a
    white floor), a 0.6 x 0.6 ``area_light`` under its ceiling, and a grey
    cube of side 0.6 floating ``gap`` over the floor's centre; the camera
    looks down at the cube and the floor around it.  Most of the floor's
    light under and around the cube is indirect, and its occlusion by the
    cube varies over distances of the gap: what a probe grid coarser than
    the gap cannot resolve.  Dict only (a failure-map scene)."""
    mi = _mi()
    T = mi.ScalarTransform4f
    if not 0.0 <= float(gap) <= 1.0:
        raise ValueError("contact_room: gap must be in [0, 1], got %r" % (gap,))
    sensor = _sensor([0.0, 1.6, 0.95], [0, 0.1, -0.1], [0, 1, 0], 60.0, res, spp)
    sensor["film"]["rfilter"] = {"type": "box"}
    wall = _lambert(0.7)
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": sensor,
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90),
                  "bsdf": _lambert(0.8)},
        "ceiling": {"type": "rectangle", "to_world": T().translate([0, 2, 0]).rotate(
            [1, 0, 0], 90), "bsdf": wall},
        "back": {"type": "rectangle", "to_world": T().translate([0, 1, -1]), "bsdf": wall},
        "front": {"type": "rectangle", "to_world": T().translate([0, 1, 1]).rotate(
            [0, 1, 0], 180), "bsdf": wall},
        "left": {"type": "rectangle", "to_world": T().translate([-1, 1, 0]).rotate(
            [0, 1, 0], 90), "bsdf": _lambert((0.8, 0.3, 0.2))},
        "right": {"type": "rectangle", "to_world": T().translate([1, 1, 0]).rotate(
            [0, 1, 0], -90), "bsdf": _lambert((0.2, 0.6, 0.3))},
        "cube": {"type": "cube", "to_world": T().translate([0, float(gap) + 0.3, 0]).scale(
            0.3), "bsdf": _lambert(0.5)},
        "light": {"type": "rectangle", "to_world": T().translate([0, 1.99, 0]).rotate(
            [1, 0, 0], 90).scale(0.3), "bsdf": _lambert(0.0),
                  "emitter": {"type": "area_light", "radiance": _rgb(15.0)}},
    }


# ---------------------------------------------------------------------------
# Image-based lighting: ibl_grid, grazing_floor
# ---------------------------------------------------------------------------

#: Roughness of the spheres of ``ibl_grid``, left to right.
IBL_ROUGHNESS = (0.05, 0.25, 0.5, 0.75, 1.0)


def ibl_grid(res: Resolution = (320, 140), spp: int = 64, max_depth: int = 8,
             envmap: str = SKY_EXR, env_scale: float = 1.0,
             metal_color: Color = (1.0, 0.71, 0.29),
             dielectric_color: Color = (0.8, 0.8, 0.8)) -> dict:
    """Two rows of five ``pbr`` spheres (radius 0.4, spacing 1) at roughness
    ``IBL_ROUGHNESS`` (0.05 to 1, left to right): metallic 1 with
    ``metal_color`` (top row, ids ``metal_<i>``) and metallic 0 with
    ``dielectric_color`` (bottom row, ids ``dielectric_<i>``), floating with
    no floor in an environment map alone (``envmap``: the baked sky by
    default, :data:`SUN_EXR` for the high-contrast sun), so that every
    pixel is lit by image-based lighting only.  Same scene as
    ``ibl_grid.xml``."""
    d = {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 0, 6.2], [0, 0, 0], [0, 1, 0], 40, res, spp),
        "environment": _envmap(envmap, env_scale),
    }
    for i, r in enumerate(IBL_ROUGHNESS):
        x = float(i - 2)
        d["metal_%d" % i] = _sphere([x, 0.5, 0], 0.4, _pbr(metal_color, 1.0, r))
        d["dielectric_%d" % i] = _sphere([x, -0.5, 0], 0.4, _pbr(dielectric_color, 0.0, r))
    return d


def grazing_floor(res: Resolution = (320, 120), spp: int = 64, max_depth: int = 8,
                  envmap: str = SKY_EXR, env_scale: float = 1.0,
                  base_color: Color = (0.8, 0.8, 0.8), metallic: float = 1.0,
                  roughness: float = 0.3) -> dict:
    """A large glossy ``pbr`` floor (id ``floor``, 200 x 200 units) seen
    from 0.25 units above it toward the horizon, under an environment map:
    the view direction runs from 82 degrees to grazing, where the
    split-sum's n = v = r assumption fails (the true lobe stretches
    toward the horizon; the prefiltered lookup stays round).  Same scene as
    ``grazing_floor.xml``."""
    mi = _mi()
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 0.25, 4], [0, 0, -6], [0, 1, 0], 35, res, spp),
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(100),
                  "bsdf": _pbr(base_color, metallic, roughness)},
        "environment": _envmap(envmap, env_scale),
    }


# ---------------------------------------------------------------------------
# area_lights
# ---------------------------------------------------------------------------

#: The three area lights of ``area_lights``: id -> (shape, centre, size,
#: normal or None).  Size: rectangle half extents, disk and sphere radius.
AREA_LIGHTS = {
    "light_rectangle": ("rectangle", (-1.6, 1.8, -1.2), (0.6, 0.3), (0.0, -0.866, 0.5)),
    "light_disk": ("disk", (0.0, 2.0, -1.4), 0.45, (0.0, -0.8, 0.6)),
    "light_sphere": ("sphere", (1.7, 1.3, -0.6), 0.25, None),
}


def area_lights(res: Resolution = (320, 180), spp: int = 64, max_depth: int = 8,
                metal_color: Color = (1.0, 0.71, 0.29), floor_color: Color = (0.6, 0.6, 0.6),
                floor_roughness: float = 0.3,
                rectangle_radiance: Color = (12.0, 10.0, 8.0),
                disk_radiance: Color = (8.0, 10.0, 12.0),
                sphere_radiance: Color = (20.0, 20.0, 20.0),
                two_sided: bool = False) -> dict:
    """A glossy dielectric ``pbr`` floor (id ``floor``, 8 x 8, roughness
    ``floor_roughness``) with five metallic ``pbr`` spheres (ids
    ``sphere_<i>``, radius 0.35) at the roughness ramp ``IBL_ROUGHNESS``,
    lit only by three ``area_light`` shapes (:data:`AREA_LIGHTS`): a 1.2 x 0.6
    rectangle and a disk of radius 0.45 tilted toward the scene, and a
    sphere of radius 0.25; no environment.  Remove two of the lights
    (``del d[...]``) to study one shape.  Same scene as ``area_lights.xml``."""
    mi = _mi()
    T = mi.ScalarTransform4f
    radiance = {"light_rectangle": rectangle_radiance, "light_disk": disk_radiance,
                "light_sphere": sphere_radiance}
    d = {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 2.2, 5.5], [0, 0.4, 0], [0, 1, 0], 40, res, spp),
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(4),
                  "bsdf": _pbr(floor_color, 0.0, floor_roughness)},
    }
    for i, r in enumerate(IBL_ROUGHNESS):
        d["sphere_%d" % i] = _sphere([float(i - 2), 0.35, 0.3], 0.35, _pbr(metal_color, 1.0, r))
    for name, (shape, c, size, normal) in AREA_LIGHTS.items():
        emitter = {"type": "area_light", "radiance": _rgb(radiance[name]),
                   "two_sided": bool(two_sided)}
        if shape == "sphere":
            d[name] = {"type": "sphere", "center": list(c), "radius": float(size),
                       "emitter": emitter}
            continue
        sx, sy = (size, size) if shape == "disk" else size
        target = [c[k] + normal[k] for k in range(3)]
        d[name] = {"type": shape, "emitter": emitter,
                   "to_world": T().look_at(origin=list(c), target=target,
                                           up=[0, 0, 1] if abs(normal[1]) > 0.9 else [0, 1, 0])
                   .scale([float(sx), float(sy), 1.0])}
    return d


# ---------------------------------------------------------------------------
# subsurface
# ---------------------------------------------------------------------------

#: The ``subsurface`` materials of the ``subsurface`` scene: id -> (albedo,
#: mfp in scene units, roughness).  Skin after Christensen & Burley 2015's
#: example (red scatters furthest), marble and candle wax nearly white and
#: wide, a leaf 1.3-2 mfp thick (light shows through it).
SSS_MATERIALS = {
    "skin": ((0.83, 0.58, 0.47), (0.20, 0.08, 0.05), 1.0),
    "marble": ((0.93, 0.92, 0.88), (0.15, 0.14, 0.12), 0.7),
    "wax": ((0.90, 0.75, 0.45), (0.30, 0.25, 0.20), 1.0),
    "leaf": ((0.35, 0.65, 0.15), (0.05, 0.06, 0.04), 1.0),
}

#: The methods ``subsurface(method=...)`` gives every material (path_ref:
#: the random walk, the ground truth, or Christensen-Burley's profile).
SSS_SCENE_METHODS = ("random_walk", "burley")


def _transform_as_xml(transform_4d):
    """A transform composed in double precision, as Mitsuba's XML loader
    composes ``<transform>``: the float32 product differs by an ulp (6e-8
    in a cube's vertices, 5e-7 in the floor's matrix), and a random walk
    is chaotic, so every path through the shape would take other random
    numbers than in the XML scene (test_scenes compares their images)."""
    return transform_4d


def _subsurface_bsdf(name: str, method: str) -> dict:
    albedo, mfp, roughness = SSS_MATERIALS[name]
    return {"type": "subsurface", "albedo": _rgb(albedo), "mfp": _rgb(mfp), "ior": 1.4,
            "roughness": float(roughness), "method": method}


def subsurface(res: Resolution = (256, 128), spp: int = 32, max_depth: int = 16,
               method: str = "random_walk", sun_irradiance: Color = 3.0,
               fill_radiance: Color = 0.15) -> dict:
    """Four ``subsurface`` objects (:data:`SSS_MATERIALS`, ior 1.4) in a row
    on a ``lambert`` floor, left to right: a skin sphere (``skin``, radius
    0.45, 2-9 mfp), a marble sphere (``marble``), a wax cube (``wax``, side
    0.7, turned 30 degrees) and a thin upright leaf (``leaf``, a 0.8 x 0.6 x
    0.08 box, 1.3-2 mfp thick).  A ``directional_light`` from behind on the
    right (irradiance ``sun_irradiance``) lights their far sides, so what
    shows on the near ones came through the medium (the leaf glows); a dim
    Mitsuba ``constant`` environment (``fill_radiance``) lifts the shadows.
    ``method`` (random_walk | burley) is path_ref's transport inside every
    object.  Same scene as ``subsurface.xml``.

    Side by side (``benchmarks/plot_subsurface.py`` does all five):
    path_ref's walk (``subsurface()``, the ground truth) and Burley
    (``subsurface(method="burley")``), and ``deferred`` with ``sss`` = none,
    screen_space, preintegrated: ``d = subsurface(); d["integrator"] =
    {"type": "deferred", "sss": "screen_space"}``."""
    if method not in SSS_SCENE_METHODS:
        raise ValueError("subsurface: parameter 'method' = %r is not allowed; allowed: %s"
                         % (method, ", ".join(SSS_SCENE_METHODS)))
    mi = _mi()
    D = mi.ScalarTransform4d
    return {
        "type": "scene",
        "integrator": _integrator(max_depth),
        "sensor": _sensor([0, 1.5, 6.0], [0, 0.35, 0], [0, 1, 0], 42, res, spp),
        "floor": {"type": "rectangle", "bsdf": _lambert(0.5),
                  "to_world": _transform_as_xml(D().rotate([1, 0, 0], -90).scale(6))},
        "skin": _sphere([-1.65, 0.45, 0.0], 0.45, _subsurface_bsdf("skin", method)),
        "marble": _sphere([-0.55, 0.45, 0.0], 0.45, _subsurface_bsdf("marble", method)),
        "wax": {"type": "cube", "bsdf": _subsurface_bsdf("wax", method),
                "to_world": _transform_as_xml(D().translate([0.55, 0.35, 0.0])
                                              .rotate([0, 1, 0], 30).scale(0.35))},
        "leaf": {"type": "cube", "bsdf": _subsurface_bsdf("leaf", method),
                 "to_world": _transform_as_xml(D().translate([1.6, 0.4, 0.0])
                                               .rotate([0, 1, 0], -20).scale([0.3, 0.4, 0.04]))},
        "sun": {"type": "directional_light", "direction": [-0.45, -0.5, 0.75],
                "irradiance": _rgb(sun_irradiance)},
        "fill": {"type": "constant", "radiance": _rgb(fill_radiance)},
    }


def subsurface_object_mask(scene):
    """The pixels of the ``subsurface`` scene whose centre sees one of its
    objects (anything above the floor plane y = 0), (H, W) bool: where
    the subsurface methods are compared."""
    import mitsuba as mi
    import numpy as np
    sensor = scene.sensors()[0]
    w, h = sensor.film().size()
    yy, xx = np.mgrid[0:h, 0:w]
    pos = mi.Point2f(mi.Float(((xx.ravel() + 0.5) / w).astype(np.float32)),
                     mi.Float(((yy.ravel() + 0.5) / h).astype(np.float32)))
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5))
    si = scene.ray_intersect(ray)
    return (np.array(si.is_valid()) & (np.array(si.p.y) > 1e-3)).reshape(h, w)


# ---------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------


#: Builder functions by scene name.
BUILDERS: Dict[str, Callable[..., dict]] = {
    "cornell_pbr": cornell_pbr,
    "material_grid": material_grid,
    "lights_showcase": lights_showcase,
    "sky": sky,
    "multiscatter": multiscatter,
    "ibl_grid": ibl_grid,
    "grazing_floor": grazing_floor,
    "area_lights": area_lights,
    "subsurface": subsurface,
}


#: Builders of scenes that exist as dicts only (no XML file): their
#: contents are computed or their number of objects varies.
DICT_ONLY: Dict[str, Callable[..., dict]] = {
    "fit_sphere": fit_sphere,
    "two_rooms": two_rooms,
    "mirror_room": mirror_room,
    "reflecting_floor": reflecting_floor,
    "contact_room": contact_room,
    "light_hall": light_hall,
}


def names() -> list:
    """The names of the project's scenes that have an XML file."""
    return sorted(BUILDERS)


def all_names() -> list:
    """Every scene name :func:`build` knows: :func:`names` and the dict-only
    scenes."""
    return sorted(set(BUILDERS) | set(DICT_ONLY))


def builder(name: str) -> Callable[..., dict]:
    """The builder function of scene ``name``."""
    found = BUILDERS.get(name) or DICT_ONLY.get(name)
    if found is None:
        raise KeyError("no scene builder %r; scenes: %s" % (name, ", ".join(all_names())))
    return found


def path(name: str) -> str:
    """Absolute path of the XML file of scene ``name``."""
    p = os.path.join(DIR, name if name.endswith(".xml") else name + ".xml")
    if not os.path.isfile(p):
        raise FileNotFoundError("no scene file %r in %s; scenes: %s"
                                % (name, DIR, ", ".join(names())))
    return p


def build(name: str, **kwargs) -> dict:
    """The dict of scene ``name`` (see :data:`BUILDERS`), with ``kwargs``
    passed to its builder."""
    return builder(name)(**kwargs)


def load(name: str, **kwargs):
    """``mi.load_dict(build(name, **kwargs))``."""
    return _mi().load_dict(build(name, **kwargs))
