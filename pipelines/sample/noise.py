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


def illumination_gain(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """(height, width) float32 gain: radial vignetting times a faint linear lighting gradient."""
    x = (np.arange(width) - (width - 1) / 2) / ((width - 1) / 2)
    y = (np.arange(height) - (height - 1) / 2) / ((width - 1) / 2)
    squared_radius = x[None, :] ** 2 + y[:, None] ** 2
    vignette = 1.0 - VIGNETTE_AT_CORNER * squared_radius / squared_radius.max()
    slope = rng.normal(size=2)
    slope *= LIGHTING_GRADIENT / np.linalg.norm(slope)
    gradient = 1.0 + slope[0] * x[None, :] + slope[1] * y[:, None]
    return (vignette * gradient).astype(np.float32)


def expose(radiance: np.ndarray, *, gain: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 RGB radiance -> (H, W, 3) uint8 image shaded by the (H, W) gain, with Gaussian noise."""
    image = radiance.astype(np.float32) * gain[..., None]
    image += rng.standard_normal(radiance.shape, dtype=np.float32) * COLOUR_NOISE_STD
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def sense_depth(depth: np.ndarray, *, rng: np.random.Generator, noise_per_m2: float = DEPTH_NOISE_PER_M2) -> np.ndarray:
    """(H, W) float32 exact depth, metres -> sensor depth: noise std noise_per_m2 z^2 (default 0.005), 1 mm
    steps, 0 in holes.

    Holes are a few elliptical blobs plus DROPOUT_FRACTION of single pixels.
    """
    noisy = depth + rng.standard_normal(depth.shape, dtype=np.float32) * (np.float32(noise_per_m2) * depth * depth)
    sensed = (np.rint(noisy / DEPTH_STEP_M) * DEPTH_STEP_M).astype(np.float32)
    holes = np.zeros(depth.shape, dtype=np.uint8)
    height, width = depth.shape
    for _ in range(int(rng.integers(2, 5))):
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        axes = (int(rng.integers(6, 29)), int(rng.integers(6, 29)))
        cv2.ellipse(holes, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    sensed[(holes > 0) | (rng.random(depth.shape, dtype=np.float32) < DROPOUT_FRACTION)] = 0.0
    return sensed
