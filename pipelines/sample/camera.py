"""The RGB-D camera of the sample flights and its mounting on the vehicle."""
from __future__ import annotations

import numpy as np

from pipelines.frames import CameraModel

# The ACIS rig (Eq. 2 of the ACIS paper): camera z (forward) -> body x, camera x (right) -> body -y,
# camera y (down) -> body -z, the camera 0.13 m ahead of the body origin.
ACIS_CAMERA_TO_BODY = np.array(
    [[0.0, 0.0, 1.0, 0.13], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)

SAMPLE_CAMERA = CameraModel(
    fx=600.0,
    fy=600.0,
    cx=424.0,
    cy=240.0,
    width=848,
    height=480,
    depth_scale=1000.0,
    camera_to_body=ACIS_CAMERA_TO_BODY,
)
