"""Round trips of GrabberVideoWriter files through the real decoders: OpenCV and PyAV."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import numpy.typing as npt
import pytest
from av.video.reformatter import ColorPrimaries, ColorRange

from sacrum_data.errors import RecordingError
from sacrum_data.synth.video_writer import GrabberVideoWriter, VideoCodec, video_suffix

WIDTH_PX, HEIGHT_PX, FPS = 800, 600, 30
N_FRAMES = 40
BLACK_PATCH = (slice(10, 60), slice(10, 60))
WHITE_PATCH = (slice(10, 60), slice(70, 120))


def make_gray_frames(n_frames: int) -> list[npt.NDArray[np.uint8]]:
    """Return ``n_frames`` (600, 800) test images: gradient, speckle-like noise, text, 0/255 patches."""
    rng = np.random.default_rng(7)
    y_px, x_px = np.mgrid[0:HEIGHT_PX, 0:WIDTH_PX]
    gradient = 30.0 + 170.0 * x_px / WIDTH_PX + 30.0 * y_px / HEIGHT_PX
    speckle = gradient * rng.rayleigh(0.8, size=gradient.shape) / 0.8 / 1.2533
    base = np.clip(0.5 * gradient + 0.5 * cv2.GaussianBlur(speckle, (3, 3), 0), 0, 255).astype(np.uint8)
    frames = []
    for i in range(n_frames):
        frame = base.copy()
        frame[BLACK_PATCH] = 0
        frame[WHITE_PATCH] = 255
        cv2.putText(frame, f"Depth 9 cm  frame {i}", (40, 560), cv2.FONT_HERSHEY_SIMPLEX, 1.0, 255, 2)
        cv2.circle(frame, (200 + 5 * i, 300), 30, 220, -1)
        frames.append(np.asarray(frame, dtype=np.uint8))
    return frames


def write_video(path: Path, codec: VideoCodec, frames: list[npt.NDArray[np.uint8]]) -> None:
    with GrabberVideoWriter(path, codec, fps=FPS, size_px=(WIDTH_PX, HEIGHT_PX)) as writer:
        for frame in frames:
            writer.write(frame)
        assert writer.frames_written == len(frames)


def read_with_opencv(path: Path) -> tuple[list[npt.NDArray[np.uint8]], float, tuple[int, int]]:
    """Return the BGR frames, CAP_PROP_FPS and (width, height) that cv2.VideoCapture reports."""
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened()
    fps = capture.get(cv2.CAP_PROP_FPS)
    size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(np.asarray(frame, dtype=np.uint8))
    capture.release()
    return frames, fps, size


def psnr_db(decoded: npt.NDArray[np.uint8], original: npt.NDArray[np.uint8]) -> float:
    mse = float(np.mean((decoded.astype(np.float64) - original.astype(np.float64)) ** 2))
    return float("inf") if mse == 0.0 else 10.0 * np.log10(255.0**2 / mse)


@pytest.fixture(scope="module")
def gray_frames() -> list[npt.NDArray[np.uint8]]:
    return make_gray_frames(N_FRAMES)


def test_video_suffix_fits_container() -> None:
    assert video_suffix(VideoCodec.H264) == ".mp4"
    assert video_suffix(VideoCodec.MPEG4) == ".mp4"
    assert video_suffix(VideoCodec.FFV1) == ".mkv"


@pytest.mark.parametrize("codec", list(VideoCodec))
def test_gray_video_round_trips_through_opencv_and_pyav(
    tmp_path: Path, codec: VideoCodec, gray_frames: list[npt.NDArray[np.uint8]]
) -> None:
    path = tmp_path / f"us{video_suffix(codec)}"
    write_video(path, codec, gray_frames)

    bgr_frames, fps, size = read_with_opencv(path)
    assert len(bgr_frames) == N_FRAMES
    assert size == (WIDTH_PX, HEIGHT_PX)
    assert fps == pytest.approx(FPS)
    cv_gray = [np.asarray(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), dtype=np.uint8) for frame in bgr_frames]

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == codec.value
        assert (stream.codec_context.width, stream.codec_context.height) == (WIDTH_PX, HEIGHT_PX)
        if codec is not VideoCodec.FFV1:
            assert stream.codec_context.color_range == ColorRange.MPEG
            assert stream.codec_context.color_primaries == ColorPrimaries.SMPTE170M
            assert stream.codec_context.colorspace == 6  # AVCOL_SPC_SMPTE170M (BT.601)
        time_base = stream.time_base
        assert time_base is not None
        decoded = list(container.decode(stream))
    pts = [frame.pts for frame in decoded if frame.pts is not None]
    assert len(pts) == N_FRAMES
    assert pts == sorted(pts)
    assert len(set(pts)) == N_FRAMES
    times_s = np.array([float(Fraction(p) * time_base) for p in pts])
    np.testing.assert_allclose(times_s, np.arange(N_FRAMES) / FPS, atol=1e-3)
    av_gray = [np.asarray(frame.to_ndarray(format="gray"), dtype=np.uint8) for frame in decoded]

    for decoder_frames in (cv_gray, av_gray):
        if codec is VideoCodec.FFV1:
            for got, want in zip(decoder_frames, gray_frames, strict=True):
                np.testing.assert_array_equal(got, want)
        else:
            assert min(map(psnr_db, decoder_frames, gray_frames)) > 40.0
        # No range stretch or clip: black stays black and white stays white.
        assert float(decoder_frames[0][BLACK_PATCH].mean()) < 2.0
        assert float(decoder_frames[0][WHITE_PATCH].mean()) > 253.0


def make_bgr_frame(gray: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """A colour frame with smooth chroma (4:2:0 keeps it) over the gray speckle."""
    tint = np.linspace(-40.0, 40.0, gray.shape[1])[None, :]
    channels = [gray + tint, gray + 0.0 * tint, gray - tint]
    return np.clip(np.dstack(channels), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("codec", [VideoCodec.H264, VideoCodec.FFV1])
def test_bgr_video_round_trips(
    tmp_path: Path, codec: VideoCodec, gray_frames: list[npt.NDArray[np.uint8]]
) -> None:
    frames = [make_bgr_frame(gray) for gray in gray_frames[:8]]
    path = tmp_path / f"colour{video_suffix(codec)}"
    write_video(path, codec, frames)

    cv_frames, _, _ = read_with_opencv(path)
    with av.open(str(path)) as container:
        av_frames = [
            np.asarray(frame.to_ndarray(format="bgr24"), dtype=np.uint8)
            for frame in container.decode(video=0)
        ]
    assert len(cv_frames) == len(av_frames) == len(frames)
    for decoder_frames in (cv_frames, av_frames):
        if codec is VideoCodec.FFV1:
            for got, want in zip(decoder_frames, frames, strict=True):
                np.testing.assert_array_equal(got, want)
        else:
            assert min(map(psnr_db, decoder_frames, frames)) > 35.0


def test_same_frames_give_same_bytes(tmp_path: Path, gray_frames: list[npt.NDArray[np.uint8]]) -> None:
    for codec in VideoCodec:
        first, second = (tmp_path / f"{name}_{codec}{video_suffix(codec)}" for name in "ab")
        write_video(first, codec, gray_frames[:5])
        write_video(second, codec, gray_frames[:5])
        assert first.read_bytes() == second.read_bytes(), codec


def test_bad_frames_raise(tmp_path: Path) -> None:
    with GrabberVideoWriter(tmp_path / "x.mp4", VideoCodec.H264) as writer:
        with pytest.raises(RecordingError, match=r"shape \(480, 640\).*expected uint8"):
            writer.write(np.zeros((480, 640), np.uint8))
        with pytest.raises(RecordingError, match="dtype float32"):
            writer.write(np.zeros((HEIGHT_PX, WIDTH_PX), np.float32))
        with pytest.raises(RecordingError, match=r"shape \(600, 800, 4\)"):
            writer.write(np.zeros((HEIGHT_PX, WIDTH_PX, 4), np.uint8))
        writer.write(np.zeros((HEIGHT_PX, WIDTH_PX), np.uint8))
        with pytest.raises(RecordingError, match="as the first frame"):
            writer.write(np.zeros((HEIGHT_PX, WIDTH_PX, 3), np.uint8))
    with pytest.raises(RecordingError, match="is closed"):
        writer.write(np.zeros((HEIGHT_PX, WIDTH_PX), np.uint8))


def test_bad_targets_raise(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"suffix '\.mp4' does not fit codec ffv1 \(use '\.mkv'\)"):
        GrabberVideoWriter(tmp_path / "x.mp4", VideoCodec.FFV1)
    with pytest.raises(RecordingError, match=r"suffix '\.avi' does not fit codec h264"):
        GrabberVideoWriter(tmp_path / "x.avi", VideoCodec.H264)
    (tmp_path / "old.mkv").write_bytes(b"")
    with pytest.raises(RecordingError, match="exists already"):
        GrabberVideoWriter(tmp_path / "old.mkv", VideoCodec.FFV1)
    with pytest.raises(RecordingError, match="even width and height"):
        GrabberVideoWriter(tmp_path / "odd.mp4", VideoCodec.MPEG4, size_px=(801, 600))


def test_closing_without_frames_raises_and_leaves_no_file(tmp_path: Path) -> None:
    writer = GrabberVideoWriter(tmp_path / "empty.mkv", VideoCodec.FFV1)
    with pytest.raises(RecordingError, match="No frames were written"):
        writer.close()
    assert not (tmp_path / "empty.mkv").exists()
    writer.close()
