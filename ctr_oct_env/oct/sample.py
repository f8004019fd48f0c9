"""Biological samples below the tip (paper Fig. 3: cucumber, kiwi, grape) and their static field.

A sample is a stack of layers under a curved surface, fixed in the B-scan frame (the probe and
the sample are both fixed to the bench, so the sample is fixed in the base frame too). Each layer
has a backscatter coefficient µb (sets the mean speckle intensity, through the system constant of
:class:`~ctr_oct_env.oct.config.ImagingConfig`) and an attenuation coefficient µt (the signal
decays as exp(−2 µt z) with the physical depth z). Cellular layers (parenchyma) modulate µb with
a Voronoi pattern of bright cell walls. The complex speckle field of these scatterers is drawn
once per episode and convolved with the amplitude PSF (see :func:`build_sample_field`).

Coefficient ranges at ~1300 nm: µt ≈ 1-10 /mm for soft tissue and fruit, skin 2-4× more
scattering than flesh (Faber et al., Opt. Express 12:4353, 2004; Saeys et al., Appl. Opt.
47:908, 2008). The preset values below are assumptions inside those ranges.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from pydantic import Field, model_validator
from scipy.ndimage import gaussian_filter, gaussian_filter1d
from scipy.signal import lfilter

from ctr_oct_env.config import StrictModel
from ctr_oct_env.oct.config import ImagingConfig

__all__ = [
    "SAMPLE_PRESETS",
    "LayerConfig",
    "SampleConfig",
    "StaticSample",
    "build_sample_field",
    "preset_sample",
]


class LayerConfig(StrictModel):
    """One tissue layer; thickness 0 means it extends to the bottom of the image."""

    thickness_m: float = Field(0.0, ge=0.0)
    backscatter_per_mm: float = Field(0.5, gt=0.0)  # µb, relative units of the system constant
    attenuation_per_mm: float = Field(2.0, ge=0.0)  # µt (scattering + absorption), 1/mm
    cell_size_m: float = Field(0.0, ge=0.0)  # Voronoi cell pitch; 0 = homogeneous
    cell_aspect: float = Field(1.0, gt=0.0)  # lateral / axial cell size
    cell_wall_m: float = Field(6e-6, gt=0.0)  # half-thickness of the bright cell walls
    cell_wall_gain: float = Field(3.0, ge=0.0)  # µb multiplier on the cell walls
    cell_interior_gain: float = Field(0.3, ge=0.0)  # µb multiplier inside the cells
    # Wall-to-wall variation (each wall between two cells draws its own): log-normal std of the
    # wall brightness and of its thickness, and beading along a wall (relative depth of a cosine
    # of pitch cell_bead_pitch_m). Real plant tissue shows thin, beaded walls of varying
    # brightness (issue 11); the values are assumptions.
    cell_wall_brightness_sigma: float = Field(0.6, ge=0.0, le=3.0)
    cell_wall_thickness_sigma: float = Field(0.35, ge=0.0, le=2.0)
    cell_bead_depth: float = Field(0.6, ge=0.0, le=1.0)
    cell_bead_pitch_m: float = Field(14e-6, gt=0.0)
    boundary_undulation_m: float = Field(0.0, ge=0.0)  # rms waviness of the bottom boundary


class SampleConfig(StrictModel):
    """A layered sample with a curved surface; random parts are drawn per episode."""

    name: str = "custom"
    surface_depth_fraction: float = Field(0.6, ge=0.0, le=1.0)  # apex depth / image depth
    surface_depth_jitter_fraction: float = Field(0.03, ge=0.0, le=0.5)  # uniform ± range
    curvature_radius_m: float = Field(15e-3, gt=0.0)  # convex: surface drops at the edges
    tilt_max_rad: float = Field(0.05, ge=0.0, le=0.5)  # uniform ± tilt of the surface
    roughness_m: float = Field(5e-6, ge=0.0)  # rms of the smooth surface profile noise
    refractive_index: float = Field(1.35, ge=1.0)  # fruit flesh ≈ water, 1.32 at 1.3 µm (Hale 1973)
    coefficient_jitter: float = Field(0.15, ge=0.0, le=0.9)  # ± relative µb, µt spread
    # Bright entrance interface (air/tissue Fresnel + roughness): µb × boost over the first
    # surface_boost_depth_m below the surface (assumption).
    # 20 µm: cuticle + epidermis, so the surface band is 25-32 µm FWHM (optical) as on real
    # fruit B-scans (issue 11); the old 8 µm gave 12 µm.
    surface_boost: float = Field(4.0, ge=0.0)
    surface_boost_depth_m: float = Field(20e-6, ge=0.0)
    # Specular part of the surface return: this fraction of the Fresnel reflectance
    # ((n − 1) / (n + 1))² comes back as from a mirror, coupled into the fiber as
    # exp(−(2θ / θ_div)²) with θ the angle between the surface normal and the beam (assumption:
    # a waxy skin is smooth on the beam's scale over part of its area).
    specular_fraction: float = Field(0.03, ge=0.0, le=1.0)
    layers: tuple[LayerConfig, ...] = (LayerConfig(),)

    @model_validator(mode="after")
    def _last_layer_open(self) -> SampleConfig:
        if not self.layers:
            raise ValueError("layers: at least one layer is required")
        return self


def _preset(name: str, **kw: object) -> SampleConfig:
    return SampleConfig(name=name, **kw)


# Fig. 3 (C, F, I): bright thin skin, then cellular flesh. Values are assumptions (see module doc).
SAMPLE_PRESETS: dict[str, SampleConfig] = {
    "cucumber": _preset(
        "cucumber",
        surface_depth_fraction=0.6,
        curvature_radius_m=15e-3,  # cucumber ⌀ ≈ 30 mm
        layers=(
            LayerConfig(thickness_m=40e-6, backscatter_per_mm=2.0, attenuation_per_mm=6.0),
            LayerConfig(thickness_m=250e-6, backscatter_per_mm=0.8, attenuation_per_mm=3.0,
                        cell_size_m=35e-6, cell_aspect=1.6, boundary_undulation_m=15e-6),
            LayerConfig(backscatter_per_mm=0.4, attenuation_per_mm=1.5, cell_size_m=120e-6,
                        cell_wall_m=5e-6, cell_interior_gain=0.15),
        ),
    ),
    "kiwi": _preset(
        "kiwi",
        surface_depth_fraction=0.58,
        curvature_radius_m=25e-3,  # kiwifruit ⌀ ≈ 50 mm
        roughness_m=12e-6,
        specular_fraction=0.01,  # hairy skin: little mirror-like area (assumption)
        layers=(
            LayerConfig(thickness_m=110e-6, backscatter_per_mm=1.5, attenuation_per_mm=8.0,
                        boundary_undulation_m=20e-6),
            LayerConfig(backscatter_per_mm=0.45, attenuation_per_mm=2.5, cell_size_m=90e-6,
                        cell_wall_gain=2.5, cell_interior_gain=0.25),
        ),
    ),
    "grape": _preset(
        "grape",
        surface_depth_fraction=0.62,
        curvature_radius_m=8e-3,  # grape ⌀ ≈ 16 mm
        layers=(
            LayerConfig(thickness_m=60e-6, backscatter_per_mm=1.8, attenuation_per_mm=5.0),
            LayerConfig(backscatter_per_mm=0.25, attenuation_per_mm=1.0, cell_size_m=180e-6,
                        cell_aspect=1.3, cell_wall_m=4e-6, cell_interior_gain=0.1),
        ),
    ),
}


def preset_sample(name: str) -> SampleConfig:
    """The sample preset ``name``; a ValueError naming it and the presets if there is none."""
    if name not in SAMPLE_PRESETS:
        raise ValueError(f"unknown sample preset {name!r}; choose one of "
                         f"{', '.join(SAMPLE_PRESETS)}")  # fmt: skip
    return SAMPLE_PRESETS[name]


_FWHM_TO_SIGMA_I = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))  # intensity FWHM → std
PSF_MARGIN_ROWS = 24  # rows computed above the highest surface point (> the PSF kernel radius)


class StaticSample:
    """The per-episode sample: complex field (H, W) and its geometry in px."""

    def __init__(self, field: np.ndarray, surface_px: np.ndarray, top_intensity: float,
                 coefficients: list[tuple[float, float]]) -> None:
        self.field = field
        self.surface_px = surface_px
        self.top_intensity = top_intensity
        self.coefficients = coefficients
        nz = np.abs(field) > 0
        first = np.where(nz.any(axis=0), nz.argmax(axis=0), field.shape[0])
        #: first row of each column where the static field is non-zero (exactly 0 above)
        self.first_signal_row = np.ascontiguousarray(first, dtype=np.int64)


@nb.njit(cache=True, inline="always")
def _mix(h: int) -> int:  # pragma: no cover - numba
    h ^= h >> 16
    h = (h * 0x7FEB352D) & 0xFFFFFFFF
    h ^= h >> 15
    h = (h * 0x846CA68B) & 0xFFFFFFFF
    return h ^ (h >> 16)


@nb.njit(cache=True)
def _pair_uniforms(a: int, b: int) -> tuple[float, float, float]:  # pragma: no cover - numba
    """Three uniforms in (0, 1) from the (unordered) pair of cell ids (a, b): one wall's draws."""
    lo, hi = min(a, b), max(a, b)
    h0 = _mix((lo * 0x9E3779B1 + hi * 0x85EBCA77 + 0x165667B1) & 0xFFFFFFFF)
    h1 = _mix((h0 + 0x9E3779B9) & 0xFFFFFFFF)
    h2 = _mix((h1 + 0x9E3779B9) & 0xFFFFFFFF)
    return (h0 + 0.5) / 4294967296.0, (h1 + 0.5) / 4294967296.0, (h2 + 0.5) / 4294967296.0


