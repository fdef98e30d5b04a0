"""The deterministic synthetic sample flight: a riveted, cracked aircraft skin panel seen by an RGB-D camera."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.sample.camera import SAMPLE_CAMERA, stereo_camera
from iiw.pipelines.sample.layout import ground_truth, layout_panel
from iiw.pipelines.sample.noise import expose, illumination_gain, sense_depth
from iiw.pipelines.sample.options import RenderOptions
from iiw.pipelines.sample.render import render_colour, render_depth
from iiw.pipelines.sample.texture import paint_panel
from iiw.pipelines.sample.trajectory import FRAME_INTERVAL_S, Trajectory, body_poses

DEFAULT_FRAMES = 40
SAMPLE_STRUCTURE = {"kind": "aircraft", "identifier": "N-SAMPLE"}

# Independent random streams, so that e.g. the frame count never changes the panel.
_LAYOUT_STREAM, _TEXTURE_STREAM, _TRAJECTORY_STREAM, _ILLUMINATION_STREAM, _FRAME_STREAM = range(1, 6)


@dataclass(frozen=True, eq=False)
class SampleFlight:
    """A synthetic recording, rendered frame by frame on demand.

    ground_truth: docs/flight-format.md's ground_truth.json content (world metres) plus "rivets".
    body_poses: frame_count (4, 4) float64 body-to-world poses. texture: the panel texture (H, W, 3) uint8.
    """

    name: str
    structure: dict
    camera: CameraModel
    frame_count: int
    ground_truth: dict
    seed: int
    body_poses: tuple[np.ndarray, ...] = field(repr=False)
    texture: np.ndarray = field(repr=False)
    illumination: np.ndarray = field(repr=False)
    options: RenderOptions = RenderOptions()

    def frames(self) -> Iterator[Frame]:
        """The frames in order; each is rendered when asked for and is the same on every call."""
        for index, body_to_world in enumerate(self.body_poses):
            rng = np.random.default_rng([self.seed, _FRAME_STREAM, index])
            camera_to_world = body_to_world @ self.camera.camera_to_body
            colour = expose(render_colour(self.texture, self.camera, camera_to_world), gain=self.illumination, rng=rng)
            depth = sense_depth(
                render_depth(self.camera, camera_to_world), rng=rng, noise_per_m2=self.options.depth_noise_per_m2
            )
            right = None
            if self.camera.right is not None:
                right_to_world = camera_to_world @ np.linalg.inv(self.camera.right.extrinsics())
                right = expose(
                    render_colour(self.texture, self.camera, right_to_world), gain=self.illumination, rng=rng
                )
            yield Frame(
                index=index,
                timestamp=round(index * FRAME_INTERVAL_S, 6),
                colour=colour,
                depth=depth if self.options.depth else None,
                body_to_world=body_to_world.copy(),
                right=right,
            )


def generate_flight(
    *, trajectory: Trajectory = "line", seed: int = 0, frames: int | None = None, options: RenderOptions | None = None
) -> SampleFlight:
    """The sample flight for `trajectory` ('line' or 'zigzag'), panel and noise fixed by `seed` (>= 0).

    frames: number of frames (default 40), spread evenly along the trajectory at 10 Hz.
    options: standoff, depth noise and stereo right camera (pipelines.sample.options; default: the 1 m RGB-D
    flight).
    The same arguments always give byte-identical frames; the panel depends on the seed alone.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, not {seed!r}")
    options = options or RenderOptions()
    camera = SAMPLE_CAMERA if options.stereo_baseline_m is None else stereo_camera(options.stereo_baseline_m)
    layout = layout_panel(np.random.default_rng([seed, _LAYOUT_STREAM]))
    poses = body_poses(
        trajectory,
        frames=DEFAULT_FRAMES if frames is None else frames,
        camera_to_body=camera.camera_to_body,
        rng=np.random.default_rng([seed, _TRAJECTORY_STREAM]),
        standoff_m=options.standoff_m,
    )
    return SampleFlight(
        name=f"sample-{trajectory}-s{seed}{options.name_suffix()}",
        structure=dict(SAMPLE_STRUCTURE),
        camera=camera,
        frame_count=len(poses),
        ground_truth=ground_truth(layout),
        seed=seed,
        body_poses=tuple(poses),
        texture=paint_panel(layout, np.random.default_rng([seed, _TEXTURE_STREAM])),
        illumination=illumination_gain(
            camera.width, camera.height, np.random.default_rng([seed, _ILLUMINATION_STREAM])
        ),
        options=options,
    )
