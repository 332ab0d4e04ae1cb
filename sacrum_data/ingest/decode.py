"""One pass over a subject's frames: the ultrasound region cut out and resized, with times and motion.

Every frame gives its time and its motion; only the frames a caller keeps (those a bin can take) are
kept (`frame_images`: held as cut out up to a byte budget, else resized), the others' motion is measured
on their resized pixels, sampled from the cut-out (`area_samples`). A video is decoded in a thread a few
frames ahead of this work (`read_ahead`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import av
import cv2
import numpy as np
import numpy.typing as npt

from sacrum_data.errors import RecordingError
from sacrum_data.ingest.area_samples import AreaSampler, area_sampler
from sacrum_data.ingest.crop import crop_and_resize, detect_ultrasound_region
from sacrum_data.ingest.discover import FrameSourceKind, SubjectInputs, find_image_topics
from sacrum_data.ingest.frame_images import FrameImages
from sacrum_data.ingest.frame_motion import FrameMotion
from sacrum_data.ingest.keep_frames import KeepFrames
from sacrum_data.ingest.read_ahead import read_ahead
from sacrum_data.records import CropBox, Float64Array, Int64Array
from sacrum_data.sources.bags import open_recording
from sacrum_data.sources.frame_tables import iter_png_frames
from sacrum_data.sources.frames_in_bag import iter_message_frames
from sacrum_data.sources.pixels import frame_to_gray
from sacrum_data.sources.plus import choose_transform, iter_plus_frames, read_plus_sequence, usable_frames
from sacrum_data.sources.video import VideoFrame, iter_video_frames, probe_video

logger = logging.getLogger(__name__)

CROP_SAMPLES = 96
"""Frames sampled across the recording to find the ultrasound region."""
MOTION_STRIDE = 4
"""Image motion is measured on every 4th pixel of every 4th row: cheap, and enough for speckle."""
CHECKED_FRAMES = 4
"""The first frames are resized whole and their samples compared with the sampler's before it is used;
every frame kept resized is compared again (a difference: the pass is made again without sampler),
every frame held when it is read (`frame_images`)."""
READ_AHEAD = 8
"""Decoded frames a video's decode runs ahead of the work on them (a few MB)."""


@dataclass(frozen=True)
class DecodedFrames:
    """Every frame of the source, cut and resized; arrays of shape (N, ...)."""

    pts_ns: npt.NDArray[np.int64]
    """Presentation time: the container clock for videos, the robot clock for PNG and bag frames."""
    images: FrameImages
    """(H, W) frames at the stored size: those kept (`decode_frames`' `keep`), by frame index."""
    motion: npt.NDArray[np.float64]
    """Mean absolute change from the previous frame (gray levels, on a shrunk copy); 0 for the first.
    Which frames repeat the one before is `repeats.repeated_frames` of it."""
    shift_px: npt.NDArray[np.float64]
    """In-plane shift from the previous frame along the probe's axis, in pixels of the shrunk copy
    (phase correlation; only measured when asked for, else zeros)."""
    crop: CropBox
    crop_detected: bool
    screen_hw: tuple[int, int]
    source_index: Int64Array | None = None
    """(N,) each frame's index in its source (a PLUS sequence's frames with a non-OK status are not
    decoded, so the indices skip them); None: 0..N-1."""


@dataclass(frozen=True)
class FrameRegion:
    """Where the ultrasound image lies in a source's frames."""

    box: CropBox
    detected: bool
    """Found from the frames (else session.yaml's box, or a PLUS sequence's whole frame)."""
    screen_hw: tuple[int, int]


def find_region(inputs: SubjectInputs) -> FrameRegion:
    """The ultrasound region: session.yaml's box, else detected from frames sampled across the source
    (a PLUS sequence's frames are the scanner's image itself: the whole frame).

    Raises:
        RecordingError: the source cannot be read, holds no frames, or has no detectable region.
    """
    _expected_count(inputs)  # opens the source first: a truncated video says so here
    return FrameRegion(*_crop_box(inputs))


