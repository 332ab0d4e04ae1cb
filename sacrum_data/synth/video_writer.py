"""Frame-grabber video files: constant-rate H.264, MPEG-4 or FFV1 streams written with PyAV.

A frame grabber stores frames at its nominal rate: frame ``i`` gets the container time ``i / fps``
(encoder time base ``1/fps``; MP4 muxers rescale it to e.g. 1/15360, Matroska to 1/1000). The true
capture times belong to a sidecar table that is written elsewhere.

Lossy streams are 4:2:0 YUV in limited (MPEG) range with BT.601 (SMPTE 170M) matrix, primaries and
transfer, and the stream is tagged so: then OpenCV's BGR path and PyAV's ``to_ndarray(format='gray')``
both give back the gray levels that went in (an untagged stream filled with full-range Y is decoded
stretched). FFV1 is lossless: ``gray`` for gray input, ``bgr0`` for BGR input.

``VideoCodec`` is defined in ``sacrum_data.synth.formats`` (the CLI imports it without PyAV) and
re-exported here.
"""

from __future__ import annotations

import logging
from fractions import Fraction
from pathlib import Path
from types import TracebackType

import av
import numpy as np
import numpy.typing as npt
from av.container import OutputContainer
from av.video.reformatter import ColorPrimaries, ColorRange, Colorspace, ColorTrc
from av.video.stream import VideoStream

from sacrum_data.errors import RecordingError
from sacrum_data.synth.formats import VideoCodec

__all__ = ["GrabberVideoWriter", "VideoCodec", "video_suffix"]

_LOG = logging.getLogger(__name__)

# FFmpeg's AVColorSpace value for SMPTE 170M (BT.601). PyAV's `Colorspace` enum holds swscale's
# SWS_CS_* constants instead (its SMPTE170M is 5, which as an AVColorSpace means BT470BG).
_AVCOL_SPC_SMPTE170M = 6
_X264_PRESET = "ultrafast"
"""A cohort encodes about 200k frames; ultrafast is twice superfast's speed on these screens."""
_X264_PARAMS = "bframes=2"
"""ultrafast alone drops B-frames; grabbers' encoders use them, and readers must cope with reordering."""
_X264_CRF = "20"
_GRAY_TO_LIMITED = np.round(16 + np.arange(256) * 219 / 255).astype(np.uint8)
"""Full-range gray levels to BT.601 limited-range luma, the mapping swscale applies."""
_MPEG4_QSCALE = 2
_MPEG4_MAX_BIT_RATE = 20_000_000
_KEYFRAME_INTERVAL_S = 2
# Without bitexact the Matroska muxer writes a random segment UID: same frames, different bytes.
_CONTAINER_OPTIONS = {"fflags": "+bitexact"}


_ENCODER_NAME = {VideoCodec.H264: "libx264", VideoCodec.MPEG4: "mpeg4", VideoCodec.FFV1: "ffv1"}
_SUFFIX = {VideoCodec.H264: ".mp4", VideoCodec.MPEG4: ".mp4", VideoCodec.FFV1: ".mkv"}


def video_suffix(codec: VideoCodec) -> str:
    """Return the file suffix of the container that holds a stream of ``codec``.

    Args:
        codec: The video codec.

    Returns:
        ``".mp4"`` for H.264 and MPEG-4, ``".mkv"`` for FFV1.
    """
    return _SUFFIX[VideoCodec(codec)]


def _check_target(path: Path, codec: VideoCodec, fps: int, size_px: tuple[int, int]) -> None:
    problems = []
    if path.suffix.lower() != video_suffix(codec):
        problems.append(
            f"suffix '{path.suffix}' does not fit codec {codec.value} (use '{video_suffix(codec)}')"
        )
    if path.exists():
        problems.append("it exists already (remove it or choose another path)")
    elif not path.parent.is_dir():
        problems.append(f"its folder '{path.parent}' does not exist")
    if not isinstance(fps, int) or fps <= 0:
        problems.append(f"fps must be a positive integer, got {fps!r}")
    width, height = size_px
    if width <= 0 or height <= 0:
        problems.append(f"size_px must be positive (width, height), got {size_px}")
    elif codec is not VideoCodec.FFV1 and (width % 2 or height % 2):
        problems.append(f"4:2:0 {codec.value} needs an even width and height, got {size_px}")
    if problems:
        raise RecordingError(f"Cannot write video '{path}': " + "; ".join(problems) + ".")


def _configure_stream(stream: VideoStream, codec: VideoCodec, fps: int, is_color: bool) -> None:
    """Set pixel format, rate control and colour tags; must run before the first frame is encoded."""
    context = stream.codec_context
    context.time_base = Fraction(1, fps)
    context.thread_count = 1
    context.gop_size = _KEYFRAME_INTERVAL_S * fps
    if codec is VideoCodec.FFV1:
        stream.pix_fmt = "bgr0" if is_color else "gray"
        return
    stream.pix_fmt = "yuv420p"
    context.color_range = ColorRange.MPEG
    context.colorspace = _AVCOL_SPC_SMPTE170M
    context.color_primaries = ColorPrimaries.SMPTE170M
    context.color_trc = ColorTrc.SMPTE170M
    if codec is VideoCodec.H264:
        stream.options = {"preset": _X264_PRESET, "crf": _X264_CRF, "x264-params": _X264_PARAMS}
    else:
        # A fixed quantiser, like `ffmpeg -q:v 2`; the bit rate only bounds the rate controller.
        context.qmin = _MPEG4_QSCALE
        context.qmax = _MPEG4_QSCALE
        context.bit_rate = _MPEG4_MAX_BIT_RATE


