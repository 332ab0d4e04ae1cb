"""One decode pass over a subject's frames: the region found, the stored frames, their times and motion."""

from __future__ import annotations

import csv
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from sacrum_data.errors import RecordingError
from sacrum_data.ingest import decode
from sacrum_data.ingest.area_samples import area_sampler
from sacrum_data.ingest.crop import crop_and_resize
from sacrum_data.ingest.decode import MOTION_STRIDE, decode_again, decode_frames
from sacrum_data.ingest.discover import FrameSourceKind, SubjectInputs
from sacrum_data.ingest.frame_motion import mean_abs_change
from sacrum_data.ingest.keep_frames import KeepFrames
from sacrum_data.ingest.repeats import repeated_frames
from sacrum_data.ingest.session import SessionSettings
from sacrum_data.records import CropBox
from sacrum_data.synth.video_writer import GrabberVideoWriter, VideoCodec

Gray = npt.NDArray[np.uint8]

SCREEN_HW = (160, 200)
BOX = CropBox(60, 30, 96, 100)
"""The ultrasound image on the screen: x, y, width, height."""
N_FRAMES = 40
REPEATS = (10, 11, 25)
"""Frames the grabber showed twice: each repeats the frame before it."""
FPS = 25
FRAME_NS = 1_000_000_000 // FPS


def interface() -> Gray:
    """The static screen around the image: a title and a frame drawn around the image box."""
    screen = np.full(SCREEN_HW, 20, np.uint8)
    cv2.putText(screen, "SCAN 7.5MHz", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, 200, 1)
    cv2.rectangle(screen, (BOX.x - 2, BOX.y - 2), (BOX.x + BOX.w + 1, BOX.y + BOX.h + 1), 90, 1)
    cv2.putText(screen, "Depth 6", (162, 150), cv2.FONT_HERSHEY_SIMPLEX, 0.3, 150, 1)
    return screen


def screens(images: list[Gray]) -> list[Gray]:
    """The images placed into the interface."""
    frames = []
    for image in images:
        frame = interface()
        frame[BOX.slices] = image
        frames.append(frame)
    return frames


def speckle_screens() -> list[Gray]:
    rng = np.random.default_rng(3)
    images: list[Gray] = []
    for i in range(N_FRAMES):
        fresh = rng.integers(0, 256, (BOX.h, BOX.w), dtype=np.uint8)
        images.append(images[-1].copy() if i in REPEATS else fresh)
    return screens(images)


def write_video(path: Path, frames: list[Gray], codec: VideoCodec) -> Path:
    with GrabberVideoWriter(path, codec, fps=FPS, size_px=(SCREEN_HW[1], SCREEN_HW[0])) as writer:
        for frame in frames:
            writer.write(frame)
    return path


def video_inputs(video: Path, session: SessionSettings | None = None) -> SubjectInputs:
    """A subject whose frames are `video` (the pose recording is not read by the decode stage)."""
    folder = video.parent
    return SubjectInputs(
        "S01", folder, FrameSourceKind.VIDEO, video, folder / "poses.bag", None, session or SessionSettings()
    )


@dataclass(frozen=True)
class Recording:
    frames: list[Gray]
    lossless: Path
    """FFV1 in Matroska: decoded frames are the written ones."""
    h264: Path


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Recording:
    folder = tmp_path_factory.mktemp("decode")
    frames = speckle_screens()
    lossless = write_video(folder / "capture.mkv", frames, VideoCodec.FFV1)
    h264 = write_video(folder / "capture.mp4", frames, VideoCodec.H264)
    return Recording(frames, lossless, h264)


def test_the_image_region_is_found_and_stored_at_the_asked_size(recording: Recording) -> None:
    calls: list[tuple[int, int]] = []
    decoded = decode_frames(
        video_inputs(recording.lossless), (50, 48), lambda n, total: calls.append((n, total))
    )
    assert (decoded.crop, decoded.crop_detected, decoded.screen_hw) == (BOX, True, SCREEN_HW)
    assert len(decoded.images) == N_FRAMES
    assert {(image.shape, image.dtype) for image in decoded.images} == {((50, 48), np.dtype(np.uint8))}
    for i in (0, 17, N_FRAMES - 1):
        np.testing.assert_array_equal(decoded.images[i], crop_and_resize(recording.frames[i], BOX, (50, 48)))
    assert calls == [(N_FRAMES, N_FRAMES)]


