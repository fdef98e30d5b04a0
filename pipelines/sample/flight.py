"""The deterministic synthetic sample flight: a riveted, cracked aircraft skin panel seen by an RGB-D camera."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings import write_recording
from iiw.pipelines.sample.camera import sample_camera, stereo_camera
from iiw.pipelines.sample.layout import ground_truth, layout_panel
from iiw.pipelines.sample.noise import expose, illumination_gain, sense_depth
from iiw.pipelines.sample.options import RenderOptions
from iiw.pipelines.sample.render import render_colour, render_depth
from iiw.pipelines.sample.scene import PanelSurface, build_surface, render_surface_colour, render_surface_depth
from iiw.pipelines.sample.texture import paint_panel
from iiw.pipelines.sample.trajectory import Trajectory, body_poses
from iiw.pipelines.sample.variation import Variation
from iiw.pipelines.sample.varied import (
    FrameKnobs,
    draw_frame_knobs,
    draw_glare,
    recorded_poses,
    sense_varied_depth,
    varied_radiance,
)

DEFAULT_FRAMES = 40
SAMPLE_STRUCTURE = {"kind": "aircraft", "identifier": "N-SAMPLE"}

# Independent random streams, so that e.g. the frame count never changes the panel; a Variation's draws use
# streams of their own (variation.py, varied.py), so the default flight draws the same with or without one.
_LAYOUT_STREAM, _TEXTURE_STREAM, _TRAJECTORY_STREAM, _ILLUMINATION_STREAM, _FRAME_STREAM = range(1, 6)
_VARIED_TEXTURE_STREAM, _SURFACE_STREAM = 12, 13


@dataclass(frozen=True, eq=False)
class SampleFlight:
    """A synthetic recording, rendered frame by frame on demand.

    ground_truth: docs/flight-format.md's ground_truth.json content (world metres) plus "rivets" and
    "non_defects". body_poses: frame_count (4, 4) float64 body-to-world poses as recorded. texture: the panel
    texture (H, W, 3) uint8.
    variation: what this flight varies (Variation() for the default flight); surface: its stepped or edged
    panel, None for the flat default one; true_body_poses: the poses the frames were rendered from when the
    recorded ones carry an error, else None; knobs: each frame's exposure, blur and depth bias draws; glare:
    (H, W) float32 radiance the glare adds, None without glare.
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
    variation: Variation = Variation()
    surface: PanelSurface | None = None
    true_body_poses: tuple[np.ndarray, ...] | None = field(default=None, repr=False)
    knobs: tuple[FrameKnobs, ...] = field(default=(), repr=False)
    glare: np.ndarray | None = field(default=None, repr=False)

    def frames(self) -> Iterator[Frame]:
        """The frames in order; each is rendered when asked for and is the same on every call."""
        for index, recorded in enumerate(self.body_poses):
            rng = np.random.default_rng([self.seed, _FRAME_STREAM, index])
            true_pose = recorded if self.true_body_poses is None else self.true_body_poses[index]
            camera_to_world = true_pose @ self.camera.camera_to_body
            knobs = self.knobs[index] if self.knobs else None
            colour = self._colour(camera_to_world, knobs, rng)
            depth = self._depth(camera_to_world, knobs, index, rng)
            right = None
            if self.camera.right is not None:
                right_to_world = camera_to_world @ np.linalg.inv(self.camera.right.extrinsics())
                right = self._colour(right_to_world, knobs, rng)
            yield Frame(
                index=index,
                timestamp=round(index * (1 / self.options.frame_rate_hz), 6),
                colour=colour,
                depth=depth if self.options.depth else None,
                body_to_world=recorded.copy(),
                right=right,
            )

    def write(self, out: Path, *, layout: str = "native", progress: Callable[[int], None] | None = None) -> Path:
        """Render the flight into a recording at `out` in one of pipelines.recordings' layouts, with its structure
        and ground truth where the layout keeps them; returns the file or folder made. progress: called with the
        frames written so far."""
        return write_recording(
            out,
            layout=layout,
            name=self.name,
            structure=self.structure,
            camera=self.camera,
            frames=self.frames(),
            ground_truth=self.ground_truth,
            progress=progress,
        )

    def _colour(self, camera_to_world: np.ndarray, knobs: FrameKnobs | None, rng: np.random.Generator) -> np.ndarray:
        if self.surface is None:
            radiance = render_colour(self.texture, self.camera, camera_to_world)
        else:
            radiance = render_surface_colour(self.surface, self.texture, self.camera, camera_to_world)
        gain = self.illumination
        if knobs is not None:
            radiance = varied_radiance(radiance, glare=self.glare, knobs=knobs)
            gain = gain * np.float32(knobs.exposure_gain)
        return expose(radiance, gain=gain, rng=rng)

    def _depth(
        self, camera_to_world: np.ndarray, knobs: FrameKnobs | None, index: int, rng: np.random.Generator
    ) -> np.ndarray:
        if self.surface is None:
            exact = render_depth(self.camera, camera_to_world)
        else:
            exact = render_surface_depth(self.surface, self.camera, camera_to_world)
        if knobs is None:
            return sense_depth(exact, rng=rng, noise_per_m2=self.options.depth_noise_per_m2)
        return sense_varied_depth(
            exact,
            rng=rng,
            noise_per_m2=self.options.depth_noise_per_m2,
            variation=self.variation,
            knobs=knobs,
            seed=self.seed,
            index=index,
        )


