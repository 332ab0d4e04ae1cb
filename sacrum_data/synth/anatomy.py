"""Synthetic lower-back anatomy: one subject's parameters and their height maps over the back plane.

Patient frame (mm): X lateral (0 = nominal midline), Y cranio-caudal (+ cranial, 0 = top of S1),
depth below the skin (+ down). In a posterior view the first bony surface is all ultrasound can see,
so bone is stored as 2.5-D height fields ("depth of the first bony hit") on 0.5 mm texels; the
renderer samples them once per scanline (research note us-simulator.md, sections 2.2 and 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]

TEXEL_MM = 0.5
X_RANGE_MM = (-135.0, 135.0)
Y_RANGE_MM = (-145.0, 215.0)
NO_BONE_FILL_MM = 1.0e4  # finite stand-in for "no bone" in the interpolation stack
LEVEL_NONE = -1
LEVEL_SACRUM = 0
_LEVEL_NAMES = {LEVEL_SACRUM: "S", 1: "L1", 2: "L2", 3: "L3", 4: "L4", 5: "L5"}
# Lamina depth relative to L3 at 40 deg lordosis: Kawchuk's MRI spinous-process depths, L1..L5, S1.
_LORDOSIS_PROFILE_MM = (-4.6, -4.4, 0.0, 6.0, 9.3, 11.0)
# Free bone ends curve down over this radius; a jump of more than _STEP_MM between texels is an end.
_EDGE_RADIUS_MM = 3.5
_STEP_MM = 3.0


class BoneKind(IntEnum):
    """Kind of the first bony surface under a texel (an IntEnum so that it fits a uint8 map)."""

    NONE = 0
    LUMBAR = 1
    SACRUM = 2
    ILIUM = 3


class LstvKind(StrEnum):
    """Lumbosacral transitional vertebra variant."""

    NONE = "none"
    SACRALISED_L5 = "sacralised_L5"
    LUMBARISED_S1 = "lumbarised_S1"


class Sex(StrEnum):
    """Sex of a synthetic subject (drives fat distribution, sacrum width, lordosis, LSTV odds)."""

    FEMALE = "female"
    MALE = "male"


def name_level(level: int) -> str:
    """Return the name of a vertebral level code: 'L1'..'L5', 'S' or 'none'."""
    return _LEVEL_NAMES.get(level, "none")


@dataclass(frozen=True)
class SubjectParams:
    """Every anatomical parameter of one synthetic subject; JSON-ready via `dataclasses.asdict`.

    Attributes:
        anatomy_seed: seed of the subject's fine structure (bone roughness, reflectivity, fat).
        sex: 'female' or 'male'.
        age_years: age; older muscle is brighter (fatty infiltration).
        bmi: body-mass index, kg/m^2; drives fat and so every depth (~1 mm per unit).
        dermis_mm: dermis thickness (bright top line).
        fat_mm: subcutaneous fat at the L3 midline.
        fat_lateral_gain: fat multiplier far laterally (flanks).
        gluteal_fat_gain: extra fat fraction over the buttocks (caudal).
        muscle_cover_mm: muscle from the fascia down to the L3 lamina.
        muscle_echo_db: muscle echogenicity offset.
        fibre_angle_deg: obliquity of the muscle striation in the long-axis view.
        spine_offset_mm: lateral offset of the spine from X = 0 at Y = 0.
        spine_angle_deg: angle of the spine to the Y axis (+ = drifts to +X cranially).
        scoliosis_mm: amplitude of a sinusoidal lateral curve.
        scoliosis_wavelength_mm: wavelength of that curve.
        scoliosis_phase_rad: phase of that curve at Y = 0.
        pitch_l5_mm: cranio-caudal length of the L5 segment (vertebra plus disc).
        pitch_l4_mm: same for L4.
        pitch_l3_mm: same for L3.
        pitch_l2_mm: same for L2.
        pitch_l1_mm: same for L1.
        lordosis_deg: L1-S1 lordosis (prone); scales the caudal deepening of the laminae.
        lamina_slope_mm: depth change along one lamina (the saw-tooth height).
        window_fraction: interlaminar window length as a fraction of the segment pitch.
        spinous_height_mm: how far the spinous-process tip stands above the lamina.
        transverse_extra_mm: transverse processes lie this much deeper than the lamina.
        complex_gap_mm: the posterior complex lies this much below the lamina's deep end.
        anterior_gap_mm: the anterior complex lies this much below the posterior complex.
        sacrum_length_mm: length of the dorsal sacrum from the top of S1.
        sacrum_half_width_mm: half-width of the sacrum at S1.
        sacrum_inclination_deg: slope of the sacral plate to the skin (deepest at S1).
        foramina_visibility: 0..1, how deep and dark the posterior foramina gaps are.
        lstv: lumbosacral transitional vertebra: 'none', 'sacralised_L5' or 'lumbarised_S1'.
        psis_offset_mm: lateral distance of the PSIS from the spine axis.
        psis_y_mm: Y of the PSIS (about the S2 level).
        iliac_crest_level: level of the crest top (4.0 = centre of L4, 5.0 = centre of L5).
        ilium_cover_mm: soft tissue below the fat over the PSIS.
        ilium_slope: deepening of the gluteal surface of the ilium per mm lateral.
        ilium_caudal_slope: deepening of the ilium per mm caudal of the PSIS level.
        ilium_reflectivity: echo strength of the ilium relative to the sacrum.
        roughness_mm: amplitude of the bone-surface roughness.
        back_radius_mm: transverse radius of the convex back.
        lumbar_concavity_mm: depth of the lumbar hollow of the skin surface.
        buttock_bulge_mm: height of the buttocks above the sacral skin.
        cleft_depth_mm: depth of the natal cleft below the probe bridging it.
        indentation_mm: how far a pressed probe sinks into the tissue (coupling margin).
    """

    anatomy_seed: int
    sex: str
    age_years: float
    bmi: float
    dermis_mm: float
    fat_mm: float
    fat_lateral_gain: float
    gluteal_fat_gain: float
    muscle_cover_mm: float
    muscle_echo_db: float
    fibre_angle_deg: float
    spine_offset_mm: float
    spine_angle_deg: float
    scoliosis_mm: float
    scoliosis_wavelength_mm: float
    scoliosis_phase_rad: float
    pitch_l5_mm: float
    pitch_l4_mm: float
    pitch_l3_mm: float
    pitch_l2_mm: float
    pitch_l1_mm: float
    lordosis_deg: float
    lamina_slope_mm: float
    window_fraction: float
    spinous_height_mm: float
    transverse_extra_mm: float
    complex_gap_mm: float
    anterior_gap_mm: float
    sacrum_length_mm: float
    sacrum_half_width_mm: float
    sacrum_inclination_deg: float
    foramina_visibility: float
    lstv: str
    psis_offset_mm: float
    psis_y_mm: float
    iliac_crest_level: float
    ilium_cover_mm: float
    ilium_slope: float
    ilium_caudal_slope: float
    ilium_reflectivity: float
    roughness_mm: float
    back_radius_mm: float
    lumbar_concavity_mm: float
    buttock_bulge_mm: float
    cleft_depth_mm: float
    indentation_mm: float

    def pitches_mm(self) -> tuple[float, float, float, float, float]:
        """Segment pitches from L5 (caudal) to L1 (cranial)."""
        return (self.pitch_l5_mm, self.pitch_l4_mm, self.pitch_l3_mm, self.pitch_l2_mm, self.pitch_l1_mm)


class _Draw:
    """Draws scalars whose spread is scaled by the variability knob."""

    def __init__(self, rng: np.random.Generator, variability: float) -> None:
        self.rng = rng
        self.v = variability

    def normal(self, mean: float, sd: float, lo: float = -math.inf, hi: float = math.inf) -> float:
        return float(np.clip(mean + self.v * sd * self.rng.standard_normal(), lo, hi))

    def uniform(self, lo: float, hi: float) -> float:
        half = 0.5 * (hi - lo) * self.v
        return float(self.rng.uniform(0.5 * (lo + hi) - half, 0.5 * (lo + hi) + half))


def draw_subject(rng: np.random.Generator, *, variability: float, lstv_probability: float) -> SubjectParams:
    """Draw one subject from the cohort distributions of section 3.2 of the research note.

    Args:
        rng: the generator to draw from (the only source of randomness).
        variability: scales every sigma and range around the typical values (0.3 easy, 1 paper, 1.5 hard).
        lstv_probability: probability of a lumbosacral transitional vertebra (men 1.3x, women 0.7x).

    Returns:
        The subject's parameters.
    """
    d = _Draw(rng, variability)
    female = bool(rng.random() < 0.5)
    bmi = d.normal(24.0, 3.5, 17.0, 40.0)
    lstv_p = lstv_probability * (0.7 if female else 1.3)
    lstv = LstvKind.NONE
    if rng.random() < lstv_p:
        lstv = LstvKind.SACRALISED_L5 if rng.random() < 0.5 else LstvKind.LUMBARISED_S1
    pitch = d.normal(36.0, 2.0, 30.0, 42.0)
    pitches = [float(np.clip(pitch + d.normal(0.0, 1.0), 28.0, 44.0)) for _ in range(5)]
    age = d.uniform(22.0, 60.0)
    return SubjectParams(
        anatomy_seed=int(rng.integers(0, 2**31 - 1)),
        sex=str(Sex.FEMALE if female else Sex.MALE),
        age_years=age,
        bmi=bmi,
        dermis_mm=d.uniform(1.5, 3.0),
        fat_mm=max(2.0, 4.0 + 1.0 * (bmi - 18.0) + d.normal(0.0, 3.0)),
        fat_lateral_gain=d.uniform(1.2, 1.6),
        gluteal_fat_gain=max(0.0, d.uniform(0.2, 0.6) + (0.2 if female else 0.0)),
        muscle_cover_mm=d.uniform(20.0, 33.0) + (0.0 if female else 2.0),
        muscle_echo_db=d.normal(0.05 * (age - 40.0), 2.0, -6.0, 6.0),
        fibre_angle_deg=d.uniform(0.0, 15.0),
        spine_offset_mm=d.normal(0.0, 8.0, -20.0 * max(1.0, variability), 20.0 * max(1.0, variability)),
        spine_angle_deg=d.normal(0.0, 2.0, -8.0, 8.0),
        scoliosis_mm=min(abs(d.normal(0.0, 4.0)), 10.0 * max(1.0, variability)),
        scoliosis_wavelength_mm=d.uniform(250.0, 400.0),
        scoliosis_phase_rad=float(rng.uniform(0.0, 2.0 * math.pi)),
        pitch_l5_mm=pitches[0],
        pitch_l4_mm=pitches[1],
        pitch_l3_mm=pitches[2],
        pitch_l2_mm=pitches[3],
        pitch_l1_mm=pitches[4],
        lordosis_deg=d.normal(44.0 if female else 38.0, 8.0, 10.0, 70.0),
        lamina_slope_mm=d.uniform(8.0, 13.0),
        window_fraction=d.normal(0.25, 0.05, 0.12, 0.4),
        spinous_height_mm=d.uniform(8.0, 14.0),
        transverse_extra_mm=d.uniform(15.0, 24.0),
        complex_gap_mm=d.uniform(4.0, 8.0),
        anterior_gap_mm=d.uniform(14.0, 20.0),
        sacrum_length_mm=d.uniform(80.0, 100.0),
        sacrum_half_width_mm=d.uniform(38.0, 48.0) + (1.5 if female else -1.5),
        sacrum_inclination_deg=max(0.0, d.uniform(5.0, 25.0)),
        foramina_visibility=float(np.clip(d.uniform(0.5, 1.0), 0.0, 1.0)),
        lstv=str(lstv),
        psis_offset_mm=d.uniform(28.0, 40.0),
        psis_y_mm=d.normal(-22.0, 5.0),
        iliac_crest_level=d.normal(4.0, 0.5, 3.0, 5.5),
        ilium_cover_mm=d.uniform(8.0, 18.0),
        ilium_slope=d.uniform(0.3, 0.5),
        ilium_caudal_slope=d.uniform(-0.1, 0.3),
        ilium_reflectivity=d.normal(0.9, 0.12, 0.5, 1.2),
        roughness_mm=d.uniform(0.05, 0.25),
        back_radius_mm=d.uniform(150.0, 300.0),
        lumbar_concavity_mm=d.uniform(5.0, 20.0),
        buttock_bulge_mm=d.uniform(20.0, 45.0) + 0.8 * (bmi - 24.0) + (6.0 if female else 0.0),
        cleft_depth_mm=max(1.0, d.uniform(4.0, 12.0) + 0.3 * (bmi - 24.0)),
        indentation_mm=float(np.clip(d.uniform(2.0, 5.0) + 0.1 * (bmi - 24.0), 1.0, 7.0)),
    )


class MapSample(NamedTuple):
    """Map values at a set of points (each array has the shape of the query points)."""

    bone_depth_mm: F32
    cos_incidence: F32
    reflectivity: F32
    deep_depth_mm: F32
    dermis_mm: F32
    fat_mm: F32
    septum_mm: F32
    cleft_depth_mm: F32
    skin_height_mm: F32
    bone_kind: npt.NDArray[np.uint8]
    level: npt.NDArray[np.int8]


# Channel order of Anatomy.stack (the float maps of MapSample, in order).
STACK_CHANNELS = MapSample._fields[:9]


@dataclass(frozen=True, eq=False)
class Anatomy:
    """One subject's maps over the back plane; texel (i, j) sits at (origin_x + j*t, origin_y + i*t).

    Attributes:
        params: the subject's parameters.
        origin_x_mm: X of texel column 0.
        origin_y_mm: Y of texel row 0.
        texel_mm: texel size.
        bone_depth_mm: (H, W) depth of the first bony surface, np.inf where there is none.
        bone_kind: (H, W) BoneKind of that surface.
        level: (H, W) vertebral level code (1..5 = L1..L5, 0 = sacrum, -1 = none); lumbar codes also
            cover the soft gaps of the spine band (windows, between transverse processes).
        cos_incidence: (H, W) cosine between the bone normal and the beam (1 where there is no bone).
        reflectivity: (H, W) echo strength of the bone surface (foramina, roughness, ilium factor).
        deep_depth_mm: (H, W) depth of the posterior complex seen through windows, np.inf elsewhere.
        dermis_mm: (H, W) dermis thickness.
        fat_mm: (H, W) subcutaneous fat thickness (the fascia lies at dermis + fat).
        septum_mm: (H, W) depth of the intermuscular septum.
        cleft_depth_mm: (H, W) depth of the skin below a probe bridging the natal cleft.
        skin_map_mm: (H, W) elevation of the (bridged) back surface above the table.
        stack: (H, W, 9) float32 copy of the float maps in STACK_CHANNELS order, np.inf replaced by
            NO_BONE_FILL_MM, for one-gather bilinear sampling.
    """

    params: SubjectParams
    origin_x_mm: float
    origin_y_mm: float
    texel_mm: float
    bone_depth_mm: F32
    bone_kind: npt.NDArray[np.uint8]
    level: npt.NDArray[np.int8]
    cos_incidence: F32
    reflectivity: F32
    deep_depth_mm: F32
    dermis_mm: F32
    fat_mm: F32
    septum_mm: F32
    cleft_depth_mm: F32
    skin_map_mm: F32
    stack: F32

    def skin_height_mm(self, x_mm: npt.ArrayLike, y_mm: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Elevation of the back surface above the table where a probe rests on it (cleft bridged).

        Convex across, with the lumbar hollow and the buttock bulge caudally; the robot's z follows it.

        Args:
            x_mm: X of the points, any shape.
            y_mm: Y of the points, the same shape.

        Returns:
            Elevations (float64, the points' shape), bilinear between texels.
        """
        x = np.asarray(x_mm, dtype=np.float64)
        y = np.asarray(y_mm, dtype=np.float64)
        h, w = self.skin_map_mm.shape
        fx = np.clip((x - self.origin_x_mm) / self.texel_mm, 0.0, w - 1.001)
        fy = np.clip((y - self.origin_y_mm) / self.texel_mm, 0.0, h - 1.001)
        ix, iy = fx.astype(np.intp), fy.astype(np.intp)
        ax, ay = fx - ix, fy - iy
        m = self.skin_map_mm
        top = m[iy, ix] * (1.0 - ax) + m[iy, ix + 1] * ax
        bottom = m[iy + 1, ix] * (1.0 - ax) + m[iy + 1, ix + 1] * ax
        return np.asarray(top * (1.0 - ay) + bottom * ay, dtype=np.float64)

    def sample(self, x_mm: npt.ArrayLike, y_mm: npt.ArrayLike) -> MapSample:
        """Sample every map at points (bilinear; nearest for kinds, levels and at bone edges).

        Args:
            x_mm: X of the points, any shape.
            y_mm: Y of the points, the same shape.

        Returns:
            The map values, each with the points' shape; bone depths are np.inf where there is no bone.
        """
        x = np.asarray(x_mm, dtype=np.float32)
        y = np.asarray(y_mm, dtype=np.float32)
        h, w = self.bone_kind.shape
        fx = np.clip((x.ravel() - self.origin_x_mm) / self.texel_mm, 0.0, w - 1.001)
        fy = np.clip((y.ravel() - self.origin_y_mm) / self.texel_mm, 0.0, h - 1.001)
        ix = fx.astype(np.intp)
        iy = fy.astype(np.intp)
        ax = (fx - ix)[:, None]
        ay = (fy - iy)[:, None]
        flat = self.stack.reshape(h * w, -1)
        i00 = iy * w + ix
        c00, c01, c10, c11 = flat[i00], flat[i00 + 1], flat[i00 + w], flat[i00 + w + 1]
        vals = (c00 * (1 - ax) + c01 * ax) * (1 - ay) + (c10 * (1 - ax) + c11 * ax) * ay
        nearest = (iy + (ay[:, 0] > 0.5)) * w + ix + (ax[:, 0] > 0.5)
        # A texel next to "no bone" would blend with the fill value: take the nearest texel there.
        for ch in (0, 3):
            edge = np.maximum(np.maximum(c00[:, ch], c01[:, ch]), np.maximum(c10[:, ch], c11[:, ch]))
            edge_pts = edge >= NO_BONE_FILL_MM
            vals[edge_pts, ch] = flat[nearest[edge_pts], ch]
            vals[vals[:, ch] >= 0.5 * NO_BONE_FILL_MM, ch] = np.inf
        out = [vals[:, c].reshape(x.shape).astype(np.float32) for c in range(vals.shape[1])]
        kind = self.bone_kind.reshape(-1)[nearest].reshape(x.shape)
        level = self.level.reshape(-1)[nearest].reshape(x.shape)
        return MapSample._make([*out, kind, level])