@nb.njit(cache=True)
def _cell_gain(y_um: np.ndarray, w: int, px_x: float, cell_x: float, cell_y: float,
               jitter: np.ndarray, wall_um: float, lo: float, hi: float, sig_b: float,
               sig_t: float, bead: float, bead_pitch: float) -> np.ndarray:  # pragma: no cover
    """µb gain (rows, w) of a jittered Voronoi tissue at physical depths ``y_um`` (µm).

    Inside a cell ``lo``; on the wall between cells a and b, lo + (hi − lo) · B · bead ·
    exp(−(e / (wall_um · T))²), e the distance to the wall (the bisector of the two seeds), B
    and T drawn per wall, log-uniform with std ``sig_b`` / ``sig_t`` in log (B of mean 1),
    bead = 1 + ``bead`` · cos(2π s / ``bead_pitch`` + φ) along the wall (s: position along it,
    φ per wall).
    """
    out = np.empty((y_um.shape[0], w), dtype=np.float32)
    gh, gw = jitter.shape[0], jitter.shape[1]
    rb = math.sqrt(3.0) * sig_b
    norm_b = math.sinh(rb) / rb if rb > 0.0 else 1.0  # E[exp(U)], U uniform on ±√3 σ_b
    rt = math.sqrt(3.0) * sig_t
    for i in range(y_um.shape[0]):
        yy = y_um[i]
        gi = int(yy / cell_y)
        for j in range(w):
            xx = j * px_x
            gj = int(xx / cell_x)
            d1, d2 = 1e30, 1e30
            a1, a2 = 0, 0
            s1y, s1x, s2y, s2x = 0.0, 0.0, 0.0, 0.0
            for a in range(max(gi - 1, 0), min(gi + 2, gh)):
                for b in range(max(gj - 1, 0), min(gj + 2, gw)):
                    sy = (a + jitter[a, b, 0]) * cell_y
                    sx = (b + jitter[a, b, 1]) * cell_x
                    d = (yy - sy) ** 2 + (xx - sx) ** 2
                    if d < d1:
                        d2, a2, s2y, s2x = d1, a1, s1y, s1x
                        d1, a1, s1y, s1x = d, a * gw + b, sy, sx
                    elif d < d2:
                        d2, a2, s2y, s2x = d, a * gw + b, sy, sx
            if d2 >= 1e29:
                out[i, j] = lo
                continue
            ny, nx = s2y - s1y, s2x - s1x
            sep = math.sqrt(ny * ny + nx * nx)
            e = (d2 - d1) / (2.0 * sep)
            u0, u1, u2 = _pair_uniforms(a1, a2)
            half = wall_um * math.exp(rt * (2.0 * u1 - 1.0))
            if e > 3.5 * half:  # exp(−(e / half)²) < 5e-6
                out[i, j] = lo
                continue
            along = ((yy - 0.5 * (s1y + s2y)) * (-nx) + (xx - 0.5 * (s1x + s2x)) * ny) / sep
            bright = math.exp(rb * (2.0 * u0 - 1.0)) / norm_b
            bd = 1.0 + bead * math.cos(2.0 * math.pi * (along / bead_pitch + u2))
            shape = math.exp(-((e / half) ** 2))
            out[i, j] = max(lo + (hi - lo) * bright * bd * shape, 0.0)
    return out


