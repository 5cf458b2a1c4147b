"""Environment light: an equirectangular HDR image around the scene, and the numpy mirror of
its importance sampling in shaders/include/environment.glsl and environment_sampling.glsl
(docs/environment.md derives it).

The mapping, y up: image column u in [0, 1) left to right, row v in [0, 1) top to bottom;
theta = pi v from +y (the top row is the zenith), phi = 2 pi u, and the image's direction is
(-sin(theta) sin(phi), cos(theta), sin(theta) cos(phi)): the image's centre (u = 0.5) lies
along -z, u = 0.25 along -x, u = 0.75 along +x, so that a camera looking along -z sees the
image unmirrored. `rotation` degrees turn the environment about +y (counter-clockwise seen
from above): the world direction of image azimuth phi is at phi - rotation, so a lookup adds
rotation / 360 to u.

Sampling: per pixel (i, j) the weight w = luma(L_ij) x sin(theta_j) (theta_j at the row's
centre), a piecewise-constant density over (u, v) drawn as a row (marginal CDF of the rows'
weights) and then a column (the row's conditional CDF of luma; the row's sin factors out),
each by binary search, uniform within the pixel. Its solid-angle pdf is
p(u, v) / (2 pi^2 sin(theta)) with theta the direction's own.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from app.tmath import LUMA

# A row's CDF is one invocation's loop in shaders/environment/environment_cdf.comp, and the
# image one texture: 16384 is both GL 4.3's least GL_MAX_TEXTURE_SIZE and well inside
# llvmpipe's loop budget per invocation (about 65535 iterations).
MAX_WIDTH = 16384


class EnvironmentImageError(ValueError):
    """An environment image that cannot be used; one line (the scene loader adds the key)."""


def read_environment_image(path: Path) -> np.ndarray:
    """The image as (H, W, 3) float32 linear RGB, top row first: .exr through OpenEXR,
    .hdr (Radiance RGBE) through OpenImageIO. Greyscale (one channel) is repeated."""
    suffix = path.suffix.lower()
    if suffix == ".exr":
        pixels = _read_exr(path)
    elif suffix == ".hdr":
        pixels = _read_hdr(path)
    else:
        raise EnvironmentImageError(f"{path.name}: expected an .exr or .hdr image")
    height, width = pixels.shape[:2]
    if width != 2 * height:
        raise EnvironmentImageError(f"{path.name}: expected an equirectangular image (width = "
                                    f"2 x height), got {width}x{height}")
    if width > MAX_WIDTH:
        raise EnvironmentImageError(f"{path.name}: {width} pixels wide; at most {MAX_WIDTH}")
    if not np.isfinite(pixels).all() or (pixels < 0.0).any():
        raise EnvironmentImageError(f"{path.name}: has negative or non-finite pixels (NaN, Inf)")
    return pixels


def _rgb(channels: dict[str, np.ndarray], name: str) -> np.ndarray:
    if all(c in channels for c in "RGB"):
        return np.dstack([channels[c] for c in "RGB"]).astype(np.float32)
    if "Y" in channels:
        return np.repeat(channels["Y"][..., None], 3, axis=2).astype(np.float32)
    raise EnvironmentImageError(f"{name}: expected channels R, G, B (or Y), got "
                                f"{', '.join(sorted(channels)) or 'none'}")


def _read_exr(path: Path) -> np.ndarray:
    from app.output import read_exr  # OpenEXR is imported only where an EXR is read

    try:
        channels = read_exr(path)
    except Exception as error:  # OpenEXR raises RuntimeError and others for broken files
        raise EnvironmentImageError(f"cannot read {path.name}: {_one_line(error)}") from None
    return _rgb(channels, path.name)


def _read_hdr(path: Path) -> np.ndarray:
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise EnvironmentImageError(f"cannot read {path.name}: {_one_line(oiio.geterror())}")
    try:
        pixels = image.read_image("float")
        channels = image.spec().nchannels
    finally:
        image.close()
    if pixels is None:
        raise EnvironmentImageError(f"cannot read {path.name}: {_one_line(oiio.geterror())}")
    pixels = np.asarray(pixels, np.float32).reshape(*pixels.shape[:2], channels)
    return _rgb({"Y": pixels[..., 0]} if channels == 1
                else {c: pixels[..., k] for k, c in enumerate("RGB")}, path.name)


def _one_line(error: BaseException | str) -> str:
    return " ".join(str(error).split()) or type(error).__name__


# --- the mapping


def direction_to_uv(dirs: np.ndarray, rotation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Image coordinates (u, v) of unit directions (..., 3) (environment_uv)."""
    dirs = np.asarray(dirs, np.float64)
    u = np.arctan2(-dirs[..., 0], dirs[..., 2]) / (2.0 * math.pi) + rotation_deg / 360.0
    v = np.arccos(np.clip(dirs[..., 1], -1.0, 1.0)) / math.pi
    return u - np.floor(u), v


def uv_to_direction(u: np.ndarray, v: np.ndarray, rotation_deg: float) -> np.ndarray:
    """Unit directions (..., 3) of image coordinates (as sample_environment makes them)."""
    phi = 2.0 * math.pi * (np.asarray(u, np.float64) - rotation_deg / 360.0)
    theta = math.pi * np.asarray(v, np.float64)
    return np.stack([-np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)],
                    axis=-1)


