"""Write the neutral studio environment ``scenes/studio.exr`` that lights a
glTF asset without lights (``shading.load_gltf``'s default), made
procedurally.

    python scenes/make_studio_env.py [--width 256] [--height 128] [--out scenes/studio.exr]

What a model viewer shows an asset in: soft grey light from everywhere, a
grey backdrop below the horizon (never black), and three soft boxes -- key
(upper left, on the camera's side), fill (right) and rim (behind, above) --
so that metals have something to reflect and shapes read.  Colourless
(R = G = B), so the asset's own colours are what one sees.

Units (the viewers' convention, see ``shading/tools/gltf.py``): radiance
as the renderer's values; a white Lambert surface facing up reflects
radiance ``E_up / pi`` = :data:`TARGET_UP_RADIANCE`, a fully exposed pixel
at exposure 0 before tone mapping.

Content, in Mitsuba's envmap frame (+y up; glTF's +y up and +z toward the
default camera), written with make_sun_env.make (the envmap's texel
mapping and solid-angle-weighted supersampling):

- above the horizon: ``DOME_HORIZON`` rising linearly in y to ``DOME_ZENITH``;
- below: the backdrop ``FLOOR``, blended over ``HORIZON_BLEND`` in y;
- soft boxes: ``L_k exp(-(1 - d . k) / (1 - cos SOFTBOX_RADIUS_DEG))``.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np

try:
    from scenes.make_sun_env import env_arguments, make, write_env
except ImportError:                      # run as a script from scenes/
    from make_sun_env import env_arguments, make, write_env

DOME_ZENITH = 0.62
DOME_HORIZON = 0.37
FLOOR = 0.25
#: Half-width in y of the blend from the dome to the floor (a horizon a
#: camera sees as a soft line, not an edge).
HORIZON_BLEND = 0.04
#: Angular scale of a soft box (its radiance falls to 1/e at this angle).
SOFTBOX_RADIUS_DEG = 14.0
#: (direction toward the box, peak radiance): key, fill, rim.
SOFTBOXES = (((-0.55, 0.6, 0.6), 7.5),
             ((0.75, 0.25, 0.6), 2.5),
             ((0.15, 0.55, -0.8), 5.0))
#: What a white Lambert surface facing up reflects (E_up / pi), measured on
#: the written map by tests/test_scenes.py.
TARGET_UP_RADIANCE = 1.0

HERE = os.path.dirname(os.path.abspath(__file__))


def radiance(d: np.ndarray) -> np.ndarray:
    """The studio's radiance (..., 3) arriving from unit directions d."""
    y = d[..., 1]
    dome = DOME_HORIZON + (DOME_ZENITH - DOME_HORIZON) * np.clip(y, 0.0, 1.0)
    t = np.clip((y + HORIZON_BLEND) / (2.0 * HORIZON_BLEND), 0.0, 1.0)
    t = t * t * (3.0 - 2.0 * t)
    L = FLOOR * (1.0 - t) + dome * t
    w = 1.0 - math.cos(math.radians(SOFTBOX_RADIUS_DEG))
    for k, peak in SOFTBOXES:
        k = np.asarray(k, dtype=np.float64)
        k = k / np.linalg.norm(k)
        L = L + peak * np.exp(-(1.0 - d @ k) / w)
    return np.repeat(L[..., None], 3, axis=-1)


def main(argv=None) -> int:
    args = env_arguments(__doc__, 256, 128, os.path.join(HERE, "studio.exr"), argv)
    env = make(args.width, args.height, supersample=4, radiance=radiance)
    write_env(args.out, env.astype(np.float16).astype(np.float32),
              "scenes/make_studio_env.py: equirectangular, +y up, envmap texel "
              "mapping; neutral studio")
    return 0


if __name__ == "__main__":
    sys.exit(main())