def _smooth_profile(rng: np.random.Generator, n: int, rms: float, sigma_px: float) -> np.ndarray:
    if rms <= 0.0:
        return np.zeros(n)
    p = gaussian_filter1d(rng.standard_normal(n), sigma_px, mode="reflect")
    return p * (rms / max(float(p.std()), 1e-12))


def _psf_filter(field: np.ndarray, sigma_px: tuple[float, float]) -> np.ndarray:
    """Convolve a complex field with the Gaussian amplitude PSF, preserving E|field|²."""
    sig = (sigma_px[1], sigma_px[0])  # (rows, cols)
    imp = np.zeros((41, 41), dtype=np.float64)
    imp[20, 20] = 1.0
    k = gaussian_filter(imp, sig, mode="constant")
    norm = 1.0 / math.sqrt(float((k**2).sum()))
    re = gaussian_filter(field.real, sig, mode="reflect")
    im = gaussian_filter(field.imag, sig, mode="reflect")
    return ((re + 1j * im) * norm).astype(np.complex64)


def _bloom(intensity: np.ndarray, imaging: ImagingConfig) -> np.ndarray:
    """Add the axial PSF side lobes: I + Σ_{y' ≠ y} I[y'] · a · exp(−|y − y'| Δy / L) per column.

    Side lobes of independent scatterers add in power (random phases), so the pedestal is
    convolved with the intensity; a two-sided exponential is two first-order recursive passes.
    """
    a = 10.0 ** (imaging.sidelobe_db / 10.0)
    r = math.exp(-imaging.pixel_size_m[1] / imaging.sidelobe_length_m)
    fwd = lfilter([0.0, a * r], [1.0, -r], intensity, axis=0)
    bwd = lfilter([0.0, a * r], [1.0, -r], intensity[::-1], axis=0)[::-1]
    return intensity + fwd + bwd


