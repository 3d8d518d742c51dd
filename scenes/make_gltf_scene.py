"""Write ``scenes/gltf_showcase.glb``, the project's own glTF 2.0 scene, and
hold :class:`GltfBuilder`, the small writer (on ``pygltflib``) that this
script and ``tests/test_gltf.py`` build glTF files with.

The scene (our geometry and textures, so its licence is the project's):
a 6 m checkered floor (sRGB base-colour texture, nearest filter), a
turntable node (rotated) carrying a cube (metallic-roughness and normal
textures) and a gold sphere (factors only), a small emissive tile, a sun
(directional, 3 lux), a point light (2.2 cd, range 8 m) and a spot light
(6 cd, cone 15-25 degrees), and a perspective camera (yfov 0.7 rad, aspect
4:3).  Y up, metres.  The values are in the viewers' convention of
shading/tools/gltf.py (photometric numbers as radiance, exposure 0), what
the 2000 lux / 1500 cd / 4000 cd of its first version were over 683 lm/W.

Run:  python scenes/make_gltf_scene.py [OUT.glb]
"""
from __future__ import annotations

import io
import math
import os
import sys
from typing import Optional, Sequence

import numpy as np

#: Where the committed scene goes.
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "gltf_showcase.glb")

FLOAT, UINT32, UINT16 = 5126, 5125, 5123
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
NEAREST, LINEAR = 9728, 9729
REPEAT, CLAMP, MIRROR = 10497, 33071, 33648


