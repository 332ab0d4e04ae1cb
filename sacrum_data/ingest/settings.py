"""What ingest is told: `IngestConfig` (the command line), resolved once per subject over its session.yaml
and the defaults into `SubjectSettings` (command line > session.yaml > defaults).

Light on purpose (no numpy): the CLI reads the options' help from here for `--help`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from enum import StrEnum
from typing import TYPE_CHECKING, Any

from sacrum_data.errors import ConfigError
from sacrum_data.ingest.session import LATENCY_LIMIT_MS, SessionSettings

if TYPE_CHECKING:
    from sacrum_data.ingest.grid import GridConfig
    from sacrum_data.ingest.sweeps import SweepConfig

DEFAULT_FRAME_SIZE_HW = (272, 258)
"""The stored frame size, height x width: the authors' loader's."""
DEFAULT_SWEEPS = 11


class Sampling(StrEnum):
    """How the frames of a bin are chosen among its candidates."""

    NEAREST = "nearest"
    """The frames nearest the segment's centre (the authors' rule)."""
    SPREAD = "spread"
    """Frames nearest to evenly spaced points across the segment."""


def parse_size_hw(text: str) -> tuple[int, int]:
    """'HEIGHTxWIDTH' (or 'HEIGHT,WIDTH') as two positive integers, e.g. '272x258' -> (272, 258).

    Raises:
        ConfigError: not two positive integers.
    """
    try:
        height, width = (int(v) for v in text.lower().replace("x", ",").split(","))
    except ValueError:
        raise ConfigError(f"expected HEIGHTxWIDTH, e.g. 272x258, got {text!r}") from None
    if height <= 0 or width <= 0:
        raise ConfigError(f"sizes must be positive, got {text!r}")
    return height, width


def parse_frame_pair(text: str | None) -> tuple[str, str] | None:
    """'PARENT,CHILD' (a TF chain's two frames) as a pair; None stays None.

    Raises:
        ConfigError: not two non-empty names.
    """
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"expected PARENT,CHILD, got {text!r}")
    return parts[0], parts[1]


def _doc(text: str, default: Any) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass(frozen=True)
class IngestConfig:
    """Everything ingest can be told; what is left None is taken from each subject's session.yaml, else
    from the default. Each field's help is the command line's `--help`."""

    sweeps: int | None = _doc(f"Sweeps per subject [default: {DEFAULT_SWEEPS} or session.yaml].", None)
    cols: int = _doc("Segments of equal length per sweep.", 15)
    frames_per_bin: int = _doc("Frames stored in every bin.", 5)
    sampling: Sampling = field(
        default=Sampling.NEAREST,
        metadata={
            "help": "nearest: the frames nearest each segment's centre; spread: spread over the segment."
        },
    )
    allow_repeat: bool = _doc(
        "Fill a bin short of frames (counting those past its edges and those that look like repeats, "
        "unless --strict-bins) by repeating them (flagged) instead of failing.",
        False,
    )
    strict_bins: bool = _doc(
        "Refuse a bin short of distinct frames instead of taking the nearest ones just past its edges "
        "(the authors' rule, flagged in bins.parquet).",
        False,
    )
    frame_size_hw: tuple[int, int] = _doc(
        "Stored frame size HEIGHTxWIDTH (the authors' loader used 272x258).", DEFAULT_FRAME_SIZE_HW
    )
    pose_topic: str | None = _doc(
        "The probe pose topic, when a recording has several moving candidates.", None
    )
    pose_frames: tuple[str, str] | None = _doc("PARENT,CHILD frames of a TF pose chain.", None)
    pose_transform: str | None = _doc(
        "The probe pose's transform in a PLUS sequence (e.g. ProbeToTracker), when several move.", None
    )
    reverse_rows: bool | None = _doc("Row 0 = the last sweep acquired instead of the first.", None)
    flip_cols: bool | None = _doc(
        "Column 0 = the end where the first sweep ends instead of where it starts.", None
    )
    video_latency_ms: float | None = _doc(
        "Grabber latency: images precede their recorded times by this; 0 keeps the recorded times "
        "[default: session.yaml's, else estimated from the image's motion at the sweeps' edges].",
        None,
    )
    accept_sync: bool = _doc("Use a low-confidence image-motion clock estimate instead of failing.", False)
    max_pose_gap_ms: float = _doc(
        # Sweeps are straight and slow, so interpolating over half a second misplaces a frame by well
        # under a mm.
        "A frame needs poses on both sides within this gap, else it is dropped (and counted).",
        500.0,
    )
    max_unposed_fraction: float = _doc(
        "More frames than this fraction, within the pose recording's span, without pose: an error.", 0.2
    )

    def __post_init__(self) -> None:
        problems = []
        if self.sweeps is not None and self.sweeps < 1:
            problems.append(f"sweeps must be at least 1, got {self.sweeps}")
        if self.cols < 1 or self.frames_per_bin < 1:
            problems.append(
                f"cols and frames_per_bin must be at least 1, got {self.cols}, {self.frames_per_bin}"
            )
        if min(self.frame_size_hw) < 1:
            problems.append(f"frame_size_hw must be positive, got {self.frame_size_hw}")
        if (
            self.video_latency_ms is not None
            and not -LATENCY_LIMIT_MS <= self.video_latency_ms <= LATENCY_LIMIT_MS
        ):
            problems.append(
                f"video_latency_ms must be a number of ms in [{-LATENCY_LIMIT_MS:g}, {LATENCY_LIMIT_MS:g}], "
                f"got {self.video_latency_ms:g}"
            )
        if not self.max_pose_gap_ms > 0:
            problems.append(f"max_pose_gap_ms must be positive, got {self.max_pose_gap_ms:g}")
        if not 0 <= self.max_unposed_fraction <= 1:
            problems.append(f"max_unposed_fraction must lie in [0, 1], got {self.max_unposed_fraction:g}")
        if problems:
            raise ConfigError("; ".join(problems))

    @staticmethod
    def help(name: str) -> str:
        """The help text of one field (the command line's option help)."""
        return str(next(f for f in fields(IngestConfig) if f.name == name).metadata["help"])

    def parameters(self) -> dict[str, Any]:
        """The configuration as plain JSON values, stored with every dataset version."""
        values = asdict(self)
        values["sampling"] = self.sampling.value
        return values


@dataclass(frozen=True)
class SubjectSettings:
    """One subject's settings after the precedence: command line > session.yaml > defaults."""

    config: IngestConfig
    """What the command line said (its fields without a per-subject counterpart are used as they are)."""
    pose_topic: str | None
    pose_frames: tuple[str, str] | None
    pose_transform: str | None
    sweeps: int
    reverse_rows: bool
    flip_cols: bool
    video_latency_ms: float | None
    video_start_ns: int | None

    def sweep_config(self) -> SweepConfig:
        """How the subject's sweeps are found and ordered."""
        from sacrum_data.ingest.sweeps import SweepConfig

        return SweepConfig(expected=self.sweeps, reverse_rows=self.reverse_rows, flip_cols=self.flip_cols)

    def grid_config(self) -> GridConfig:
        """How the subject's sweeps are cut into bins and the bins filled."""
        from sacrum_data.ingest.grid import GridConfig

        config = self.config
        return GridConfig(
            config.cols,
            config.frames_per_bin,
            config.sampling,
            allow_repeat=config.allow_repeat,
            strict_bins=config.strict_bins,
        )


def resolve(config: IngestConfig, session: SessionSettings) -> SubjectSettings:
    """A subject's settings: each field from the command line when given, else its session.yaml, else the
    default. The one place where that precedence is decided."""
    return SubjectSettings(
        config=config,
        pose_topic=config.pose_topic or session.pose_topic,
        pose_frames=config.pose_frames or session.pose_frames,
        pose_transform=config.pose_transform or session.pose_transform,
        sweeps=config.sweeps or session.sweeps or DEFAULT_SWEEPS,
        reverse_rows=_first(config.reverse_rows, session.reverse_rows),
        flip_cols=_first(config.flip_cols, session.flip_cols),
        video_latency_ms=config.video_latency_ms
        if config.video_latency_ms is not None
        else session.video_latency_ms,
        video_start_ns=session.video_start_ns,
    )


def _first(*values: bool | None) -> bool:
    return next((v for v in values if v is not None), False)
