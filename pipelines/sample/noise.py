"""What an RGB-D sensor like the RealSense D455 does to a perfect view: shading, noise, quantisation, holes."""

from __future__ import annotations

import cv2
import numpy as np

COLOUR_NOISE_STD = 2.5
VIGNETTE_AT_CORNER = 0.25
LIGHTING_GRADIENT = 0.08
DEPTH_NOISE_PER_M2 = 0.005
DEPTH_STEP_M = 0.001
DROPOUT_FRACTION = 0.01


def illumination_gain(
    width: int,
    height: int,
    rng: np.random.Generator,
    *,
    vignette_at_corner: float = VIGNETTE_AT_CORNER,
    lighting_gradient: float = LIGHTING_GRADIENT,
) -> np.ndarray:
    """(height, width) float32 gain: radial vignetting (vignette_at_corner lost at the corners) times a linear
    lighting gradient (lighting_gradient gained from the centre to the side edge, in a direction from `rng`)."""
    x = (np.arange(width) - (width - 1) / 2) / ((width - 1) / 2)
    y = (np.arange(height) - (height - 1) / 2) / ((width - 1) / 2)
    squared_radius = x[None, :] ** 2 + y[:, None] ** 2
    vignette = 1.0 - vignette_at_corner * squared_radius / squared_radius.max()
    slope = rng.normal(size=2)
    slope *= lighting_gradient / np.linalg.norm(slope)
    gradient = 1.0 + slope[0] * x[None, :] + slope[1] * y[:, None]
    return (vignette * gradient).astype(np.float32)


def expose(radiance: np.ndarray, *, gain: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 RGB radiance -> (H, W, 3) uint8 image shaded by the (H, W) gain, with Gaussian noise."""
    image = radiance.astype(np.float32) * gain[..., None]
    image += rng.standard_normal(radiance.shape, dtype=np.float32) * COLOUR_NOISE_STD
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def sense_depth(
    depth: np.ndarray,
    *,
    rng: np.random.Generator,
    noise_per_m2: float = DEPTH_NOISE_PER_M2,
    error_per_m2: np.ndarray | np.float32 | float | None = None,
) -> np.ndarray:
    """(H, W) float32 exact depth, metres -> sensor depth: noise std noise_per_m2 z^2 (default 0.005), 1 mm
    steps, 0 in holes. error_per_m2: an (H, W) or scalar systematic error e, depth += e z^2 (bias, correlated
    noise), added before the quantisation.

    Holes are a few elliptical blobs plus DROPOUT_FRACTION of single pixels.
    """
    noisy = depth + rng.standard_normal(depth.shape, dtype=np.float32) * (np.float32(noise_per_m2) * depth * depth)
    if error_per_m2 is not None:
        noisy += (np.float32(error_per_m2) * depth * depth).astype(np.float32)
    sensed = (np.rint(noisy / DEPTH_STEP_M) * DEPTH_STEP_M).astype(np.float32)
    holes = np.zeros(depth.shape, dtype=np.uint8)
    height, width = depth.shape
    for _ in range(int(rng.integers(2, 5))):
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        axes = (int(rng.integers(6, 29)), int(rng.integers(6, 29)))
        cv2.ellipse(holes, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    sensed[(holes > 0) | (rng.random(depth.shape, dtype=np.float32) < DROPOUT_FRACTION)] = 0.0
    return sensed


def smooth_field(shape: tuple[int, int], rng: np.random.Generator, *, scale_px: float) -> np.ndarray:
    """(H, W) float32 zero-mean, unit-std Gaussian random field whose features are about scale_px across."""
    height, width = shape
    step = max(1, int(scale_px // 4))
    coarse = rng.standard_normal((height // step + 2, width // step + 2), dtype=np.float32)
    blurred = cv2.GaussianBlur(coarse, (0, 0), max(scale_px / step / 2, 0.5))
    field = cv2.resize(blurred, (width + 2 * step, height + 2 * step), interpolation=cv2.INTER_CUBIC)
    field = field[step : step + height, step : step + width]
    return (field - field.mean()) / max(float(field.std()), 1e-6)


def patch_dropout(shape: tuple[int, int], rng: np.random.Generator, *, fraction: float) -> np.ndarray:
    """(H, W) bool: patches of lost depth (dark, shiny or edge pixels) covering `fraction` of the image."""
    if fraction <= 0:
        return np.zeros(shape, dtype=bool)
    field = smooth_field(shape, rng, scale_px=12.0)
    threshold = np.partition(field.ravel(), -int(round(fraction * field.size)))[-int(round(fraction * field.size))]
    return field >= threshold


def motion_blur(image: np.ndarray, *, length_px: float, angle_rad: float) -> np.ndarray:
    """(H, W, C) float32 image smeared along a line length_px long at angle_rad (image x right, y down)."""
    if length_px < 0.5:
        return image
    half = int(np.ceil(length_px / 2))
    size = 2 * half + 1
    kernel = np.zeros((size * 8, size * 8), np.uint8)
    direction = np.array([np.cos(angle_rad), np.sin(angle_rad)]) * length_px / 2 * 8
    centre = np.array([size * 4 - 0.5, size * 4 - 0.5])
    ends = [np.rint((centre + sign * direction) * 16).astype(int) for sign in (-1, 1)]
    cv2.line(kernel, tuple(ends[0]), tuple(ends[1]), 255, 8, cv2.LINE_AA, 4)
    kernel = cv2.resize(kernel, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32)
    return cv2.filter2D(image, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REFLECT)


def glare(shape: tuple[int, int], spots: np.ndarray) -> np.ndarray:
    """(H, W) float32 radiance added by specular spots: (S, 4) rows of x, y, radius px and peak grey levels."""
    height, width = shape
    ys, xs = np.mgrid[:height, :width].astype(np.float32)
    added = np.zeros(shape, np.float32)
    for x, y, radius, peak in spots:
        added += np.float32(peak) * np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / np.float32(2 * radius**2))
    return added