class GltfBuilder:
    """A glTF 2.0 document grown one object at a time; every ``add_*``
    returns the new object's index.  Binary data goes to one buffer: the
    GLB's BIN chunk, or a data URI (``.gltf``) unless ``external_bin``."""

    def __init__(self, generator: str = "shading scenes/make_gltf_scene.py"):
        import pygltflib as g
        self.g = g
        self.doc = g.GLTF2(asset=g.Asset(version="2.0", generator=generator))
        self.blob = bytearray()
        self.lights = []

    # -- data ------------------------------------------------------------
    def add_view(self, data: bytes, target: Optional[int] = None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc.bufferViews.append(self.g.BufferView(buffer=0, byteOffset=len(self.blob),
                                                      byteLength=len(data), target=target))
        self.blob += data
        return len(self.doc.bufferViews) - 1

    def add_accessor(self, arr, kind: str, component: int = FLOAT,
                     target: Optional[int] = None) -> int:
        dtype = {FLOAT: "<f4", UINT32: "<u4", UINT16: "<u2"}[component]
        a = np.ascontiguousarray(arr, dtype=dtype)
        n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[kind]
        a2 = a.reshape(-1, n)
        view = self.add_view(a2.tobytes(), target)
        acc = self.g.Accessor(bufferView=view, componentType=component, count=len(a2),
                              type=kind)
        if kind == "VEC3" and component == FLOAT:  # POSITION needs min/max
            acc.min = a2.min(axis=0).tolist()
            acc.max = a2.max(axis=0).tolist()
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def add_mesh(self, positions, indices, normals=None, uvs=None, material=None,
                 name=None, extra_attributes=None) -> int:
        attrs = self.g.Attributes(POSITION=self.add_accessor(positions, "VEC3",
                                                             target=ARRAY_BUFFER))
        if normals is not None:
            attrs.NORMAL = self.add_accessor(normals, "VEC3", target=ARRAY_BUFFER)
        if uvs is not None:
            attrs.TEXCOORD_0 = self.add_accessor(uvs, "VEC2", target=ARRAY_BUFFER)
        for k, (arr, kind) in (extra_attributes or {}).items():
            setattr(attrs, k, self.add_accessor(arr, kind, target=ARRAY_BUFFER))
        prim = self.g.Primitive(attributes=attrs, material=material,
                                indices=self.add_accessor(indices, "SCALAR", UINT32,
                                                          ELEMENT_ARRAY_BUFFER))
        self.doc.meshes.append(self.g.Mesh(primitives=[prim], name=name))
        return len(self.doc.meshes) - 1

    def add_image(self, texels) -> int:
        """An embedded PNG of ``texels`` (H x W x 3 or 4, uint8 or [0, 1] floats)."""
        from PIL import Image
        t = np.asarray(texels)
        if t.dtype != np.uint8:
            t = np.round(np.clip(t, 0, 1) * 255).astype(np.uint8)
        buf = io.BytesIO()
        Image.fromarray(t).save(buf, format="PNG")
        self.doc.images.append(self.g.Image(bufferView=self.add_view(buf.getvalue()),
                                            mimeType="image/png"))
        return len(self.doc.images) - 1

    def add_texture(self, texels, wrap_s: int = REPEAT, wrap_t: int = REPEAT,
                    mag: int = LINEAR) -> int:
        self.doc.samplers.append(self.g.Sampler(magFilter=mag, minFilter=LINEAR,
                                                wrapS=wrap_s, wrapT=wrap_t))
        self.doc.textures.append(self.g.Texture(source=self.add_image(texels),
                                                sampler=len(self.doc.samplers) - 1))
        return len(self.doc.textures) - 1

    def add_material(self, base_color=(1, 1, 1, 1), metallic=1.0, roughness=1.0,
                     base_color_texture=None, metallic_roughness_texture=None,
                     normal_texture=None, normal_scale=1.0, occlusion_texture=None,
                     occlusion_strength=1.0, emissive=(0, 0, 0), emissive_texture=None,
                     emissive_strength=None, double_sided=False, alpha_mode=None,
                     name=None) -> int:
        g = self.g
        pmr = g.PbrMetallicRoughness(baseColorFactor=list(base_color), metallicFactor=metallic,
                                     roughnessFactor=roughness)
        if base_color_texture is not None:
            pmr.baseColorTexture = g.TextureInfo(index=base_color_texture)
        if metallic_roughness_texture is not None:
            pmr.metallicRoughnessTexture = g.TextureInfo(index=metallic_roughness_texture)
        m = g.Material(pbrMetallicRoughness=pmr, emissiveFactor=list(emissive),
                       doubleSided=double_sided, name=name)
        if alpha_mode:
            m.alphaMode = alpha_mode
        if normal_texture is not None:
            m.normalTexture = g.NormalMaterialTexture(index=normal_texture, scale=normal_scale)
        if occlusion_texture is not None:
            m.occlusionTexture = g.OcclusionTextureInfo(index=occlusion_texture,
                                                        strength=occlusion_strength)
        if emissive_texture is not None:
            m.emissiveTexture = g.TextureInfo(index=emissive_texture)
        if emissive_strength is not None:
            m.extensions = {"KHR_materials_emissive_strength":
                            {"emissiveStrength": float(emissive_strength)}}
            self.use_extension("KHR_materials_emissive_strength")
        self.doc.materials.append(m)
        return len(self.doc.materials) - 1

    def use_extension(self, name: str, required: bool = False):
        if name not in self.doc.extensionsUsed:
            self.doc.extensionsUsed.append(name)
        if required and name not in self.doc.extensionsRequired:
            self.doc.extensionsRequired.append(name)

    def add_light(self, kind: str, intensity: float, color=(1, 1, 1), range=None,
                  inner=None, outer=None) -> int:
        light = {"type": kind, "color": list(color), "intensity": float(intensity)}
        if range is not None:
            light["range"] = float(range)
        if kind == "spot":
            light["spot"] = {k: float(v) for k, v in (("innerConeAngle", inner),
                                                      ("outerConeAngle", outer))
                             if v is not None}
        self.lights.append(light)
        self.use_extension("KHR_lights_punctual")
        return len(self.lights) - 1

    def add_perspective(self, yfov: float, aspect: Optional[float] = None, znear: float = 0.01,
                        zfar: Optional[float] = None) -> int:
        self.doc.cameras.append(self.g.Camera(type="perspective", perspective=self.g.Perspective(
            yfov=yfov, aspectRatio=aspect, znear=znear, zfar=zfar)))
        return len(self.doc.cameras) - 1

    def add_orthographic(self, xmag: float, ymag: float, znear: float = 0.01,
                         zfar: float = 100.0) -> int:
        self.doc.cameras.append(self.g.Camera(type="orthographic",
                                              orthographic=self.g.Orthographic(
                                                  xmag=xmag, ymag=ymag, znear=znear, zfar=zfar)))
        return len(self.doc.cameras) - 1

    def add_node(self, mesh=None, camera=None, light=None, children: Sequence[int] = (),
                 translation=None, rotation=None, scale=None, matrix=None, name=None) -> int:
        n = self.g.Node(mesh=mesh, camera=camera, children=list(children), name=name,
                        translation=None if translation is None else list(translation),
                        rotation=None if rotation is None else list(rotation),
                        scale=None if scale is None else list(scale),
                        matrix=None if matrix is None else
                        np.asarray(matrix, dtype=float).T.ravel().tolist())
        if light is not None:
            n.extensions = {"KHR_lights_punctual": {"light": light}}
        self.doc.nodes.append(n)
        return len(self.doc.nodes) - 1

    def save(self, path: str, roots: Sequence[int], external_bin: bool = False) -> str:
        """Write the document with one scene of ``roots``; ``.glb`` or ``.gltf``."""
        import base64
        g, doc = self.g, self.doc
        doc.scenes = [g.Scene(nodes=list(roots))]
        doc.scene = 0
        if self.lights:
            doc.extensions = dict(doc.extensions or {},
                                  KHR_lights_punctual={"lights": self.lights})
        data = bytes(self.blob)
        if path.lower().endswith(".glb"):
            doc.buffers = [g.Buffer(byteLength=len(data))]
            doc.set_binary_blob(data)
            doc.save_binary(path)
        else:
            if external_bin:
                bin_name = os.path.splitext(os.path.basename(path))[0] + ".bin"
                with open(os.path.join(os.path.dirname(os.path.abspath(path)), bin_name),
                          "wb") as f:
                    f.write(data)
                uri = bin_name
            else:
                uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
            doc.buffers = [g.Buffer(byteLength=len(data), uri=uri)]
            doc.save_json(path)
        return path


# ---------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------

def quad(size: float = 1.0):
    """A size x size square in the xz-plane facing +y (positions, normals,
    uvs, indices); uv (0, 0) at (-x, -z), glTF's top-left texel."""
    h = size / 2
    P = np.array([[-h, 0, -h], [h, 0, -h], [h, 0, h], [-h, 0, h]], np.float32)
    N = np.tile([0, 1, 0], (4, 1)).astype(np.float32)
    UV = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    F = np.array([0, 2, 1, 0, 3, 2], np.uint32)  # counter-clockwise seen from +y
    return P, N, UV, F


def cube(half: float = 1.0):
    """A cube of half-size ``half``: 24 vertices (flat normals, a [0, 1]^2
    uv square per face), 12 triangles wound counter-clockwise outside."""
    P, N, UV, F = [], [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v = np.cross(n, u)
            base = len(P)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                P.append(half * (n + du * u + dv * v))
                N.append(n)
                UV.append(((du + 1) / 2, (1 - dv) / 2))
            F += [base, base + 1, base + 2, base, base + 2, base + 3]
    return (np.array(P, np.float32), np.array(N, np.float32), np.array(UV, np.float32),
            np.array(F, np.uint32))


def uv_sphere(radius: float = 1.0, n_u: int = 32, n_v: int = 16):
    """A latitude-longitude sphere (smooth normals, equirectangular uvs)."""
    P, N, UV = [], [], []
    for j in range(n_v + 1):
        theta = math.pi * j / n_v
        for i in range(n_u + 1):
            phi = 2 * math.pi * i / n_u
            n = (math.sin(theta) * math.cos(phi), math.cos(theta),
                 -math.sin(theta) * math.sin(phi))
            P.append([radius * c for c in n])
            N.append(n)
            UV.append((i / n_u, j / n_v))
    F = []
    for j in range(n_v):
        for i in range(n_u):
            a, b = j * (n_u + 1) + i, (j + 1) * (n_u + 1) + i
            F += [a, b, a + 1, a + 1, b, b + 1]
    return (np.array(P, np.float32), np.array(N, np.float32), np.array(UV, np.float32),
            np.array(F, np.uint32))


def quat_axis_angle(axis, degrees: float):
    """glTF's (x, y, z, w) quaternion of a rotation about ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    s = math.sin(math.radians(degrees) / 2)
    return [float(a[0] * s), float(a[1] * s), float(a[2] * s), math.cos(math.radians(degrees) / 2)]


def quat_look(direction, up=(0.0, 1.0, 0.0)):
    """The quaternion turning glTF's -Z (a camera's or light's axis) toward
    ``direction``, +Y toward ``up``."""
    f = np.asarray(direction, float)
    f /= np.linalg.norm(f)
    z = -f
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross((1.0, 0.0, 0.0), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.stack([x, y, z], axis=1)
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    if w > 1e-6:
        return [(m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w),
                (m[1, 0] - m[0, 1]) / (4 * w), w]
    i = int(np.argmax(np.diag(m)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(max(0.0, 1 + m[i, i] - m[j, j] - m[k, k])) * 2
    q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
    q[i] = s / 4
    q[j] = (m[j, i] + m[i, j]) / s
    q[k] = (m[k, i] + m[i, k]) / s
    return q


# ---------------------------------------------------------------------------
# The showcase
# ---------------------------------------------------------------------------

def showcase(path: str = OUT) -> str:
    b = GltfBuilder()
    # floor: 8 x 8 checker tiles in sRGB, read with nearest magnification
    ij = np.add.outer(np.arange(64) // 8, np.arange(64) // 8) % 2
    checker = np.where(ij[..., None] == 0, [200, 196, 186], [70, 74, 84]).astype(np.uint8)
    floor_mat = b.add_material(base_color_texture=b.add_texture(checker, mag=NEAREST),
                               metallic=0.0, roughness=0.7, name="floor")
    # cube: stripes of metal / rough dielectric (B = metallic, G = roughness)
    x = np.arange(32)
    stripes = (x // 8 % 2 == 0)[None, :].repeat(32, 0)
    mr = np.zeros((32, 32, 3), np.uint8)
    mr[..., 1] = np.where(stripes, 80, 220)
    mr[..., 2] = np.where(stripes, 255, 0)
    # normal map: gentle bumps, tangent space, encoded (n + 1) / 2
    yy, xx = np.meshgrid(np.linspace(0, 4 * math.pi, 32), np.linspace(0, 4 * math.pi, 32),
                         indexing="ij")
    n = np.stack([0.35 * np.cos(xx), 0.35 * np.cos(yy), np.ones_like(xx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    cube_mat = b.add_material(base_color=(0.85, 0.3, 0.2, 1), metallic=1.0, roughness=1.0,
                              metallic_roughness_texture=b.add_texture(mr),
                              normal_texture=b.add_texture((n + 1) / 2), name="striped cube")
    gold = b.add_material(base_color=(1.0, 0.766, 0.336, 1), metallic=1.0, roughness=0.3,
                          name="gold")
    glow = b.add_material(base_color=(0.1, 0.1, 0.1, 1), metallic=0.0, roughness=0.5,
                          emissive=(1.0, 0.5, 0.2), emissive_strength=3.0, name="glow",
                          double_sided=True)
    P, N, UV, F = quad(6.0)
    floor = b.add_node(mesh=b.add_mesh(P, F, N, UV, floor_mat, "floor"), name="floor")
    P, N, UV, F = cube(0.45)
    cube_node = b.add_node(mesh=b.add_mesh(P, F, N, UV, cube_mat, "cube"), name="cube",
                           translation=(-0.8, 0.45, 0.0), rotation=quat_axis_angle((0, 1, 0), 20))
    P, N, UV, F = uv_sphere(0.45)
    sphere = b.add_node(mesh=b.add_mesh(P, F, N, UV, gold, "sphere"), name="sphere",
                        translation=(0.8, 0.45, 0.0))
    turntable = b.add_node(children=[cube_node, sphere], name="turntable",
                           rotation=quat_axis_angle((0, 1, 0), -15), translation=(0, 0, -0.3))
    P, N, UV, F = quad(0.5)
    tile = b.add_node(mesh=b.add_mesh(P, F, N, UV, glow, "tile"), name="glowing tile",
                      translation=(0.0, 0.002, 1.0))
    sun = b.add_node(light=b.add_light("directional", 3.0, (1.0, 0.95, 0.85)), name="sun",
                     rotation=quat_look((-0.4, -1.0, -0.5)))
    point = b.add_node(light=b.add_light("point", 2.2, (1.0, 0.8, 0.6), range=8.0),
                       name="point", translation=(1.8, 1.6, 1.2))
    spot_pos = np.array([-1.8, 2.5, 1.5])
    spot = b.add_node(light=b.add_light("spot", 6.0, (0.6, 0.75, 1.0), inner=math.radians(15),
                                        outer=math.radians(25)),
                      name="spot", translation=spot_pos.tolist(),
                      rotation=quat_look(np.array([-0.8, 0.45, -0.3]) - spot_pos))
    eye = np.array([0.0, 1.6, 4.2])
    cam = b.add_node(camera=b.add_perspective(0.7, 4 / 3, 0.05, 100.0), name="camera",
                     translation=eye.tolist(), rotation=quat_look(np.array([0, 0.35, 0]) - eye))
    return b.save(path, [floor, turntable, tile, sun, point, spot, cam])


if __name__ == "__main__":
    out = showcase(sys.argv[1] if len(sys.argv) > 1 else OUT)
    print("wrote %s (%d bytes)" % (out, os.path.getsize(out)))