def decode_frames(
    inputs: SubjectInputs,
    size_hw: tuple[int, int],
    progress: Callable[[int, int], None] | None = None,
    *,
    measure_shift: bool = False,
    pose_transform: str | None = None,
    keep: KeepFrames | None = None,
    region: FrameRegion | None = None,
    held_bytes: int = 0,
) -> DecodedFrames:
    """Find the ultrasound region (`find_region`, unless given), then decode every frame once.

    A PLUS sequence's frames are whole (no screen around them) unless session.yaml gives a crop; only
    those whose image and pose transform (`pose_transform`, else session.yaml's, else the one that
    moves, as the poses are chosen) are OK are decoded. `keep` says which frames' images are kept
    (None: all); times, motion and shifts are the same whichever are. Up to `held_bytes` of them are
    held as cut out and resized when read (`frame_images`), the same images for less work.

    Raises:
        RecordingError: the source cannot be read, holds no frames, or has no detectable region.
    """
    total = _expected_count(inputs)  # opens the source first: a truncated video says so here
    found = region or FrameRegion(*_crop_box(inputs))
    box = found.box
    sampler = area_sampler((box.h, box.w), size_hw, MOTION_STRIDE)
    named = pose_transform or inputs.session.pose_transform
    decode = _Pass(inputs, box, size_hw, measure_shift, named, total, held_bytes)
    with _opencv_threads(1):
        try:
            pts, indices, moves, shifts, images = decode(sampler, keep, progress)
        except _SampleMismatchError as mismatch:
            logger.warning("%s; resizing every frame of '%s' instead.", mismatch, inputs.frames)
            pts, indices, moves, shifts, images = decode(None, keep, progress)
    return DecodedFrames(pts, images, moves, shifts, box, found.detected, found.screen_hw, indices)


def decode_again(
    inputs: SubjectInputs,
    decoded: DecodedFrames,
    indices: Int64Array,
    *,
    pose_transform: str | None = None,
) -> Iterator[tuple[int, npt.NDArray[np.uint8]]]:
    """The images of frames `indices` (sorted, each once) of a source decoded already, as (index, image),
    from a second pass that cuts `decoded`'s crop (not searched again) and ends at the last of them."""
    size_hw = decoded.images.size_hw
    whole = CropBox(0, 0, decoded.crop.w, decoded.crop.h)
    named = pose_transform or inputs.session.pose_transform  # as decode_frames chose the frames
    wanted = iter(int(i) for i in indices)
    next_index = next(wanted, None)
    with _opencv_threads(1):
        for n, frame in enumerate(_iter_frames(inputs, box=decoded.crop, pose_transform=named)):
            if next_index is None:
                break
            if n == next_index:
                yield n, crop_and_resize(frame.gray, whole, size_hw)
                next_index = next(wanted, None)
    if next_index is not None:
        raise RecordingError(f"'{inputs.frames}' ended before frame {next_index} when decoded again.")


