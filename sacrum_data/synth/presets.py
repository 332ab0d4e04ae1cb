"""Cohort presets: how varied the subjects are and how imperfect the recordings."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import StrEnum

from sacrum_data.errors import ConfigError
from sacrum_data.synth.subject_params import SignatureRanges


class PresetName(StrEnum):
    """The shipped presets, from the test-sized to the far-harder-than-the-paper cohort."""

    TINY = "tiny"
    EASY = "easy"
    PAPER = "paper"
    """Calibrated towards the authors' data, whose stop classifier scored > 99 % on unseen subjects
    (ours: 0.981 accuracy, 0.969 balanced, over 3 cohort seeds; docs/benchmarks.md)."""
    HARD = "hard"
    """The `paper` preset before its calibration: harder to stop on than the authors' data."""
    EXTREME = "extreme"


@dataclass(frozen=True)
class Preset:
    """Everything a preset fixes about a synthetic cohort.

    Ranges are (low, high) and drawn uniformly per subject unless the field says otherwise.
    """

    name: PresetName
    anatomy_variability: float
    """Scale of the spread between subjects' bodies (`draw_subject`: fat and bone depths, vertebra
    sizes, bone shapes): 0.3 easy, 1.0 hard, 1.5 extreme."""
    imaging_variability: float
    """Scale of the spread of how they are imaged (`draw_imaging`: gain, grey map, attenuation, focus,
    tissue echoes, coupling; and the gain's drift from sweep to sweep)."""
    lstv_probability: float
    """Probability of a lumbosacral transitional vertebra (sacralised L5 or lumbarised S1)."""
    image_shape_px: tuple[int, int]
    """Native renderer resolution (depth rows, lateral columns) before it is scaled onto the screen."""
    sweep_length_mm: tuple[float, float]
    sweep_speed_mm_s: tuple[float, float]
    sweep_length_jitter_mm: float
    """Per-sweep deviation of the planned length (unequal sweeps break fixed-count segmentation)."""
    sweep_start_caudal_mm: tuple[float, float]
    """Where the operator starts the sweeps: distance caudal of the L5-S1 junction."""
    serpentine_probability: float
    """Probability that sweeps alternate direction instead of all running caudal to cranial."""
    settle_s: float
    transit_speed_mm_s: float
    pose_rates_hz: tuple[float, ...]
    """A subject's pose stream rate is drawn from these."""
    pose_jitter_ms: tuple[float, float]
    pose_gaps: tuple[int, int]
    """Number of gaps (50-500 ms without poses) in the pose stream, drawn from [low, high]."""
    pose_duplicate_fraction: float
    clock_offset_s: tuple[float, float]
    """How long before the robot log the video starts (robot log start minus video start)."""
    clock_drift_ppm: float
    """Grabber clock drift is drawn from [-clock_drift_ppm, clock_drift_ppm]."""
    latency_ms: tuple[float, float]
    """Scanner acquisition to grabber capture latency."""
    frame_jitter_ms: float
    scanner_rate_hz: tuple[float, float]
    drop_fraction: float
    drop_bursts: tuple[int, int]
    duplicate_fraction: float
    timestamps_probability: float
    """Probability that the grabber wrote per-frame timestamps (the sidecar CSV)."""
    patient_shift_mm: float
    """Largest patient movement between two sweeps (0 = the volunteer lies still)."""
    sweep_spacing_mm: float = 20.0
    """Lateral distance between neighbouring sweeps (2 cm in the paper)."""
    robot_yaw_deg: float = 20.0
    """Patient-to-robot-base yaw is drawn from [-robot_yaw_deg, robot_yaw_deg]."""
    lift_mm: float = 30.0
    """How far the probe is lifted off the skin for the transit between sweeps."""
    pose_noise_mm: float = 0.05
    """Standard deviation of the measured TCP position noise."""
    signatures: SignatureRanges = field(default_factory=SignatureRanges)
    """Ranges of the bone shapes that tell the sacrum from the laminae (the `hard` cohort's by default)."""


# `paper` before its calibration (issue 14): harder to stop on than the authors' data.
_HARD = Preset(
    name=PresetName.HARD,
    anatomy_variability=1.0,
    imaging_variability=1.0,
    lstv_probability=0.12,
    image_shape_px=(280, 156),
    sweep_length_mm=(160.0, 200.0),
    sweep_speed_mm_s=(15.0, 27.0),
    sweep_length_jitter_mm=2.0,
    sweep_start_caudal_mm=(40.0, 90.0),
    serpentine_probability=0.3,
    settle_s=1.0,
    transit_speed_mm_s=80.0,
    pose_rates_hz=(100.0, 250.0, 500.0),
    pose_jitter_ms=(0.1, 2.0),
    pose_gaps=(0, 1),
    pose_duplicate_fraction=0.0005,
    clock_offset_s=(0.0, 5.0),
    clock_drift_ppm=50.0,
    latency_ms=(50.0, 150.0),
    frame_jitter_ms=3.0,
    scanner_rate_hz=(20.0, 40.0),
    drop_fraction=0.002,
    drop_bursts=(0, 1),
    duplicate_fraction=0.001,
    timestamps_probability=0.7,
    patient_shift_mm=1.0,
)

