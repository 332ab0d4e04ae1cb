"""Ultrasound-region detection on synthetic screen captures, the crop-box parser and crop_and_resize."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from sacrum_data.errors import ConfigError, RecordingError
from sacrum_data.ingest.crop import (
    DEFAULT_SIZE_HW,
    CropDetectConfig,
    crop_and_resize,
    detect_ultrasound_region,
)
from sacrum_data.records import CropBox, check_crop_box, parse_crop_box
from sacrum_data.synth import screen as screen_module

Gray = npt.NDArray[np.uint8]
FONT = cv2.FONT_HERSHEY_SIMPLEX
SCREEN_HW = (600, 800)
TOLERANCE_PX = 3


@dataclass(frozen=True)
class Scene:
    """How a synthetic screen capture looks; frames are samples taken every ``step`` video frames."""

    box: tuple[int, int, int, int]
    shadow: str = "band"
    """'band': a static black band across the whole image width; 'under': a shadow below the moving
    bone line, half the width, to the bottom; 'none'."""
    air_every: int = 4
    """Every n-th sample has the probe in the air: reverberation lines only."""
    clock_xy: tuple[int, int] = (620, 585)
    counter_xy: tuple[int, int] = (20, 585)
    depth_falloff: float = 0.0
    """0: uniform brightness; 0.7: the deepest rows are 30 % as bright (low far gain)."""
    step: int = 30


def draw_interface(scene: Scene) -> Gray:
    """Static UI: title bar, settings text, a frame around the image, a depth ruler, focus marker, TGC."""
    width = SCREEN_HW[1]
    x, y, w, h = scene.box
    ui = np.full(SCREEN_HW, 16, np.uint8)
    cv2.rectangle(ui, (0, 0), (width - 1, 30), 40, -1)
    cv2.putText(ui, "SONO-X  MSK  L12-5  General", (10, 21), FONT, 0.6, 210, 1, cv2.LINE_AA)
    for i, text in enumerate(["Gain 55%", "DR 60 dB", "7.5 MHz", "Depth 6.0"]):
        cv2.putText(ui, text, (8, 60 + 22 * i), FONT, 0.45, 150, 1, cv2.LINE_AA)
    cv2.rectangle(ui, (max(x - 2, 0), max(y - 2, 0)), (x + w + 1, y + h + 1), 70, 1)
    for k in range(7):
        tick_y = y + k * (h - 1) // 6
        cv2.line(ui, (x + w + 4, tick_y), (x + w + 12, tick_y), 160, 1)
        cv2.putText(ui, str(k), (x + w + 15, tick_y + 4), FONT, 0.35, 160, 1, cv2.LINE_AA)
    marker = np.array([[x - 12, y + h // 3 - 5], [x - 4, y + h // 3], [x - 12, y + h // 3 + 5]], np.int32)
    cv2.fillPoly(ui, [marker], 220)
    tgc = np.array([[width - 60 + int(8 * np.sin(i)), 80 + 30 * i] for i in range(8)], np.int32)
    cv2.polylines(ui, [tgc], False, 200, 1, cv2.LINE_AA)
    return np.asarray(ui, dtype=np.uint8)


def make_screens(scene: Scene, n_frames: int = 40, seed: int = 0) -> list[Gray]:
    rng = np.random.default_rng(seed)
    x, y, w, h = scene.box
    interface = draw_interface(scene)
    gain = 1.0 - scene.depth_falloff * np.linspace(0.0, 1.0, h)[:, None]
    screens = []
    for i in range(n_frames):
        screen = interface.copy()
        image = cv2.GaussianBlur(rng.rayleigh(45.0, (h, w)), (3, 3), 0) * gain
        bone_y = int(h * (0.45 + 0.15 * np.sin(i / 3.0)))
        image[max(bone_y - 2, 0) : bone_y + 2] = 250
        if scene.shadow == "band":
            image[int(h * 0.55) : int(h * 0.7)] = 0
        elif scene.shadow == "under":
            image[bone_y + 2 :, w // 4 : 3 * w // 4] = 0
        if scene.air_every and i % scene.air_every == 0:
            image = rng.normal(0.0, 1.5, (h, w))
            for k in range(1, 6):
                image[18 * k : 18 * k + 4] += 200 // k
        screen[y : y + h, x : x + w] = np.clip(image, 0, 255).astype(np.uint8)
        second = 36_000 + i * scene.step // 30
        clock = f"{second // 3600:02d}:{second // 60 % 60:02d}:{second % 60:02d}"
        cv2.putText(screen, clock, scene.clock_xy, FONT, 0.55, 210, 1, cv2.LINE_AA)
        cv2.putText(screen, f"#{i * scene.step:06d}", scene.counter_xy, FONT, 0.5, 200, 1, cv2.LINE_AA)
        screens.append(screen)
    return screens


def assert_close(found: CropBox, truth: tuple[int, int, int, int]) -> None:
    x, y, w, h = truth
    edges = (found.x - x, found.y - y, found.x + found.w - (x + w), found.y + found.h - (y + h))
    assert max(abs(e) for e in edges) <= TOLERANCE_PX, (
        f"found {found}, truth {list(truth)}, edges off {edges}"
    )


BOXES = [
    (262, 52, 290, 520),
    (100, 80, 500, 400),
    (400, 40, 380, 300),
    (20, 40, 200, 500),
    (300, 300, 200, 150),
]


@pytest.mark.parametrize("box", BOXES, ids=[str(b) for b in BOXES])
@pytest.mark.parametrize("shadow", ["band", "under", "none"])
def test_detects_the_box_on_synthetic_screens(box: tuple[int, int, int, int], shadow: str) -> None:
    assert_close(detect_ultrasound_region(make_screens(Scene(box, shadow=shadow))), box)


def test_clock_and_counter_right_below_the_image_are_left_out() -> None:
    box = (250, 60, 300, 420)
    scene = Scene(
        box, clock_xy=(box[0] + 10, box[1] + box[3] + 14), counter_xy=(box[0] + 180, box[1] + box[3] + 14)
    )
    assert_close(detect_ultrasound_region(make_screens(scene)), box)


def test_dim_deep_rows_are_still_inside() -> None:
    box = (200, 50, 320, 500)
    assert_close(detect_ultrasound_region(make_screens(Scene(box, shadow="under", depth_falloff=0.7))), box)


def test_mostly_in_the_air_still_finds_the_whole_image() -> None:
    box = (262, 52, 290, 520)
    assert_close(detect_ultrasound_region(make_screens(Scene(box, air_every=2))), box)


def test_a_cursor_passing_by_is_left_out() -> None:
    box = (300, 120, 360, 380)
    rng = np.random.default_rng(9)
    screens = make_screens(Scene(box, shadow="none"), n_frames=60)
    for screen in screens:
        tip_x, tip_y = int(rng.integers(box[0] - 14, box[0] + 4)), int(rng.integers(0, 580))
        arrow = np.array([[tip_x, tip_y], [tip_x + 12, tip_y + 12], [tip_x + 4, tip_y + 14]], np.int32)
        cv2.fillPoly(screen, [arrow], 255)  # the pointer wanders along the image's left edge
    assert_close(detect_ultrasound_region(screens), box)


def test_sector_image_box_covers_the_fan() -> None:
    apex = (400, -90)
    fan = np.zeros(SCREEN_HW, np.uint8)
    cv2.ellipse(fan, apex, (550, 550), 90, -22, 22, 1, -1)
    cv2.ellipse(fan, apex, (150, 150), 90, -22, 22, 0, -1)
    rows, cols = np.nonzero(fan)
    truth = (int(cols.min()), int(rows.min()), int(np.ptp(cols)) + 1, int(np.ptp(rows)) + 1)
    interface = draw_interface(Scene(truth))
    screens = [np.where(fan > 0, s, interface) for s in make_screens(Scene(truth, shadow="band"))]
    assert_close(detect_ultrasound_region(screens), truth)


def test_accepts_an_iterator_and_few_frames() -> None:
    box = (262, 52, 290, 520)
    assert_close(detect_ultrasound_region(iter(make_screens(Scene(box), n_frames=12))), box)


def test_detects_the_box_after_h264_compression(tmp_path: Path) -> None:
    from sacrum_data.sources.video import iter_video_frames
    from sacrum_data.synth.video_writer import GrabberVideoWriter, VideoCodec

    box = (262, 52, 290, 520)
    path = tmp_path / "screen.mp4"
    with GrabberVideoWriter(path, VideoCodec.H264, fps=30, size_px=(800, 600)) as writer:
        for screen in make_screens(Scene(box, shadow="under"), n_frames=40):
            writer.write(screen)
    frames = (frame.gray for frame in iter_video_frames(path))
    assert_close(detect_ultrasound_region(frames, source=str(path)), box)


def test_detects_the_image_box_of_the_synthetic_scanner_screen() -> None:
    settings = screen_module.ScreenSettings(
        subject_label="ID S01",
        gain_percent=55,
        dynamic_range_db=60,
        frequency_mhz=5.0,
        depth_cm=7.0,
        frame_rate_hz=30,
        start_clock_s=36_000.0,
    )
    composer = screen_module.ScreenComposer(settings)
    rng = np.random.default_rng(5)
    screens = []
    for i in range(60):
        image = np.asarray(cv2.GaussianBlur(rng.rayleigh(40.0, (260, 200)), (3, 3), 0), dtype=np.float64)
        image[150:, 50:150] *= 0.05  # a bone shadow
        if i % 5 == 0:
            image[:] = 0.0  # probe in the air
        screens.append(composer.compose(np.clip(image, 0, 255).astype(np.uint8), time_s=10.0 * i))
    x, y, w, h = screen_module.IMAGE_BOX_PX
    assert_close(detect_ultrasound_region(screens), (x, y, w, h))


def test_still_video_is_refused() -> None:
    frames = [draw_interface(Scene((262, 52, 290, 520)))] * 20
    with pytest.raises(RecordingError, match=r"no pixel varies .* crop: \[x, y, w, h\] in session\.yaml"):
        detect_ultrasound_region(frames, source="'S01/capture.mp4'")


def test_only_a_clock_changing_is_refused() -> None:
    scene = Scene((262, 52, 290, 520))
    still = draw_interface(scene)
    frames = []
    for i in range(20):
        frame = still.copy()
        cv2.putText(frame, f"10:00:{i:02d}  #{i * 97:05d}", (560, 585), FONT, 0.9, 230, 2, cv2.LINE_AA)
        frames.append(frame)
    with pytest.raises(RecordingError, match=r"'S01/capture\.mp4' .* too small .* crop: \[x, y, w, h\]"):
        detect_ultrasound_region(frames, source="'S01/capture.mp4'")


def test_whole_frame_changing_is_refused_with_a_full_frame_hint() -> None:
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (120, 160), dtype=np.uint8) for _ in range(20)]
    with pytest.raises(RecordingError, match=r"whole 160 x 120 frame.*crop: \[0, 0, 160, 120\]"):
        detect_ultrasound_region(frames)


def test_bad_frame_sets_are_refused() -> None:
    frames = make_screens(Scene((262, 52, 290, 520)), n_frames=12)
    with pytest.raises(RecordingError, match="got 5 frames, needs at least 10"):
        detect_ultrasound_region(frames[:5])
    with pytest.raises(RecordingError, match=r"sampled frame 3 has shape \(300, 800\)"):
        detect_ultrasound_region([*frames[:3], frames[3][:300], *frames[4:]])
    with pytest.raises(RecordingError, match="needs gray"):
        detect_ultrasound_region([f.astype(np.float32) for f in frames])
    config = CropDetectConfig(min_frames=20)
    with pytest.raises(RecordingError, match="needs at least 20"):
        detect_ultrasound_region(frames, config=config)


@pytest.mark.parametrize(
    "value",
    [
        [262, 52, 290, 520],
        (262, 52, 290, 520),
        {"x": 262, "y": 52, "w": 290, "h": 520},
        np.array([262, 52, 290, 520]),
    ],
)
def test_parse_crop_box_forms(value: object) -> None:
    box = parse_crop_box(value, (600, 800))
    assert box == CropBox(262, 52, 290, 520)
    assert box.as_list() == [262, 52, 290, 520]
    assert str(box) == "[262, 52, 290, 520]"
    assert box.slices == (slice(52, 572), slice(262, 552))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("262,52,290,520", "is '262,52,290,520', not a list"),
        ([1, 2, 3], "has 3 values, not 4"),
        ([1.5, 2, 3, 4], r"x=1\.5 is not an integer"),
        ([True, 2, 3, 4], "x=True is not an integer"),
        ([-1, 2, 0, 4], "x=-1 is negative; w=0 is not positive"),
        ({"x": 1, "y": 2}, r"lacks \['w', 'h'\]"),
        ([600, 0, 300, 100], r"reaches past the 800 x 600 frame \(right edge 900"),
    ],
)
def test_parse_crop_box_errors(value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as caught:
        parse_crop_box(value, (600, 800), source="'S01/session.yaml'")
    assert "S01/session.yaml" in str(caught.value)


def test_crop_box_checks_itself() -> None:
    with pytest.raises(ConfigError, match="positive width"):
        CropBox(0, 0, 0, 10)
    with pytest.raises(ConfigError, match="four integers"):
        CropBox(0, 0, 1.0, 10)  # type: ignore[arg-type]
    assert CropBox(0, 0, 800, 600).fits((600, 800))
    assert not CropBox(1, 0, 800, 600).fits((600, 800))
    check_crop_box(CropBox(0, 0, 800, 600), (600, 800), source="x")


def test_crop_and_resize_uses_area_averaging_to_shrink() -> None:
    rng = np.random.default_rng(2)
    gray = rng.integers(0, 256, SCREEN_HW, dtype=np.uint8)
    box = CropBox(262, 52, 290, 520)
    out = crop_and_resize(gray, box)
    assert out.shape == DEFAULT_SIZE_HW
    assert out.dtype == np.uint8
    assert out.flags.c_contiguous
    np.testing.assert_array_equal(
        out, cv2.resize(gray[52:572, 262:552], (258, 272), interpolation=cv2.INTER_AREA)
    )
    grown = crop_and_resize(gray, CropBox(0, 0, 100, 100), size_hw=(272, 258))
    np.testing.assert_array_equal(
        grown, cv2.resize(gray[:100, :100], (258, 272), interpolation=cv2.INTER_LINEAR)
    )
    same = crop_and_resize(gray, CropBox(10, 20, 258, 272))
    np.testing.assert_array_equal(same, gray[20:292, 10:268])
    assert not np.shares_memory(same, gray)


def test_crop_and_resize_errors() -> None:
    gray = np.zeros((100, 100), np.uint8)
    with pytest.raises(ConfigError, match="reaches past the 100 x 100 frame"):
        crop_and_resize(gray, CropBox(50, 50, 60, 10))
    with pytest.raises(ValueError, match="uint8"):
        crop_and_resize(gray.astype(np.uint16), CropBox(0, 0, 10, 10))
    with pytest.raises(ValueError, match="size_hw"):
        crop_and_resize(gray, CropBox(0, 0, 10, 10), size_hw=(0, 5))
    with pytest.raises(ValueError, match="out must be"):
        crop_and_resize(gray, CropBox(0, 0, 10, 10), size_hw=(5, 5), out=np.zeros((5, 6), np.uint8))


@pytest.mark.parametrize(
    "box", [CropBox(262, 52, 290, 520), CropBox(0, 0, 100, 100), CropBox(10, 20, 258, 272)]
)
def test_crop_and_resize_into_an_array_writes_there_what_it_would_return(box: CropBox) -> None:
    gray = np.random.default_rng(3).integers(0, 256, SCREEN_HW, dtype=np.uint8)
    blocks = np.zeros((2, *DEFAULT_SIZE_HW), np.uint8)
    written = crop_and_resize(gray, box, out=blocks[1])
    assert np.shares_memory(written, blocks[1])
    np.testing.assert_array_equal(blocks[1], crop_and_resize(gray, box))
    assert not blocks[0].any()