@contextmanager
def _opencv_threads(count: int) -> Iterator[None]:
    """OpenCV's own thread pool limited to `count` within: the video decoder's threads already use the
    cores, and OpenCV splitting each small resize over them as well oversubscribes them (a loop of
    decode, sample and resize of an MPEG-4 subject: 10.2 s with OpenCV's 2 threads, 7.5 s with 1, on
    2 cores; docs/benchmarks.md)."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(count)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


class _SampleMismatchError(Exception):
    """The sampled pixels of a frame differ from those of the frame resized whole (another OpenCV)."""


@dataclass(frozen=True)
class _Pass:
    """One decode pass over a subject's frames, cut to `box`."""

    inputs: SubjectInputs
    box: CropBox
    size_hw: tuple[int, int]
    measure_shift: bool
    pose_transform: str | None
    total: int
    """The frame count expected (for progress)."""
    held_bytes: int = 0
    """Memory for kept frames held as cut out (`frame_images`), resized only when the bins take them."""

    def __call__(
        self,
        sampler: AreaSampler | None,
        keep: KeepFrames | None,
        progress: Callable[[int, int], None] | None,
    ) -> tuple[Int64Array, Int64Array, Float64Array, Float64Array, FrameImages]:
        """Presentation times, source indices, motion, shifts (zeros unless measured), kept images.

        A frame is resized as it is decoded only where its motion needs the resized pixels (no sampler:
        every frame; the first `CHECKED_FRAMES`, to check the sampler) or where it is likely kept and
        cannot be held; else its motion is sampled from the cut-out, and if kept it is held (resized
        when read) or, past the budget, resized and its sample checked.
        """
        total = self.total
        whole, size_hw = CropBox(0, 0, self.box.w, self.box.h), self.size_hw
        keeps = None if keep is None else keep.start()
        indices: list[int] = []
        pts: list[int] = []
        images = self._images(sampler)
        motion = FrameMotion(self.measure_shift)
        with self._frames() as frames:
            for n, frame in enumerate(frames):
                image = None
                likely = keeps is None or keeps.likely(n, frame.pts_ns)
                if sampler is None or n < CHECKED_FRAMES or (likely and not images.can_hold()):
                    image = crop_and_resize(frame.gray, whole, size_hw, out=images.spare())
                    # A copy: the spare array is written over by the next frame unless this one is kept.
                    sampled = image[::MOTION_STRIDE, ::MOTION_STRIDE].copy()
                    if (
                        n < CHECKED_FRAMES
                        and sampler
                        and not sampler.matches(frame.gray, image, MOTION_STRIDE)
                    ):
                        sampler = None
                        logger.debug("Sampled pixels differ from the resized frame's: sampler not used.")
                else:
                    sampled = sampler.sample(frame.gray)
                moved, shifted = motion.measure(sampled)
                if keeps is None or keeps(n, frame.pts_ns, moved, shifted):
                    if image is None and images.can_hold():
                        images.hold(n, frame.gray)
                    elif image is None:
                        image = crop_and_resize(frame.gray, whole, size_hw, out=images.spare())
                        if not np.array_equal(image[::MOTION_STRIDE, ::MOTION_STRIDE], sampled):
                            raise _SampleMismatchError(
                                f"frame {n}'s sampled pixels differ from its resized ones"
                            )
                    if image is not None:
                        images.add(n, image)
                indices.append(frame.index)
                pts.append(frame.pts_ns)
                images.n_frames = n + 1
                if progress is not None and images.n_frames % 250 == 0:
                    progress(images.n_frames, max(total, images.n_frames))
        if not pts:
            raise RecordingError(f"'{self.inputs.frames}' holds no frames.")
        if progress is not None:
            progress(len(pts), len(pts))
        shift = np.asarray(motion.shifts) if self.measure_shift else np.zeros(len(pts))
        return (
            np.asarray(pts, dtype=np.int64),
            np.asarray(indices, dtype=np.int64),
            np.asarray(motion.moves),
            shift,
            images,
        )

    def _images(self, sampler: AreaSampler | None) -> FrameImages:
        """Where the pass keeps images: with a sampler, frames are held up to `held_bytes`, each checked
        against its sample when read (without one, every frame is resized: its motion needs it)."""
        if sampler is None:
            return FrameImages(self.size_hw)

        def check(cut_out: npt.NDArray[np.uint8], resized: npt.NDArray[np.uint8]) -> bool:
            return sampler.matches(cut_out, resized, MOTION_STRIDE)

        return FrameImages(self.size_hw, (self.box.h, self.box.w), self.held_bytes, check)

    @contextmanager
    def _frames(self) -> Iterator[Iterator[VideoFrame]]:
        """The source's frames cut to the box: a video's decoded in a thread beside the work on each
        (`read_ahead`: both in C); other sources' are read in Python, in this thread."""
        frames = _iter_frames(self.inputs, box=self.box, pose_transform=self.pose_transform)
        if self.inputs.frame_kind is not FrameSourceKind.VIDEO:
            yield frames
            return
        with read_ahead(frames, READ_AHEAD) as drawn:
            yield drawn


def _crop_box(inputs: SubjectInputs) -> tuple[CropBox, bool, tuple[int, int]]:
    """The ultrasound region: session.yaml's box, else detected from frames sampled across the source
    (a PLUS sequence's frames are the scanner's image itself: the whole frame)."""
    samples: list[npt.NDArray[np.uint8]] = []
    if inputs.frame_kind == FrameSourceKind.PLUS:
        sequence = read_plus_sequence(inputs.frames)
        screen = (sequence.height_px, sequence.width_px)
    else:
        samples = _sample_frames(inputs, CROP_SAMPLES)
        if not samples:
            raise RecordingError(f"'{inputs.frames}' holds no frames.")
        screen = (samples[0].shape[0], samples[0].shape[1])
    if inputs.session.crop is not None:
        box = CropBox(*inputs.session.crop)
        if not box.fits(screen):
            raise RecordingError(
                f"crop {box} in session.yaml of '{inputs.folder}' reaches past the "
                f"{screen[1]} x {screen[0]} frames."
            )
        return box, False, screen
    if inputs.frame_kind == FrameSourceKind.PLUS:
        return CropBox(0, 0, screen[1], screen[0]), False, screen
    return detect_ultrasound_region(samples, source=f"'{inputs.frames}'"), True, screen