def build_anatomy(params: SubjectParams) -> Anatomy:
    """Build the maps of one subject (about 50-100 ms).

    Args:
        params: the subject's parameters.

    Returns:
        The subject's anatomy.
    """
    rng = np.random.default_rng(params.anatomy_seed)
    grid = _make_grid(params, X_RANGE_MM, Y_RANGE_MM, TEXEL_MM)
    soft = _make_soft_tissue(params, grid, rng)
    bones = _make_bones(params, grid)
    bone_depth = soft.dermis_mm + soft.fat_mm + bones.depth_below_fascia_mm
    bone_depth += _smooth_noise(rng, bone_depth.shape, 4, params.roughness_mm)
    bone_depth = _smooth_bone(bone_depth, TEXEL_MM)
    deep = soft.dermis_mm + soft.fat_mm + bones.deep_below_fascia_mm
    cos_inc = _incidence_cosine(bone_depth, TEXEL_MM)
    refl = bones.reflectivity * np.exp(_smooth_noise(rng, bone_depth.shape, 5, 0.3))
    skin = _make_skin_surface(params, grid)
    maps = {
        "bone_depth_mm": bone_depth.astype(np.float32),
        "cos_incidence": cos_inc,
        "reflectivity": np.clip(refl, 0.05, 2.0).astype(np.float32),
        "deep_depth_mm": deep.astype(np.float32),
        "dermis_mm": soft.dermis_mm,
        "fat_mm": soft.fat_mm,
        "septum_mm": soft.septum_mm,
        "cleft_depth_mm": soft.cleft_depth_mm,
        "skin_height_mm": skin,
    }
    stack = np.stack([maps[c] for c in STACK_CHANNELS], axis=-1)
    stack[~np.isfinite(stack)] = NO_BONE_FILL_MM
    return Anatomy(
        params=params,
        origin_x_mm=X_RANGE_MM[0],
        origin_y_mm=Y_RANGE_MM[0],
        texel_mm=TEXEL_MM,
        bone_depth_mm=maps["bone_depth_mm"],
        bone_kind=bones.kind,
        level=bones.level,
        cos_incidence=cos_inc,
        reflectivity=maps["reflectivity"],
        deep_depth_mm=maps["deep_depth_mm"],
        dermis_mm=soft.dermis_mm,
        fat_mm=soft.fat_mm,
        septum_mm=soft.septum_mm,
        cleft_depth_mm=soft.cleft_depth_mm,
        skin_map_mm=skin,
        stack=np.ascontiguousarray(stack, dtype=np.float32),
    )


