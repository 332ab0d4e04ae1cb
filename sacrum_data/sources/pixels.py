"""Pixels to 8-bit gray: decoded video frames by pixel format and luma range, image arrays by layout.

The colour range is ours to handle. A Y plane holds limited (MPEG, 16-235) or full (JPEG, 0-255)
levels; decoders that convert for you guess, and a wrong guess shifts every gray level (research
notes, "luma range"). Here each frame is converted by its own tags: full range (``yuvj*`` formats or
a JPEG range tag) is kept, limited range is stretched to 0-255, an unspecified range on YUV is
treated as limited (FFmpeg's convention). Gray pixel formats (FFV1 ``gray``) hold the values as
they are unless tagged limited. RGB formats (screen-capture codecs, FFV1 ``bgr0``) become BT.601
luma, ``0.299 R + 0.587 G + 0.114 B``, as ``cv2.cvtColor`` computes it. For 8-bit YUV the Y plane
is used directly (one vectorised stretch per pixel), so conversion adds little to the decode time.

Image arrays (PNG, image messages) go through ``convert_to_gray8``: 16-bit samples are mapped to
8 bits by a fixed scale, never by each image's own range, so gray levels stay comparable across frames.
"""

from __future__ import annotations

from enum import StrEnum
from functools import lru_cache
from typing import Any

import av
import cv2
import numpy as np
import numpy.typing as npt
from av.video.reformatter import ColorRange

from sacrum_data.records import CropBox

__all__ = [
    "ChannelOrder",
    "LumaRange",
    "convert_to_gray8",
    "frame_to_gray",
    "limited_to_full_levels",
    "luma_range",
    "stretch_limited_range",
]


class LumaRange(StrEnum):
    """The range of a stream's luma samples, as its header tags it."""

    LIMITED = "limited"
    """MPEG / TV range: black 16, white 235 (8-bit)."""
    FULL = "full"
    """JPEG / PC range: black 0, white 255."""
    UNSPECIFIED = "unspecified"
    """No tag: YUV is then read as limited range, gray formats as full range."""


class ChannelOrder(StrEnum):
    """The channel order of a colour array handed to ``convert_to_gray8``."""

    BGR = "bgr"
    RGB = "rgb"


class _Route(StrEnum):
    LUMA_PLANE = "luma_plane"
    """8-bit luma alone in plane 0 (planar or semi-planar YUV, gray): read it directly."""
    RGB = "rgb"
    """RGB, paletted or Bayer: convert to BGR, then compute luma."""
    SWSCALE = "swscale"
    """Anything else (packed YUV, more than 8 bits): let swscale make full-range gray."""


@lru_cache(maxsize=64)
def _route(pix_fmt: str) -> _Route:
    fmt = av.VideoFormat(pix_fmt)
    if fmt.is_rgb or fmt.has_palette or fmt.is_bayer:
        return _Route.RGB
    in_plane0 = [c for c in fmt.components if c.plane == 0]
    if len(in_plane0) == 1 and in_plane0[0].is_luma and in_plane0[0].bits == 8 and not fmt.is_big_endian:
        return _Route.LUMA_PLANE
    return _Route.SWSCALE


def _is_gray_format(pix_fmt: str) -> bool:
    return len(av.VideoFormat(pix_fmt).components) == 1 or pix_fmt.startswith(("gray", "ya"))


def luma_range(pix_fmt: str, color_range: int) -> LumaRange:
    """Return the luma range a stream or frame is tagged with (``yuvj*`` formats are full range)."""
    if color_range == ColorRange.JPEG or pix_fmt.startswith("yuvj"):
        return LumaRange.FULL
    if color_range == ColorRange.MPEG:
        return LumaRange.LIMITED
    return LumaRange.UNSPECIFIED


@lru_cache(maxsize=64)
def _is_full_range(pix_fmt: str, color_range: int) -> bool:
    luma = luma_range(pix_fmt, color_range)
    if luma is LumaRange.UNSPECIFIED:
        return _is_gray_format(pix_fmt)
    return luma is LumaRange.FULL


def limited_to_full_levels() -> npt.NDArray[np.uint8]:
    """The full-range level of each limited-range one, ``round((y - 16) * 255 / 219)`` clipped to 0-255."""
    levels = (np.arange(256, dtype=np.float64) - 16.0) * 255.0 / 219.0
    return np.clip(np.round(levels), 0, 255).astype(np.uint8)


_BLACK_LEVEL = np.array([16.0])
"""Limited range's black, as the scalar OpenCV subtracts from every pixel (saturating at 0)."""