def _sample_frames(inputs: SubjectInputs, count: int) -> list[npt.NDArray[np.uint8]]:
    """About `count` gray frames spread over the source; videos by seeking to key frames (cheap)."""
    if inputs.frame_kind == FrameSourceKind.VIDEO:
        return _sample_video(inputs, count)
    every = max(1, _expected_count(inputs) // count)
    return [f.gray for f in _iter_frames(inputs, every=every)]


def _sample_video(inputs: SubjectInputs, count: int) -> list[npt.NDArray[np.uint8]]:
    """Key frames nearest `count` evenly spaced times; exact positions do not matter for the crop."""
    path = inputs.frames
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            duration = float(container.duration or 0) / av.time_base
            samples: list[npt.NDArray[np.uint8]] = []
            seen: set[int | None] = set()
            for k in range(count):
                if duration > 0:
                    target = int((k + 0.5) / count * duration / float(stream.time_base or 1))
                    container.seek(target, stream=stream, backward=True, any_frame=False)
                frame = next(container.decode(stream), None)
                # Targets closer than the key-frame interval land on the same key frame: a repeat
                # looks unchanged, which hides the image from the detector; take each frame once.
                if frame is not None and frame.pts not in seen:
                    seen.add(frame.pts)
                    samples.append(frame_to_gray(frame, None))
                if duration <= 0:
                    break
    except av.error.FFmpegError as error:
        raise RecordingError(
            f"'{path}' is not a readable video ({error.strerror or error}); it is damaged: re-export it."
        ) from None
    if len(samples) < count // 2:
        # Matroska and AVI headers hold no frame count: estimate it from the duration, or every
        # frame of a long video would be kept.
        every = max(1, (_expected_count(inputs) or count) // count)
        return [f.gray for f in iter_video_frames(path, every=every)]
    return samples


def _iter_frames(
    inputs: SubjectInputs, *, every: int = 1, box: CropBox | None = None, pose_transform: str | None = None
) -> Iterator[VideoFrame]:
    if inputs.frame_kind == FrameSourceKind.VIDEO:
        yield from iter_video_frames(inputs.frames, every=every, box=box)
    elif inputs.frame_kind == FrameSourceKind.PNG:
        yield from iter_png_frames(inputs.frames, every=every, box=box)
    elif inputs.frame_kind == FrameSourceKind.PLUS:
        sequence = read_plus_sequence(inputs.frames)
        keep = usable_frames(sequence, choose_transform(sequence, pose_transform))
        yield from iter_plus_frames(sequence, keep=keep, every=every, box=box)
    else:
        topics = find_image_topics(inputs.frames)
        if len(topics) > 1:
            raise RecordingError(f"'{inputs.frames}' holds several image topics ({', '.join(topics)}).")
        with open_recording(inputs.frames) as bag:
            messages = (msg for _, _, msg in bag.messages(topics))
            yield from iter_message_frames(
                messages, every=every, box=box, source=f"'{inputs.frames}' {topics[0]}"
            )


def _expected_count(inputs: SubjectInputs) -> int:
    """Frames the source will yield, as far as its header says (for progress and sampling)."""
    if inputs.frame_kind == FrameSourceKind.VIDEO:
        info = probe_video(inputs.frames)
        if info.frame_count:
            return info.frame_count
        return int((info.duration_s or 0.0) * (info.nominal_fps or 30.0))
    if inputs.frame_kind == FrameSourceKind.PNG:
        return sum(1 for p in inputs.frames.iterdir() if p.suffix.lower() == ".png")
    if inputs.frame_kind == FrameSourceKind.PLUS:
        return read_plus_sequence(inputs.frames).n_frames
    with open_recording(inputs.frames) as bag:
        return sum(bag.topics[t].count for t in find_image_topics(inputs.frames))