def _smooth_bone(depth: F32, texel_mm: float) -> F32:
    """Round the bone surfaces over ~0.5 mm and bend every free bone end down (a bull-nose edge).

    A bone plate does not end in a vertical cliff: its edge curves away from the beam over a couple of
    mm, so its echo dims (steep incidence) and its shadow wall follows the curve. Free ends are texels
    next to "no bone" or on the shallow side of a step of more than _STEP_MM to a neighbour.
    """
    bone = np.isfinite(depth)
    filled = np.where(bone, depth, np.float32(0.0)).astype(np.float32)
    weight = cv2.GaussianBlur(bone.astype(np.float32), (5, 5), 1.0)
    smooth = cv2.GaussianBlur(filled, (5, 5), 1.0) / np.maximum(weight, np.float32(1e-3))
    out = np.where(bone, smooth, np.float32(0.0)).astype(np.float32)
    deep = cv2.dilate(np.where(bone, depth, np.float32(1e4)).astype(np.float32), np.ones((3, 3), np.uint8))
    free = (~bone) | (deep > out + _STEP_MM)
    dist_mm = cv2.distanceTransform((~free).astype(np.uint8), cv2.DIST_L2, 5) * texel_mm
    s = np.clip(dist_mm - 0.5 * texel_mm, 0.0, _EDGE_RADIUS_MM) / _EDGE_RADIUS_MM
    out += np.float32(_EDGE_RADIUS_MM) * (1.0 - np.sqrt(1.0 - (1.0 - s) ** 2)).astype(np.float32)
    out[~bone] = np.inf
    return out.astype(np.float32)


