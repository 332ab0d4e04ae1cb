"""A simulated probe over a synthetic subject: continuous poses on the subject's sweep geometry, moves with
positioning noise and patient drift, frames rendered where the probe is, and the truth's sacrum map.

The model (docs/navigation.md says why):
    * Grid units: the subject's sweep plan gives the grid a robot would record (11 sweeps x 15 segments).
      A pose has continuous grid coordinates (u, v): u = row (sweep), v = column (segment), bin centres at
      whole numbers, the scanned area u in [-0.5, rows - 0.5], v in [-0.5, cols - 0.5]. A move adds one
      sweep spacing across (UP: u - 1, DOWN: u + 1) or one segment along (LEFT: v - 1, RIGHT: v + 1) to the
      *current* pose, so errors accumulate as on a robot that moves relative to where it is.
    * Positioning noise: each reached position gets an independent N(0, noise_mm^2) error on X and on Y,
      and the probe's yaw about the skin normal an N(0, noise_deg^2) error (fresh at every move: the robot
      holds the orientation, but not perfectly). A move whose target lies outside the scanned area is
      refused (a bump: the probe stays), and a noisy pose is clipped into the area.
    * Patient motion: the subject drifts `drift_mm` per action in a direction drawn per run; the truth and
      the images move with the patient (renderer coordinates = scan frame less the drift).
    * Frames: like a bin's frames, `frames_per_pose` frames lie along the sweep around the pose, as far
      apart as the scanner's frames were (sweep speed / frame rate); an observation shows one of them,
      drawn, with the gain of the nearest sweep, resized to the agent's image size (pixel-area averaging,
      as `data.resize_frames`).
    * Over the sacrum: `renderer.truth_at(x, y, 0).f_sacrum >= 0.25`, the rule of the truth's sacrum
      bins (`label --from-truth`). Distances to the sacrum use a raster of that fraction (`SacrumMap`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sacrum_data.synth.scene import GOAL_FRACTION, SubjectScene, subject_scene
from sacrum_train.data import resize_frames
from sacrum_train.env import Action
from sacrum_train.errors import TrainConfigError

ROWS, COLS = 11, 15
"""The grid a synthetic subject's sweeps make: 11 sweeps of 15 segments."""
MAP_STEP_MM = 2.0
"""Raster spacing of the sacrum map (X and Y)."""
MAP_MARGIN_MM = 10.0
"""How far the sacrum map reaches beyond the scanned area (room for noise and drift)."""
ROW_STEP = (-1, 1, 0, 0, 0)
COL_STEP = (0, 0, -1, 1, 0)
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ProbeConfig:
    """How the simulated probe moves and what it shows."""

    noise_mm: float = 0.0
    """Positioning noise: SD of the error of each reached position, per axis in the skin plane (mm)."""
    noise_deg: float = 0.0
    """Rotation noise: SD of the probe's yaw error about the skin normal at each reached pose (degrees)."""
    drift_mm: float = 0.0
    """Patient motion: how far the subject drifts per action (mm), in a direction drawn per run."""
    frames_per_pose: int = 5
    """Frames around a pose along the sweep, like a bin's frames; an observation shows one, drawn."""
    image_size: tuple[int, int] | None = (64, 64)
    """(height, width) of the frames an agent sees; None keeps the renderer's size (the preset's)."""

    def __post_init__(self) -> None:
        problems = [
            f"{name} must be >= 0, not {getattr(self, name)}"
            for name in ("noise_mm", "noise_deg", "drift_mm")
            if not getattr(self, name) >= 0.0
        ]
        if self.frames_per_pose < 1:
            problems.append(f"frames_per_pose must be >= 1, not {self.frames_per_pose}")
        if self.image_size is not None and min(self.image_size) < 1:
            problems.append(f"image_size must be positive, not {self.image_size}")
        if problems:
            raise TrainConfigError("Bad probe settings: " + "; ".join(problems) + ".")