def generate_flight(
    *,
    trajectory: Trajectory = "line",
    seed: int = 0,
    frames: int | None = None,
    options: RenderOptions | None = None,
    variation: Variation | None = None,
) -> SampleFlight:
    """The sample flight for `trajectory` ('line' or 'zigzag'), panel and noise fixed by `seed` (>= 0).

    frames: number of frames (default 40), spread evenly along the trajectory at 10 Hz.
    options: standoff, depth noise and stereo right camera (pipelines.sample.options; default: the 1 m RGB-D
    flight), frame rate and image size.
    variation: what the flight varies beyond the default (pipelines.sample.variation; Variation.draw(seed) for
    all of it); None or Variation() renders the default flight.
    The same arguments always give byte-identical frames; the panel depends on the seed and variation alone.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, not {seed!r}")
    options = options or RenderOptions()
    variation = variation or Variation()
    camera = sample_camera(*options.image_size)
    if options.stereo_baseline_m is not None:
        camera = stereo_camera(options.stereo_baseline_m, camera)
    layout = layout_panel(np.random.default_rng([seed, _LAYOUT_STREAM]), variation=variation)
    poses = body_poses(
        trajectory,
        frames=DEFAULT_FRAMES if frames is None else frames,
        camera_to_body=camera.camera_to_body,
        rng=np.random.default_rng([seed, _TRAJECTORY_STREAM]),
        standoff_m=options.standoff_m,
    )
    surface = build_surface(variation, np.random.default_rng([seed, _SURFACE_STREAM]))
    truth = ground_truth(layout, surface=surface)
    lighting = {}
    if variation.vignette is not None:
        lighting["vignette_at_corner"] = variation.vignette
    if variation.lighting_gradient is not None:
        lighting["lighting_gradient"] = variation.lighting_gradient
    name = f"sample-{trajectory}-s{seed}{options.name_suffix()}"
    true_body_poses: tuple[np.ndarray, ...] | None = None
    knobs: tuple[FrameKnobs, ...] = ()
    glare: np.ndarray | None = None
    if not variation.is_default:
        name += "-varied"
        truth["variation"] = json.loads(json.dumps(variation.to_json()))
        true_body_poses = tuple(poses) if variation.pose_error is not None else None
        knobs = draw_frame_knobs(variation, seed=seed, poses=poses, camera=camera)
        glare = draw_glare(variation, seed=seed, camera=camera)
        poses = recorded_poses(variation, seed=seed, poses=poses)
    return SampleFlight(
        name=name,
        structure=dict(SAMPLE_STRUCTURE),
        camera=camera,
        frame_count=len(poses),
        ground_truth=truth,
        seed=seed,
        body_poses=tuple(poses),
        texture=paint_panel(
            layout,
            np.random.default_rng([seed, _TEXTURE_STREAM]),
            variation=variation,
            variation_rng=np.random.default_rng([seed, _VARIED_TEXTURE_STREAM]),
        ),
        illumination=illumination_gain(
            camera.width, camera.height, np.random.default_rng([seed, _ILLUMINATION_STREAM]), **lighting
        ),
        options=options,
        variation=variation,
        surface=surface,
        true_body_poses=true_body_poses,
        knobs=knobs,
        glare=glare,
    )
