"""Light sweeps: several images of one spot of riveted skin under a low-angle directional light rotated around it.

CIMP's pod turned a lamp around a rivet the way an inspector swings a flashlight. What the sweep shows, and how
each thing is rendered here:
- paint: Lambertian, its fine brushing texture and the lamp's fall-off across the view change with the light;
- rivet heads: shaded domes whose lit side turns with the light, ringed by a dark groove;
- cracks: narrow and deep, light falls in and does not return, so they are dark from every direction;
- scratches: shallow grooves with polished walls: shaded (darker than the paint, so a single image can pass one
  for a crack) except when the light comes from across the scratch, where the walls mirror it back as a glint.
The spot is seen straight on at 2 px per millimetre; the ground truth is in the images' pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from iiw.pipelines.errors import ParameterError

PIXELS_PER_MM = 2.0
SWEEP_WIDTH, SWEEP_HEIGHT = 320, 240
LIGHT_ELEVATION_DEG = 20.0
RIVET_RADIUS_MM = 2.75
_GROOVE_MM = 0.6
_PAINT = 166.0
_CRACK_REFLECTANCE = 0.22
_SCRATCH_SHADE = 0.6
_GLINT = 150.0
# Specular lobe of a scratch's walls: cos^k of the angle between the light's azimuth and the scratch's normal.
_GLINT_EXPONENT = 8
_NOISE_STD = 2.5
_OVERSAMPLE = 4


@dataclass(frozen=True)
class SampleSweep:
    """A light sweep of one spot. images: (N, H, W, 3) uint8 RGB; azimuths_deg: (N,) light azimuth per image.

    rivets: (R, 2) float64 rivet centres (x, y) in pixels; rivet_radius_px. cracks, scratches: lists of
    ((K, 2) pixel polyline, width px). crack_mask, scratch_mask: (H, W) bool pixels of each.
    """

    images: np.ndarray
    azimuths_deg: np.ndarray
    rivets: np.ndarray
    rivet_radius_px: float
    cracks: list[tuple[np.ndarray, float]]
    scratches: list[tuple[np.ndarray, float]]
    crack_mask: np.ndarray
    scratch_mask: np.ndarray


def _coverage(shape: tuple[int, int], polyline: np.ndarray, width_px: float) -> np.ndarray:
    """(H, W) float32 0..1 antialiased coverage of a polyline stroke `width_px` wide."""
    height, width = shape
    fine = np.zeros((height * _OVERSAMPLE, width * _OVERSAMPLE), dtype=np.uint8)
    points = np.rint(((polyline + 0.5) * _OVERSAMPLE - 0.5) * 16).astype(np.int32)
    cv2.polylines(fine, [points], False, 255, max(1, int(round(width_px * _OVERSAMPLE))), cv2.LINE_AA, 4)
    return cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


def _walk(rng: np.random.Generator, start: np.ndarray, heading: float, length: float) -> np.ndarray:
    points, travelled = [start], 0.0
    while travelled < length:
        heading += rng.normal(0.0, 0.35)
        run = min(rng.uniform(3.0, 7.0), length - travelled)
        points.append(points[-1] + run * np.array([np.cos(heading), np.sin(heading)]))
        travelled += run
    return np.array(points)


def _layout(rng: np.random.Generator):
    pitch = rng.uniform(25.0, 30.0) * PIXELS_PER_MM
    row_y = SWEEP_HEIGHT / 2 + rng.uniform(-10.0, 10.0)
    first = rng.uniform(0.3, 0.7) * pitch
    xs = np.arange(first, SWEEP_WIDTH - 8, pitch)
    rivets = np.column_stack([xs, np.full(len(xs), row_y)])
    radius = RIVET_RADIUS_MM * PIXELS_PER_MM
    cracks, scratches = [], []
    inner = rivets[(rivets[:, 0] > 30) & (rivets[:, 0] < SWEEP_WIDTH - 30)]
    for centre in inner[rng.permutation(len(inner))[: int(rng.integers(1, 3))]]:
        heading = rng.choice([-1.0, 1.0]) * np.pi / 2 + rng.uniform(-0.8, 0.8)
        start = centre + (radius + _GROOVE_MM * PIXELS_PER_MM + 1.0) * np.array([np.cos(heading), np.sin(heading)])
        cracks.append((_walk(rng, start, heading, rng.uniform(25.0, 60.0)), float(rng.uniform(1.2, 2.2))))
    for _ in range(int(rng.integers(2, 4))):
        middle = rng.uniform([40, 30], [SWEEP_WIDTH - 40, SWEEP_HEIGHT - 30])
        if np.hypot(*(rivets - middle).T).min() < radius + 20:
            continue
        direction = rng.uniform(0.0, np.pi)
        half = rng.uniform(20.0, 50.0) * np.array([np.cos(direction), np.sin(direction)])
        scratches.append((np.array([middle - half, middle + half]), float(rng.uniform(1.0, 1.6)), direction))
    return rivets, radius, cracks, scratches


def generate_sweep(*, seed: int = 0, lights: int = 8) -> SampleSweep:
    """A sweep of `lights` images (light azimuths evenly around the circle) of a spot laid out by `seed`."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, not {seed!r}")
    if not 2 <= lights <= 64:
        raise ParameterError(f"a light sweep needs 2 to 64 lights, not {lights}")
    rng = np.random.default_rng([seed, 7])
    rivets, radius, cracks, scratches = _layout(rng)
    shape = (SWEEP_HEIGHT, SWEEP_WIDTH)
    ys, xs = np.mgrid[:SWEEP_HEIGHT, :SWEEP_WIDTH].astype(np.float32)
    brushing = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigmaX=12.0, sigmaY=0.6)
    brushing *= 0.04 / brushing.std()
    # Dome normals and the groove ring around each head.
    dome_nx = np.zeros(shape, np.float32)
    dome_ny = np.zeros(shape, np.float32)
    dome = np.zeros(shape, bool)
    groove = np.zeros(shape, bool)
    for cx, cy in rivets:
        r = np.hypot(xs - cx, ys - cy)
        head = r <= radius
        dome |= head
        groove |= (r > radius) & (r <= radius + _GROOVE_MM * PIXELS_PER_MM)
        dome_nx[head] = ((xs - cx) / radius)[head] * 0.8
        dome_ny[head] = ((ys - cy) / radius)[head] * 0.8
    dome_nz = np.sqrt(np.clip(1.0 - dome_nx**2 - dome_ny**2, 0.0, 1.0))
    crack_cover = np.zeros(shape, np.float32)
    for points, width in cracks:
        crack_cover = np.maximum(crack_cover, _coverage(shape, points, width))
    scratch_covers = [(_coverage(shape, points, width), direction) for points, width, direction in scratches]
    elevation = np.radians(LIGHT_ELEVATION_DEG)
    azimuths = np.arange(lights) * 360.0 / lights
    images = []
    for k, azimuth in enumerate(np.radians(azimuths)):
        light = np.array([np.cos(azimuth) * np.cos(elevation), np.sin(azimuth) * np.cos(elevation), np.sin(elevation)])
        # The lamp sits off to the side it shines from, so the view darkens away from it.
        falloff = 1.0 - 0.15 * ((xs - SWEEP_WIDTH / 2) * light[0] + (ys - SWEEP_HEIGHT / 2) * light[1]) / SWEEP_WIDTH
        paint = _PAINT * (0.55 + 0.45 * (1.0 + brushing * np.cos(azimuth))) * falloff
        lambert = np.clip(dome_nx * light[0] + dome_ny * light[1] + dome_nz * light[2], 0.0, 1.0)
        image = np.where(dome, _PAINT * (0.35 + 1.3 * lambert) + 60.0 * lambert**20, paint)
        image = np.where(groove, 0.4 * paint, image)
        for cover, direction in scratch_covers:
            across = abs(np.cos(azimuth - (direction + np.pi / 2))) ** _GLINT_EXPONENT
            wall = _SCRATCH_SHADE * paint + _GLINT * across
            image = image + (wall - image) * cover
        image = image + (_CRACK_REFLECTANCE * paint - image) * crack_cover
        noise = np.random.default_rng([seed, 8, k]).normal(0.0, _NOISE_STD, shape)
        grey = np.clip(np.rint(image + noise), 0, 255).astype(np.uint8)
        images.append(np.dstack([grey, grey, grey]))
    scratch_cover = np.zeros(shape, np.float32)
    for cover, _ in scratch_covers:
        scratch_cover = np.maximum(scratch_cover, cover)
    return SampleSweep(
        images=np.stack(images),
        azimuths_deg=azimuths,
        rivets=rivets,
        rivet_radius_px=radius,
        cracks=cracks,
        scratches=[(points, width) for points, width, _ in scratches],
        crack_mask=crack_cover >= 0.5,
        scratch_mask=(scratch_cover >= 0.5) & (crack_cover < 0.5),
    )