PRESETS: dict[PresetName, Preset] = {
    PresetName.TINY: Preset(
        name=PresetName.TINY,
        anatomy_variability=0.3,
        imaging_variability=0.3,
        lstv_probability=0.0,
        image_shape_px=(96, 64),
        sweep_length_mm=(120.0, 120.0),
        sweep_speed_mm_s=(20.0, 20.0),
        sweep_length_jitter_mm=0.0,
        sweep_start_caudal_mm=(30.0, 40.0),
        serpentine_probability=0.0,
        settle_s=0.3,
        transit_speed_mm_s=150.0,
        pose_rates_hz=(100.0,),
        pose_jitter_ms=(0.1, 0.3),
        pose_gaps=(0, 0),
        pose_duplicate_fraction=0.0,
        clock_offset_s=(0.5, 1.0),
        clock_drift_ppm=0.0,
        latency_ms=(5.0, 15.0),
        frame_jitter_ms=1.0,
        scanner_rate_hz=(30.0, 30.0),
        drop_fraction=0.0,
        drop_bursts=(0, 0),
        duplicate_fraction=0.0,
        timestamps_probability=1.0,
        patient_shift_mm=0.0,
        lift_mm=10.0,
    ),
    PresetName.EASY: Preset(
        name=PresetName.EASY,
        anatomy_variability=0.3,
        imaging_variability=0.3,
        lstv_probability=0.0,
        image_shape_px=(280, 156),
        sweep_length_mm=(170.0, 190.0),
        sweep_speed_mm_s=(18.0, 24.0),
        sweep_length_jitter_mm=0.0,
        sweep_start_caudal_mm=(50.0, 70.0),
        serpentine_probability=0.0,
        settle_s=1.0,
        transit_speed_mm_s=80.0,
        pose_rates_hz=(250.0,),
        pose_jitter_ms=(0.1, 0.3),
        pose_gaps=(0, 0),
        pose_duplicate_fraction=0.0,
        clock_offset_s=(0.0, 2.0),
        clock_drift_ppm=20.0,
        latency_ms=(30.0, 80.0),
        frame_jitter_ms=2.0,
        scanner_rate_hz=(27.0, 33.0),
        drop_fraction=0.001,
        drop_bursts=(0, 0),
        duplicate_fraction=0.0005,
        timestamps_probability=1.0,
        patient_shift_mm=0.0,
    ),
    # The authors' data, by the one measure of it that does not involve navigation (their stop
    # classifier: > 99 % on unseen subjects): `hard`'s recordings, with the subjects' spread and bone
    # shapes calibrated on the trainer's stop classifier (docs/benchmarks.md, "Calibrating `paper`").
    # The scanner's spread at 0.25 won on the direct render but not on ingested recordings (session 17).
    PresetName.PAPER: dataclasses.replace(
        _HARD,
        name=PresetName.PAPER,
        anatomy_variability=0.05,
        imaging_variability=0.5,
        lstv_probability=0.0,
        signatures=SignatureRanges(
            sacrum_inclination_deg=(0.0, 8.0),
            lamina_slope_mm=(11.0, 15.0),
            window_fraction=0.3,
            foramina_visibility=(0.8, 1.0),
        ),
    ),
    PresetName.HARD: _HARD,
    PresetName.EXTREME: Preset(
        name=PresetName.EXTREME,
        anatomy_variability=1.5,
        imaging_variability=1.5,
        lstv_probability=0.25,
        image_shape_px=(280, 156),
        sweep_length_mm=(150.0, 220.0),
        sweep_speed_mm_s=(12.0, 30.0),
        sweep_length_jitter_mm=5.0,
        sweep_start_caudal_mm=(30.0, 100.0),
        serpentine_probability=0.5,
        settle_s=0.8,
        transit_speed_mm_s=80.0,
        pose_rates_hz=(100.0, 250.0, 500.0, 1000.0),
        pose_jitter_ms=(0.3, 3.0),
        pose_gaps=(1, 3),
        pose_duplicate_fraction=0.001,
        clock_offset_s=(0.0, 5.0),
        clock_drift_ppm=50.0,
        latency_ms=(50.0, 200.0),
        frame_jitter_ms=4.0,
        scanner_rate_hz=(20.0, 40.0),
        drop_fraction=0.004,
        drop_bursts=(1, 2),
        duplicate_fraction=0.002,
        timestamps_probability=0.4,
        patient_shift_mm=4.0,
    ),
}


def get_preset(name: str) -> Preset:
    """Return the preset called `name`.

    Raises:
        ConfigError: if there is no such preset.
    """
    try:
        return PRESETS[PresetName(name)]
    except ValueError:
        known = ", ".join(p.value for p in PresetName)
        raise ConfigError(f"Unknown preset '{name}'; choose one of: {known}.") from None