def _to_video_frame(frame: npt.NDArray[np.uint8], pix_fmt: str) -> av.VideoFrame:
    """Convert a gray (H, W) or BGR (H, W, 3) uint8 array into a frame of the stream's format."""
    if pix_fmt == "yuv420p" and frame.ndim == 2:
        return _gray_to_yuv420p(frame)
    source = av.VideoFrame.from_ndarray(
        np.ascontiguousarray(frame), format="gray" if frame.ndim == 2 else "bgr24"
    )
    if pix_fmt == "yuv420p":
        return source.reformat(
            format=pix_fmt, dst_colorspace=Colorspace.SMPTE170M, dst_color_range=ColorRange.MPEG
        )
    if source.format.name != pix_fmt:
        return source.reformat(format=pix_fmt)
    return source


def _gray_to_yuv420p(gray: npt.NDArray[np.uint8]) -> av.VideoFrame:
    """Gray straight into limited-range planes (neutral chroma): 3x faster than a swscale reformat."""
    height, width = gray.shape
    planes = np.empty((height * 3 // 2, width), dtype=np.uint8)
    planes[:height] = _GRAY_TO_LIMITED[gray]
    planes[height:] = 128
    return av.VideoFrame.from_ndarray(planes, format="yuv420p")


class GrabberVideoWriter:
    """Write the video file a frame grabber leaves on disk, one frame at a time.

    Frame ``i`` gets container time ``i / fps``. The first frame fixes the layout: gray (H, W) or
    BGR (H, W, 3), uint8, with (W, H) == ``size_px``; every later frame must match it.

    Example:
        >>> with GrabberVideoWriter(Path("sweep.mp4"), VideoCodec.H264) as writer:  # doctest: +SKIP
        ...     for image in images:
        ...         writer.write(image)

    Args:
        path: The file to create; its suffix must be ``video_suffix(codec)``. It must not exist.
        codec: The video codec.
        fps: The nominal frame rate in frames per second.
        size_px: The frame size (width, height) in pixels.

    Raises:
        RecordingError: The path, rate or size does not fit.
    """

    def __init__(
        self, path: Path, codec: VideoCodec, *, fps: int = 30, size_px: tuple[int, int] = (800, 600)
    ) -> None:
        self._path = Path(path)
        self._codec = VideoCodec(codec)
        _check_target(self._path, self._codec, fps, size_px)
        self._fps = fps
        self._width_px, self._height_px = size_px
        self._frame_shape: tuple[int, ...] | None = None
        self._frames_written = 0
        self._container: OutputContainer | None = av.open(str(self._path), "w", options=_CONTAINER_OPTIONS)
        stream = self._container.add_stream(_ENCODER_NAME[self._codec], rate=fps)
        if not isinstance(stream, VideoStream):
            raise TypeError(f"PyAV made a {type(stream).__name__} for encoder {_ENCODER_NAME[self._codec]}")
        self._stream = stream
        self._stream.width = self._width_px
        self._stream.height = self._height_px

    @property
    def frames_written(self) -> int:
        """The number of frames handed to the encoder so far."""
        return self._frames_written

    @property
    def path(self) -> Path:
        """The file being written."""
        return self._path

    def write(self, frame: npt.NDArray[np.uint8]) -> None:
        """Encode one frame at container time ``frames_written / fps``.

        Args:
            frame: A gray (H, W) or BGR (H, W, 3) uint8 image of the writer's size.

        Raises:
            RecordingError: The writer is closed, or the frame's dtype or shape does not fit.
        """
        container = self._require_open()
        self._check_frame(frame)
        if self._frame_shape is None:
            _configure_stream(self._stream, self._codec, self._fps, is_color=frame.ndim == 3)
            self._frame_shape = frame.shape
        video_frame = _to_video_frame(frame, self._stream.pix_fmt or "")
        video_frame.pts = self._frames_written
        container.mux(self._stream.encode(video_frame))
        self._frames_written += 1

    def close(self) -> None:
        """Flush the encoder and finish the file; closing twice is harmless.

        Raises:
            RecordingError: No frame was written, so no file was made.
        """
        if self._container is None:
            return
        container, self._container = self._container, None
        if self._frames_written:
            container.mux(self._stream.encode(None))
        container.close()
        if not self._frames_written:
            self._path.unlink(missing_ok=True)
            raise RecordingError(f"No frames were written to '{self._path}', so no video file was made.")
        _LOG.debug("Wrote %d frames to %s", self._frames_written, self._path)

    def __enter__(self) -> GrabberVideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        elif self._container is not None:
            # Keep the caller's exception: release the file without the "no frames" check.
            try:
                self.close()
            except RecordingError:
                _LOG.debug("Closing '%s' after an error left no frames", self._path)

    def _require_open(self) -> OutputContainer:
        if self._container is None:
            raise RecordingError(f"Video writer for '{self._path}' is closed; open a new one to write more.")
        return self._container

    def _check_frame(self, frame: npt.NDArray[np.uint8]) -> None:
        height, width = self._height_px, self._width_px
        allowed = [self._frame_shape] if self._frame_shape else [(height, width), (height, width, 3)]
        if frame.dtype == np.uint8 and frame.shape in allowed:
            return
        layout = "as the first frame" if self._frame_shape else "(gray or BGR)"
        raise RecordingError(
            f"Frame {self._frames_written} for '{self._path}' has shape {frame.shape} and dtype "
            f"{frame.dtype}; expected uint8 of shape {' or '.join(map(str, allowed))} {layout}."
        )
