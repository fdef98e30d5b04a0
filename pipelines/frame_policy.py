"""Which frames of a flight are worth processing. Pure: numpy on frames and results, no database, no files.

A 30 frames/s camera keeps a crack in view for dozens of frames, and most of them show nothing a processed frame
did not already show. The coverage policy processes a frame when it

- shows enough surface that no processed frame showed (its depth, back-projected into cells of the world),
- shows enough surface finer than any processed frame saw it (metres per pixel at that range),
- has in view a candidate (a detection so far) that has fewer processed views than wanted, from a direction at
  least view_angle_deg from the candidate's views so far and from the latest processed frame that had it in view
  (at 30 frames/s neighbouring frames see a candidate from nearly the same place and add no evidence that a
  processed neighbour did not; and a flight's many candidates, each wanting its own spaced views, would otherwise
  ask for nearly every frame between them), or
- follows the last processed frame by more than the longest gap allowed (frames or seconds),

and skips it otherwise. Frames without depth are always processed: there is nothing to judge their coverage by.
"every_frame" is the other mode: every frame is processed.

One FrameSelector decides a flight's frames in order (`decide`), and is told what each processed frame found
(`observe`). A result steers decisions only from `lag_frames` frames after its own frame on, so a driver that
processes frames in parallel decides exactly what a serial one decides, provided it has observed every processed
frame up to `frame.index - lag_frames` before it decides `frame` (see `FrameSelector.observe_due`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict

from iiw.pipelines import registry
from iiw.pipelines.evidence.visibility import project_points
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.backproject import pixel_rays
from iiw.pipelines.geometry.poses import transform_points
from iiw.pipelines.params import choice, slider
from iiw.pipelines.processing import FrameResult

FramePolicyMode = Literal["every_frame", "coverage"]
# A frame's coverage samples: packed cell keys (N,), metres per pixel (N,), world points (N, 3) metres and the unit
# rays (N, 3) from the camera to them.
Samples = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

# Cell indices are packed into one int64, 21 bits per axis offset to be non-negative (+-10 km at 1 cm cells).
_AXIS_BITS = 21
_AXIS_OFFSET = 1 << (_AXIS_BITS - 1)
# A candidate's projection must lie this far inside the image border to count as in view (pixels).
_VIEW_MARGIN_PX = 8.0
# The frame's depth at a candidate may differ from the candidate's own by this share of its range (and at least
# _OCCLUSION_FLOOR_M) before the candidate counts as hidden from the frame.
_OCCLUSION_SHARE = 0.1
_OCCLUSION_FLOOR_M = 0.05
# A new candidate's views are counted over at most this many of the latest processed frames, so a long flight's
# memory and per-candidate cost stay bounded.
_RECENT_VIEWS = 256


class PosedDepth(Protocol):
    """What a frame policy reads of a frame: a Frame, or a PosedFrame when the colour image is not at hand."""

    @property
    def index(self) -> int: ...
    @property
    def timestamp(self) -> float: ...
    @property
    def depth(self) -> np.ndarray | None: ...
    @property
    def body_to_world(self) -> np.ndarray: ...


@dataclass(frozen=True)
class PosedFrame:
    """A frame's index, timestamp (s), (H, W) float32 depth in metres (or None) and (4, 4) body_to_world pose,
    without its images: all that a FrameSelector decides by."""

    index: int
    timestamp: float
    depth: np.ndarray | None
    body_to_world: np.ndarray


class FramePolicyParams(BaseModel):
    """Which frames a flight processes: every one, or those that add surface, resolution or views of candidates."""

    model_config = ConfigDict(extra="forbid")

    mode: FramePolicyMode = choice(
        "every_frame",
        help="'every_frame' processes every frame; 'coverage' processes a frame when it shows new surface, finer "
        "surface, a candidate that wants another view, or ends a gap that is too long",
    )
    min_new_surface: float = slider(
        0.2,
        ge=0.01,
        le=1.0,
        step=0.01,
        help="Share (0-1) of a frame's depth samples on cells no processed frame saw (or saw coarser by "
        "resolution_gain) that makes the frame worth processing",
    )
    resolution_gain: float = slider(
        1.5,
        ge=1.05,
        le=10.0,
        step=0.05,
        help="How many times finer (metres per pixel) than every processed view a cell must be seen to count as "
        "newly resolved (ratio)",
    )
    views_per_candidate: int = slider(
        6,
        ge=1,
        le=100,
        step=1,
        unit="frames",
        help="Processed frames wanted with each candidate (a detection so far) in view; a frame that shows a "
        "candidate with fewer is processed",
    )
    view_angle_deg: float = slider(
        4.0,
        ge=0.0,
        le=89.0,
        step=0.5,
        unit="deg",
        help="A frame counts as another view of a candidate when the direction from the candidate to its camera "
        "differs by at least this angle from those to the cameras of the candidate's views so far and of the "
        "latest processed frame that had it in view (0: every processed frame with the candidate in view)",
    )
    candidate_gate_m: float = slider(
        0.03,
        ge=0.001,
        le=1.0,
        step=0.001,
        unit="m",
        help="Detections this close to a candidate are the same candidate",
    )
    max_gap_frames: int = slider(
        30,
        ge=1,
        le=100000,
        step=1,
        unit="frames",
        help="A frame this many frames after the last processed one is processed whatever it shows",
    )
    max_gap_s: float = slider(
        2.0,
        ge=0.01,
        le=3600.0,
        step=0.01,
        unit="s",
        help="A frame this long after the last processed one is processed whatever it shows",
    )
    cell_m: float = slider(
        0.02,
        ge=0.001,
        le=1.0,
        step=0.001,
        unit="m",
        help="Edge of the world cells coverage is counted in",
    )
    sample_step_px: int = slider(
        16,
        ge=1,
        le=128,
        step=1,
        unit="px",
        help="Every sample_step_px-th depth pixel in each direction is a coverage sample",
    )
    lag_frames: int = slider(
        16,
        ge=0,
        le=1000,
        step=1,
        unit="frames",
        help="A processed frame's detections steer the choice of frames from this many frames after it on, so "
        "frames processed in parallel are chosen exactly as in order (more lets the other core store frames ahead "
        "while a processed one's result is awaited; later steering costs candidates views)",
    )


@dataclass(frozen=True)
class FrameDecision:
    """Whether to process a frame, and why (one line, for logs and the console)."""

    process: bool
    reason: str


@registry.register("frame_policy", "frame_policy", FramePolicyParams)
def frame_selector(camera: CameraModel, *, params: FramePolicyParams) -> FrameSelector:
    """Frame policy: which frames of a flight are processed (every frame, or those that add coverage or views)."""
    return FrameSelector(params, camera=camera)


class FrameSelector:
    """Decides a flight's frames in order by its FramePolicyParams (see the module docstring).

    camera: the flight's camera (intrinsics, camera_to_body, distortion) that frames are back-projected with.
    """

    def __init__(self, params: FramePolicyParams, *, camera: CameraModel):
        self.params = params
        self.camera = camera
        self.processed = 0
        self.skipped = 0
        self._last: tuple[int, float] | None = None  # (index, timestamp) of the last processed frame
        # Coverage: sorted packed cell keys and the finest metres-per-pixel a processed frame saw each at.
        self._cells = np.empty(0, dtype=np.int64)
        self._finest = np.empty(0, dtype=np.float64)
        # The latest processed frames' world-to-camera poses and coarse depth, to count a new candidate's views.
        self._views: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=_RECENT_VIEWS)
        self._min_view_cos = float(np.cos(np.radians(params.view_angle_deg)))
        # Candidates: (N, 3) world positions, the processed views each had and (N, views_per_candidate + 1, 3) the
        # unit directions from each to the cameras of those views (zero in the slots not filled yet), the last slot
        # the latest processed frame's that had it in view, a view or not; those with all the views they want are
        # dropped.
        self._positions = np.empty((0, 3), dtype=np.float64)
        self._view_counts = np.empty(0, dtype=np.int64)
        self._view_directions = np.empty((0, params.views_per_candidate + 1, 3), dtype=np.float64)
        self._known = np.empty((0, 3), dtype=np.float64)  # every candidate ever, to merge repeated detections
        self._pending: list[tuple[int, np.ndarray]] = []  # observed (frame index, (M, 3) positions) not yet due
        self._rays: dict[int, np.ndarray] = {}  # sample step -> _grid_rays

    def observe_due(self, frame_index: int) -> int:
        """The highest frame index whose results must have been observed before `frame_index` is decided."""
        return frame_index - self.params.lag_frames

    def decide(self, frame: Frame | PosedDepth) -> FrameDecision:
        """Whether `frame` (the flight's next one, frames in index order) is to be processed. A frame decided for
        processing counts as processed from now on (its coverage and views), before its result is observed."""
        decision = self._decision(frame)
        if decision.process:
            self.processed += 1
        else:
            self.skipped += 1
        return decision

    def observe(self, frame: Frame | PosedDepth, result: FrameResult) -> None:
        """What processing `frame` found: its located detections become candidates once they are due."""
        located = [o.position for o in result.observations if o is not None]
        positions = np.asarray(located, dtype=np.float64).reshape(-1, 3)
        self._pending.append((frame.index, positions))

    def _decision(self, frame: PosedDepth) -> FrameDecision:
        if self.params.mode == "every_frame":
            return self._process(frame, "every frame")
        if frame.depth is None:
            return self._process(frame, "no depth to judge its coverage by")
        self._take_due(frame.index)
        if self._last is None:
            return self._process(frame, "first frame")
        last_index, last_time = self._last
        if frame.index - last_index >= self.params.max_gap_frames:
            return self._process(frame, f"{frame.index - last_index} frames since the last processed one")
        if frame.timestamp - last_time >= self.params.max_gap_s:
            return self._process(frame, f"{frame.timestamp - last_time:.2f} s since the last processed one")
        wanting = self._candidates_in_view(frame)
        if wanting.size:
            first = int(wanting[0])
            return self._process(
                frame,
                f"candidate at {np.round(self._positions[first], 3).tolist()} has "
                f"{self._view_counts[first]} of {self.params.views_per_candidate} views",
            )
        samples = self._samples(frame, step=self.params.sample_step_px)
        if samples is None:
            return FrameDecision(False, "no depth in its samples")
        new, finer = self._coverage(samples)
        if new >= self.params.min_new_surface:
            return self._process(frame, f"{new:.0%} new surface")
        if finer >= self.params.min_new_surface:
            return self._process(frame, f"{finer:.0%} of its surface seen finer than before")
        return FrameDecision(False, f"adds nothing: {new:.0%} new surface, {finer:.0%} finer")

    def _process(self, frame: PosedDepth, reason: str) -> FrameDecision:
        self._last = (frame.index, frame.timestamp)
        if self.params.mode == "coverage" and frame.depth is not None:
            covered = self._samples(frame, step=self._cover_step(frame.depth))
            if covered is not None:
                self._cover(covered[0], covered[1])
            world_to_camera = np.linalg.inv(self._camera_to_world(frame))
            coarse = self._coarse_depth(frame.depth)
            if len(self._positions):
                self._add_views(*self._views_from(world_to_camera, coarse))
                self._retire()
            self._views.append((world_to_camera, coarse))
        return FrameDecision(True, reason)

    def _camera_to_world(self, frame: PosedDepth) -> np.ndarray:
        return np.asarray(frame.body_to_world, dtype=np.float64) @ self.camera.camera_to_body

    # ---- coverage -------------------------------------------------------------------------------------------

    def _cover_step(self, depth: np.ndarray) -> int:
        """The pixel step that puts a processed frame's samples at most half a cell apart on the surface at its
        median depth, so that the cells it saw are all marked (at most sample_step_px)."""
        coarse = self._coarse_depth(depth)
        valid = coarse[coarse > 0]
        if valid.size == 0:
            return self.params.sample_step_px
        spacing = self.params.cell_m * self.camera.fx / (2.0 * float(np.median(valid)))
        return int(np.clip(np.floor(spacing), 1, self.params.sample_step_px))

    def _samples(self, frame: PosedDepth, *, step: int) -> Samples | None:
        """The frame's coverage Samples at every step-th pixel, None where its sampled depth has none."""
        assert frame.depth is not None
        sampled = frame.depth[step // 2 :: step, step // 2 :: step]
        rows, cols = np.nonzero(sampled > 0)
        if rows.size == 0:
            return None
        z = sampled[rows, cols].astype(np.float64)
        rays = self._grid_rays(step, sampled.shape)[rows, cols]
        points = np.column_stack([rays * z[:, None], z])
        pose = self._camera_to_world(frame)
        world = transform_points(pose, points)
        unit = (world - pose[:3, 3]) / np.linalg.norm(points, axis=1)[:, None]
        return self._keys(world), z / self.camera.fx, world, unit

    def _grid_rays(self, step: int, shape: tuple[int, ...]) -> np.ndarray:
        """(h, w, 2) normalised rays (x/z, y/z) of every step-th pixel (from step // 2), computed once per step:
        undistorting them is most of a frame's sampling cost."""
        if step not in self._rays:
            v, u = np.mgrid[step // 2 : self.camera.height : step, step // 2 : self.camera.width : step]
            self._rays[step] = pixel_rays(u, v, camera=self.camera)
        rays = self._rays[step]
        if rays.shape[:2] != tuple(shape):
            raise ValueError(
                f"depth of shape {shape} at step {step} does not fit the {self.camera.width}x"
                f"{self.camera.height} camera"
            )
        return rays

    def _keys(self, world: np.ndarray) -> np.ndarray:
        cells = np.floor(world / self.params.cell_m).astype(np.int64) + _AXIS_OFFSET
        return (cells[:, 0] << (2 * _AXIS_BITS)) | (cells[:, 1] << _AXIS_BITS) | cells[:, 2]

    def _coverage(self, samples: Samples) -> tuple[float, float]:
        """Shares of the samples on cells no processed frame saw, and on cells seen resolution_gain times finer.

        A sample also counts as seen when the cell half a cell nearer or further along its ray was: depth noise
        moves a surface point across a cell boundary along the ray from one frame to the next."""
        keys, metres_per_px, world, rays = samples
        known = np.zeros(len(keys), dtype=bool)
        finest = np.full(len(keys), np.inf)
        if len(self._cells):
            along_ray = rays * (0.5 * self.params.cell_m)
            for shifted in (keys, self._keys(world - along_ray), self._keys(world + along_ray)):
                where = np.minimum(np.searchsorted(self._cells, shifted), len(self._cells) - 1)
                hit = self._cells[where] == shifted
                known |= hit
                finest = np.where(hit, np.minimum(finest, self._finest[where]), finest)
        finer = known & (finest >= metres_per_px * self.params.resolution_gain)
        return float(np.mean(~known)), float(np.mean(finer))

    def _cover(self, keys: np.ndarray, metres_per_px: np.ndarray) -> None:
        """Add a processed frame's samples to the coverage, keeping each cell's finest view."""
        all_keys = np.concatenate([self._cells, keys])
        all_finest = np.concatenate([self._finest, metres_per_px])
        order = np.lexsort((all_finest, all_keys))  # by key, finest first
        all_keys, all_finest = all_keys[order], all_finest[order]
        first = np.ones(len(all_keys), dtype=bool)
        first[1:] = all_keys[1:] != all_keys[:-1]
        self._cells, self._finest = all_keys[first], all_finest[first]

    # ---- candidates -----------------------------------------------------------------------------------------

    def _take_due(self, frame_index: int) -> None:
        """Turn the observed detections of frames at least lag_frames before `frame_index` into candidates."""
        due_by = self.observe_due(frame_index)
        due = [positions for index, positions in self._pending if index <= due_by]
        self._pending = [(index, positions) for index, positions in self._pending if index > due_by]
        for positions in due:
            for position in positions:
                self._add_candidate(position)

    def _add_candidate(self, position: np.ndarray) -> None:
        gate = self.params.candidate_gate_m
        if len(self._known) and np.min(np.linalg.norm(self._known - position, axis=1)) <= gate:
            return
        self._known = np.vstack([self._known, position])
        self._positions = np.vstack([self._positions, position])
        self._view_counts = np.append(self._view_counts, 0)
        self._view_directions = np.concatenate([self._view_directions, np.zeros((1, *self._view_directions.shape[1:]))])
        last = np.array([len(self._positions) - 1])
        for world_to_camera, coarse in self._views:
            if self._view_counts[-1] >= self.params.views_per_candidate:
                break
            self._add_views(*self._views_from(world_to_camera, coarse, among=last))
        self._retire()

    def _retire(self) -> None:
        """Forget the candidates that have all the views they want."""
        wanting = self._view_counts < self.params.views_per_candidate
        self._positions, self._view_counts = self._positions[wanting], self._view_counts[wanting]
        self._view_directions = self._view_directions[wanting]

    def _directions(self, positions: np.ndarray, world_to_camera: np.ndarray) -> np.ndarray:
        """(N, 3) unit directions from each world position to the camera of `world_to_camera`."""
        towards = np.linalg.inv(world_to_camera)[:3, 3] - positions
        return towards / np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-12)

    def _views_from(
        self, world_to_camera: np.ndarray, coarse: np.ndarray, *, among: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The candidates (of `among`, default all) that a frame of this pose and coarse depth has in view: their
        indices (M,), the (M, 3) unit directions from them to its camera, and (M,) bool whether each direction is
        at least view_angle_deg from the candidate's views so far and from the latest processed one with it in
        view (a new view)."""
        among = np.arange(len(self._positions)) if among is None else among
        seen = among[self._in_view(self._positions[among], world_to_camera, coarse)]
        directions = self._directions(self._positions[seen], world_to_camera)
        if self.params.view_angle_deg == 0:
            return seen, directions, np.ones(len(seen), dtype=bool)
        # Unfilled slots are zero vectors: a cosine of 0, a right angle, always far enough apart.
        cosines = np.einsum("nvk,nk->nv", self._view_directions[seen], directions)
        return seen, directions, np.all(cosines <= self._min_view_cos, axis=1)

    def _add_views(self, seen: np.ndarray, directions: np.ndarray, new: np.ndarray) -> None:
        """A processed frame with the candidates `seen` in view (_views_from): one more view of those it is new
        to, and the latest processed direction of all of them."""
        views = seen[new]
        self._view_directions[views, self._view_counts[views]] = directions[new]
        self._view_counts[views] += 1
        self._view_directions[seen, -1] = directions

    def _candidates_in_view(self, frame: PosedDepth) -> np.ndarray:
        """Indices of the candidates wanting views that `frame` would add a view of, fewest views first."""
        if not len(self._positions):
            return np.empty(0, dtype=np.int64)
        assert frame.depth is not None
        world_to_camera = np.linalg.inv(self._camera_to_world(frame))
        seen, _, new = self._views_from(world_to_camera, self._coarse_depth(frame.depth))
        wanting = seen[new]
        return wanting[np.argsort(self._view_counts[wanting], kind="stable")]

    def _coarse_depth(self, depth: np.ndarray) -> np.ndarray:
        step = self.params.sample_step_px
        return np.ascontiguousarray(depth[step // 2 :: step, step // 2 :: step])

    def _in_view(self, positions: np.ndarray, world_to_camera: np.ndarray, coarse: np.ndarray | None) -> np.ndarray:
        """(N,) bool: each world position projects inside the image, in front of the camera, and not hidden by a
        nearer (or further) surface in the frame's coarse depth."""
        camera = self.camera
        projected = project_points(positions, camera=camera, camera_to_world=np.linalg.inv(world_to_camera))
        u, v, z = projected.T
        inside = (
            (z > 0)
            & (u >= _VIEW_MARGIN_PX)
            & (u < camera.width - _VIEW_MARGIN_PX)
            & (v >= _VIEW_MARGIN_PX)
            & (v < camera.height - _VIEW_MARGIN_PX)
        )
        if coarse is None or not inside.any():
            return inside
        step = self.params.sample_step_px
        rows = np.clip(((v[inside] - step // 2) / step).round().astype(int), 0, coarse.shape[0] - 1)
        cols = np.clip(((u[inside] - step // 2) / step).round().astype(int), 0, coarse.shape[1] - 1)
        measured = coarse[rows, cols]
        agrees = (measured <= 0) | (
            np.abs(measured - z[inside]) <= np.maximum(_OCCLUSION_SHARE * z[inside], _OCCLUSION_FLOOR_M)
        )
        inside[np.flatnonzero(inside)[~agrees]] = False
        return inside
