"""A synthetic subject as `sacrum-data synth` draws it, before anything is rendered or written.

`draw_session` is the one place where a subject's random streams are drawn: `synthesize_subject` writes
what it draws, and `subject_scene` hands the same subject to tools that render it at poses of their own
(the benchmarks, the off-grid navigation of `sacrum-train navigate`) without writing anything.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

import numpy as np

from sacrum_data.records import Float64Array
from sacrum_data.synth.anatomy import Anatomy, build_anatomy
from sacrum_data.synth.frame_truth import FrameTruth
from sacrum_data.synth.grabber import GrabbedFrames, GrabberClock, draw_grabber_clock, simulate_grabber
from sacrum_data.synth.imaging import ImagingParams, draw_imaging
from sacrum_data.synth.presets import Preset, PresetName, get_preset
from sacrum_data.synth.render import Renderer
from sacrum_data.synth.robot import RobotSetup, draw_robot_setup
from sacrum_data.synth.subject_params import draw_subject
from sacrum_data.synth.trajectory import SweepPlan, Trajectory, build_trajectory, draw_sweep_plan
from sacrum_data.synth.truth import GOAL_FRACTION

__all__ = [
    "GOAL_FRACTION",
    "FrameTruth",
    "Preset",
    "PresetName",
    "Renderer",
    "SubjectScene",
    "SubjectSession",
    "SweepPlan",
    "draw_session",
    "get_preset",
    "session_renderer",
    "subject_renderer",
    "subject_scene",
]

N_SWEEPS = 11
EPOCH_2025 = int(dt.datetime(2025, 1, 6, tzinfo=dt.UTC).timestamp())


@dataclass(frozen=True)
class SubjectSession:
    """Everything drawn for one subject before anything is rendered."""

    anatomy: Anatomy
    imaging: ImagingParams
    trajectory: Trajectory
    setup: RobotSetup
    clock: GrabberClock
    frames: GrabbedFrames
    epoch_ns: int
    has_timestamps: bool
    render_seed: int
    gain_per_sweep_db: Float64Array


def draw_session(seed: int, index: int, preset: Preset) -> SubjectSession:
    """Draw the subject, the scanner settings, the robot's scan and the grabber's clock.

    Subject `index` of a cohort of seed `seed`: the same arguments give the same subject, whatever the
    cohort's size.
    """
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, index]).spawn(7)]
    params = draw_subject(
        streams[0],
        variability=preset.anatomy_variability,
        lstv_probability=preset.lstv_probability,
        signatures=preset.signatures,
    )
    imaging = draw_imaging(streams[1], variability=preset.imaging_variability)
    trajectory = build_trajectory(draw_sweep_plan(streams[2], preset, n_sweeps=N_SWEEPS), preset)
    setup = draw_robot_setup(streams[3], preset, N_SWEEPS)
    clock = draw_grabber_clock(streams[4], preset, trajectory.duration_s)
    frames = simulate_grabber(streams[4], clock, preset)
    extra = streams[5]
    epoch_s = EPOCH_2025 + int(extra.integers(0, 300)) * 86400 + int(extra.integers(8 * 3600, 17 * 3600))
    return SubjectSession(
        anatomy=build_anatomy(params),
        imaging=imaging,
        trajectory=trajectory,
        setup=setup,
        clock=clock,
        frames=frames,
        epoch_ns=epoch_s * 10**9 + int(extra.integers(0, 10**9)),
        has_timestamps=bool(extra.random() < preset.timestamps_probability),
        render_seed=int(extra.integers(0, 2**31)),
        gain_per_sweep_db=extra.normal(0.0, 1.0 * preset.imaging_variability, N_SWEEPS),
    )


def session_renderer(session: SubjectSession, preset: Preset) -> Renderer:
    """The renderer of a drawn subject, with the noise fields its recordings were rendered with."""
    return Renderer(
        session.anatomy, session.imaging, seed=session.render_seed, shape_px=preset.image_shape_px
    )


@dataclass(frozen=True)
class SubjectScene:
    """One subject of a synthetic cohort, ready to be rendered at any probe pose.

    Coordinates are the patient frame of the renderer (mm; X lateral, Y along the spine, + cranial), which
    is the scan frame of `plan` while the patient has not moved.
    """

    preset: Preset
    renderer: Renderer
    plan: SweepPlan
    """The sweeps as the robot planned them, in acquisition order (grid row i = sweep i)."""
    gain_per_sweep_db: Float64Array
    """The gain change of each sweep's frames (n_sweeps,)."""
    scanner_rate_hz: float
    """Images per second of the subject's scanner: frames lie speed / rate apart along a sweep."""


def subject_scene(preset: Preset | str, seed: int, index: int) -> SubjectScene:
    """Subject `index` (0 = S01) of `sacrum-data synth --preset P --seed S`, drawn exactly as it draws it.

    Raises:
        ConfigError: an unknown preset name.
    """
    chosen = get_preset(preset) if isinstance(preset, str) else preset
    session = draw_session(seed, index, chosen)
    return SubjectScene(
        preset=chosen,
        renderer=session_renderer(session, chosen),
        plan=session.trajectory.plan,
        gain_per_sweep_db=session.gain_per_sweep_db,
        scanner_rate_hz=session.clock.scanner_rate_hz,
    )


def subject_renderer(preset: Preset | str, seed: int, index: int) -> tuple[Renderer, SweepPlan]:
    """Subject `index` of a cohort drawn as `sacrum-data synth` draws it: its renderer and sweep plan."""
    scene = subject_scene(preset, seed, index)
    return scene.renderer, scene.plan
