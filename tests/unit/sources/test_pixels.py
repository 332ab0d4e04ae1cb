"""Gray conversion by pixel format and luma range, on videos written by PyAV, OpenCV and our writer."""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np
import pytest
from av.video.reformatter import ColorRange

from sacrum_data.records import CropBox
from sacrum_data.sources.pixels import (
    ChannelOrder,
    LumaRange,
    convert_to_gray8,
    limited_to_full_levels,
    stretch_limited_range,
)
from sacrum_data.sources.video import probe_video
from sacrum_data.synth.video_writer import VideoCodec
from tests.unit.sources.videofactory import (
    HEIGHT,
    PATCHES,
    WIDTH,
    Gray,
    Writer,
    decode,
    make_colour_screens,
    make_images,
    psnr_db,
    write_grabber,
    write_opencv,
    write_pyav,
)


def patch_mean(gray: Gray, level: int) -> float:
    row, col = PATCHES[level]
    return float(gray[row + 4 : row + 28, col + 4 : col + 28].mean())


WRITERS: dict[str, Writer] = {
    "h264-limited-ours.mp4": lambda p, im: write_grabber(p, VideoCodec.H264, im),
    "mpeg4-limited-ours.mp4": lambda p, im: write_grabber(p, VideoCodec.MPEG4, im),
    "mjpeg-yuvj420p.mkv": lambda p, im: write_pyav(p, "mjpeg", "yuvj420p", im, qscale=2),
    "mjpeg-yuvj420p.avi": lambda p, im: write_pyav(p, "mjpeg", "yuvj420p", im, qscale=2),
    "h264-full-tagged.mkv": lambda p, im: write_pyav(
        p, "libx264", "yuv420p", im, color_range=ColorRange.JPEG, options={"crf": "12"}
    ),
    "h264-untagged-bframes.mov": lambda p, im: write_pyav(
        p, "libx264", "yuv420p", im, options={"crf": "12", "bf": "3"}
    ),
    "h264-yuv444p.mp4": lambda p, im: write_pyav(p, "libx264", "yuv444p", im, options={"crf": "12"}),
    "ffv1-yuv422p.mkv": lambda p, im: write_pyav(p, "ffv1", "yuv422p", im),
    "ffv1-yuv420p10le.mkv": lambda p, im: write_pyav(p, "ffv1", "yuv420p10le", im),
    "raw-yuyv422.avi": lambda p, im: write_pyav(p, "rawvideo", "yuyv422", im),
    "raw-nv12.mkv": lambda p, im: write_pyav(p, "rawvideo", "nv12", im),
    "opencv-mp4v.mp4": lambda p, im: write_opencv(p, "mp4v", im),
    "opencv-xvid.avi": lambda p, im: write_opencv(p, "XVID", im),
    "opencv-mjpg.avi": lambda p, im: write_opencv(p, "MJPG", im),
}


@pytest.mark.parametrize("name", sorted(WRITERS))
def test_lossy_round_trip_keeps_gray_levels(tmp_path: Path, images: list[Gray], name: str) -> None:
    path = WRITERS[name](tmp_path / name, images)
    decoded = decode(path)
    assert len(decoded) == len(images)
    assert min(psnr_db(d, s) for d, s in zip(decoded, images, strict=True)) > 40.0
    for level in PATCHES:
        # A range mistake moves 64 by 8 levels and 200 by 14 (or black/white by 16-20).
        assert patch_mean(decoded[0], level) == pytest.approx(level, abs=1.5), level


@pytest.mark.parametrize(
    "writer",
    [
        lambda p, im: write_grabber(p / "gray.mkv", VideoCodec.FFV1, im),
        lambda p, im: write_pyav(p / "gray.mkv", "ffv1", "gray", im),
        lambda p, im: write_opencv(p / "gray.mkv", "FFV1", im),
    ],
    ids=["ours", "pyav", "opencv"],
)
def test_ffv1_gray_round_trip_is_bit_exact(tmp_path: Path, images: list[Gray], writer: Writer) -> None:
    path = writer(tmp_path, images)
    decoded = decode(path)
    assert len(decoded) == len(images)
    for got, want in zip(decoded, images, strict=True):
        np.testing.assert_array_equal(got, want)


