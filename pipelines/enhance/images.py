"""The image contract every filter keeps: (H, W) grey or (H, W, 3) RGB, uint8 or uint16, returned in kind.

Filters compute in float32 on the image's own scale (0..255 or 0..65535) and round back, saturating, to the input
dtype, so a chain can mix filters freely and a 16-bit recording keeps its depth of grey. Colour images are
filtered on their luminance Y (YCrCb, ITU-R BT.601) and keep their chroma: defects are changes of brightness,
hues do not shift, and one channel costs a third of three (the preview follows a slider at 1280x720).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.images import require_image


def check_image(image: np.ndarray, *, filter_name: str) -> None:
    """ParameterError unless `image` is (H, W) or (H, W, 3), uint8 or uint16."""
    require_image(image, owner=f"filter {filter_name!r}")


def check_pair(left: np.ndarray, right: np.ndarray, *, filter_name: str) -> None:
    """ParameterError unless both images are valid and alike in shape and dtype."""
    check_image(left, filter_name=filter_name)
    check_image(right, filter_name=filter_name)
    if left.shape != right.shape or left.dtype != right.dtype:
        raise ParameterError(
            f"filter {filter_name!r}: left and right images differ ({left.shape} {left.dtype} vs "
            f"{right.shape} {right.dtype})"
        )


def cv_depth(dtype: np.dtype) -> int:
    """OpenCV's depth code for uint8 / uint16, for saturating, rounding conversions."""
    return cv2.CV_8U if dtype == np.uint8 else cv2.CV_16U


class Luminance:
    """An image's luminance as float32 (H, W) `values` (and `original`, in its dtype), and a way back to an image
    with a new luminance.

    Grey images are their own luminance; colour ones are split into YCrCb, whose chroma `with_values` keeps.
    """

    def __init__(self, image: np.ndarray):
        self.dtype = image.dtype
        self._ycrcb = None if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2YCrCb)
        # (H, W) luminance in the image's dtype; not to be modified.
        self.original = image if self._ycrcb is None else cv2.extractChannel(self._ycrcb, 0)
        self.values = self.original.astype(np.float32)

    def with_rounded(self, luminance: np.ndarray) -> np.ndarray:
        """The image with luminance `luminance` (already in the image's dtype) and its own chroma. Call it once:
        it reuses the split image's buffer."""
        if self._ycrcb is None:
            return luminance
        cv2.insertChannel(luminance, self._ycrcb, 0)
        return cv2.cvtColor(self._ycrcb, cv2.COLOR_YCrCb2RGB)


def gaussian_blur(values: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian low-pass of float32 `values` with std `sigma` px, kernel 2 * ceil(3 sigma) + 1 wide, borders
    reflected (a flat image stays flat)."""
    size = 2 * math.ceil(3.0 * sigma) + 1
    return cv2.GaussianBlur(values, (size, size), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
