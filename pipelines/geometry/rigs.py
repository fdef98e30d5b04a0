"""Camera-to-body chains: how a camera is mounted on the vehicle, as named presets or a chain of transforms.

A chain lists rigid transforms from the camera outwards (camera -> mount -> ... -> body); composing it gives
the camera_to_body of CameraModel. The body's pose in the world (body_to_world) closes the chain.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from iiw.pipelines.errors import ParameterError

# The ACIS rig (Eq. 2 of the ACIS paper): camera z (forward) -> body x, camera x (right) -> body -y,
# camera y (down) -> body -z, the camera 0.13 m ahead of the body origin.
ACIS_CAMERA_TO_BODY = np.array(
    [[0.0, 0.0, 1.0, 0.13], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)

RIG_PRESETS: dict[str, np.ndarray] = {
    # The camera's pose is the body's pose (TUM, hand-held recordings).
    "identity": np.eye(4),
    "acis": ACIS_CAMERA_TO_BODY,
}


def preset(name: str) -> np.ndarray:
    """(4, 4) float64 camera_to_body of a named rig preset; ParameterError listing the presets otherwise."""
    if name not in RIG_PRESETS:
        raise ParameterError(f"unknown camera rig {name!r}; known rigs: {', '.join(sorted(RIG_PRESETS))}")
    return RIG_PRESETS[name].copy()


def compose_chain(links: Sequence[np.ndarray | str]) -> np.ndarray:
    """camera_to_body of a chain listed from the camera outwards: [camera_to_mount, mount_to_body, ...].

    Each link is a (4, 4) rigid transform or a preset name. An empty chain is the identity.
    """
    camera_to_body = np.eye(4)
    for link in links:
        transform = preset(link) if isinstance(link, str) else np.asarray(link, dtype=np.float64)
        if transform.shape != (4, 4):
            raise ParameterError(f"a rig link must be a 4x4 transform or a preset name, not shape {transform.shape}")
        camera_to_body = transform @ camera_to_body
    return camera_to_body
