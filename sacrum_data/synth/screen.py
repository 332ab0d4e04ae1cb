"""The scanner's screen as a frame grabber sees it: the B-mode image inside the machine's user interface."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

SCREEN_SIZE_PX = (800, 600)
"""Width and height of the grabbed screen."""
IMAGE_BOX_PX = (262, 52, 290, 520)
"""Where the B-mode image sits on the screen: x, y, width, height (39 x 70 mm at ~7.4 px/mm)."""
BACKGROUND = 14
TEXT = 200
DIM_TEXT = 130
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class ScreenSettings:
    """What the scanner shows around the image for one session."""

    subject_label: str
    gain_percent: int
    dynamic_range_db: int
    frequency_mhz: float
    depth_cm: float
    frame_rate_hz: int
    start_clock_s: float
    """Wall-clock time of day shown at the session's start, seconds after midnight."""


class ScreenComposer:
    """Composes grabbed screens: a static interface drawn once, then the image and a ticking clock."""

    def __init__(self, settings: ScreenSettings) -> None:
        self._settings = settings
        self._background = _draw_interface(settings)
        self._clock_text = ""
        self._clock_patch = np.zeros((22, 150), dtype=np.uint8)

    def compose(self, image: npt.NDArray[np.uint8], time_s: float) -> npt.NDArray[np.uint8]:
        """Return the (600, 800) gray screen with `image` (depth x lateral) scaled into its box.

        Args:
            image: the B-mode image, any size; it is resized to the image box.
            time_s: seconds since the session started, for the on-screen clock.
        """
        x, y, w, h = IMAGE_BOX_PX
        screen = self._background.copy()
        screen[y : y + h, x : x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_LINEAR)
        screen[566:588, 640:790] = self._clock(time_s)
        return screen

    def _clock(self, time_s: float) -> npt.NDArray[np.uint8]:
        total = int(self._settings.start_clock_s + time_s) % 86400
        text = f"{total // 3600:02d}:{total // 60 % 60:02d}:{total % 60:02d}"
        if text != self._clock_text:
            patch = np.full((22, 150), BACKGROUND, dtype=np.uint8)
            cv2.putText(patch, text, (8, 17), FONT, 0.6, TEXT, 1, cv2.LINE_AA)
            self._clock_text, self._clock_patch = text, patch
        return self._clock_patch


def _draw_interface(settings: ScreenSettings) -> npt.NDArray[np.uint8]:
    """The parts of the screen that do not change during a session."""
    width, height = SCREEN_SIZE_PX
    screen = np.full((height, width), BACKGROUND, dtype=np.uint8)
    cv2.rectangle(screen, (0, 0), (width - 1, 34), 38, -1)
    cv2.putText(screen, "PHANTOM-US  MSK Spine", (12, 23), FONT, 0.6, TEXT, 1, cv2.LINE_AA)
    cv2.putText(screen, settings.subject_label, (330, 23), FONT, 0.55, TEXT, 1, cv2.LINE_AA)
    cv2.putText(screen, "L8-3", (700, 23), FONT, 0.6, TEXT, 1, cv2.LINE_AA)
    lines = [
        f"Gain {settings.gain_percent}%",
        f"DR {settings.dynamic_range_db} dB",
        f"Freq {settings.frequency_mhz:.1f} MHz",
        f"Depth {settings.depth_cm:.1f} cm",
        f"FR {settings.frame_rate_hz} Hz",
        "Focus 1",
        "MI 0.9  TIs 0.4",
    ]
    for i, line in enumerate(lines):
        cv2.putText(screen, line, (16, 80 + 28 * i), FONT, 0.5, DIM_TEXT, 1, cv2.LINE_AA)
    x, y, w, h = IMAGE_BOX_PX
    cv2.rectangle(screen, (x - 2, y - 2), (x + w + 1, y + h + 1), 60, 1)
    for cm in range(int(settings.depth_cm) + 1):
        ty = y + round(cm / settings.depth_cm * (h - 1))
        cv2.line(screen, (x + w + 6, ty), (x + w + 16, ty), DIM_TEXT, 1)
        cv2.putText(screen, str(cm), (x + w + 20, ty + 5), FONT, 0.4, DIM_TEXT, 1, cv2.LINE_AA)
    focus_y = y + int(h * 0.35)
    triangle = np.array([[x - 14, focus_y - 6], [x - 6, focus_y], [x - 14, focus_y + 6]], dtype=np.int32)
    cv2.fillPoly(screen, [triangle], TEXT)
    _draw_tgc(screen, 640, 80, 120, 300)
    cv2.putText(screen, "TGC", (690, 400), FONT, 0.45, DIM_TEXT, 1, cv2.LINE_AA)
    cv2.rectangle(screen, (0, 560), (width - 1, height - 1), 30, -1)
    cv2.putText(screen, "Frz  Store  Cine", (16, 584), FONT, 0.5, DIM_TEXT, 1, cv2.LINE_AA)
    return screen


def _draw_tgc(screen: npt.NDArray[np.uint8], x: int, y: int, w: int, h: int) -> None:
    """The time-gain-compensation sliders, as a column of ticks with a curve through them."""
    points = []
    for i in range(8):
        ty = y + i * h // 7
        cv2.line(screen, (x, ty), (x + w, ty), 45, 1)
        points.append([x + w // 2 + int(10 * np.sin(i)), ty])
    cv2.polylines(screen, [np.array(points, dtype=np.int32)], False, TEXT, 1, cv2.LINE_AA)
