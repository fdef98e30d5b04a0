"""Monoscopic enhancement (IIW section V.B.1): high-frequency emphasis, unsharp masking and CLAHE.

Every filter takes (H, W) grey or (H, W, 3) RGB, uint8 or uint16, and returns the same shape and dtype.
Colour images are filtered on their luminance and keep their chroma (pipelines.enhance.images).
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict

from iiw.pipelines.enhance.images import Luminance, check_image, cv_depth, gaussian_blur
from iiw.pipelines.images import full_scale
from iiw.pipelines.params import slider
from iiw.pipelines.registry import register


class HighFrequencyEmphasisParams(BaseModel):
    """Parameters of high-frequency emphasis (also used by its stereoscopic form)."""

    model_config = ConfigDict(extra="forbid")

    high_pass_gain: float = slider(
        2.0,
        ge=0.0,
        le=10.0,
        step=0.1,
        help="Sensitivity: gain of the high-pass image (detail finer than the kernel scale); 1 keeps it as is",
    )
    low_pass_fraction: float = slider(
        0.8,
        ge=0.0,
        le=1.0,
        step=0.05,
        unit="fraction",
        help="Fraction of the low-pass image (the smooth background) added back; 1 keeps it, 0 removes it",
    )
    kernel_sigma_px: float = slider(
        3.0,
        ge=0.5,
        le=20.0,
        step=0.5,
        unit="px",
        help="Scale separating low from high frequencies: std of the Gaussian low-pass",
    )


def emphasise(image: np.ndarray, *, params: HighFrequencyEmphasisParams) -> tuple[np.ndarray, Luminance, np.ndarray]:
    """(emphasised image in the input dtype, its Luminance, float32 (H, W) low-pass of the luminance).

    gain * (Y - low) + fraction * low is computed as gain * Y + (fraction - gain) * low in one saturating,
    rounding OpenCV pass.
    """
    luminance = Luminance(image)
    low = gaussian_blur(luminance.values, params.kernel_sigma_px)
    emphasised = cv2.addWeighted(
        luminance.values,
        float(params.high_pass_gain),
        low,
        float(params.low_pass_fraction - params.high_pass_gain),
        0.0,
        dtype=cv_depth(image.dtype),
    )
    return luminance.with_rounded(emphasised), luminance, low


@register("filter", "high_frequency_emphasis", HighFrequencyEmphasisParams)
def high_frequency_emphasis(image: np.ndarray, *, params: HighFrequencyEmphasisParams) -> np.ndarray:
    """High-frequency emphasis: gain x high-pass plus a fraction of the low-pass, as in the IIW's flow chart.

    low = Gaussian(Y, kernel_sigma_px); Y' = high_pass_gain * (Y - low) + low_pass_fraction * low, rounded and
    saturated, where Y is the grey image or a colour image's luminance. Scratches, cracks and corrosion
    texture, all fine detail, are amplified while the smooth background (lighting, shading) is attenuated.
    """
    check_image(image, filter_name="high_frequency_emphasis")
    out, _, _ = emphasise(image, params=params)
    return out


class UnsharpMaskParams(BaseModel):
    """Parameters of unsharp masking."""

    model_config = ConfigDict(extra="forbid")

    amount: float = slider(1.0, ge=0.0, le=5.0, step=0.1, help="How much of the detail is added back (0: none)")
    radius_px: float = slider(2.0, ge=0.5, le=20.0, step=0.5, unit="px", help="Std of the Gaussian blur")
    threshold: float = slider(
        0.0,
        ge=0.0,
        le=255.0,
        step=1.0,
        unit="levels of 255",
        help="Detail smaller than this (in 8-bit grey levels; scaled for 16-bit) is left alone, so noise is "
        "not sharpened",
    )


@register("filter", "unsharp_mask", UnsharpMaskParams)
def unsharp_mask(image: np.ndarray, *, params: UnsharpMaskParams) -> np.ndarray:
    """Sharpening by unsharp masking: the detail (image minus its blur) added back, where it exceeds a threshold.

    detail = Y - Gaussian(Y, radius_px); Y' = Y + amount * detail where |detail| >= threshold (in levels of
    255, times 257 for uint16), Y elsewhere; rounded and saturated. Y: the grey image or the luminance.
    """
    check_image(image, filter_name="unsharp_mask")
    luminance = Luminance(image)
    amount = float(params.amount)
    blurred = gaussian_blur(luminance.values, params.radius_px)
    sharpened = cv2.addWeighted(luminance.values, 1.0 + amount, blurred, -amount, 0.0, dtype=cv_depth(image.dtype))
    if params.threshold > 0:
        limit = np.float32(params.threshold * full_scale(image.dtype) / 255.0)
        small = cv2.absdiff(luminance.values, blurred) < limit
        sharpened[small] = luminance.original[small]
    return luminance.with_rounded(sharpened)


class ClaheParams(BaseModel):
    """Parameters of contrast-limited adaptive histogram equalisation."""

    model_config = ConfigDict(extra="forbid")

    clip_limit: float = slider(
        2.0,
        ge=1.0,
        le=40.0,
        step=0.5,
        help="Contrast limit: a tile's histogram bins are clipped at this multiple of the mean bin count",
    )
    tile_grid: int = slider(8, ge=1, le=32, step=1, help="Tiles across each side of the image (8: an 8x8 grid)")


@register("filter", "clahe", ClaheParams)
def clahe(image: np.ndarray, *, params: ClaheParams) -> np.ndarray:
    """Adaptive histogram equalisation (CLAHE): compensates for uneven lighting, tile by tile.

    OpenCV's CLAHE of the grey image or luminance with a tile_grid x tile_grid grid; 256 bins for uint8,
    65536 for uint16.
    """
    check_image(image, filter_name="clahe")
    grid = (int(params.tile_grid), int(params.tile_grid))
    equaliser = cv2.createCLAHE(clipLimit=float(params.clip_limit), tileGridSize=grid)
    if image.ndim == 2:
        return equaliser.apply(image)
    luminance = Luminance(image)
    return luminance.with_rounded(equaliser.apply(luminance.original))
