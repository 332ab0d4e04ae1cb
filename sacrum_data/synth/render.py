"""Fast para-sagittal B-mode renderer over a synthetic anatomy, with per-frame ground truth.

Each image column is one scanline with one (X, Y) on the back, so the anatomy maps are sampled once
per scanline and the depth profiles are built by broadcasting (research note us-simulator.md, 2.2):
tissue echogenicity x shadow x attenuation/TGC multiplies patient-anchored complex speckle, coherent
specular lines (skin, fascia, bone, deep complexes, reverberation ghosts) are added, the point-spread
function is two separable Gaussian blurs of the real and imaginary parts, and the envelope is
log-compressed. About 2-4 ms for a 280 x 156 image on one core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from sacrum_data.synth.anatomy import (
    LEVEL_NONE,
    Anatomy,
    BoneKind,
    MapSample,
    name_level,
)
from sacrum_data.synth.speckle import AnchoredSpeckle, FreshNoisePool, TissueTextures, between_columns

F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]
_LN10_20 = math.log(10.0) / 20.0
_VISIBLE_MARGIN_MM = 3.0
_VISIBLE_COS = 0.3
_DIFFUSE_BONE = 0.08  # share of the bone echo scattered diffusely (cos^1.5) rather than specularly


@dataclass(frozen=True)
class ImagingParams:
    """Scanner and coupling settings of one subject's session; JSON-ready via `dataclasses.asdict`.

    Attributes:
        gain_db: overall gain offset.
        dynamic_range_db: log-compression dynamic range.
        display_gamma: exponent of the grey map (>1 darker mid-tones).
        muscle_grey: displayed grey (0..1) of plain muscle at 0 dB gain, after the grey map.
        centre_frequency_mhz: transmit centre frequency.
        attenuation_db_cm_mhz: muscle attenuation.
        fat_attenuation_db_cm_mhz: subcutaneous fat attenuation.
        tgc_mismatch_db_cm_mhz: TGC slope minus the muscle attenuation it should compensate.
        noise_floor_db: electronic noise before TGC, relative to muscle speckle.
        psf_lateral_mm: lateral Gaussian sigma of the point-spread function.
        psf_axial_mm: axial Gaussian sigma of the point-spread function.
        focus_depth_mm: transmit focus depth.
        focus_gain_db: extra brightness at the focus.
        fat_echo_db: fat echogenicity relative to muscle.
        dermis_echo_db: dermis echogenicity relative to muscle.
        bone_echo_db: bone surface echo relative to muscle speckle.
        specular_power: exponent p of the cos(incidence)^p falloff of bone echoes.
        reverberation_gain: amplitude of the bone ghost at twice its depth.
        clutter_gain: near-field haze per 10 mm of fat.
        coupling_quality: 0..1; below 0.92 dry-gel patches without contact appear, more the lower it is.
        cleft_coupling: fraction of the natal-cleft gap filled by gel.
        sheet_spacing_mm: elevational spacing of independent speckle sheets.
        fresh_noise_fraction: share of the speckle amplitude redrawn every frame.
        ring_spacing_mm: period of the ring-down lines of an uncoupled probe.
    """

    gain_db: float
    dynamic_range_db: float
    display_gamma: float
    muscle_grey: float
    centre_frequency_mhz: float
    attenuation_db_cm_mhz: float
    fat_attenuation_db_cm_mhz: float
    tgc_mismatch_db_cm_mhz: float
    noise_floor_db: float
    psf_lateral_mm: float
    psf_axial_mm: float
    focus_depth_mm: float
    focus_gain_db: float
    fat_echo_db: float
    dermis_echo_db: float
    bone_echo_db: float
    specular_power: float
    reverberation_gain: float
    clutter_gain: float
    coupling_quality: float
    cleft_coupling: float
    sheet_spacing_mm: float
    fresh_noise_fraction: float
    ring_spacing_mm: float


def draw_imaging(rng: np.random.Generator, *, variability: float) -> ImagingParams:
    """Draw one subject's imaging settings (section 3.2 of the research note).

    Args:
        rng: the generator to draw from.
        variability: scales every sigma and range around the typical values.

    Returns:
        The imaging settings.
    """
    v = variability

    def uni(lo: float, hi: float, clip_lo: float = -math.inf, clip_hi: float = math.inf) -> float:
        c, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * v
        return float(np.clip(rng.uniform(c - half, c + half), clip_lo, clip_hi))

    freq = uni(4.5, 6.0, 3.5, 7.0)
    return ImagingParams(
        gain_db=float(v * 3.0 * rng.standard_normal()),
        dynamic_range_db=uni(50.0, 65.0, 40.0, 75.0),
        display_gamma=uni(0.85, 1.15, 0.7, 1.3),
        muscle_grey=uni(0.17, 0.27, 0.12, 0.35),
        centre_frequency_mhz=freq,
        attenuation_db_cm_mhz=uni(0.5, 0.7, 0.35, 0.9),
        fat_attenuation_db_cm_mhz=uni(0.6, 0.9, 0.45, 1.1),
        tgc_mismatch_db_cm_mhz=uni(-0.16, -0.02),
        noise_floor_db=uni(-60.0, -45.0, -70.0, -38.0),
        psf_lateral_mm=uni(0.35, 0.6, 0.25, 0.75) * 5.25 / freq,
        psf_axial_mm=uni(0.2, 0.3, 0.15, 0.4) * 5.25 / freq,
        focus_depth_mm=uni(25.0, 50.0, 15.0, 60.0),
        focus_gain_db=uni(0.0, 3.0, 0.0, 5.0),
        fat_echo_db=uni(-11.0, -5.0, -15.0, -2.0),
        dermis_echo_db=uni(6.0, 10.0, 3.0, 13.0),
        bone_echo_db=uni(38.0, 46.0, 32.0, 52.0),
        specular_power=uni(5.0, 14.0, 3.0, 18.0),
        reverberation_gain=uni(0.05, 0.3, 0.0, 0.45),
        clutter_gain=uni(0.05, 0.35, 0.0, 0.5),
        coupling_quality=float(np.clip(1.0 - v * rng.uniform(0.0, 0.3), 0.4, 1.0)),
        cleft_coupling=uni(0.3, 0.8, 0.0, 1.0),
        sheet_spacing_mm=uni(0.8, 1.2, 0.6, 1.3),
        fresh_noise_fraction=uni(0.1, 0.2, 0.05, 0.2),
        ring_spacing_mm=uni(1.5, 3.0, 1.0, 4.0),
    )


class FrameTruth(NamedTuple):
    """Ground truth of one frame: fractions of the aperture's scanlines (research note, 3.3).

    A scanline shows a bone when it is in contact, the bone lies above depth - 3 mm and
    cos(incidence) > 0.3. `level` names what lies under the probe centre.
    """

    f_sacrum: float
    f_lumbar: float
    f_ilium: float
    f_bone: float
    f_contact: float
    level: str


class _Profiles(NamedTuple):
    """Depth profiles, each (rows, 1) float32 over the image rows."""

    gain: F32  # TGC minus muscle attenuation (linear amplitude), with the blur normalisation
    fat_gain: F32  # gain times the extra fat attenuation exp(k * d), applied down to the fat bottom
    noise_power: F32  # power of the electronic noise after TGC
    skin: F32  # coherent skin-entry line
    clutter: F32  # near-field haze profile
    ring: F32  # ring-down lines of an uncoupled scanline
    haze: F32  # depth profile of the unshadowed clutter haze
    leak: F32  # echo that reaches into acoustic shadows (multipath, side lobes), growing with depth


class Renderer:
    """Renders B-mode frames and their ground truth for one subject.

    Args:
        anatomy: the subject's maps.
        imaging: the subject's scanner and coupling settings.
        seed: seed of every noise field (speckle, textures, dry-gel patches).
        shape_px: (rows, columns) of the image; rows span depth 0..depth_mm, columns the aperture.
        depth_mm: imaging depth.
        aperture_mm: probe aperture (L8-3: 39 mm).
    """

    def __init__(
        self,
        anatomy: Anatomy,
        imaging: ImagingParams,
        *,
        seed: int,
        shape_px: tuple[int, int],
        depth_mm: float = 70.0,
        aperture_mm: float = 39.0,
    ) -> None:
        rows, cols = shape_px
        self.anatomy = anatomy
        self.imaging = imaging
        self.seed = seed
        self.shape_px = (rows, cols)
        self.depth_mm = depth_mm
        self.aperture_mm = aperture_mm
        self._dz = depth_mm / (rows - 1)
        self._du = aperture_mm / (cols - 1)
        self._u = np.linspace(-0.5 * aperture_mm, 0.5 * aperture_mm, cols)
        self._u_ext = np.append(self._u, 0.0)  # scanlines plus the probe centre
        self._u32 = self._u.astype(np.float32)
        self._inv_uu = 1.0 / float(self._u @ self._u)
        edge = (2.0 * self._u / aperture_mm) ** 2
        self._edge_relief = (0.6 * anatomy.params.indentation_mm * edge).astype(np.float32)
        self._depth = np.linspace(0.0, depth_mm, rows, dtype=np.float32)[:, None]
        self._col_index = np.arange(cols)
        p = anatomy.params
        obese = float(np.clip((p.bmi - 25.0) / 10.0, 0.0, 1.0))
        self._sigma_px = (
            imaging.psf_lateral_mm * (1.0 + 0.3 * obese) / self._du,
            imaging.psf_axial_mm * (1.0 + 0.3 * obese) / self._dz,
        )
        rng = np.random.default_rng([seed, p.anatomy_seed, 0x7E7])
        self._speckle = AnchoredSpeckle(seed, n_rows=rows, sheet_spacing_mm=imaging.sheet_spacing_mm)
        self._fresh = FreshNoisePool(seed, self.shape_px)
        self._in_air: U8 | None = None
        self._textures = TissueTextures(
            rng,
            rows=rows,
            dz_mm=self._dz,
            du_mm=self._du,
            fibre_angle_deg=p.fibre_angle_deg,
            muscle_echo_db=p.muscle_echo_db,
            fat_echo_db=imaging.fat_echo_db,
        )
        self._prof = _make_profiles(imaging, self._depth, self._sigma_px)
        widen = ((self._depth[:, 0] - imaging.focus_depth_mm) / 18.0) ** 2
        self._widen = np.clip(widen / 2.0, 0.0, 1.0).astype(np.float32)[:, None]
        # The dry-gel patches draw from their own stream, so texture changes do not move them.
        gel_rng = np.random.default_rng([seed, p.anatomy_seed, 0x6E1])
        self._near = _nearest_stack(anatomy, gel_rng, imaging.coupling_quality)
        self._lut = np.clip(255.0 * (np.arange(256) / 255.0) ** imaging.display_gamma + 0.5, 0, 255)
        self._lut = self._lut.astype(np.uint8)
        self._pad = 2 * (math.ceil(6.0 / self._dz) + 1)  # spare rows around the line buffers
        self._offsets: dict[tuple[float, float], npt.NDArray[np.intp]] = {}

    @property
    def row_depths_mm(self) -> F32:
        """Depth of each image row, (rows,)."""
        return self._depth[:, 0]

    def scanlines(self, x_mm: float, y_mm: float, yaw_rad: float) -> tuple[npt.NDArray[np.float64], ...]:
        """Patient (X, Y) of each image column, two (columns,) arrays."""
        return x_mm + self._u * math.sin(yaw_rad), y_mm + self._u * math.cos(yaw_rad)

    def truth_at(self, x_mm: float, y_mm: float, yaw_rad: float, *, contact: float = 1.0) -> FrameTruth:
        """Ground truth of the frame at a pose, without rendering it (tens of microseconds).

        Args:
            x_mm: probe centre X.
            y_mm: probe centre Y.
            yaw_rad: probe yaw; the long axis points along (sin yaw, cos yaw).
            contact: 1 pressed on the skin, 0 in the air, in between lifting or descending.

        Returns:
            The frame's truth.
        """
        near = self._sample_nearest(x_mm, y_mm, yaw_rad)
        return self._truth(near, self._coupling(near, contact))

    def render(
        self,
        x_mm: float,
        y_mm: float,
        yaw_rad: float,
        *,
        contact: float = 1.0,
        gain_db: float = 0.0,
        frame_key: int = 0,
    ) -> tuple[U8, FrameTruth]:
        """Render the frame at a pose.

        Args:
            x_mm: probe centre X.
            y_mm: probe centre Y.
            yaw_rad: probe yaw; column 0 lies at u = -aperture/2 (caudal when yaw is 0).
            contact: 1 pressed on the skin (air only where geometry or gel says), 0 in the air (ring-down
                only), in between lifting or descending (the aperture ends lose contact first).
            gain_db: per-sweep gain change, added to the subject's gain.
            frame_key: selects the per-frame fresh noise, deterministically with the seed.

        Returns:
            The (rows, columns) uint8 image and its truth.
        """
        near = self._sample_nearest(x_mm, y_mm, yaw_rad)
        coupling = self._coupling(near, contact)
        if contact <= 0.0 and gain_db == 0.0:
            # In the air the scanner shows the same ring-down whatever lies below: render it once.
            if self._in_air is None:
                self._in_air = self._display(self._log_envelope(x_mm, y_mm, yaw_rad, coupling, 0), 0.0)
            return self._in_air.copy(), self._truth(near, coupling)
        log_env = self._log_envelope(x_mm, y_mm, yaw_rad, coupling, frame_key)
        return self._display(log_env, gain_db), self._truth(near, coupling)

    def echo_db(
        self, x_mm: float, y_mm: float, yaw_rad: float, *, contact: float = 1.0, frame_key: int = 0
    ) -> F32:
        """Echo level in dB re plain muscle (rows, columns) before gain and display mapping.

        The same pipeline as `render` up to the log compression, for calibration and physics checks.
        """
        coupling = self._coupling(self._sample_nearest(x_mm, y_mm, yaw_rad), contact)
        log_env = self._log_envelope(x_mm, y_mm, yaw_rad, coupling, frame_key)
        return np.asarray(log_env * np.float32(20.0 / math.log(10.0)), dtype=np.float32)

    def _log_envelope(self, x_mm: float, y_mm: float, yaw_rad: float, coupling: F32, frame_key: int) -> F32:
        """Natural log of the video-filtered envelope, (rows, columns)."""
        xs, ys = self.scanlines(x_mm, y_mm, yaw_rad)
        smp = self.anatomy.sample(xs, ys)
        s_mm = x_mm * math.sin(yaw_rad) + y_mm * math.cos(yaw_rad)
        # The lattice is read a fraction of a column on where the probe stands between columns: rounding
        # to whole columns made the image slide in steps of 1.65 px at 272 x 258 (a slow start of a
        # sweep showed as a still frame, then a jump), which no scanner's speckle does.
        column = s_mm / self._du - 0.5 * (self.shape_px[1] - 1)
        first_col = math.floor(column)
        lattice = (first_col, column - first_col)
        elev_mm = x_mm * math.cos(yaw_rad) - y_mm * math.sin(yaw_rad)
        re, im = self._field(smp, coupling, lattice, elev_mm, frame_key)
        env = cv2.magnitude(re, im)
        # Scanners low-pass the detected envelope; without it log-compressed nulls form a black net.
        env = cv2.GaussianBlur(env, (0, 0), sigmaX=0.26 / self._du, sigmaY=0.17 / self._dz)
        return np.asarray(cv2.log(np.maximum(env, np.float32(1e-6))), dtype=np.float32)

    def _field(
        self, smp: MapSample, coupling: F32, lattice: tuple[int, float], elev_mm: float, frame_key: int
    ) -> tuple[F32, F32]:
        """Blurred complex echo field (real, imaginary), each (rows, columns), before compression.

        `lattice`: the first lattice column under the image and how far (0-1 of a column) past it.
        """
        prof = self._prof
        fat_bottom = (smp.dermis_mm + smp.fat_mm)[None, :]
        amp = self._tissue(smp, fat_bottom, lattice, elev_mm)
        shadow, coh, ghost = self._reflectors(smp, fat_bottom, lattice, elev_mm)
        # The extra fat loss grows down to the fat bottom and stays constant below: a max (or min) of
        # the two gain profiles, since exp(k d) is monotonic.
        below_fat = prof.gain * np.exp(np.float32(self._fat_k) * fat_bottom)
        gain = (np.maximum if self._fat_k <= 0.0 else np.minimum)(prof.fat_gain, below_fat)
        gain *= coupling[None, :]
        # Clutter from aberration and multiple scattering in fat is not shadowed: obese = less contrast.
        haze = (0.02 * self.imaging.clutter_gain * smp.fat_mm)[None, :] * prof.haze
        amp *= shadow
        amp += haze
        amp *= gain
        coh *= shadow
        coh += ghost
        coh *= gain
        first_col, frac = lattice
        w_re, w_im = (
            between_columns(part, frac, keep_power=True)
            for part in self._speckle.field(first_col, self.shape_px[1] + 1, elev_mm)
        )
        f_re, f_im = self._fresh.frame(frame_key)
        eps = self.imaging.fresh_noise_fraction
        # Fresh speckle (eps * amp) and electronic noise are independent circular Gaussians: one draw
        # with their summed power stands for both.
        fresh = amp * np.float32(eps)
        fresh *= fresh
        fresh += prof.noise_power
        np.sqrt(fresh, out=fresh)
        # Rough bone: the specular echo is partly coherent, partly anchored speckle.
        amp *= np.float32(math.sqrt(1.0 - eps * eps))
        re = (amp + np.float32(0.7) * coh) * w_re
        re += coh
        re += fresh * f_re
        im = (amp + np.float32(0.7) * coh) * w_im
        im += fresh * f_im
        if float(coupling.min()) < 1.0:
            # Ring-down of the uncoupled lens: coherent, evenly spaced bands with no tissue speckle.
            re += prof.ring * (1.0 - coupling)[None, :]
        sx, sy = self._sigma_px
        re = np.asarray(cv2.GaussianBlur(re, (0, 0), sigmaX=sx, sigmaY=sy), np.float32)
        im = np.asarray(cv2.GaussianBlur(im, (0, 0), sigmaX=sx, sigmaY=sy), np.float32)
        return self._widen_beam(re), self._widen_beam(im)

    def _widen_beam(self, part: F32) -> F32:
        """Blend towards a twice-as-wide lateral PSF away from the focus (the beam's depth of field)."""
        sx = self._sigma_px[0]
        ksize = (round(sx * 7.0) | 1, 1)
        # sigma_x * sqrt(3) on top of sigma_x doubles the width; sqrt(2) keeps speckle power.
        wide = cv2.GaussianBlur(part, ksize, sigmaX=sx * math.sqrt(3.0), sigmaY=0.0) * np.float32(
            math.sqrt(2.0)
        )
        return np.asarray(part + self._widen * (wide - part), dtype=np.float32)

    @property
    def _fat_k(self) -> float:
        """Extra fat attenuation (amplitude, per mm of depth in fat), negative."""
        im = self.imaging
        extra = im.fat_attenuation_db_cm_mhz - im.attenuation_db_cm_mhz
        return -2.0 * im.centre_frequency_mhz * extra / 10.0 * _LN10_20

    def _tissue(self, smp: MapSample, fat_bottom: F32, lattice: tuple[int, float], elev_mm: float) -> F32:
        """Diffuse scattering amplitude (rows, columns): dermis, fat with septa, muscle, clutter."""
        d = self._depth
        n, tex = self.shape_px[1], self._textures
        first_col, frac = lattice
        mus = between_columns(tex.columns(tex.muscle, first_col, n + 1, elev_mm, salt=17), frac)
        fat = between_columns(tex.columns(tex.fat, first_col, n + 1, elev_mm, salt=91), frac)
        amp = np.where(d < fat_bottom, fat, mus)
        dermis_amp = np.float32(math.exp(self.imaging.dermis_echo_db * _LN10_20))
        amp = np.where(d < smp.dermis_mm[None, :], dermis_amp, amp)
        haze = self.imaging.clutter_gain * smp.fat_mm / 20.0
        top = self._prof.clutter.shape[0]
        amp[:top] += self._prof.clutter * haze[None, :].astype(np.float32)
        return amp

    def _reflectors(
        self, smp: MapSample, fat_bottom: F32, lattice: tuple[int, float], elev_mm: float
    ) -> tuple[F32, F32, F32]:
        """Shadow transmission, shadowed coherent lines and the unshadowed ghost, each (rows, columns)."""
        im, p = self.imaging, self.anatomy.params
        rows, cols = self.shape_px
        pad = self._pad
        lines = np.zeros((rows + 2 * pad, cols), np.float32)
        # The bone echo and its ghost are not shadowed: they lie at or under the top of the shadow.
        unshadowed = np.zeros_like(lines)
        bone = smp.bone_depth_mm
        bone_amp = math.exp(im.bone_echo_db * _LN10_20)
        aberration = np.exp(-0.45 * _LN10_20 * smp.fat_mm)  # phase aberration in fat: ~0.45 dB/mm
        cos = smp.cos_incidence
        # Specular echoes fall off steeply with the tilt of the surface; the rough cortex also scatters
        # diffusely, so steep flanks and rounded ends stay faintly visible.
        angular = (1.0 - _DIFFUSE_BONE) * cos**im.specular_power + _DIFFUSE_BONE * cos**1.5
        spec = bone_amp * smp.reflectivity * angular * aberration
        dz = self._dz
        first_col, frac = lattice
        mod = between_columns(
            self._textures.columns(self._textures.lines, first_col, cols + 1, elev_mm, salt=5), frac
        )
        # Thin cortical echo, patchy along the surface: sharp top, short fade into the shadow.
        self._splat(unshadowed, pad, bone / dz, spec * mod[2], 0.1 / dz, 0.15 / dz, (0.8 / dz, 0.03))
        self._splat(lines, pad, fat_bottom[0] / dz, 1.8 * mod[0], 0.25 / dz, 0.2 / dz)
        self._splat(lines, pad, smp.septum_mm / dz, 1.2 * mod[1], 0.3 / dz, 0.0)
        # The membranous superficial fascia splits thick fat into two layers.
        membrane = np.clip((smp.fat_mm - 8.0) / 8.0, 0.0, 1.0) * mod[1]
        self._splat(lines, pad, (smp.dermis_mm + 0.45 * smp.fat_mm) / dz, 1.5 * membrane, 0.3 / dz, 0.0)
        post = smp.deep_depth_mm
        ant = post + p.anterior_gap_mm
        deep_amp = 0.12 * bone_amp * aberration
        self._splat(lines, pad, post / dz, 0.6 * deep_amp, 0.4 / dz, 0.3 / dz)
        self._splat(lines, pad, ant / dz, deep_amp, 0.35 / dz, 0.5 / dz)
        ghost_amp = 0.06 * im.reverberation_gain * spec * (2.0 * bone < self.depth_mm)
        self._splat(unshadowed, pad, 2.0 * bone / dz, ghost_amp, 0.7 / dz, 1.2 / dz)
        stop = np.minimum(bone, ant) + 0.2
        # Beam width softens the shadow walls; multipath and side lobes leak a little echo into it
        # (the leak depends on depth only, so it commutes with the lateral blur).
        leak = self._prof.leak
        mask = np.where(self._depth < stop[None, :], np.float32(1.0) - leak, np.float32(0.0))
        sx = max(1.5 * self._sigma_px[0], 1.0 / self._du)
        blurred = cv2.GaussianBlur(mask, (round(sx * 6.0) | 1, 1), sigmaX=sx, sigmaY=0.0)
        shadow = np.asarray(blurred + leak, dtype=np.float32)
        coh = lines[pad : pad + rows] + self._prof.skin
        return shadow, coh, unshadowed[pad : pad + rows]

    def _splat(
        self,
        out: F32,
        pad: int,
        depth_px: npt.ArrayLike,
        amp: npt.ArrayLike,
        sigma_px: float,
        tail_px: float,
        long_tail: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Add one thin line per column: Gaussian rise, optional exponential tail below its depth.

        `long_tail` is (decay in px, relative amplitude) of a second, weaker exponential tail.
        `out` has `pad` spare rows above and below the image; lines reach at most pad // 2 rows.
        """
        rows, half = out.shape[0] - 2 * pad, pad // 2
        offsets = self._kernel_offsets(sigma_px, max(tail_px, 0.75 * long_tail[0]), half)
        dpx = np.asarray(depth_px, dtype=np.float32)
        ok = np.isfinite(dpx) & (dpx > -half) & (dpx < rows + half - 1)
        dpx = np.where(ok, dpx, np.float32(-half))
        idx = np.floor(dpx).astype(np.intp)[None, :] + offsets
        x = idx - dpx[None, :]
        w = np.exp(-((x * np.float32(1.0 / sigma_px)) ** 2))
        if tail_px > 0.0:
            tail = np.exp(x * np.float32(-1.0 / tail_px))
            if long_tail[0] > 0.0:
                tail += np.float32(long_tail[1]) * np.exp(x * np.float32(-1.0 / long_tail[0]))
            w = np.where(x > 0.0, tail, w)
        out[idx + pad, self._col_index] += w * np.where(ok, amp, np.float32(0.0)).astype(np.float32)

    def _kernel_offsets(self, sigma_px: float, tail_px: float, half: int) -> npt.NDArray[np.intp]:
        """Row offsets (K, 1) that cover a line kernel: 2.5 sigma above, 2.5 sigma or 4 tails below."""
        key = (sigma_px, tail_px)
        found = self._offsets.get(key)
        if found is None:
            up = min(half, math.ceil(2.5 * sigma_px) + 1)
            down = min(half, math.ceil(max(2.5 * sigma_px, 4.0 * tail_px)) + 1)
            found = self._offsets[key] = np.arange(-up, down + 1)[:, None]
        return found

    def _display(self, log_env: F32, gain_db: float) -> U8:
        """Log-compressed envelope to uint8 grey through the subject's gain, dynamic range and grey map."""
        dr = self.imaging.dynamic_range_db
        # muscle_grey is the displayed grey of 0 dB, after the grey map.
        floor_db = -(self.imaging.muscle_grey ** (1.0 / self.imaging.display_gamma)) * dr
        scale = 255.0 / dr * 20.0 / math.log(10.0)
        offset = (self.imaging.gain_db + gain_db - floor_db) * 255.0 / dr
        grey = np.clip(log_env * np.float32(scale) + np.float32(offset), 0.0, 255.0).astype(np.uint8)
        return np.asarray(cv2.LUT(grey, self._lut), dtype=np.uint8)

    def _sample_nearest(self, x_mm: float, y_mm: float, yaw_rad: float) -> F32:
        """Truth channels at the scanlines and the probe centre (last row), (columns + 1, 7)."""
        a = self.anatomy
        h, w = a.bone_kind.shape
        inv = 1.0 / a.texel_mm
        # Written with plain ufuncs: truth_at runs for every frame of a cohort, ~20 small-array calls.
        fx = (x_mm - a.origin_x_mm) * inv + 0.5 + self._u_ext * (math.sin(yaw_rad) * inv)
        fy = (y_mm - a.origin_y_mm) * inv + 0.5 + self._u_ext * (math.cos(yaw_rad) * inv)
        ix = np.minimum(np.maximum(fx, 0.0), w - 1.0).astype(np.intp)
        iy = np.minimum(np.maximum(fy, 0.0), h - 1.0).astype(np.intp)
        return np.asarray(self._near[iy * w + ix], dtype=np.float32)

    def _coupling(self, near: F32, contact: float) -> F32:
        """Acoustic coupling of each scanline, 0..1 (section 3.4 of the research note).

        The probe face rests on the best-fit line of the skin under it, pressed `indentation_mm` into
        the highest point; a scanline couples while the face still presses the skin under it. The face
        presses its ends less (tissue bulges around a flat face), so lifting decouples the ends first.
        """
        skin = near[:-1, 4] - near[:-1, 4].mean()
        skin -= self._u32 * (float(self._u32 @ skin) * self._inv_uu)
        cleft = near[:-1, 5] * np.float32(1.0 - self.imaging.cleft_coupling)
        indent = self.anatomy.params.indentation_mm
        press = skin + np.float32(contact * indent - float(skin.max())) - cleft - self._edge_relief
        return np.asarray(np.minimum(np.maximum(press * 2.0, 0.0), 1.0) * near[:-1, 6], dtype=np.float32)

    def _truth(self, near: F32, coupling: F32) -> FrameTruth:
        lines = near[:-1]
        n = float(lines.shape[0])
        touch = coupling > 0.5
        vis = touch & (lines[:, 0] < self.depth_mm - _VISIBLE_MARGIN_MM) & (lines[:, 1] > _VISIBLE_COS)
        counts = np.bincount((lines[:, 2] * vis).astype(np.intp), minlength=4).tolist()
        centre_kind, centre_level = int(near[-1, 2]), int(near[-1, 3])
        if centre_kind == BoneKind.ILIUM:
            level = "ilium"
        else:
            level = name_level(centre_level) if centre_level != LEVEL_NONE else "none"
        return FrameTruth(
            f_sacrum=counts[BoneKind.SACRUM] / n,
            f_lumbar=counts[BoneKind.LUMBAR] / n,
            f_ilium=counts[BoneKind.ILIUM] / n,
            f_bone=(n - counts[BoneKind.NONE]) / n,
            f_contact=int(np.count_nonzero(touch)) / n,
            level=level,
        )


def _blur_power_norm(sigma_px: tuple[float, float]) -> float:
    """1 / sqrt(sum of squared kernel weights): keeps white noise at unit power through the PSF blur."""
    total = 1.0
    for s in sigma_px:
        k = cv2.getGaussianKernel(round(s * 8 + 1) | 1, s, cv2.CV_64F)
        total *= float(np.sum(k * k))
    return 1.0 / math.sqrt(total)


def _make_profiles(im: ImagingParams, depth: F32, sigma_px: tuple[float, float]) -> _Profiles:
    d = depth.astype(np.float64)
    f = im.centre_frequency_mhz
    focus = im.focus_gain_db * np.exp(-(((d - im.focus_depth_mm) / 15.0) ** 2))
    net_db = 2.0 * f * im.tgc_mismatch_db_cm_mhz * d / 10.0 + focus
    tgc_db = 2.0 * f * (im.attenuation_db_cm_mhz + im.tgc_mismatch_db_cm_mhz) * d / 10.0
    norm = _blur_power_norm(sigma_px)
    extra = im.fat_attenuation_db_cm_mhz - im.attenuation_db_cm_mhz
    fat_loss = np.exp(-2.0 * f * extra / 10.0 * _LN10_20 * d)
    noise = np.exp((im.noise_floor_db + tgc_db) * _LN10_20) * norm
    skin = 6.0 * np.exp(-(((d - 0.2) / 0.3) ** 2))
    clutter = np.exp(-d / 8.0)
    clutter = clutter[: int(np.count_nonzero(clutter > 0.01))]
    ring = np.zeros_like(d)
    for k in range(int(32.0 / im.ring_spacing_mm) + 1):
        dk = k * im.ring_spacing_mm
        ring += 60.0 * math.exp(-dk / 6.5) * np.exp(-(((d - dk) / 0.28) ** 2))
    f32 = np.float32
    gain = np.exp(net_db * _LN10_20) * norm
    return _Profiles(
        gain.astype(f32),
        (gain * fat_loss).astype(f32),
        (noise * noise).astype(f32),
        skin.astype(f32),
        clutter.astype(f32),
        ring.astype(f32),
        (0.4 + 1.2 * (d / 70.0) ** 1.5).astype(f32),
        ((0.012 + 0.06 * im.reverberation_gain) * (0.5 + 2.5 * (d / 70.0) ** 3)).astype(f32),
    )


def _nearest_stack(anatomy: Anatomy, rng: np.random.Generator, coupling_quality: float) -> F32:
    """(H*W, 7) float32 of the per-scanline truth channels: bone depth, cos, kind, level, skin, cleft, gel.

    The gel channel is the coupling factor of dry-gel patches (0 dry .. 1 wet), smooth over ~15 mm.
    """
    h, w = anatomy.bone_kind.shape
    coarse = rng.standard_normal((h // 30 + 2, w // 30 + 2)).astype(np.float32)
    z = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    p_dry = 0.05 * max(0.0, 0.92 - coupling_quality)  # well-gelled sessions have no dry patches
    gel = np.ones((h, w), np.float32)
    if p_dry > 0.0:
        thr = float(np.quantile(z, p_dry))
        gel = np.clip((z - thr) / 0.08, 0.0, 1.0).astype(np.float32)
    chans = (
        anatomy.bone_depth_mm,
        anatomy.cos_incidence,
        anatomy.bone_kind.astype(np.float32),
        anatomy.level.astype(np.float32),
        anatomy.skin_map_mm,
        anatomy.cleft_depth_mm,
        gel,
    )
    return np.stack([c.reshape(-1) for c in chans], axis=1).astype(np.float32)