def irradiance_bound(radiance: np.ndarray) -> float:
    """The most luma irradiance the environment can give a surface, for the pre-exposure:
    pi x its brightest pixel, or its integral over the whole sphere (cos <= 1; the pixels'
    midpoint rule), whichever is less."""
    luma = radiance @ np.asarray(LUMA)
    height, width = luma.shape
    sin_theta = np.sin(math.pi * (np.arange(height) + 0.5) / height)
    integral = float((luma * sin_theta[:, None]).sum()) * 2.0 * math.pi ** 2 / (width * height)
    return min(math.pi * float(luma.max()), integral)


def radiance_at(radiance: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The texture's bilinear lookup (environment_radiance): texel centres at (i + 0.5) / W,
    wrapping in u, clamped in v."""
    height, width, _ = radiance.shape
    x, y = np.asarray(u) * width - 0.5, np.asarray(v) * height - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    xa, xb = x0 % width, (x0 + 1) % width
    ya, yb = np.clip(y0, 0, height - 1), np.clip(y0 + 1, 0, height - 1)
    pixels = radiance.astype(np.float64)
    return ((pixels[ya, xa] * (1 - fx) + pixels[ya, xb] * fx) * (1 - fy)
            + (pixels[yb, xa] * (1 - fx) + pixels[yb, xb] * fx) * fy)


def irradiance(radiance: np.ndarray, normal: np.ndarray, rotation_deg: float,
               refine: int = 4) -> np.ndarray:
    """RGB irradiance on an unoccluded surface of unit `normal`: the integral of the
    bilinear radiance x max(cos, 0) by the midpoint rule on a grid `refine` times finer than
    the pixels (d omega = 2 pi^2 sin(theta) du dv)."""
    height, width, _ = radiance.shape
    u = (np.arange(refine * width) + 0.5) / (refine * width)
    v = (np.arange(refine * height) + 0.5) / (refine * height)
    v, u = np.meshgrid(v, u, indexing="ij")
    cos = np.maximum(uv_to_direction(u, v, rotation_deg) @ np.asarray(normal, np.float64), 0.0)
    d_omega = 2.0 * math.pi ** 2 * np.sin(math.pi * v) / (refine * refine * width * height)
    return (radiance_at(radiance, u, v) * (cos * d_omega)[..., None]).sum(axis=(0, 1))


# --- importance sampling (mirrors environment_cdf.comp and environment_sampling.glsl)


def build_cdf(radiance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(marginal (H,), conditional (H, W)): inclusive prefix sums, unnormalised, in float32
    summed in order as the compute shader sums them: per row of luma, then over rows of
    (row luma total x sin(theta_j))."""
    height, width = radiance.shape[:2]
    luma = (radiance.astype(np.float32) @ np.asarray(LUMA, np.float32)).astype(np.float32)
    conditional = np.cumsum(luma, axis=1, dtype=np.float32)
    sin_theta = np.sin(np.pi * (np.arange(height, dtype=np.float32) + 0.5) / height,
                       dtype=np.float32)
    marginal = np.cumsum(conditional[:, -1] * sin_theta, dtype=np.float32)
    return marginal, conditional


def bin_probabilities(marginal: np.ndarray, conditional: np.ndarray) -> np.ndarray:
    """(H, W): the probability that a sample lands in each pixel (what the sampling draws,
    from the CDFs' steps, and what a histogram of samples should match)."""
    rows = np.diff(marginal.astype(np.float64), prepend=0.0) / float(marginal[-1])
    totals = conditional[:, -1].astype(np.float64)
    within = np.diff(conditional.astype(np.float64), axis=1, prepend=0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        within = np.where(totals[:, None] > 0.0, within / totals[:, None], 0.0)
    return rows[:, None] * within


def pdf(dirs: np.ndarray, marginal: np.ndarray, conditional: np.ndarray,
        rotation_deg: float) -> np.ndarray:
    """Solid-angle pdf of the environment's samples at unit directions (..., 3)."""
    height, width = conditional.shape
    u, v = direction_to_uv(dirs, rotation_deg)
    i = np.minimum((u * width).astype(np.int64), width - 1)
    j = np.minimum((v * height).astype(np.int64), height - 1)
    p_uv = bin_probabilities(marginal, conditional)[j, i] * width * height
    sin_theta = np.sqrt(np.maximum(1.0 - np.asarray(dirs, np.float64)[..., 1] ** 2, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(sin_theta > 0.0, p_uv / (2.0 * math.pi ** 2 * sin_theta), 0.0)


def sample(xi: np.ndarray, marginal: np.ndarray, conditional: np.ndarray,
           rotation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Directions (n, 3) for uniform numbers xi (n, 2), and their pdf: a row by the marginal
    CDF, a column by that row's conditional CDF, each the first bin whose prefix exceeds
    xi x total, and uniform within the pixel. The pdf is the drawn pixel's (pdf() of the
    direction may round into a neighbour on a pixel's edge)."""
    height, width = conditional.shape
    x = xi[:, 0] * float(marginal[-1])
    j = np.minimum(np.searchsorted(marginal, x, side="right"), height - 1)
    below = np.where(j > 0, marginal[np.maximum(j - 1, 0)], 0.0)
    dv = (x - below) / (marginal[j] - below)
    row = conditional[j]
    y = xi[:, 1] * row[:, -1]
    i = np.minimum([np.searchsorted(r, t, side="right") for r, t in zip(row, y, strict=True)],
                   width - 1)
    left = np.where(i > 0, row[np.arange(len(i)), np.maximum(i - 1, 0)], 0.0)
    du = (y - left) / (row[np.arange(len(i)), i] - left)
    v = (j + dv) / height
    p_uv = bin_probabilities(marginal, conditional)[j, i] * width * height
    return (uv_to_direction((i + du) / width, v, rotation_deg),
            p_uv / (2.0 * math.pi ** 2 * np.sin(math.pi * v)))