def _specular(imaging: ImagingConfig, sample: SampleConfig, surface: np.ndarray) -> np.ndarray:
    """Peak SNR (linear, noise = 1) of the specular surface return per column.

    Fresnel reflectance ((n − 1)/(n + 1))² × ``specular_fraction`` × the system sensitivity ×
    the depth gain at the surface × the fiber coupling exp(−(2θ/θ_div)²) of a mirror tilted by
    θ (the angle between the in-plane surface normal and the beam; θ_div = λ / (π w0), the
    beam's far-field half-angle; the out-of-plane slope is taken as 0, an assumption).
    """
    if sample.specular_fraction <= 0.0 or not imaging.specular_surface:
        return np.zeros_like(surface)
    n = sample.refractive_index
    fresnel = ((n - 1.0) / (n + 1.0)) ** 2
    theta = np.arctan(np.gradient(surface, imaging.pixel_size_m[0]))
    div = imaging.wavelength_m / (math.pi * imaging.beam_waist_m)
    coupling = np.exp(-((2.0 * theta / div) ** 2))
    peak = 10.0 ** (imaging.sensitivity_db / 10.0) * fresnel * sample.specular_fraction
    return peak * imaging.depth_gain(surface) * coupling


def build_sample_field(imaging: ImagingConfig, sample: SampleConfig,
                       rng: np.random.Generator) -> StaticSample:
    """Draw one episode's sample and return its complex field (H, W) complex64 on display rows.

    Synthesis on the native axial grid (``imaging.axial_oversampling`` samples per display row):
    scatterer intensity I = K · µb(x, y) · exp(−2 Σ µt_i z_i) · G(y), with K the system
    constant (``snr_db_per_unit_backscatter``), z the physical depth below the surface (image
    depth / refractive index) and G the confocal gate × roll-off; a circular Gaussian scatterer
    field of that variance (fully developed speckle) convolved with the amplitude PSF; the
    specular surface return (:func:`_specular`). Then, as the instrument software maps its
    A-scan onto the display rows, |·|² is averaged over each row's native samples (3:1 box by
    default), the PSF side lobes are added (:func:`_bloom`), and a column whose specular return
    saturates the detector gets its streak. The stored field has that intensity as |·|² and the
    phase of the row's summed native field; the per-frame noise (of the same resampling, see
    OCTImager) is added to it coherently.
    """
    h, w = imaging.shape
    k = imaging.axial_oversampling
    px_x, px_y = imaging.pixel_size_m
    xs = (np.arange(w) - 0.5 * (w - 1)) * px_x
    apex = (sample.surface_depth_fraction
            + rng.uniform(-1, 1) * sample.surface_depth_jitter_fraction) * imaging.depth_m
    tilt = rng.uniform(-1, 1) * sample.tilt_max_rad
    centre = rng.uniform(-0.25, 0.25) * imaging.width_m
    surface = apex + (xs - centre) ** 2 / (2 * sample.curvature_radius_m) + math.tan(tilt) * xs
    surface = surface + _smooth_profile(rng, w, sample.roughness_m, 40e-6 / px_x)
    # The field is exactly 0 above the surface: compute rows from just above it (PSF margin).
    row0 = int(np.clip(math.floor(surface.min() / px_y) - PSF_MARGIN_ROWS, 0, h))
    hs = h - row0
    # native sample r of display row y sits at (y − 1/2 + (r + 1/2) / k) px
    ys = (row0 - 0.5 + (np.arange(hs * k) + 0.5) / k) * px_y
    depth = (ys[:, None] - surface[None, :]) / sample.refractive_index  # physical, m
    inside = depth >= 0.0
    mub = np.zeros((hs * k, w))
    tau = np.zeros((hs * k, w))  # ∫ µt dz, dimensionless
    top = 0.0
    bottom = np.zeros(w)
    coeffs = []
    for li, layer in enumerate(sample.layers):
        jb, jt = 1.0 + sample.coefficient_jitter * rng.uniform(-1, 1, 2)
        mu_b = layer.backscatter_per_mm * jb
        mu_t = layer.attenuation_per_mm * jt * 1e3  # 1/m
        coeffs.append((mu_b, mu_t))
        last = li == len(sample.layers) - 1 or layer.thickness_m == 0.0
        thick = np.full(w, np.inf) if last else layer.thickness_m + _smooth_profile(
            rng, w, layer.boundary_undulation_m, 60e-6 / px_x)
        if not last:
            thick = np.maximum(thick, 2e-6)
        lo, hi = bottom, bottom + thick
        in_layer = inside & (depth >= lo[None, :]) & (depth < hi[None, :])
        tau += mu_t * np.clip(depth - lo[None, :], 0.0, np.where(np.isinf(thick), 1e9, thick))
        gain = np.ones((hs * k, w))
        if layer.cell_size_m > 0.0:
            cx = layer.cell_size_m * math.sqrt(layer.cell_aspect) * 1e6
            cy = layer.cell_size_m / math.sqrt(layer.cell_aspect) * 1e6
            gh = int(imaging.depth_m * 1e6 / cy) + 2
            gw = int(imaging.width_m * 1e6 / cx) + 2
            jit = rng.uniform(0.1, 0.9, (gh, gw, 2))
            rows = np.flatnonzero(in_layer.any(axis=1))  # the cell map only where the layer is
            if rows.size:
                ra, rb = int(rows[0]), int(rows[-1]) + 1
                y_um = np.maximum(ys[ra:rb], 0.0) * 1e6 / sample.refractive_index
                gain[ra:rb] = _cell_gain(
                    np.ascontiguousarray(y_um), w, px_x * 1e6, cx, cy, jit,
                    layer.cell_wall_m * 1e6, layer.cell_interior_gain, layer.cell_wall_gain,
                    layer.cell_wall_brightness_sigma, layer.cell_wall_thickness_sigma,
                    layer.cell_bead_depth, layer.cell_bead_pitch_m * 1e6)
        mub = np.where(in_layer, mu_b * gain, mub)
        if li == 0:
            top = mu_b
        bottom = hi
        if last:
            break
    mub = np.where(inside & (depth < sample.surface_boost_depth_m), mub * sample.surface_boost,
                   mub)
    k_sys = 10.0 ** (imaging.snr_db_per_unit_backscatter / 10.0)
    intensity = k_sys * mub * np.exp(-2.0 * tau) * imaging.depth_gain(ys)[:, None]
    amp = np.sqrt(intensity).astype(np.float32)
    white = rng.standard_normal((2, hs * k, w), dtype=np.float32) * np.float32(math.sqrt(0.5))
    sig_x, sig_y = imaging.psf_amplitude_sigma_px
    native = _psf_filter((white[0] + 1j * white[1]) * amp, (sig_x, sig_y * k))
    i_nat = native.real.astype(np.float64) ** 2 + native.imag.astype(np.float64) ** 2
    spec = _specular(imaging, sample, surface)
    if spec.max() > 0.0:  # mirror-like main lobe (intensity FWHM = the axial resolution)
        sd = imaging.axial_resolution_m * _FWHM_TO_SIGMA_I
        i_nat += spec[None, :] * np.exp(-0.5 * ((ys[:, None] - surface[None, :]) / sd) ** 2)
    # resample: the mean intensity of each display row's k native samples
    i_disp = i_nat.reshape(hs, k, w).mean(axis=1)
    phase = native.reshape(hs, k, w).sum(axis=1)
    full = np.zeros((h, w))
    full[row0:] = _bloom(i_disp, imaging) if imaging.sidelobes else i_disp
    sat = 10.0 ** (imaging.saturation_snr_db / 10.0)
    streak = np.where(spec > sat, spec * 10.0 ** (imaging.streak_db / 10.0), 0.0)
    full += streak[None, :]
    ph = np.zeros((h, w), dtype=np.complex128)
    ph[row0:] = phase
    mag = np.abs(ph)
    unit = np.where(mag > 0, ph / np.where(mag > 0, mag, 1.0), 1.0)
    field = (np.sqrt(full) * unit).astype(np.complex64)
    return StaticSample(field, (surface / px_y).astype(np.float64), k_sys * top, coeffs)
