"""OCTImager: synthetic Telesto-II-class B-scans of the fiber, the tubes and the sample.

Per episode (:meth:`OCTImager.new_episode`): the static sample field and the fiber's body-fixed
texture table are drawn from the rng; the detector-noise bank is drawn once per process from a
fixed seed (one detector). Per frame (:meth:`OCTImager.render`):
three uniforms are drawn (noise-bank row/column offset and a global noise phase, whatever the
ROI), the per-column geometry is computed for the columns rendered, and one fused numba pass
forms E = sample (delayed/shadowed) + fiber + tube + noise and maps |E|² to 8 bits.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ctr_oct_env.oct import kernels as K
from ctr_oct_env.oct.config import FiberConfig, ImagingConfig, ProbePose
from ctr_oct_env.oct.sample import (
    SampleConfig,
    StaticSample,
    build_sample_field,
    preset_sample,
)
from ctr_oct_env.oct.scene import SceneState

__all__ = ["SPECKLE_DB_STD", "Episode", "OCTImager", "fixed_pattern"]

# std of 10·log10 of an exponentially distributed intensity: (10 / ln 10) · π / √6 dB
SPECKLE_DB_STD = 10.0 / math.log(10.0) * math.pi / math.sqrt(6.0)
Roi = tuple[int, int, int, int]
NOISE_BANK_SEED = 20170924  # fixed: the bank is part of the (simulated) instrument
SAMPLE_POOL_SEED = 3  # seeds the pooled samples (index i uses [SAMPLE_POOL_SEED, i])


@dataclass(frozen=True)
class Episode:
    """Per-episode precomputation: the drawn sample and the random banks (read-only)."""

    sample_config: SampleConfig
    sample: StaticSample
    noise_bank: np.ndarray  # (H + M, W + M) complex64, E|n|² = 1
    tex_re: np.ndarray  # (2**TEX_BITS,) float32, fiber/tube body-fixed texture
    tex_im: np.ndarray
    wall_intensity: float  # intrinsic mean intensity of the capillary walls (noise = 1)


def _resampled(z: np.ndarray) -> np.ndarray:
    """(k, ...) complex native samples → (...) complex64 of the row: |·|² the mean of |z_i|²,
    the phase of Σ z_i (the 3:1 box resampling of the sample field, see build_sample_field)."""
    if z.shape[0] == 1:
        return z[0].astype(np.complex64)
    mean = (z.real.astype(np.float64) ** 2 + z.imag.astype(np.float64) ** 2).mean(axis=0)
    tot = z.sum(axis=0)
    mag = np.abs(tot)
    unit = np.where(mag > 0, tot / np.where(mag > 0, mag, 1.0), 1.0)
    return (np.sqrt(mean) * unit).astype(np.complex64)


@functools.lru_cache(maxsize=4)
def _noise_bank(rows: int, cols: int, looks: int = 1) -> np.ndarray:
    """Detector-noise bank (rows, cols) complex64, E|n|² = 1, read-only.

    Drawn once per process from a fixed seed (one detector): frames differ by the random window
    offset and phase that ``render`` draws from the episode's generator, so episodes stay seeded
    and a reset skips ~10 ms of draws. ``looks`` = the axial oversampling: each entry is the
    resampled noise of that many independent native samples (|n|² ~ Gamma(looks, 1/looks)).
    """
    rng = np.random.default_rng(NOISE_BANK_SEED)
    nb = rng.standard_normal((2, looks, rows, cols), dtype=np.float32)
    bank = _resampled((nb[0] + 1j * nb[1]) * np.float32(math.sqrt(0.5)))
    bank.flags.writeable = False
    return bank


def fixed_pattern(config: ImagingConfig) -> np.ndarray:
    """Fixed-pattern power per display row (H,) float32, added to |E|² of every A-scan of every
    frame (noise = 1).

    Fixed-pattern noise: per native row a complex circular Gaussian offset of mean power
    ``fixed_pattern_db`` (drawn once from a fixed seed: it belongs to the instrument), the same
    in every A-scan; the display row shows the mean of its native rows' powers (its
    interference with the detector noise averages out over the row's native samples and is
    left out). Plus the DC / autocorrelation line, ``dc_line_snr_db`` at ``dc_line_row_px``.
    Zeros when both are off.
    """
    h, k = config.height_px, config.axial_oversampling
    rows = np.zeros(h, dtype=np.float64)
    if config.fixed_pattern:
        z = np.random.default_rng([NOISE_BANK_SEED, 1]).standard_normal((2, k, h))
        p = 0.5 * 10.0 ** (config.fixed_pattern_db / 10.0)
        rows = (p * (z[0] ** 2 + z[1] ** 2)).mean(axis=0)
    if config.dc_line:
        rows[config.dc_line_row_px] += 10.0 ** (config.dc_line_snr_db / 10.0)
    out = rows.astype(np.float32)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=96)
def _pooled_sample(imaging: ImagingConfig, sample: SampleConfig, index: int) -> StaticSample:
    """Sample ``index`` of the pool of ``sample`` (deterministic in its arguments, read-only)."""
    static = build_sample_field(imaging, sample, np.random.default_rng([SAMPLE_POOL_SEED, index]))
    static.field.flags.writeable = False
    return static


class OCTImager:
    """Renders B-scans of a :class:`SceneState` seen by a probe at ``probe`` (see module doc)."""

    def __init__(self, config: ImagingConfig | None = None, probe: ProbePose | None = None,
                 fiber: FiberConfig | None = None) -> None:
        self.config = config or ImagingConfig()
        self.probe = probe or ProbePose()
        self.fiber = fiber or FiberConfig()
        c = self.config
        self._px = c.pixel_size_m
        ys = np.arange(c.height_px) * self._px[1]
        self._grow = np.sqrt(c.depth_gain(ys)).astype(np.float64)
        self._lut, self._lut_base, self._lut_shift = self._build_lut()
        self._fpn = fixed_pattern(c)
        self._tube_band_px = min(max(self.fiber.tube_surface_band_m / self._px[1], 1.0),
                                 K.TUBE_ROWS - 2.0)
        self._opt = np.empty(K.N_OPT)
        self._opt[K.OPT_TUBE_INTENSITY] = 10.0 ** (self.fiber.tube_surface_snr_db / 10.0)
        self._opt[K.OPT_TUBE_PITCH] = self.fiber.texture_pitch_m
        self._opt[K.OPT_STREAK_INTENSITY] = 10.0 ** (c.specular_streak_snr_db / 10.0)
        self._opt[K.OPT_DIVERGENCE] = c.wavelength_m / (math.pi * c.beam_waist_m)
        self._opt[K.OPT_STREAK_ON] = 1.0 if c.specular_streak else 0.0
        f = self.fiber
        self._static_fib = np.zeros(K.N_FIB)  # FIB_* entries that do not move with the fiber
        self._static_fib[K.FIB_LENGTH] = f.length_m
        self._static_fib[K.FIB_R_OUTER] = f.outer_radius_m
        self._static_fib[K.FIB_R_INNER] = f.inner_radius_m
        self._static_fib[K.FIB_N_GLASS] = f.refractive_index
        self._static_fib[K.FIB_TILT_EXPONENT] = f.tilt_exponent
        self._static_fib[K.FIB_SHADOW_T] = f.shadow_transmission
        self._static_fib[K.FIB_END_WIDTH] = c.lateral_resolution_m
        self._static_fib[K.FIB_TEXTURE_PITCH] = f.texture_pitch_m
        self._static_fib[K.FIB_PHI_STEP] = c.beam_waist_m / f.outer_radius_m
        self._beam = np.empty(K.N_BEAM)
        self._beam[K.BEAM_WAIST] = c.beam_waist_m
        self._beam[K.BEAM_RAYLEIGH] = c.rayleigh_range_m
        self._beam[K.BEAM_FOCUS_DEPTH] = c.focus_depth_fraction * c.depth_m
        self._beam[K.BEAM_DEPTH] = c.depth_m
        self._beam[K.BEAM_HALF_WIDTH] = 0.5 * c.width_m
        self._beam[K.BEAM_SEG_MARGIN] = 2.0 * self._px[0]
        self._rot = np.ascontiguousarray(self.probe.matrix)
        self._origin = np.ascontiguousarray(self.probe.origin)

    # ---------------------------------------------------------------- set-up
    def _build_lut(self) -> tuple[np.ndarray, int, int]:
        """uint8 LUT indexed by the top bits of float32(|E|²): dB window → 0..255."""
        c = self.config
        shift = 23 - c.lut_mantissa_bits
        i_lo = np.float32(10.0 ** ((c.display_floor_db - 1.0) / 10.0))
        i_hi = np.float32(10.0 ** ((c.display_floor_db + c.display_range_db + 1.0) / 10.0))
        base = int(np.array([i_lo]).view(np.uint32)[0]) >> shift
        top = int(np.array([i_hi]).view(np.uint32)[0]) >> shift
        idx = np.arange(base, top + 1, dtype=np.uint64)
        lo_bits = (idx << np.uint64(shift)).astype(np.uint32)
        hi_bits = ((idx + np.uint64(1)) << np.uint64(shift)).astype(np.uint32)
        i_mid = np.sqrt(lo_bits.view(np.float32).astype(np.float64)
                        * hi_bits.view(np.float32).astype(np.float64))
        return self.quantize_db(10.0 * np.log10(i_mid)), base, shift

    def quantize_db(self, db: np.ndarray) -> np.ndarray:
        """dB image → uint8 through the display window (exact, no LUT)."""
        c = self.config
        g = (np.asarray(db, dtype=np.float64) - c.display_floor_db) * (255.0 / c.display_range_db)
        return np.clip(np.rint(g), 0, 255).astype(np.uint8)

    def new_episode(self, sample: SampleConfig | str | None = None,
                    rng: np.random.Generator | None = None, pool_size: int = 0) -> Episode:
        """Draw one episode's sample (a config or a preset name) and fiber texture.

        ``pool_size`` > 0 draws the sample from a pool of that many seeded samples of the preset
        (built once per process, then cached): one integer is drawn from ``rng`` and the reset
        costs ~1 ms instead of ~15 ms. 0 draws a fresh sample from ``rng``.
        """
        rng = rng if rng is not None else np.random.default_rng()
        if sample is None:
            sample = "cucumber"
        if isinstance(sample, str):
            sample = preset_sample(sample)
        c = self.config
        if pool_size > 0:
            static = _pooled_sample(c, sample, int(rng.integers(pool_size)))
        else:
            static = build_sample_field(c, sample, rng)
        bank = _noise_bank(c.height_px + c.noise_bank_margin_px,
                           c.width_px + c.noise_bank_margin_px, c.axial_oversampling)
        tex = rng.standard_normal((2, 1 << K.TEX_BITS), dtype=np.float32)
        tex *= np.float32(math.sqrt(0.5))
        tex_re, tex_im = np.ascontiguousarray(tex[0]), np.ascontiguousarray(tex[1])
        delta_db = self.fiber.cnr * math.sqrt(2.0) * SPECKLE_DB_STD
        wall = static.top_intensity * 10.0 ** (delta_db / 10.0)
        return Episode(sample, static, bank, tex_re, tex_im, wall)

    # ---------------------------------------------------------------- geometry
    def to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        """Base-frame points (..., 3) → (..., 3) = [x_px, y_px, out_of_plane_m].

        Pixel centres are at integer coordinates; x_px = (W − 1)/2 is the centre column.
        """
        b = self.probe.to_bscan(points_m)
        out = np.empty_like(b)
        out[..., 0] = b[..., 0] / self._px[0] + 0.5 * (self.config.width_px - 1)
        out[..., 1] = b[..., 1] / self._px[1]
        out[..., 2] = b[..., 2]
        return out

    def tip_pixel(self, state: SceneState) -> np.ndarray:
        """Ground-truth fiber end [x_px, y_px, out_of_plane_m] (geometric, no optical delay)."""
        out = np.empty(3)
        K.pixel_of(self._rot, self._origin, state.fiber_tip_m, self._px[0], self._px[1],
                   self.config.width_px, out)
        return out

    def _packs(self, ep: Episode, state: SceneState) -> tuple[np.ndarray, np.ndarray]:
        """The capillary pack ``fib`` and the tube segments ``segs`` of a scene (B-scan frame)."""
        fib = np.empty(K.N_FIB)
        K.fiber_pack(self._rot, self._origin, state.fiber_tip_m, state.fiber_direction,
                     self._static_fib, self._beam, ep.wall_intensity, fib)
        segs = K.tube_segments_bscan(self._rot, self._origin, state.tube_points_m,
                                     state.tube_radius_m, self._beam)
        return fib, segs

    def _frame_parts(self, ep: Episode, state: SceneState, x0: int, x1: int):
        """Per-column arrays and the fiber/tube patches for columns [x0, x1) (see K.frame_parts)."""
        c = self.config
        fib, segs = self._packs(ep, state)
        return K.frame_parts(x0, x1, c.width_px, c.height_px, self._px[0], self._px[1], fib,
                             segs, self._opt, self._grow, ep.tex_re, ep.tex_im,
                             self._tube_band_px, ep.sample.first_signal_row)

    def _roi(self, roi: Roi | None) -> Roi:
        h, w = self.config.shape
        if roi is None:
            return (0, 0, w, h)
        x0, y0, x1, y1 = (int(v) for v in roi)
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            raise ValueError(f"roi {roi} must satisfy 0 <= x0 < x1 <= {w}, 0 <= y0 < y1 <= {h}")
        return (x0, y0, x1, y1)

    def batch_arrays(self) -> dict[str, np.ndarray]:
        """The imager's constant arrays by the names the batched render takes
        (:mod:`ctr_oct_env.batch`): the probe's rotation and origin, the fiber's static
        profile, the beam, the optics, the growth table, the display LUT, the fixed pattern."""
        return {"rot": self._rot, "origin": self._origin, "static_fib": self._static_fib,
                "beam": self._beam, "opt": self._opt, "grow": self._grow, "lut": self._lut,
                "fpn": self._fpn}  # fmt: skip

    def batch_scalars(self) -> dict[str, float]:
        """The imager's constant scalars by the names the batched render takes."""
        return {"tube_band": self._tube_band_px, "lut_base": self._lut_base,
                "lut_shift": self._lut_shift}  # fmt: skip

    def draw(self, rng: np.random.Generator) -> tuple[int, int, float, float]:
        """A frame's random draws (:meth:`render` makes them; a batched render makes them here):
        the noise bank's offsets (px) and the noise phase's cosine and sine."""
        return self._draw(rng)

    def _draw(self, rng: np.random.Generator) -> tuple[int, int, float, float]:
        """The frame's only random draws: bank offsets and noise phase (always 3 uniforms)."""
        u = rng.random(3)
        m = self.config.noise_bank_margin_px
        ph = 2.0 * math.pi * float(u[2])
        return min(int(u[0] * m), m - 1), min(int(u[1] * m), m - 1), math.cos(ph), math.sin(ph)

    # ---------------------------------------------------------------- rendering
    def render(self, ep: Episode, state: SceneState, rng: np.random.Generator,
               roi: Roi | None = None) -> np.ndarray:
        """8-bit B-scan (H, W), or exactly its [y0:y1, x0:x1] part for roi = (x0, y0, x1, y1)."""
        x0, y0, x1, y1 = self._roi(roi)
        oy, ox, nc, ns = self._draw(rng)
        c = self.config
        out = np.empty((y1 - y0, x1 - x0), dtype=np.uint8)
        K.render_u8(x0, y0, x1, y1, c.width_px, c.height_px, self._px[0], self._px[1],
                    self._rot, self._origin, state.fiber_tip_m, state.fiber_direction,
                    state.tube_points_m, state.tube_radius_m, self._static_fib, self._beam,
                    self._opt, ep.wall_intensity, self._grow, ep.tex_re, ep.tex_im,
                    self._tube_band_px, ep.sample.first_signal_row, ep.sample.field,
                    ep.noise_bank, oy, ox, np.float32(nc), np.float32(ns), self._fpn, self._lut,
                    self._lut_base, self._lut_shift, out)
        return out

    def complex_field(self, ep: Episode, state: SceneState, rng: np.random.Generator,
                      roi: Roi | None = None, noise: bool = True) -> np.ndarray:
        """Complex field (H, W) complex64 on the display rows before |·|² (|·|² is the row's
        resampled intensity); draws the same 3 uniforms. ``noise=False``: without the detector
        noise. The fixed-pattern power (:func:`fixed_pattern`) is not in it: it adds to |·|²
        (:meth:`render_db`)."""
        x0, y0, x1, y1 = self._roi(roi)
        oy, ox, nc, ns = self._draw(rng)
        if not noise:
            nc = ns = 0.0
        f_t, i_t, patch, tpatch, flags, *_ = self._frame_parts(ep, state, x0, x1)
        cs, ce = int(flags[K.FL_COL_START]), int(flags[K.FL_COL_END])
        out = np.empty((y1 - y0, x1 - x0), dtype=np.complex64)
        K.compose_c64(y0, y1, x0, x1, cs, ce, flags, ep.sample.field, f_t, i_t, patch, tpatch,
                      ep.noise_bank, oy, ox, np.float32(nc), np.float32(ns), self._fpn, out)
        return out

    def render_db(self, ep: Episode, state: SceneState, rng: np.random.Generator,
                  roi: Roi | None = None, noise: bool = True) -> np.ndarray:
        """Pre-quantisation image 10·log10 (|E|² + fixed pattern) in dB above the mean noise
        power (float32); ``noise=False``: the field alone."""
        e = self.complex_field(ep, state, rng, roi, noise)
        i = e.real.astype(np.float64) ** 2 + e.imag.astype(np.float64) ** 2
        if noise:
            _, y0, _, y1 = self._roi(roi)
            i += self._fpn[y0:y1, None]
        return (10.0 * np.log10(np.maximum(i, 1e-30))).astype(np.float32)

    def fiber_bands(self, ep: Episode, state: SceneState) -> dict[str, np.ndarray]:
        """Centre-plane wall bands per column (apparent rows, px; NaN where no fiber)."""
        w = self.config.width_px
        fib, segs = self._packs(ep, state)
        fcol = np.empty((w, K.N_FCOL))
        icol = np.empty((w, K.N_ICOL), dtype=np.int64)
        band = np.empty((w, K.NB, K.N_BAND))
        bkey = np.empty((w, K.NB), dtype=np.int64)
        K.columns(0, w, w, self._px[0], self._px[1], fib, segs, self._opt, K.NODE_Z, K.NODE_W,
                  fcol, icol, band, bkey)
        top, bottom = band[:, 0], band[:, 1]  # centre node (NODE_Z[0] = 0): top, bottom wall
        hit = top[:, K.BAND_AMP] > 0
        nan = np.full(w, np.nan)
        shadow = icol[:, K.IC_SHADOW_ROW]
        return {
            "top_lo": np.where(hit, top[:, K.BAND_LO], nan),
            "top_hi": np.where(hit, top[:, K.BAND_HI], nan),
            "bot_lo": np.where(hit, bottom[:, K.BAND_LO], nan),
            "bot_hi": np.where(hit, bottom[:, K.BAND_HI], nan),
            "shadow_row": np.where(shadow < 1 << 29, shadow, -1),
            "delay_px": icol[:, K.IC_DELAY].astype(np.float64),
            "tube_top": fcol[:, K.FC_TUBE_TOP],
        }
