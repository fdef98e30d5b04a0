"""Paints a PanelLayout into the panel texture: painted aluminium, seams, rivet domes and defects.

Strokes and fills are drawn four times oversampled and averaged down, so line widths below a texel come out
as partial coverage instead of jagged one-texel lines; a final slight blur keeps the warp into the camera
image (about 1.7 texels per pixel at 1 m) from aliasing.
"""

from __future__ import annotations

import cv2
import numpy as np

from iiw.pipelines.sample.layout import RIVET_RADIUS_MM, PanelLayout
from iiw.pipelines.sample.panel import TEXTURE_HEIGHT, TEXTURE_WIDTH
from iiw.pipelines.sample.variation import Variation

PAINT_COLOUR = (166, 170, 174)
SEAM_COLOUR = (112, 115, 119)
SEAM_WIDTH_MM = 1.5
_GROOVE_COLOUR = (72, 74, 77)
_GROOVE_WIDTH_MM = 0.6
_LIGHT_DIRECTION = np.array([-0.45, -0.55, 0.70]) / np.linalg.norm([-0.45, -0.55, 0.70])
_DOME_FLATTENING = 1.6
_OVERSAMPLE = 4
_SPRITE_OVERSAMPLE = 8
_SHIFT_BITS = 4
_BRUSHING_STD = 2.5
_GRIME_COLOUR = (96, 88, 74)
_ANTIALIAS_SIGMA_TEXELS = 0.7


def paint_panel(
    layout: PanelLayout,
    rng: np.random.Generator,
    *,
    variation: Variation | None = None,
    variation_rng: np.random.Generator | None = None,
) -> np.ndarray:
    """(TEXTURE_HEIGHT, TEXTURE_WIDTH, 3) uint8 RGB texture of the panel, one texel per millimetre.

    variation: its paint colour and texture, grime, added seams and scratches and rivet shading, the grime and
    orange peel drawn from variation_rng (so `rng` draws what it draws for the default panel).
    """
    variation = variation or Variation()
    paint = variation.paint_rgb or PAINT_COLOUR
    brushing = variation.paint_texture if variation.paint_texture is not None else _BRUSHING_STD
    canvas = _painted_aluminium(rng, colour=paint, brushing_std=brushing)
    if variation_rng is not None and variation.paint_texture is not None:
        canvas += _orange_peel(variation_rng, variation.paint_texture)[..., None]
    if variation_rng is not None and variation.dirt:
        _blend_field(canvas, _grime(variation_rng, variation.dirt), _GRIME_COLOUR)
    default_seams = len(layout.seams_mm) - len(layout.added_seams)
    for seam in layout.seams_mm[:default_seams]:
        _blend(canvas, _coverage(seam, width_mm=SEAM_WIDTH_MM), SEAM_COLOUR)
    for line, seam in zip(layout.seams_mm[default_seams:], layout.added_seams, strict=True):
        _blend(canvas, _coverage(line, width_mm=seam.width_mm), tuple(c * seam.shade for c in paint))
        if seam.step_mm > 0:
            # The raised skin's lit lip, just past the dark joint.
            across = np.array([0.0, 1.0]) if seam.axis == "horizontal" else np.array([1.0, 0.0])
            lip = line + (seam.width_mm / 2 + 0.5) * across
            _blend(canvas, _coverage(lip, width_mm=0.6), tuple(min(255.0, c * 1.25) for c in paint))
    by_kind = {kind: [d for d in layout.defects if d.kind == kind] for kind in ("crack", "scratch", "paint-chip")}
    for scratch in by_kind["scratch"]:
        _blend(canvas, _coverage(scratch.polyline_mm, width_mm=scratch.width_mm), scratch.colour)
    for scratch in layout.scratches:
        # Bright burred edges either side of a shallow groove a little darker than the paint.
        _blend(canvas, _coverage(scratch.polyline_mm, width_mm=2.4 * scratch.width_mm), scratch.colour)
        _blend(canvas, _coverage(scratch.polyline_mm, width_mm=0.8 * scratch.width_mm), tuple(c * 0.8 for c in paint))
    for chip in by_kind["paint-chip"]:
        if chip.outline_mm is not None:
            _blend(canvas, _coverage(chip.outline_mm, width_mm=None), chip.colour)
    pattern = variation.rivets
    if pattern is None:
        _stamp_rivets(canvas, layout.rivets_mm, _rivet_sprite())
    else:
        azimuth = np.radians(pattern.light_azimuth_deg)
        light = np.array([np.cos(azimuth), -np.sin(azimuth), 1.2])
        sprite = _rivet_sprite(radius_mm=pattern.radius_mm, light=light / np.linalg.norm(light), relief=pattern.relief)
        _stamp_rivets(canvas, layout.rivets_mm, sprite, paint=paint)
    for crack in by_kind["crack"]:
        _blend(canvas, _coverage(crack.polyline_mm, width_mm=crack.width_mm), crack.colour)
    canvas = cv2.GaussianBlur(canvas, (0, 0), _ANTIALIAS_SIGMA_TEXELS)
    return np.clip(np.rint(canvas), 0, 255).astype(np.uint8)