def stretch_limited_range(luma: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """``limited_to_full_levels`` applied to every pixel, as a new array.

    Two vectorised passes (a saturating subtract, then a scale rounded to nearest) take about half the
    time of a table look-up (``cv2.LUT`` is not vectorised). They give the table's levels exactly: no
    ``(y - 16) * 255 / 219`` lies within 1/438 of a rounding tie, far beyond float32's error
    (tests/unit/sources/test_pixels.py checks all 256 levels).
    """
    shifted = cv2.subtract(luma, _BLACK_LEVEL)
    return np.asarray(cv2.convertScaleAbs(shifted, dst=shifted, alpha=255.0 / 219.0), dtype=np.uint8)


def frame_to_gray(frame: av.VideoFrame, box: CropBox | None) -> npt.NDArray[np.uint8]:
    """Return full-range 8-bit gray of ``frame`` (only ``box`` of it, when given), a new (H, W) array."""
    pix_fmt = frame.format.name
    route = _route(pix_fmt)
    full_range = _is_full_range(pix_fmt, frame.color_range)
    if route is _Route.LUMA_PLANE:
        plane = frame.planes[0]
        rows = np.frombuffer(memoryview(plane), np.uint8, count=plane.line_size * plane.height)
        luma = rows.reshape(plane.height, plane.line_size)[:, : frame.width]
        if box is not None:
            luma = luma[box.slices]
        return luma.copy() if full_range else stretch_limited_range(luma)
    if route is _Route.RGB:
        bgr = frame.to_ndarray(format="bgr24")
        if box is not None:
            bgr = bgr[box.slices]
        return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    source_range = ColorRange.JPEG if full_range else ColorRange.MPEG
    gray = frame.reformat(format="gray", src_color_range=source_range, dst_color_range=ColorRange.JPEG)
    pixels = np.asarray(gray.to_ndarray(), dtype=np.uint8)
    return pixels[box.slices].copy() if box is not None else pixels


def convert_to_gray8(
    image: npt.NDArray[Any],
    *,
    order: ChannelOrder = ChannelOrder.BGR,
    significant_bits: int = 16,
) -> npt.NDArray[np.uint8]:
    """Convert a decoded image array (PNG, image message) to 8-bit gray.

    Colour becomes BT.601 luma (``cv2.cvtColor``); alpha is dropped; 16-bit values are mapped by the
    fixed scale ``round(v * 255 / (2**significant_bits - 1))``, values above the top clipped to 255.

    Args:
        image: (H, W), (H, W, 1), (H, W, 2) gray+alpha, (H, W, 3) or (H, W, 4) colour; uint8 or uint16.
        order: Channel order of a colour image.
        significant_bits: Bits used by 16-bit samples (16: full scale; 12 for 12-bit data stored unscaled).

    Returns:
        A new (H, W) uint8 array.

    Raises:
        ValueError: Unsupported dtype, layout or bit count.
    """
    if image.dtype not in (np.uint8, np.uint16) or image.ndim not in (2, 3):
        raise ValueError(f"Cannot make gray of an array of shape {image.shape} and dtype {image.dtype}")
    channels = 1 if image.ndim == 2 else image.shape[2]
    gray: npt.NDArray[Any]
    if channels in (1, 2):
        gray = image if image.ndim == 2 else image[:, :, 0]
    elif channels in (3, 4):
        rgb = order is ChannelOrder.RGB
        code = {3: (cv2.COLOR_BGR2GRAY, cv2.COLOR_RGB2GRAY), 4: (cv2.COLOR_BGRA2GRAY, cv2.COLOR_RGBA2GRAY)}
        gray = np.asarray(cv2.cvtColor(np.ascontiguousarray(image), code[channels][rgb]))
    else:
        raise ValueError(f"Cannot make gray of an image with {channels} channels")
    if gray.dtype == np.uint16:
        return np.asarray(_sixteen_to_eight_lut(significant_bits)[gray], dtype=np.uint8)
    return np.array(gray, dtype=np.uint8, copy=True)


@lru_cache(maxsize=8)
def _sixteen_to_eight_lut(significant_bits: int) -> npt.NDArray[np.uint8]:
    if not 1 <= significant_bits <= 16:
        raise ValueError(f"significant_bits must be 1..16, got {significant_bits}")
    top = 2**significant_bits - 1
    levels: npt.NDArray[np.float64] = np.minimum(np.arange(65536, dtype=np.float64), top) * 255.0 / top
    return np.rint(levels).astype(np.uint8)