def test_only_the_kept_frames_images_are_made_and_nothing_else_changes(recording: Recording) -> None:
    size_hw = (37, 41)  # not whole-number factors of the box: the other frames' motion is sampled
    assert area_sampler((BOX.h, BOX.w), size_hw, MOTION_STRIDE) is not None
    inputs = video_inputs(recording.h264)
    every = decode_frames(inputs, size_hw, measure_shift=True)
    on_sweeps = np.zeros(N_FRAMES, dtype=bool)
    on_sweeps[5:30:3] = True
    some = decode_frames(
        inputs, size_hw, measure_shift=True, keep=KeepFrames(candidates=on_sweeps, skip_repeats=False)
    )
    for field in ("pts_ns", "motion", "shift_px", "source_index"):
        np.testing.assert_array_equal(getattr(some, field), getattr(every, field))
    assert len(some.images) == N_FRAMES
    np.testing.assert_array_equal(some.images.holds(np.arange(N_FRAMES)), on_sweeps)
    for i in np.flatnonzero(on_sweeps):
        np.testing.assert_array_equal(some.images[i], every.images[i])
    with pytest.raises(IndexError, match="frame 4 "):
        some.images[4]


def test_frames_held_as_cut_out_give_the_same_images_for_fewer_resizes_in_the_pass(
    recording: Recording, monkeypatch: pytest.MonkeyPatch
) -> None:
    size_hw = (37, 41)
    inputs = video_inputs(recording.h264)
    on_sweeps = np.zeros(N_FRAMES, dtype=bool)
    on_sweeps[5:30:3] = True
    keep = KeepFrames(candidates=on_sweeps, skip_repeats=False)
    resized = decode_frames(inputs, size_hw, measure_shift=True, keep=keep)
    calls: list[int] = []

    def counted(*args: object, **kwargs: object) -> npt.NDArray[np.uint8]:
        calls.append(1)
        return crop_and_resize(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(decode, "crop_and_resize", counted)
    resizes = {}
    area = resized.crop.w * resized.crop.h  # the cut-out's bytes
    for room in (0, 3, N_FRAMES):
        calls.clear()
        held = decode_frames(inputs, size_hw, measure_shift=True, keep=keep, held_bytes=room * area)
        resizes[room] = len(calls)
        for field in ("pts_ns", "motion", "shift_px", "source_index"):
            np.testing.assert_array_equal(getattr(held, field), getattr(resized, field))
        np.testing.assert_array_equal(held.images.holds(np.arange(N_FRAMES)), on_sweeps)
        for i in np.flatnonzero(on_sweeps):
            np.testing.assert_array_equal(held.images[i], resized.images[i])
    # Each frame held is one resize fewer in the pass; with room for all, only the checked first frames.
    assert resizes[0] - resizes[3] == 3
    assert resizes[N_FRAMES] == decode.CHECKED_FRAMES


def test_decoding_again_gives_the_frames_asked_for_and_ends_at_the_last(
    recording: Recording, monkeypatch: pytest.MonkeyPatch
) -> None:
    inputs = video_inputs(recording.h264)
    every = decode_frames(inputs, (37, 41))
    none_kept = np.zeros(N_FRAMES, dtype=bool)
    some = decode_frames(inputs, (37, 41), keep=KeepFrames(candidates=none_kept))
    pulled: list[int] = []
    iter_frames = decode._iter_frames

    def counting(*args: object, **kwargs: object) -> object:
        for frame in iter_frames(*args, **kwargs):  # type: ignore[arg-type]
            pulled.append(frame.index)
            yield frame

    monkeypatch.setattr(decode, "_iter_frames", counting)
    again = dict(decode_again(inputs, some, np.array([3, 11, 17])))
    assert sorted(again) == [3, 11, 17]
    for i, image in again.items():
        np.testing.assert_array_equal(image, every.images[i])
    assert max(pulled) <= 18  # the pass stopped after frame 17 (the next one read, at most)
    with pytest.raises(RecordingError, match=f"ended before frame {N_FRAMES}"):
        list(decode_again(inputs, some, np.array([5, N_FRAMES])))


def test_the_pass_runs_opencv_on_one_thread_and_gives_the_count_back(
    recording: Recording, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sacrum_data.ingest.decode as decode

    seen: set[int] = set()

    def resize(*args: object, **kwargs: object) -> npt.NDArray[np.uint8]:
        seen.add(cv2.getNumThreads())
        return crop_and_resize(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(decode, "crop_and_resize", resize)
    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        decode_frames(video_inputs(recording.lossless), (50, 48))
        assert (seen, cv2.getNumThreads()) == ({1}, 2)
    finally:
        cv2.setNumThreads(before)


def test_a_videos_frames_are_decoded_in_a_thread_ahead_of_the_work_on_them(
    recording: Recording, monkeypatch: pytest.MonkeyPatch
) -> None:
    iter_frames = decode._iter_frames
    decoded_on: set[str] = set()

    def failing(*args: object, **kwargs: object) -> object:
        for frame in iter_frames(*args, **kwargs):  # type: ignore[arg-type]
            decoded_on.add(threading.current_thread().name)
            if frame.index == 20:
                raise RecordingError("frame 20 fails to decode")
            yield frame

    monkeypatch.setattr(decode, "_iter_frames", failing)
    with pytest.raises(RecordingError, match="frame 20 fails"):
        decode_frames(video_inputs(recording.lossless), (50, 48))
    assert decoded_on == {"read-ahead"}
    assert not [t for t in threading.enumerate() if t.name == "read-ahead"]


def test_times_are_the_container_clock(recording: Recording) -> None:
    decoded = decode_frames(video_inputs(recording.lossless), (BOX.h, BOX.w))
    assert decoded.pts_ns.dtype == np.int64
    np.testing.assert_array_equal(decoded.pts_ns, np.arange(N_FRAMES) * FRAME_NS)
    # At the box's own size the stored frames are the written images, pixel for pixel.
    np.testing.assert_array_equal(decoded.images[5], recording.frames[5][BOX.slices])


def test_still_frames_have_no_motion_and_are_flagged_as_repeats(recording: Recording) -> None:
    decoded = decode_frames(video_inputs(recording.lossless), (50, 48))
    repeats = np.isin(np.arange(N_FRAMES), REPEATS)
    assert decoded.motion.shape == (N_FRAMES,)
    assert decoded.motion[0] == 0.0
    np.testing.assert_array_equal(decoded.motion[repeats], 0.0)
    # Fresh uniform speckle differs by about a third of the gray range; area averaging halves that.
    assert decoded.motion[1:][~repeats[1:]].min() > 20.0
    assert np.flatnonzero(repeated_frames(decoded.motion)).tolist() == list(REPEATS)
    np.testing.assert_array_equal(decoded.shift_px, np.zeros(N_FRAMES))


def test_a_lossy_video_gives_the_same_region_and_repeats(recording: Recording) -> None:
    decoded = decode_frames(video_inputs(recording.h264), (50, 48))
    found = np.array(decoded.crop.as_list())
    # Compression rings next to the image and its frame line: a pixel or two of slack.
    assert np.abs(found - np.array(BOX.as_list())).max() <= 4
    assert decoded.crop_detected
    assert np.flatnonzero(repeated_frames(decoded.motion)).tolist() == list(REPEATS)
    assert decoded.motion[list(REPEATS)].max() < 1.0
    np.testing.assert_array_equal(decoded.pts_ns, np.arange(N_FRAMES) * FRAME_NS)


def test_repeats_are_told_by_the_motion_on_sweeps_not_by_the_still_frames_between_them() -> None:
    # A recording still 4 frames in 5 (the probe in the air, pauses: motion near 0), and on
    # its sweeps shows each scanner frame 1.5 times: repeats re-encoded (motion up to about 1.3 gray
    # levels) among fresh frames (5-12), as on the `paper` cohort's H.264 videos.
    rng = np.random.default_rng(7)
    n = 6000
    on_sweep = np.zeros(n, dtype=bool)
    for start in range(200, n - 400, 1500):
        on_sweep[start : start + 300] = True
    repeat = on_sweep & (np.arange(n) % 3 == 0)
    motion = rng.uniform(0.0, 0.02, n)
    motion[on_sweep] = rng.uniform(5.0, 12.0, int(on_sweep.sum()))
    motion[repeat] = rng.uniform(0.2, 1.3, int(repeat.sum()))
    motion[0] = 0.0
    np.testing.assert_array_equal(repeated_frames(motion, scale_from=on_sweep)[on_sweep], repeat[on_sweep])
    # By every frame's scale the still frames set it, and the re-encoded repeats pass for fresh frames.
    by_all = repeated_frames(motion)
    assert by_all[repeat].mean() < 0.1
    assert not repeated_frames(np.zeros(5))[0]  # the first frame repeats nothing


def test_session_crop_is_taken_as_given(recording: Recording) -> None:
    box = CropBox(70, 40, 60, 50)
    session = SessionSettings(crop=(box.x, box.y, box.w, box.h))
    decoded = decode_frames(video_inputs(recording.lossless, session), (box.h, box.w))
    assert (decoded.crop, decoded.crop_detected) == (box, False)
    np.testing.assert_array_equal(decoded.images[7], recording.frames[7][box.slices])


def test_a_session_crop_past_the_frame_is_an_error(recording: Recording) -> None:
    session = SessionSettings(crop=(150, 30, 60, 50))
    with pytest.raises(
        RecordingError, match=r"crop \[150, 30, 60, 50\] in session\.yaml of '.*' reaches past the 200 x 160"
    ):
        decode_frames(video_inputs(recording.lossless, session), (50, 48))


def test_in_plane_shift_follows_the_direction_of_motion(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    noise = rng.integers(0, 256, (BOX.h, BOX.w + 200)).astype(np.float32)
    texture = cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 4), None, 0, 255, cv2.NORM_MINMAX)
    images = [np.asarray(texture[:, 8 * i : 8 * i + BOX.w], dtype=np.uint8) for i in range(20)]
    session = SessionSettings(crop=(BOX.x, BOX.y, BOX.w, BOX.h))
    shifts = []
    for name, order in (("left.mkv", images), ("right.mkv", images[::-1])):
        video = write_video(tmp_path / name, screens(order), VideoCodec.FFV1)
        decoded = decode_frames(video_inputs(video, session), (BOX.h, BOX.w), measure_shift=True)
        assert decoded.shift_px[0] == 0.0
        shifts.append(decoded.shift_px[1:])
    # The image content moves 8 px (2 px of the shrunk copy) per frame, to the left and then back.
    assert np.all((shifts[0] > -3.0) & (shifts[0] < -0.8))
    assert np.all((shifts[1] > 0.8) & (shifts[1] < 3.0))


def test_png_frames_are_timed_by_their_table(tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    stamps = 1_700_000_000_000_000_000 + np.cumsum(np.full(16, 33_000_000) + np.arange(16) * 1000)
    with (folder / "frames.csv").open("w", newline="") as table:
        rows = csv.writer(table)
        rows.writerow(["frame_index", "filename", "timestamp_ns"])
        for i, frame in enumerate(speckle_screens()[:16]):
            cv2.imwrite(str(folder / f"{i:04d}.png"), frame)
            rows.writerow([i, f"{i:04d}.png", int(stamps[i])])
    inputs = SubjectInputs(
        "S01", tmp_path, FrameSourceKind.PNG, folder, tmp_path / "poses.bag", None, SessionSettings()
    )
    decoded = decode_frames(inputs, (50, 48))
    np.testing.assert_array_equal(decoded.pts_ns, stamps)
    assert (decoded.crop, decoded.crop_detected) == (BOX, True)
    assert np.flatnonzero(repeated_frames(decoded.motion)).tolist() == [10, 11]


@pytest.mark.parametrize("shape", [(68, 65), (1, 1), (256, 256), (600, 800)])
def test_the_mean_absolute_change_is_numpys_float32_mean_to_the_bit(shape: tuple[int, int]) -> None:
    # To the bit where numpy's float32 sum is exact (under 2**24 / 255 pixels: every sampled stored
    # size up to 1024 x 1024); beyond, the exact mean rounded to float32, which numpy's is not.
    rng = np.random.default_rng(shape[0])
    for _ in range(50):
        a = rng.integers(0, 256, shape, dtype=np.uint8)
        b = np.clip(a.astype(int) + rng.integers(-3, 4, shape), 0, 255).astype(np.uint8)
        for x, y in ((a, b), (a, rng.integers(0, 256, shape, dtype=np.uint8)), (a, a)):
            exact = np.abs(y.astype(np.int64) - x).sum() / x.size
            assert mean_abs_change(x, y) == float(np.float32(exact))
            if x.size <= 2**24 // 255:
                by_numpy = np.mean(np.abs(y.astype(np.float32) - x.astype(np.float32)))
                assert mean_abs_change(x, y) == float(by_numpy)
