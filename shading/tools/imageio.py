"""Reading and writing images: linear OpenEXR and sRGB PNG previews.

EXR files are written and read with the ``OpenEXR`` package (one float32
2-D array per channel, channel names such as ``R``, ``G``, ``B``,
``albedo.R``, ``depth.T``); PNG previews go through ``mi.Bitmap``.  Arrays
are numpy, ``(height, width)`` or ``(height, width, channels)``, linear
radiance unless a function says otherwise.

Tone mapping for previews is the simplest one that is honest about what a
renderer produced: clip to [0, 1] and apply the sRGB transfer function.

Ref: IEC 61966-2-1:1999 (sRGB), the piecewise transfer function of Sec. 5.2
(encoding, Eq. 5 there; decoding its inverse).
"""
from __future__ import annotations

import os
from typing import Dict, Mapping, Sequence

import numpy as np

#: sRGB piecewise transfer function constants (IEC 61966-2-1): the linear
#: segment below this linear value, its slope, and the power-law segment.
SRGB_LINEAR_CUTOFF = 0.0031308
SRGB_LINEAR_SLOPE = 12.92
SRGB_GAMMA = 2.4
SRGB_A = 0.055
#: The same cut-off on the encoded side (= SRGB_LINEAR_CUTOFF * slope).
SRGB_ENCODED_CUTOFF = 0.04045

#: Names given to the channels of an image with 1, 3 or 4 channels.
_DEFAULT_NAMES = {1: ("Y",), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}


# ---------------------------------------------------------------------------
# Transfer function and tone mapping
# ---------------------------------------------------------------------------

def srgb_oetf(linear: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] to sRGB-encoded values in [0, 1].

    Ref: IEC 61966-2-1:1999, Sec. 5.2: 12.92 x below 0.0031308, else
    1.055 x^(1/2.4) - 0.055.  Inputs outside [0, 1] are clipped first."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    power = (1.0 + SRGB_A) * np.power(x, 1.0 / SRGB_GAMMA) - SRGB_A
    return np.where(x <= SRGB_LINEAR_CUTOFF, SRGB_LINEAR_SLOPE * x, power)


def srgb_eotf(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] back to linear: the inverse of
    :func:`srgb_oetf`."""
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    power = np.power((v + SRGB_A) / (1.0 + SRGB_A), SRGB_GAMMA)
    return np.where(v <= SRGB_ENCODED_CUTOFF, v / SRGB_LINEAR_SLOPE, power)


def tonemap(rgb: np.ndarray, exposure: float = 0.0, operator: str = "none") -> np.ndarray:
    """Linear RGB to a displayable sRGB float image in [0, 1]: scale by
    2^exposure, the tone mapper ``operator`` (:mod:`shading.tools.tonemap`:
    'neutral', 'aces', or 'none', a clip), sRGB OETF.  Non-finite values
    display as black."""
    from shading.tools import tonemap as tm
    return srgb_oetf(tm.apply(rgb, exposure, operator))


def to_numpy(image) -> np.ndarray:
    """A Mitsuba/Dr.Jit tensor, an ``mi.Bitmap`` or an array as a float32
    numpy array (height, width[, channels])."""
    return np.array(image, dtype=np.float32, copy=True)


# ---------------------------------------------------------------------------
# OpenEXR
# ---------------------------------------------------------------------------

def channel_names(n: int) -> Sequence[str]:
    """Default channel names for an image of ``n`` channels."""
    if n in _DEFAULT_NAMES:
        return _DEFAULT_NAMES[n]
    return tuple("C%d" % i for i in range(n))


def write_exr(path: str, image: np.ndarray, names: Sequence[str] | None = None,
              extra: Mapping[str, np.ndarray] | None = None,
              header: Mapping | None = None) -> None:
    """Write a linear float32 EXR (ZIP compression).

    ``image`` is (H, W) or (H, W, C); ``names`` names its C channels
    (default R, G, B[, A]).  ``extra`` adds channels by name, each (H, W).
    ``header`` adds string/number attributes to the file header."""
    import OpenEXR

    img = to_numpy(image)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3:
        raise ValueError("write_exr: expected an (H, W) or (H, W, C) image, got shape %s"
                         % (img.shape,))
    names = list(names) if names is not None else list(channel_names(img.shape[2]))
    if len(names) != img.shape[2]:
        raise ValueError("write_exr: %d channel names for %d channels"
                         % (len(names), img.shape[2]))
    channels = {}
    for i, name in enumerate(names):
        channels[name] = np.ascontiguousarray(img[:, :, i], dtype=np.float32)
    for name, arr in (extra or {}).items():
        arr = to_numpy(arr)
        if arr.shape != img.shape[:2]:
            raise ValueError("write_exr: channel %r has shape %s, image is %s"
                             % (name, arr.shape, img.shape[:2]))
        channels[name] = np.ascontiguousarray(arr, dtype=np.float32)
    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    hdr.update(header or {})
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    with OpenEXR.File(hdr, channels) as f:
        f.write(str(path))


def read_exr(path: str) -> Dict[str, np.ndarray]:
    """All channels of an EXR as ``{name: float32 (H, W) array}``, in the
    file's channel order."""
    import OpenEXR

    if not os.path.isfile(path):
        raise FileNotFoundError("no such EXR file: %s" % path)
    with OpenEXR.File(str(path), separate_channels=True) as f:
        return {name: np.array(ch.pixels, dtype=np.float32)
                for name, ch in f.channels().items()}


def read_exr_header(path: str) -> dict:
    """The header attributes of an EXR file."""
    import OpenEXR

    with OpenEXR.File(str(path), header_only=True) as f:
        return dict(f.header())


def read_rgb(path: str) -> np.ndarray:
    """The linear RGB image (H, W, 3) of an EXR (channels R, G, B), or of a
    PNG (decoded from sRGB to linear)."""
    if str(path).lower().endswith(".png"):
        return srgb_eotf(read_png(path)[..., :3]).astype(np.float32)
    channels = read_exr(path)
    missing = [c for c in "RGB" if c not in channels]
    if missing:
        raise ValueError("%s has no channel(s) %s; channels: %s"
                         % (path, ", ".join(missing), ", ".join(channels)))
    return np.stack([channels[c] for c in "RGB"], axis=-1)


# ---------------------------------------------------------------------------
# PNG
# ---------------------------------------------------------------------------

def write_png(path: str, rgb: np.ndarray, exposure: float = 0.0,
              operator: str = "none") -> None:
    """Write an 8-bit sRGB PNG preview of a linear RGB image (exposure, tone
    mapper ``operator``, sRGB OETF: :func:`tonemap`).  Only the first three
    channels are used; a one-channel image is written as grey."""
    import mitsuba as mi

    img = to_numpy(rgb)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    encoded = np.round(tonemap(img[:, :, :3], exposure, operator) * 255.0).astype(np.uint8)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    bitmap = mi.Bitmap(np.ascontiguousarray(encoded), pixel_format=mi.Bitmap.PixelFormat.RGB)
    bitmap.write(str(path))


def read_png(path: str) -> np.ndarray:
    """A PNG as float values in [0, 1] (still sRGB-encoded), (H, W, C)."""
    import mitsuba as mi

    if not os.path.isfile(path):
        raise FileNotFoundError("no such PNG file: %s" % path)
    bitmap = mi.Bitmap(str(path))
    arr = np.array(bitmap)
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / 255.0
    if arr.dtype == np.uint16:
        return arr.astype(np.float32) / 65535.0
    return arr.astype(np.float32)