def _painted_aluminium(rng: np.random.Generator, *, colour, brushing_std: float) -> np.ndarray:
    """(H, W, 3) float32 paint with fine horizontal brushing (std brushing_std grey levels) and a faint
    large-scale mottle."""
    shape = (TEXTURE_HEIGHT, TEXTURE_WIDTH)
    brushing = cv2.GaussianBlur(rng.standard_normal(shape, dtype=np.float32), (0, 0), sigmaX=15.0, sigmaY=0.5)
    brushing *= brushing_std / brushing.std()
    coarse = rng.standard_normal((TEXTURE_HEIGHT // 100 + 2, TEXTURE_WIDTH // 100 + 2)).astype(np.float32)
    mottle = 3.0 * cv2.resize(coarse, (TEXTURE_WIDTH, TEXTURE_HEIGHT), interpolation=cv2.INTER_CUBIC)
    return np.array(colour, dtype=np.float32) + (brushing + mottle)[..., None]


def _orange_peel(rng: np.random.Generator, std: float) -> np.ndarray:
    """(H, W) float32 isotropic paint texture a few millimetres across, std grey levels."""
    peel = cv2.GaussianBlur(rng.standard_normal((TEXTURE_HEIGHT, TEXTURE_WIDTH), dtype=np.float32), (0, 0), 1.5)
    return peel * (std / peel.std())


def _grime(rng: np.random.Generator, fraction: float) -> np.ndarray:
    """(H, W) float32 0..0.4 soft-edged grime cover over about `fraction` of the panel, faintly streaked."""
    coarse = rng.standard_normal((TEXTURE_HEIGHT // 40 + 2, TEXTURE_WIDTH // 40 + 2)).astype(np.float32)
    field = cv2.resize(coarse, (TEXTURE_WIDTH, TEXTURE_HEIGHT), interpolation=cv2.INTER_CUBIC)
    streaks = cv2.GaussianBlur(
        rng.standard_normal((TEXTURE_HEIGHT, TEXTURE_WIDTH), dtype=np.float32), (0, 0), sigmaX=6.0, sigmaY=30.0
    )
    field += 0.4 * streaks / streaks.std()
    threshold = np.quantile(field, 1.0 - fraction)
    return np.clip((field - threshold) / 0.8, 0.0, 1.0) * 0.4


def _blend_field(canvas: np.ndarray, alpha: np.ndarray, colour) -> None:
    canvas += (np.array(colour, dtype=np.float32) - canvas) * alpha[..., None]


def _coverage(points_mm: np.ndarray, *, width_mm: float | None) -> tuple[tuple[slice, slice], np.ndarray]:
    """Where a stroke (width_mm given) or a filled polygon (None) lies: texture window and its 0..1 coverage."""
    pad = (width_mm or 0.0) / 2 + 2.0
    low = np.maximum(np.floor(points_mm.min(axis=0) - pad), 0).astype(int)
    high = np.minimum(np.ceil(points_mm.max(axis=0) + pad) + 1, [TEXTURE_WIDTH, TEXTURE_HEIGHT]).astype(int)
    width, height = high - low
    fine = np.zeros((height * _OVERSAMPLE, width * _OVERSAMPLE), dtype=np.uint8)
    # Texel centre x sits at oversampled x * k + (k - 1) / 2 once averaged down.
    fine_points = ((points_mm - low) * _OVERSAMPLE + (_OVERSAMPLE - 1) / 2) * (1 << _SHIFT_BITS)
    fine_points = np.rint(fine_points).astype(np.int32)
    if width_mm is None:
        cv2.fillPoly(fine, [fine_points], 255, cv2.LINE_AA, _SHIFT_BITS)
    else:
        thickness = max(1, round(width_mm * _OVERSAMPLE))
        cv2.polylines(fine, [fine_points], False, 255, thickness, cv2.LINE_AA, _SHIFT_BITS)
    alpha = cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    return (slice(low[1], high[1]), slice(low[0], high[0])), alpha


def _blend(canvas: np.ndarray, coverage: tuple[tuple[slice, slice], np.ndarray], colour) -> None:
    window, alpha = coverage
    region = canvas[window]
    region += (np.array(colour, dtype=np.float32) - region) * alpha[..., None]


def _stamp_rivets(canvas: np.ndarray, centres_mm: np.ndarray, sprite, *, paint=PAINT_COLOUR) -> None:
    """Composite one shaded dome sprite (premultiplied RGB for PAINT_COLOUR paint, alpha) at every (integer) rivet
    centre; heads take the paint's colour."""
    premultiplied, alpha = sprite
    if tuple(paint) != PAINT_COLOUR:
        premultiplied = premultiplied * (np.array(paint, dtype=np.float32) / np.array(PAINT_COLOUR, np.float32))
    half = alpha.shape[0] // 2
    for u, v in centres_mm.astype(int):
        window = canvas[v - half : v + half + 1, u - half : u + half + 1]
        window *= 1.0 - alpha[..., None]
        window += premultiplied


def _rivet_sprite(
    *, radius_mm: float = RIVET_RADIUS_MM, light: np.ndarray = _LIGHT_DIRECTION, relief: float = _DOME_FLATTENING
) -> tuple[np.ndarray, np.ndarray]:
    """A dome-head rivet lit from `light` (unit vector; default the upper left), its height relief times the
    circle's, ringed by a dark groove: premultiplied RGB and alpha."""
    half = int(np.ceil(radius_mm + _GROOVE_WIDTH_MM + 1))
    size = (2 * half + 1) * _SPRITE_OVERSAMPLE
    offsets = (np.arange(size) + 0.5) / _SPRITE_OVERSAMPLE - 0.5 - half
    dx, dy = np.meshgrid(offsets, offsets)
    radius = np.hypot(dx, dy)
    height = np.sqrt(np.clip(radius_mm**2 - radius**2, 0.0, None)) * relief
    normals = np.dstack([dx, dy, height])
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    lambert = np.clip(normals @ light, 0.0, 1.0)
    head = np.array(PAINT_COLOUR) * (0.45 + 0.7 * lambert[..., None]) + 70.0 * lambert[..., None] ** 24
    head_mask = radius <= radius_mm
    groove_mask = ~head_mask & (radius <= radius_mm + _GROOVE_WIDTH_MM)
    colour = np.where(head_mask[..., None], head, np.array(_GROOVE_COLOUR, dtype=np.float64))
    alpha = (head_mask | groove_mask).astype(np.float32)
    coarse = (2 * half + 1, 2 * half + 1)
    premultiplied = cv2.resize((colour * alpha[..., None]).astype(np.float32), coarse, interpolation=cv2.INTER_AREA)
    return premultiplied, cv2.resize(alpha, coarse, interpolation=cv2.INTER_AREA)