def _incidence_cosine(depth: F32, texel_mm: float) -> F32:
    """Cosine of the angle between the surface normal of a depth field and the vertical beam."""
    filled = np.where(np.isfinite(depth), depth, np.float32(200.0)).astype(np.float32)
    gy, gx = np.gradient(filled, texel_mm)
    cos = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
    cos[~np.isfinite(depth)] = 1.0
    return np.asarray(cos, dtype=np.float32)


# ---------------------------------------------------------------------------------------------------
# Shape builders. Bone depths are built "below the fascia" (dermis + fat added by build_anatomy), so
# thicker fat (BMI, buttocks, flanks) pushes every bone deeper, as Ravi et al. and Kawchuk report.


class _Grid(NamedTuple):
    x: F32  # (1, W) X of the texel columns
    y: F32  # (H, 1) Y of the texel rows
    dx: F32  # (H, W) X relative to the spine axis
    adx: F32  # (H, W) |dx|
    y0: float
    texel: float

    def rows(self, y_lo: float, y_hi: float) -> slice:
        """Row slice covering Y in [y_lo, y_hi), clipped to the map."""
        n = self.y.shape[0]
        r0 = int(np.clip(math.floor((y_lo - self.y0) / self.texel), 0, n))
        r1 = int(np.clip(math.ceil((y_hi - self.y0) / self.texel), 0, n))
        return slice(r0, r1)


