"""Stereoscopic enhancement (IIW section V.B.2) and the display of a stereo pair.

Each filter takes the left image first and the right image of the rectified pair as the keyword `right`
(its registry entry lists the input "right"); both (H, W) grey or (H, W, 3) RGB, uint8 or uint16, alike.
Disparity convention (Middlebury, KITTI): a point at x_left in the left image is at x_right = x_left - d in the
right image; larger d is nearer the viewer.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict

from iiw.pipelines.enhance.chain import StereoPair
from iiw.pipelines.enhance.images import check_pair
from iiw.pipelines.enhance.monoscopic import HighFrequencyEmphasisParams, emphasise
from iiw.pipelines.params import choice, slider
from iiw.pipelines.registry import register

RIGHT = ("right",)


@register("filter", "stereo_emphasis", HighFrequencyEmphasisParams, inputs=RIGHT)
def stereo_emphasis(image: np.ndarray, *, right: np.ndarray, params: HighFrequencyEmphasisParams) -> StereoPair:
    """Stereoscopic high-frequency emphasis: the monoscopic emphasis applied to the left and the right image."""
    check_pair(image, right, filter_name="stereo_emphasis")
    return StereoPair(*(emphasise(side, params=params)[0] for side in (image, right)))


class AugmentedStereoParams(HighFrequencyEmphasisParams):
    """Parameters of augmented-stereoscopic emphasis: the emphasis, the feature threshold and the depth offset."""

    threshold_sigmas: float = slider(
        2.5,
        ge=0.5,
        le=10.0,
        step=0.1,
        unit="std",
        help="Dynamic threshold: a pixel is a feature where its high-pass magnitude exceeds this many standard "
        "deviations of the image's high-pass",
    )
    depth_offset_px: int = slider(
        4,
        ge=-40,
        le=40,
        step=1,
        unit="px",
        help="Extra disparity given to the features: positive makes them loom above the surface, negative sink",
    )


def feature_mask(luminance: np.ndarray, low: np.ndarray, *, threshold_sigmas: float) -> np.ndarray:
    """(H, W) bool: where the high-pass |luminance - low| exceeds threshold_sigmas standard deviations of the
    high-pass over the image (a threshold that follows the image's own contrast). Both float32 (H, W)."""
    high = cv2.subtract(luminance, low)
    _, std = cv2.meanStdDev(high)
    return np.abs(high) > np.float32(threshold_sigmas * float(std[0, 0]))


@register("filter", "augmented_stereo_emphasis", AugmentedStereoParams, inputs=RIGHT)
def augmented_stereo_emphasis(image: np.ndarray, *, right: np.ndarray, params: AugmentedStereoParams) -> StereoPair:
    """Augmented-stereoscopic emphasis: emphasised features overlaid on the originals with extra disparity.

    (1) both images are high-frequency emphasised; (2) each is thresholded dynamically (feature_mask) to pick
    the features of interest; (3) the left image's features are overlaid, with their emphasised values, on the
    original left image in place, and the right image's features on the original right image shifted by
    -depth_offset_px columns (their disparity grows by the offset). Every other pixel is the original's.
    Features shifted past the border are dropped.
    """
    check_pair(image, right, filter_name="augmented_stereo_emphasis")
    out = []
    for side, shift in ((image, 0), (right, -int(params.depth_offset_px))):
        emphasised, luminance, low = emphasise(side, params=params)
        features = shifted(
            feature_mask(luminance.values, low, threshold_sigmas=params.threshold_sigmas), right_px=shift, down_px=0
        )
        overlaid = side.copy()
        overlaid[features] = shifted(emphasised, right_px=shift, down_px=0)[features]
        out.append(overlaid)
    return StereoPair(*out)


class DisparityAdjustParams(BaseModel):
    """Parameters of the displayed pair's disparity adjustment."""

    model_config = ConfigDict(extra="forbid")

    horizontal_px: int = slider(
        0,
        ge=-100,
        le=100,
        step=1,
        unit="px",
        help="Shift of the right image to the right (adds to every disparity: the scene recedes)",
    )
    vertical_px: int = slider(
        0, ge=-50, le=50, step=1, unit="px", help="Shift of the right image downwards (corrects vertical misalignment)"
    )


def shifted(image: np.ndarray, *, right_px: int, down_px: int) -> np.ndarray:
    """`image` moved right by right_px and down by down_px pixels (negative: left, up); uncovered pixels 0."""
    height, width = image.shape[:2]
    out = np.zeros_like(image)
    if abs(right_px) >= width or abs(down_px) >= height:
        return out
    source_y = slice(max(0, -down_px), height - max(0, down_px))
    source_x = slice(max(0, -right_px), width - max(0, right_px))
    target_y = slice(max(0, down_px), height - max(0, -down_px))
    target_x = slice(max(0, right_px), width - max(0, -right_px))
    out[target_y, target_x] = image[source_y, source_x]
    return out


@register("filter", "disparity_adjust", DisparityAdjustParams, inputs=RIGHT)
def disparity_adjust(image: np.ndarray, *, right: np.ndarray, params: DisparityAdjustParams) -> StereoPair:
    """Horizontal and vertical disparity adjustment, so the viewer can fuse the displayed pair comfortably.

    The left image is unchanged; the right image moves by (horizontal_px, vertical_px), black where uncovered.
    """
    check_pair(image, right, filter_name="disparity_adjust")
    return StereoPair(image.copy(), shifted(right, right_px=int(params.horizontal_px), down_px=int(params.vertical_px)))


class StereoViewParams(BaseModel):
    """Parameters of the stereo display."""

    model_config = ConfigDict(extra="forbid")

    mode: Literal["side_by_side", "anaglyph", "over_under"] = choice(
        "anaglyph",
        help="side_by_side: left | right; anaglyph: red from the left image, green and blue from the right (for "
        "red-cyan glasses); over_under: left above right",
    )


@register("filter", "stereo_view", StereoViewParams, inputs=RIGHT)
def stereo_view(image: np.ndarray, *, right: np.ndarray, params: StereoViewParams) -> np.ndarray:
    """The pair composed into one image for the browser: side-by-side, red-cyan anaglyph or over-under.

    side_by_side: (H, 2W[, 3]); over_under: (2H, W[, 3]); anaglyph: (H, W, 3) RGB, red channel from the left image
    and green and blue from the right (grey images count as all three channels). Put it last in a chain: it is for
    viewing, and a chain that is processed must keep the frame's size.
    """
    check_pair(image, right, filter_name="stereo_view")
    if params.mode == "side_by_side":
        return np.concatenate([image, right], axis=1)
    if params.mode == "over_under":
        return np.concatenate([image, right], axis=0)
    left_rgb, right_rgb = (side if side.ndim == 3 else np.repeat(side[..., None], 3, axis=2) for side in (image, right))
    return np.concatenate([left_rgb[..., :1], right_rgb[..., 1:]], axis=2)