@dataclass(frozen=True)
class ProbeGeometry:
    """The grid of a subject's sweep plan in the scan frame (mm): where rows and columns lie."""

    x_row0_mm: float
    """X of row 0's nominal sweep line."""
    row_step_mm: float
    """X change of one row down (signed: one sweep spacing towards the last sweep)."""
    y_col0_mm: float
    """Y of column 0's centre (the caudal end, where the first sweep starts)."""
    col_step_mm: float
    """Y change of one column right (one segment, signed)."""
    rows: int = ROWS
    cols: int = COLS

    @classmethod
    def from_scene(cls, scene: SubjectScene) -> ProbeGeometry:
        """The grid of the scene's sweeps: rows one sweep spacing apart, the mean sweep cut in 15."""
        plan = scene.plan
        rows = plan.n_sweeps
        direction = 1.0 if plan.x_mm[-1] >= plan.x_mm[0] else -1.0
        row_step = direction * scene.preset.sweep_spacing_mm
        low = float(np.minimum(plan.y_start_mm, plan.y_end_mm).mean())
        high = float(np.maximum(plan.y_start_mm, plan.y_end_mm).mean())
        sign = 1.0 if plan.y_end_mm[0] >= plan.y_start_mm[0] else -1.0
        col_step = sign * (high - low) / COLS
        first = low if sign > 0 else high
        x0 = float(plan.x_mm.mean()) - 0.5 * (rows - 1) * row_step
        return cls(x0, row_step, first + 0.5 * col_step, col_step, rows, COLS)

    def to_mm(self, u: float, v: float) -> tuple[float, float]:
        """Scan-frame (X, Y) of grid coordinates (u, v)."""
        return self.x_row0_mm + u * self.row_step_mm, self.y_col0_mm + v * self.col_step_mm

    def to_grid(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        """Grid coordinates (u, v) of a scan-frame position."""
        return (x_mm - self.x_row0_mm) / self.row_step_mm, (y_mm - self.y_col0_mm) / self.col_step_mm

    def inside(self, u: float, v: float) -> bool:
        """Whether (u, v) lies in the scanned area (a tolerance of 1e-9 for rounding)."""
        eps = 1e-9
        return -0.5 - eps <= u <= self.rows - 0.5 + eps and -0.5 - eps <= v <= self.cols - 0.5 + eps

    def clip(self, u: float, v: float) -> tuple[float, float]:
        """(u, v) clipped into the scanned area."""
        return min(max(u, -0.5), self.rows - 0.5), min(max(v, -0.5), self.cols - 0.5)

    def bin_of(self, x_mm: float, y_mm: float) -> tuple[int, int]:
        """The (row, col) bin a scan-frame position lies in (the nearest one outside the area)."""
        u, v = self.clip(*self.to_grid(x_mm, y_mm))
        return min(math.floor(u + 0.5), self.rows - 1), min(math.floor(v + 0.5), self.cols - 1)

    def area_mm(self) -> tuple[float, float, float, float]:
        """(x_low, x_high, y_low, y_high) of the scanned area in the scan frame."""
        xs = sorted(self.to_mm(u, 0.0)[0] for u in (-0.5, self.rows - 0.5))
        ys = sorted(self.to_mm(0.0, v)[1] for v in (-0.5, self.cols - 0.5))
        return xs[0], xs[1], ys[0], ys[1]


@dataclass(frozen=True)
class SacrumMap:
    """The truth's sacrum fraction on a raster over the scanned area, in the patient frame."""

    x_mm: FloatArray
    """Raster X, increasing (nx,)."""
    y_mm: FloatArray
    """Raster Y, increasing (ny,)."""
    f_sacrum: FloatArray
    """`truth_at(x, y, 0).f_sacrum` at the raster points (ny, nx)."""

    @classmethod
    def from_scene(
        cls, scene: SubjectScene, geometry: ProbeGeometry, step_mm: float = MAP_STEP_MM
    ) -> SacrumMap:
        """Sample the truth over the area and a margin (a few thousand `truth_at` calls)."""
        x0, x1, y0, y1 = geometry.area_mm()
        xs = np.arange(x0 - MAP_MARGIN_MM, x1 + MAP_MARGIN_MM + step_mm / 2, step_mm)
        ys = np.arange(y0 - MAP_MARGIN_MM, y1 + MAP_MARGIN_MM + step_mm / 2, step_mm)
        truth = scene.renderer.truth_at
        f = np.array([[truth(float(x), float(y), 0.0).f_sacrum for x in xs] for y in ys])
        return cls(xs, ys, f)

    def fraction(self, x_mm: npt.ArrayLike, y_mm: npt.ArrayLike) -> FloatArray:
        """Bilinear sacrum fraction at patient-frame points (broadcast shapes; clamped at the edges)."""
        fx = np.clip((np.asarray(x_mm, np.float64) - self.x_mm[0]) / (self.x_mm[1] - self.x_mm[0]), 0, None)
        fy = np.clip((np.asarray(y_mm, np.float64) - self.y_mm[0]) / (self.y_mm[1] - self.y_mm[0]), 0, None)
        fx, fy = np.broadcast_arrays(
            np.minimum(fx, len(self.x_mm) - 1.0), np.minimum(fy, len(self.y_mm) - 1.0)
        )
        ix = np.minimum(fx.astype(np.intp), len(self.x_mm) - 2)
        iy = np.minimum(fy.astype(np.intp), len(self.y_mm) - 2)
        ax, ay = fx - ix, fy - iy
        f = self.f_sacrum
        top = f[iy, ix] * (1 - ax) + f[iy, ix + 1] * ax
        bottom = f[iy + 1, ix] * (1 - ax) + f[iy + 1, ix + 1] * ax
        return np.asarray(top * (1 - ay) + bottom * ay, dtype=np.float64)


@dataclass
class ProbeState:
    """Where one simulated probe is: its pose in the scan frame and how far the patient has moved."""

    x_mm: float
    y_mm: float
    yaw_rad: float = 0.0
    shift_x_mm: float = 0.0
    """Patient displacement (scan frame); renderer coordinates are the pose less it."""
    shift_y_mm: float = 0.0
    drift_angle_rad: float = 0.0
    """Direction of the patient's drift."""

    @property
    def patient_xy(self) -> tuple[float, float]:
        """The probe centre in the patient (renderer) frame."""
        return self.x_mm - self.shift_x_mm, self.y_mm - self.shift_y_mm


class ProbeSubject:
    """One synthetic subject for the simulated probe: its scene, grid geometry and sacrum map."""

    def __init__(self, scene: SubjectScene, index: int, subject_id: str | None = None) -> None:
        """Args:
        scene: the subject (`sacrum_data.synth.scene.subject_scene`).
        index: its index in the cohort (0 = S01).
        subject_id: its id (default S01, S02, ...).
        """
        self.scene = scene
        self.index = index
        self.subject_id = subject_id or f"S{index + 1:02d}"
        self.geometry = ProbeGeometry.from_scene(scene)
        self.sacrum = SacrumMap.from_scene(scene, self.geometry)

    def __deepcopy__(self, memo: dict[int, object]) -> ProbeSubject:
        # Immutable by convention; gymnasium deep-copies env kwargs, which would copy the renderer.
        return self

    @classmethod
    def draw(cls, preset: str, seed: int, index: int) -> ProbeSubject:
        """Subject `index` of `sacrum-data synth --preset P --seed S`."""
        return cls(subject_scene(preset, seed, index), index)

    def f_sacrum(self, state: ProbeState) -> float:
        """The truth's sacrum fraction under the probe (yaw 0, as the truth's bins are defined)."""
        x, y = state.patient_xy
        return float(self.scene.renderer.truth_at(x, y, 0.0).f_sacrum)

    def over_sacrum(self, state: ProbeState) -> bool:
        """Whether the probe lies over the sacrum as the truth defines a sacrum bin."""
        return self.f_sacrum(state) >= GOAL_FRACTION

    def moves_to_sacrum(self, state: ProbeState) -> int:
        """The fewest moves from the pose to a pose over the sacrum (by the map), on the lattice of poses
        its moves reach inside the area: the grid's Manhattan bin distance, the grid moved to the probe.
        rows + cols when no pose of the lattice is over the sacrum."""
        g = self.geometry
        u, v = g.to_grid(state.x_mm, state.y_mm)
        i = np.arange(math.ceil(-0.5 - u - 1e-9), math.floor(g.rows - 0.5 - u + 1e-9) + 1)
        j = np.arange(math.ceil(-0.5 - v - 1e-9), math.floor(g.cols - 0.5 - v + 1e-9) + 1)
        px, py = state.patient_xy
        f = self.sacrum.fraction(px + i[None, :] * g.row_step_mm, py + j[:, None] * g.col_step_mm)
        over = f >= GOAL_FRACTION
        if not over.any():
            return g.rows + g.cols
        return int((np.abs(i)[None, :] + np.abs(j)[:, None])[over].min())

    def render(
        self, state: ProbeState, slot: int, frame_key: int, config: ProbeConfig
    ) -> npt.NDArray[np.uint8]:
        """One of the frames around the pose (uint8 [H, W] at `config.image_size`).

        Args:
            slot: which of the `frames_per_pose` frames along the sweep (0 = the most caudal).
            frame_key: selects the frame's fresh noise (deterministic with the subject).
        """
        plan = self.scene.plan
        row, _ = self.geometry.bin_of(state.x_mm, state.y_mm)
        spacing = float(plan.speed_mm_s[row]) / self.scene.scanner_rate_hz
        offset = (slot - 0.5 * (config.frames_per_pose - 1)) * spacing
        x, y = state.patient_xy
        image, _ = self.scene.renderer.render(
            x,
            y + offset,
            state.yaw_rad,
            gain_db=float(self.scene.gain_per_sweep_db[row]),
            frame_key=frame_key,
        )
        if config.image_size is None:
            return image
        return resize_frames(image, config.image_size)


def move_probe(
    subject: ProbeSubject, state: ProbeState, action: int, config: ProbeConfig, noise: FloatArray
) -> bool:
    """Apply one action to `state` in place; True when the move was refused at the area's border.

    Args:
        action: an `Action`; STOP leaves the pose as it is (the patient still drifts).
        noise: three standard normal draws (X, Y, yaw) for this move, scaled here by the config.
    """
    g = subject.geometry
    bumped = False
    if action != Action.STOP:
        u, v = g.to_grid(state.x_mm, state.y_mm)
        target = (u + ROW_STEP[action], v + COL_STEP[action])
        if g.inside(*target):
            x, y = g.to_mm(*target)
            u, v = g.clip(*g.to_grid(x + config.noise_mm * noise[0], y + config.noise_mm * noise[1]))
            state.x_mm, state.y_mm = g.to_mm(u, v)
            state.yaw_rad = math.radians(config.noise_deg) * float(noise[2])
        else:
            bumped = True
    state.shift_x_mm += config.drift_mm * math.cos(state.drift_angle_rad)
    state.shift_y_mm += config.drift_mm * math.sin(state.drift_angle_rad)
    return bumped


def oracle_action(subject: ProbeSubject, state: ProbeState) -> int:
    """The truth's move: STOP over the sacrum, else the move with the fewest moves left to the sacrum
    (ties: the larger sacrum fraction at the target; moves out of the area never)."""
    if subject.over_sacrum(state):
        return int(Action.STOP)
    g = subject.geometry
    u, v = g.to_grid(state.x_mm, state.y_mm)
    best: tuple[float, float, int] | None = None
    for action in (Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT):
        target = (u + ROW_STEP[action], v + COL_STEP[action])
        if not g.inside(*target):
            continue
        x, y = g.to_mm(*target)
        there = ProbeState(x, y, 0.0, state.shift_x_mm, state.shift_y_mm)
        key = (float(subject.moves_to_sacrum(there)), -subject.f_sacrum(there), int(action))
        best = key if best is None or key < best else best
    assert best is not None  # a grid of 11 x 15 always has a neighbour inside
    return best[2]