class _SoftTissue(NamedTuple):
    dermis_mm: F32
    fat_mm: F32
    septum_mm: F32
    cleft_depth_mm: F32


class _Bones(NamedTuple):
    depth_below_fascia_mm: F32
    deep_below_fascia_mm: F32
    kind: npt.NDArray[np.uint8]
    level: npt.NDArray[np.int8]
    reflectivity: F32


def _smoothstep(x: npt.NDArray[np.floating] | float) -> F32:
    t = np.clip(x, 0.0, 1.0)
    return np.asarray(t * t * (3.0 - 2.0 * t), dtype=np.float32)


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, ...], cell: int, amplitude: float) -> F32:
    """Smooth zero-mean noise of roughly `amplitude` standard deviation, correlated over `cell` texels."""
    h, w = shape[0], shape[1]
    coarse = rng.standard_normal((h // cell + 3, w // cell + 3)).astype(np.float32)
    fine = cv2.resize(coarse, (w + 3 * cell, h + 3 * cell), interpolation=cv2.INTER_CUBIC)
    return (fine[cell : cell + h, cell : cell + w] * np.float32(amplitude / 0.8)).astype(np.float32)


def _make_grid(
    params: SubjectParams, xr: tuple[float, float], yr: tuple[float, float], texel: float
) -> _Grid:
    x = np.arange(xr[0], xr[1] + 0.5 * texel, texel, dtype=np.float32)[None, :]
    y = np.arange(yr[0], yr[1] + 0.5 * texel, texel, dtype=np.float32)[:, None]
    axis = (
        params.spine_offset_mm
        + math.tan(math.radians(params.spine_angle_deg)) * y
        + params.scoliosis_mm
        * (np.sin(2 * math.pi * y / params.scoliosis_wavelength_mm + params.scoliosis_phase_rad))
    )
    dx = (x - axis).astype(np.float32)
    return _Grid(x, y, dx, np.abs(dx), float(yr[0]), texel)


def _level_bounds(params: SubjectParams) -> list[tuple[int, float, float]]:
    """(level, y_lo, y_hi) from L5 (caudal, starting at Y = 0) to L1."""
    out, lo = [], 0.0
    for i, pitch in enumerate(params.pitches_mm()):
        out.append((5 - i, lo, lo + pitch))
        lo += pitch
    return out


def _muscle_cover(params: SubjectParams, y: F32) -> F32:
    """Depth of the lamina mid-line below the fascia along Y: deeper caudally with lordosis."""
    bounds = _level_bounds(params)
    centres = [-12.0] + [0.5 * (lo + hi) for _, lo, hi in bounds]
    profile = [_LORDOSIS_PROFILE_MM[5]] + [_LORDOSIS_PROFILE_MM[lv - 1] for lv, _, _ in bounds]
    scale = params.lordosis_deg / 40.0
    offs = np.interp(y, centres, profile).astype(np.float32)
    return (params.muscle_cover_mm + scale * offs).astype(np.float32)


def _make_soft_tissue(params: SubjectParams, g: _Grid, rng: np.random.Generator) -> _SoftTissue:
    """Dermis, subcutaneous fat (thicker laterally and over the buttocks), septum, natal cleft."""
    shape = g.dx.shape
    dermis = params.dermis_mm * (1.0 + _smooth_noise(rng, shape, 40, 0.1))
    lateral = 1.0 + (params.fat_lateral_gain - 1.0) * _smoothstep(g.adx / 110.0)
    buttock = 1.0 / (1.0 + np.exp((g.y + 35.0) / 12.0))
    gluteal = 1.0 + params.gluteal_fat_gain * buttock * (0.4 + 0.6 * _smoothstep(g.adx / 60.0))
    fat = params.fat_mm * lateral * gluteal * (1.0 + _smooth_noise(rng, shape, 60, 0.08))
    septum = dermis + fat + 0.45 * params.muscle_cover_mm + _smooth_noise(rng, shape, 50, 3.0)
    cleft_top = -0.55 * params.sacrum_length_mm
    width = 3.0 + 0.15 * max(0.0, params.bmi - 18.0)
    cleft = params.cleft_depth_mm * _smoothstep((cleft_top - g.y) / 25.0) * np.exp(-((g.dx / width) ** 2))
    f32 = np.float32
    return _SoftTissue(dermis.astype(f32), fat.astype(f32), septum.astype(f32), cleft.astype(f32))


def _make_skin_surface(params: SubjectParams, g: _Grid) -> F32:
    """Back surface elevation above the table (mm): convex across, lumbar hollow, buttocks."""
    r = params.back_radius_mm
    across = r - np.sqrt(np.maximum(r * r - g.x * g.x, 1.0))
    hollow = params.lumbar_concavity_mm * np.exp(-(((g.y - 90.0) / 55.0) ** 2))
    bulge_y = 1.0 / (1.0 + np.exp((g.y + 55.0) / 28.0))
    # The buttocks bulge either side of the sacrum; the midline over the sacrum stays flat.
    bulge_x = _smoothstep((np.abs(g.x) - 5.0) / 45.0) * (
        0.6 + 0.4 * np.exp(-(((np.abs(g.x) - 60.0) / 50.0) ** 2))
    )
    return np.asarray(200.0 - across - hollow + params.buttock_bulge_mm * bulge_y * bulge_x, dtype=np.float32)


def _make_bones(params: SubjectParams, g: _Grid) -> _Bones:
    """First bony hit below the fascia over the whole map: lumbar levels, sacrum, ilium."""
    shape = g.dx.shape
    inf = np.float32(np.inf)
    lumbar = np.full(shape, inf, np.float32)
    sacrum = np.full(shape, inf, np.float32)
    ilium = np.full(shape, inf, np.float32)
    deep = np.full(shape, inf, np.float32)
    level = np.full(shape, LEVEL_NONE, np.int8)
    refl = np.ones(shape, np.float32)
    for lv, lo, hi in _level_bounds(params):
        rows = g.rows(lo, hi)
        lumbar[rows], deep[rows] = _lumbar_level(params, g, rows, lv, lo, hi)
        level[rows][g.adx[rows] < 50.0] = lv
    sac_rows = g.rows(-params.sacrum_length_mm, 0.0)
    sacrum[sac_rows], sac_deep, refl[sac_rows] = _sacrum_plate(params, g, sac_rows)
    deep[sac_rows] = np.minimum(deep[sac_rows], sac_deep)
    il_rows = g.rows(Y_RANGE_MM[0], 100.0)
    ilium[il_rows] = _ilium_plate(params, g, il_rows)
    depth = np.minimum(np.minimum(lumbar, sacrum), ilium)
    kind = np.zeros(shape, np.uint8)
    kind[np.isfinite(lumbar) & (lumbar <= depth)] = BoneKind.LUMBAR
    kind[np.isfinite(sacrum) & (sacrum <= depth)] = BoneKind.SACRUM
    kind[np.isfinite(ilium) & (ilium <= depth)] = BoneKind.ILIUM
    level[kind == BoneKind.SACRUM] = LEVEL_SACRUM
    level[kind == BoneKind.ILIUM] = LEVEL_NONE
    refl[kind == BoneKind.ILIUM] *= params.ilium_reflectivity
    # Beyond the first bony hit the deep complex is invisible; keep it only in the gaps.
    deep[np.isfinite(depth) & (depth < deep)] = inf
    return _Bones(depth, deep, kind, level, refl)


def _lumbar_level(
    params: SubjectParams, g: _Grid, rows: slice, lv: int, lo: float, hi: float
) -> tuple[F32, F32]:
    """Lamina saw-tooth, articular pillar, spinous process and transverse process of one level."""
    y = g.y[rows]
    adx, dx = g.adx[rows], g.dx[rows]
    t = (y - lo) / (hi - lo)  # 0 at the caudal end of the segment
    cover = _muscle_cover(params, y)
    w = params.window_fraction
    slope = params.lamina_slope_mm
    sacralised = lv == 5 and params.lstv == LstvKind.SACRALISED_L5
    inf = np.float32(np.inf)
    if sacralised:
        s1 = _muscle_cover(params, np.zeros((1, 1), np.float32)) + 2.0
        plate = s1 - 0.04 * y + 0.1 * adx
        lam = np.where(adx < 26.0, plate, inf)
    else:
        # Thick shallow caudal edge, sloping and steepening cranially: the saw-tooth / horse head.
        tooth = cover + slope * (np.clip((t - w) / (1.0 - w), 0.0, 1.0) ** 1.15 - 0.5) + 0.1 * adx
        lam = np.where((adx < 18.0) & (t >= w), tooth, inf)
        # One rounded hump per level, a V-shaped notch (the facet joint) where two levels meet.
        edge = np.minimum(t, 1.0 - t)
        hump = cover + 1.0 - 5.5 * np.maximum(np.sin(np.pi * t), 0.0) + 0.12 * (adx - 14.0)
        hump = hump + 5.0 * np.exp(-((edge / 0.05) ** 2)) + 6.0 * _smoothstep((adx - 24.0) / 3.0)
        lam = np.minimum(lam, np.where((adx >= 14.0) & (adx < 27.0), hump, inf))
    # A convex cap: round along the spine (vertical at its ends), parabolic across it.
    along = np.clip(np.abs(t - 0.6) / 0.32, 0.0, 1.0)
    cap = cover - params.spinous_height_mm + 10.0 * (1.0 - np.sqrt(1.0 - along**2)) + 0.45 * dx * dx
    lam = np.minimum(lam, np.where((adx < 5.0) & (t > 0.28) & (t < 0.92), cap, inf))
    tp_len = (16.0, 20.0, 22.0, 20.0, 15.0)[lv - 1] + (6.0 if sacralised else 0.0)
    tp_half = (8.0 if lv == 5 else 6.0) * (1.5 if sacralised else 1.0)
    yc = lo + 0.55 * (hi - lo)
    tp = cover + params.transverse_extra_mm + 0.1 * (adx - 24.0) + 3.0 * ((y - yc) / tp_half) ** 2
    tp = tp + 8.0 * _smoothstep((adx - (20.0 + tp_len)) / 4.0)
    in_tp = (adx >= 24.0) & (adx < 24.0 + tp_len) & (np.abs(y - yc) < tp_half)
    lam = np.minimum(lam, np.where(in_tp, tp, inf))
    window = (adx < 14.0) & (t < w) & (not sacralised)
    deep = np.where(window, cover + 0.5 * slope + params.complex_gap_mm, inf)
    return lam.astype(np.float32), deep.astype(np.float32)


def _sacrum_plate(params: SubjectParams, g: _Grid, rows: slice) -> tuple[F32, F32, F32]:
    """Dorsal sacrum: inclined plate, median crest, foramina, S1 top edge, optional lumbarised S1."""
    y = g.y[rows]
    adx = g.adx[rows]
    length = params.sacrum_length_mm
    yr = -y  # distance below the top of S1
    hw = params.sacrum_half_width_mm - (params.sacrum_half_width_mm - 14.0) * (yr / length) ** 1.1
    s1 = _muscle_cover(params, np.zeros((1, 1), np.float32)) + 2.0
    m = s1 - math.tan(math.radians(params.sacrum_inclination_deg)) * yr
    m = np.maximum(m, 4.0) + 0.002 * adx * adx + 7.0 * _smoothstep((adx - (hw - 7.0)) / 7.0)
    crest = (
        3.5 * (0.5 + 0.5 * np.cos(2.0 * np.pi * yr / (length / 5.0))) * np.clip(1 - (adx / 4.5) ** 2, 0, 1)
    )
    m = m - crest + 8.0 * _smoothstep((yr - (length - 12.0)) / 12.0)
    if params.lstv != LstvKind.SACRALISED_L5:
        m = m + 7.0 * np.clip(1.0 - yr / 4.0, 0.0, 1.0) ** 2
    refl = np.ones(m.shape, np.float32)
    vis = params.foramina_visibility
    scale = params.sacrum_half_width_mm / 42.0
    for fy, fx, rad in ((0.17, 22.0, 4.5), (0.33, 17.0, 3.8), (0.48, 15.0, 3.4), (0.62, 13.0, 3.0)):
        r2 = ((adx - fx * scale) ** 2 + (yr - fy * length) ** 2) / (rad * rad)
        bowl = np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))
        m = m + 11.0 * vis * bowl
        refl *= 1.0 - 0.9 * vis * np.minimum(1.0, 3.0 * bowl)
    deep = np.full(m.shape, np.inf, np.float32)
    if params.lstv == LstvKind.LUMBARISED_S1:
        s1_len = 0.3 * length
        gap = params.window_fraction * params.pitch_l5_mm * 0.7
        tooth = params.lamina_slope_mm * (0.5 - (yr - 0.0) / (s1_len - gap))
        m = np.where(yr < s1_len - gap, m + tooth, m)
        in_gap = (yr >= s1_len - gap) & (yr < s1_len) & (adx < 14.0)
        deep = np.where(in_gap, m + params.complex_gap_mm, deep)
        m = np.where(in_gap, np.inf, m)
    m = np.where(adx < hw, m, np.inf)
    return m.astype(np.float32), deep.astype(np.float32), refl