def test_ffv1_gray16_keeps_the_top_eight_bits(tmp_path: Path, images: list[Gray]) -> None:
    path = write_pyav(tmp_path / "g16.mkv", "ffv1", "gray16le", images)
    assert probe_video(path).pix_fmt == "gray16le"
    for got, want in zip(decode(path), images, strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("kind", ["h264", "ffv1", "opencv-mp4v"])
def test_colour_capture_becomes_standard_luma(tmp_path: Path, kind: str) -> None:
    screens = make_colour_screens(6)
    if kind == "h264":
        path = write_grabber(tmp_path / "c.mp4", VideoCodec.H264, screens)
    elif kind == "ffv1":
        path = write_grabber(tmp_path / "c.mkv", VideoCodec.FFV1, screens)
    else:
        path = write_opencv(tmp_path / "c.mp4", "mp4v", screens)
    decoded = decode(path)
    luma = [np.asarray(cv2.cvtColor(s, cv2.COLOR_BGR2GRAY), dtype=np.uint8) for s in screens]
    if kind == "ffv1":
        assert probe_video(path).pix_fmt == "bgr0"
        np.testing.assert_array_equal(decoded[0], luma[0])
    assert min(psnr_db(d, w) for d, w in zip(decoded, luma, strict=True)) > 40.0
    for k in range(4):
        block = (slice(100, 124), slice(32 * k + 4, 32 * k + 28))
        assert float(decoded[0][block].mean()) == pytest.approx(float(luma[0][block].mean()), abs=1.5)


def test_limited_range_levels_are_stretched_exactly(tmp_path: Path) -> None:
    """Y = 16 and 235 written as raw limited-range samples come back as 0 and 255."""
    path = tmp_path / "raw.mkv"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("rawvideo", rate=30)
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        stream.codec_context.color_range = ColorRange.MPEG
        frame = av.VideoFrame(WIDTH, HEIGHT, "yuv420p")
        luma = np.full((HEIGHT, WIDTH), 16, np.uint8)
        luma[:, 80:] = 235
        luma[:, 40:80] = 126  # (126 - 16) * 255 / 219 = 128.08
        for index, plane in enumerate(frame.planes):
            rows = np.frombuffer(memoryview(plane), np.uint8).reshape(plane.height, plane.line_size)
            rows[:, :] = 128 if index else 0
            if index == 0:
                rows[:, :WIDTH] = luma
        frame.pts = 0
        container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    info = probe_video(path)
    assert info.luma_range is LumaRange.LIMITED
    (gray,) = decode(path)
    assert set(np.unique(gray[:, :40])) == {0}
    assert set(np.unique(gray[:, 40:80])) == {128}
    assert set(np.unique(gray[:, 80:])) == {255}


def test_limited_range_stretch_gives_every_level_of_the_table() -> None:
    """All 256 input levels, in a strided crop of a wider plane as the decoder hands them over."""
    plane = np.zeros((20, 64), np.uint8)
    plane[2:18, 8:24] = np.arange(256, dtype=np.uint8).reshape(16, 16)
    view = plane[2:18, 8:24]
    stretched = stretch_limited_range(view)
    np.testing.assert_array_equal(stretched, limited_to_full_levels()[view])
    assert stretched.flags.c_contiguous
    assert not np.shares_memory(stretched, plane)
    assert limited_to_full_levels()[[0, 16, 126, 235, 255]].tolist() == [0, 0, 128, 255, 255]


def test_box_on_limited_and_rgb_routes_matches_full_frame(tmp_path: Path) -> None:
    box = CropBox(x=30, y=10, w=90, h=100)
    screens = make_colour_screens(3)
    for path in (
        write_grabber(tmp_path / "l.mp4", VideoCodec.H264, make_images(3)),
        write_grabber(tmp_path / "c.mkv", VideoCodec.FFV1, screens),
        write_pyav(tmp_path / "y.avi", "rawvideo", "yuyv422", make_images(3)),
    ):
        full, cropped = decode(path), decode(path, box=box)
        for f, c in zip(full, cropped, strict=True):
            np.testing.assert_array_equal(c, f[box.slices])


def test_convert_to_gray8_layouts() -> None:
    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[..., 0] = 255  # red in RGB order
    assert int(convert_to_gray8(rgb, order=ChannelOrder.RGB)[0, 0]) == 76
    assert int(convert_to_gray8(rgb, order=ChannelOrder.BGR)[0, 0]) == 29
    gray_alpha = np.stack([np.full((2, 3), 9, np.uint8), np.zeros((2, 3), np.uint8)], axis=2)
    assert convert_to_gray8(gray_alpha).tolist() == [[9, 9, 9]] * 2
    assert convert_to_gray8(np.array([[0, 32768, 65535]], np.uint16)).tolist() == [[0, 128, 255]]
    assert convert_to_gray8(np.array([[0, 2048, 4095]], np.uint16), significant_bits=12).tolist() == [
        [0, 128, 255]
    ]
    with pytest.raises(ValueError, match="float32"):
        convert_to_gray8(np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError, match="significant_bits"):
        convert_to_gray8(np.zeros((2, 2), np.uint16), significant_bits=17)