def _ilium_plate(params: SubjectParams, g: _Grid, rows: slice) -> F32:
    """Posterior ilium: PSIS, gluteal surface deepening laterally, iliac crest running cranio-laterally."""
    y = g.y[rows]
    a = g.adx[rows]
    po, py = params.psis_offset_mm, params.psis_y_mm
    bounds = _level_bounds(params)
    crest_level = params.iliac_crest_level
    lv_lo = min(5, max(1, math.floor(crest_level)))
    centre = {lv: 0.5 * (lo + hi) for lv, lo, hi in bounds}
    # Level codes grow cranially downwards (L5=5 caudal), so interpolate between the two centres.
    frac = crest_level - lv_lo
    y_top = centre[lv_lo] + frac * (centre[min(5, lv_lo + 1)] - centre[lv_lo]) if lv_lo < 5 else centre[5]
    y_top -= (crest_level - 5.0) * params.pitch_l5_mm if crest_level > 5.0 else 0.0
    x_top = po + 65.0  # the crest reaches its top (the intercristal level) far laterally
    crest = py + (y_top - py) * _smoothstep((a - po + 5.0) / (x_top - po)) - 0.1 * np.maximum(a - x_top, 0.0)
    caudal = py - 35.0 - 0.6 * np.maximum(a - po, 0.0)
    length = params.sacrum_length_mm
    yr = np.clip(-y, 0.0, length)
    hw_sac = params.sacrum_half_width_mm - (params.sacrum_half_width_mm - 14.0) * (yr / length) ** 1.1
    x_si = np.where(y < 0.0, hw_sac - 3.0, po)
    m = params.ilium_cover_mm + np.where(a >= po, params.ilium_slope * (a - po), 0.9 * (po - a))
    m = m - 4.0 * np.exp(-((a - po) ** 2 + (y - py) ** 2) / (2.0 * 7.0**2))
    m = m + params.ilium_caudal_slope * np.maximum(0.0, (py - 15.0) - y)
    m = m + 12.0 * _smoothstep((y - (crest - 10.0)) / 10.0) + 10.0 * _smoothstep((caudal + 10.0 - y) / 10.0)
    inside = (a > x_si) & (y < crest) & (y > caudal)
    return np.where(inside, m, np.inf).astype(np.float32)
