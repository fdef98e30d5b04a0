"""The scene model of the sample panel: rivet rows, seams and defects, in panel millimetres (see panel.py).

Everything is drawn from one numpy Generator, so a seed fixes the panel. Defects are kept apart from each
other, and cracks from rivets and seams, so each defect's midpoint sits on the defect's own paint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from iiw.pipelines.sample.panel import TEXTURE_HEIGHT, TEXTURE_WIDTH, panel_to_world, world_to_panel

if TYPE_CHECKING:
    from iiw.pipelines.sample.scene import PanelSurface
    from iiw.pipelines.sample.variation import Variation

RIVET_RADIUS_MM = 2.75

# Every trajectory keeps this part of the panel in view for most of its frames.
_DEFECT_REGION_MM = (*world_to_panel(0.9, 1.32), *world_to_panel(-0.9, 0.68))
_LAP_SEAMS_Z = (1.3, 0.7)
_BUTT_SEAMS_Y = (0.75, -0.75)
_STRINGER_ROWS_Z = (1.5, 1.1, 0.9, 0.5)
_LAP_ROW_OFFSET_MM = 14.0
_CLEARANCE_FROM_RIVETS_MM = 3.0
_CLEARANCE_FROM_SEAMS_MM = 4.0
_CLEARANCE_BETWEEN_DEFECTS_MM = 12.0
_ATTEMPTS_PER_DEFECT = 300
# The world lines of the default panel's seams and rivet rows (z) and columns (y), metres.
SEAMS_Z_M = _LAP_SEAMS_Z
SEAMS_Y_M = _BUTT_SEAMS_Y
RIVETED_Z_M = tuple(round(z + side * _LAP_ROW_OFFSET_MM / 1000, 6) for z in _LAP_SEAMS_Z for side in (1, -1))
RIVETED_Z_M += _STRINGER_ROWS_Z
RIVETED_Y_M = tuple(round(y + side * _LAP_ROW_OFFSET_MM / 1000, 6) for y in _BUTT_SEAMS_Y for side in (1, -1))

CRACK_COLOUR = (38, 36, 35)
SCRATCH_COLOUR = (226, 229, 233)
BARE_METAL_COLOUR = (208, 212, 216)
PRIMER_COLOUR = (112, 120, 92)

DefectKind = Literal["crack", "scratch", "paint-chip"]


@dataclass(frozen=True)
class Defect:
    """One defect painted on the panel.

    polyline_mm: (N, 2) float64 panel u, v millimetres; for a paint chip, its longest axis.
    outline_mm: (M, 2) closed outline of a paint chip, None for line defects.
    colour: RGB the defect is painted with.
    """

    kind: DefectKind
    polyline_mm: np.ndarray
    width_mm: float
    from_rivet: bool
    colour: tuple[int, int, int]
    outline_mm: np.ndarray | None = None

    @property
    def length_mm(self) -> float:
        return float(np.linalg.norm(np.diff(self.polyline_mm, axis=0), axis=1).sum())

    @property
    def midpoint_mm(self) -> np.ndarray:
        """(2,) point halfway along the polyline."""
        return point_along(self.polyline_mm, self.length_mm / 2)


@dataclass(frozen=True)
class PanelLayout:
    """rivets_mm: (R, 2) integer-valued rivet centres. seams_mm: each (2, 2) seam end points, the default seams
    first, then the added ones (added_seams, in the same order). scratches: the added bright-edged scratches,
    which are not defects (a Variation's)."""

    rivets_mm: np.ndarray
    seams_mm: tuple[np.ndarray, ...]
    defects: tuple[Defect, ...]
    rivet_radius_mm: float = RIVET_RADIUS_MM
    added_seams: tuple = ()
    scratches: tuple[Defect, ...] = ()


def point_along(polyline: np.ndarray, distance: float) -> np.ndarray:
    """(2,) point at arc length `distance` along an (N, 2) polyline."""
    steps = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    ends = np.cumsum(steps)
    i = min(int(np.searchsorted(ends, distance)), len(steps) - 1)
    into = distance - (ends[i] - steps[i])
    return polyline[i] + (polyline[i + 1] - polyline[i]) * (into / steps[i])


def layout_panel(rng: np.random.Generator, *, variation: Variation | None = None) -> PanelLayout:
    """Rivets, seams and 8-13 cracks, 3-5 scratches and 4-7 paint chips placed by `rng`.

    variation: its rivet pattern, added seams (cracks keep clear of them as of the others) and added
    bright-edged scratches, when set."""
    seams, rows_v, columns_u = _seams_and_rivet_lines()
    pitch = int(rng.integers(25, 31))
    pattern = variation.rivets if variation is not None else None
    radius = RIVET_RADIUS_MM
    if pattern is not None:
        pitch, radius = pattern.pitch_mm, pattern.radius_mm
        rows_v += [world_to_panel(0.0, z)[1] for z in pattern.extra_rows_z_m]
    rivets = _rivets(rows_v, columns_u, pitch)
    added = tuple(variation.seams or ()) if variation is not None else ()
    seams += [_seam_line(seam) for seam in added]
    placer = _Placer(rng, rivets, seams, rivet_radius_mm=radius)
    for _ in range(int(rng.integers(4, 8))):
        placer.place(placer.rivet_crack)
    for _ in range(int(rng.integers(4, 7))):
        placer.place(placer.free_crack)
    for _ in range(int(rng.integers(4, 8))):
        placer.place(placer.paint_chip)
    for _ in range(int(rng.integers(3, 6))):
        placer.place(placer.scratch)
    defects = tuple(placer.defects)
    for _ in range((variation.scratches or 0) if variation is not None else 0):
        placer.place(placer.bright_scratch)
    return PanelLayout(
        rivets_mm=rivets,
        seams_mm=tuple(seams),
        defects=defects,
        rivet_radius_mm=radius,
        added_seams=added,
        scratches=tuple(placer.defects[len(defects) :]),
    )


def _seam_line(seam) -> np.ndarray:
    """(2, 2) panel end points of an added seam across the whole panel."""
    if seam.axis == "horizontal":
        v = world_to_panel(0.0, seam.at_m)[1]
        return np.array([[0.0, v], [TEXTURE_WIDTH - 1.0, v]])
    u = world_to_panel(seam.at_m, 0.0)[0]
    return np.array([[u, 0.0], [u, TEXTURE_HEIGHT - 1.0]])


def ground_truth(layout: PanelLayout, *, surface: PanelSurface | None = None) -> dict:
    """The layout as docs/flight-format.md's ground_truth.json, in world metres, plus the rivet centres and the
    non-defects a finding can wrongly fire on: seams, added scratches and the panel's edges.

    surface: the panel's shape when it has lap-joint steps or an edge in view (pipelines.sample.scene): points
    take the height of the skin they lie on, and rivets and seams beyond the edge are left out.
    """

    def world(uv_mm: np.ndarray) -> list[list[float]]:
        points = panel_to_world(uv_mm) if surface is None else surface.world(uv_mm)
        return np.round(points, 6).tolist()

    defects = []
    for number, defect in enumerate(layout.defects, start=1):
        defects.append(
            {
                "id": number,
                "kind": defect.kind,
                "position": world(defect.midpoint_mm)[0],
                "length_mm": round(defect.length_mm, 3),
                "polyline": world(defect.polyline_mm),
                "width_mm": round(defect.width_mm, 3),
                "from_rivet": defect.from_rivet,
            }
        )
    rivets_mm = layout.rivets_mm if surface is None else layout.rivets_mm[surface.on_panel(layout.rivets_mm)]
    rivets = [{"position": p} for p in world(rivets_mm)]
    steps = [0.0] * (len(layout.seams_mm) - len(layout.added_seams)) + [s.step_mm for s in layout.added_seams]
    non_defects = []
    for line, step in zip(layout.seams_mm, steps, strict=True):
        kept = _densify(line, spacing=50.0)
        kept = kept if surface is None else kept[surface.on_panel(kept)]
        if len(kept) >= 2:
            non_defects.append({"kind": "seam", "polyline": world(kept), "depth_step_mm": round(step, 3)})
    for scratch in layout.scratches:
        non_defects.append(
            {"kind": "scratch", "polyline": world(scratch.polyline_mm), "width_mm": round(scratch.width_mm, 3)}
        )
    outline = _PANEL_OUTLINE_MM if surface is None else surface.outline_mm()
    for start, end in zip(outline[:-1], outline[1:], strict=True):
        non_defects.append({"kind": "edge", "polyline": world(np.array([start, end]))})
    return {
        "world_frame": "panel",
        "defects": defects,
        "rivets": rivets,
        "rivet_radius_mm": round(layout.rivet_radius_mm, 3),
        "non_defects": non_defects,
    }


# The panel's outline, closed, in panel millimetres.
_PANEL_OUTLINE_MM = np.array(
    [[0.0, 0.0], [TEXTURE_WIDTH - 1.0, 0.0], [TEXTURE_WIDTH - 1.0, TEXTURE_HEIGHT - 1.0], [0.0, TEXTURE_HEIGHT - 1.0]]
)
_PANEL_OUTLINE_MM = np.vstack([_PANEL_OUTLINE_MM, _PANEL_OUTLINE_MM[:1]])


def _seams_and_rivet_lines() -> tuple[list[np.ndarray], list[float], list[float]]:
    """Lap seams with a rivet row either side, butt seams with a rivet column either side, stringer rows."""
    seams, rows_v, columns_u = [], [], []
    right_edge, bottom_edge = TEXTURE_WIDTH - 1.0, TEXTURE_HEIGHT - 1.0
    for z in _LAP_SEAMS_Z:
        v = world_to_panel(0.0, z)[1]
        seams.append(np.array([[0.0, v], [right_edge, v]]))
        rows_v += [v - _LAP_ROW_OFFSET_MM, v + _LAP_ROW_OFFSET_MM]
    for y in _BUTT_SEAMS_Y:
        u = world_to_panel(y, 1.0)[0]
        seams.append(np.array([[u, 0.0], [u, bottom_edge]]))
        columns_u += [u - _LAP_ROW_OFFSET_MM, u + _LAP_ROW_OFFSET_MM]
    rows_v += [world_to_panel(0.0, z)[1] for z in _STRINGER_ROWS_Z]
    return seams, rows_v, columns_u


def _rivets(rows_v: list[float], columns_u: list[float], pitch: int) -> np.ndarray:
    """Rivets every `pitch` mm along rows and columns, leaving out those that would crowd a crossing line."""
    margin = 2 * pitch
    along_u = np.arange(margin, TEXTURE_WIDTH - margin, pitch, dtype=np.float64)
    along_v = np.arange(margin, TEXTURE_HEIGHT - margin, pitch, dtype=np.float64)
    keep_clear = pitch * 0.8
    centres = []
    for v in rows_v:
        u = along_u[np.min(np.abs(along_u[:, None] - np.array(columns_u)[None]), axis=1) > keep_clear]
        centres.append(np.column_stack([u, np.full(len(u), v)]))
    for u in columns_u:
        v = along_v[np.min(np.abs(along_v[:, None] - np.array(rows_v)[None]), axis=1) > keep_clear]
        centres.append(np.column_stack([np.full(len(v), u), v]))
    return np.round(np.concatenate(centres))


def _distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> float:
    """Smallest distance from any of (N, 2) points to the segments of an (M, 2) polyline."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.einsum("nmk,mk->nm", points[:, None] - a[None], ab) / np.maximum((ab * ab).sum(axis=1), 1e-12)
    nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return float(np.sqrt(((points[:, None] - nearest) ** 2).sum(axis=2)).min())


def _densify(polyline: np.ndarray, spacing: float = 0.5) -> np.ndarray:
    lengths = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    pieces = [
        a + (b - a) * np.linspace(0.0, 1.0, max(int(np.ceil(n / spacing)), 1), endpoint=False)[:, None]
        for a, b, n in zip(polyline[:-1], polyline[1:], lengths, strict=False)
    ]
    return np.concatenate(pieces + [polyline[-1:]])


def _direction(angle: float) -> np.ndarray:
    return np.array([np.cos(angle), np.sin(angle)])


class _Placer:
    """Draws candidate defects and keeps those that stay in the defect region and clear of everything else."""

    def __init__(
        self, rng: np.random.Generator, rivets: np.ndarray, seams: list[np.ndarray], *, rivet_radius_mm: float
    ):
        self.rng = rng
        self.rivet_radius_mm = rivet_radius_mm
        self.rivets = rivets
        self.seams = seams
        self.defects: list[Defect] = []
        self.footprints: list[np.ndarray] = []
        u0, v0, u1, v1 = _DEFECT_REGION_MM
        self.region_low, self.region_high = np.array([u0, v0]), np.array([u1, v1])
        self.crackable = np.flatnonzero(
            np.all((rivets > self.region_low + 20) & (rivets < self.region_high - 20), axis=1)
        )

    def place(self, candidate) -> None:
        """Keep the first acceptable candidate; if none comes in the allotted attempts the panel has one fewer."""
        for _ in range(_ATTEMPTS_PER_DEFECT):
            drawn = candidate()
            if drawn is not None:
                defect, footprint = drawn
                self.defects.append(defect)
                self.footprints.append(footprint)
                return

    def _clear(
        self, footprint: np.ndarray, *, rivet_gap: float | None, seam_gap: float | None, own_rivet: int | None = None
    ) -> bool:
        points = _densify(footprint)
        if np.any(points < self.region_low) or np.any(points > self.region_high):
            return False
        if any(_distance_to_polyline(points, other) < _CLEARANCE_BETWEEN_DEFECTS_MM for other in self.footprints):
            return False
        if seam_gap is not None and any(_distance_to_polyline(points, s) < seam_gap for s in self.seams):
            return False
        if rivet_gap is not None:
            rivets = np.delete(self.rivets, own_rivet, axis=0) if own_rivet is not None else self.rivets
            near = np.abs(rivets - points.mean(axis=0)).max(axis=1) < 200
            gaps = np.sqrt(((points[:, None] - rivets[near][None]) ** 2).sum(axis=2))
            if gaps.size and gaps.min() < rivet_gap:
                return False
        return True

    def _walk(
        self,
        start: np.ndarray,
        heading: float,
        length: float,
        *,
        step: tuple[float, float],
        drift_deg: float,
        zig_deg: tuple[float, float],
    ) -> np.ndarray:
        """A crack path: segments alternating either side of a slowly drifting heading, exactly `length` long."""
        points, travelled, side = [start], 0.0, 1.0
        while travelled < length:
            heading += np.radians(self.rng.normal(0.0, drift_deg))
            angle = heading + side * np.radians(self.rng.uniform(*zig_deg))
            run = min(self.rng.uniform(*step), length - travelled)
            points.append(points[-1] + run * _direction(angle))
            travelled += run
            side = -side
        return np.array(points)

    def _crack_width(self) -> float:
        return float(self.rng.uniform(1.0, 2.5))

    def rivet_crack(self):
        index = int(self.rng.choice(self.crackable))
        centre = self.rivets[index]
        # Away from the row, so the crack does not run straight into the neighbouring rivet.
        heading = self.rng.choice([-1.0, 1.0]) * np.pi / 2 + np.radians(self.rng.uniform(-55.0, 55.0))
        start = centre + (self.rivet_radius_mm + 0.6) * _direction(heading)
        path = self._walk(
            start, heading, self.rng.uniform(15.0, 60.0), step=(2.5, 4.5), drift_deg=6.0, zig_deg=(8.0, 30.0)
        )
        width = self._crack_width()
        if not self._clear(
            path,
            rivet_gap=self.rivet_radius_mm + _CLEARANCE_FROM_RIVETS_MM,
            seam_gap=_CLEARANCE_FROM_SEAMS_MM,
            own_rivet=index,
        ):
            return None
        return Defect("crack", path, width, True, CRACK_COLOUR), path

    def free_crack(self):
        start = self.rng.uniform(self.region_low, self.region_high)
        path = self._walk(
            start,
            self.rng.uniform(0.0, 2 * np.pi),
            self.rng.uniform(30.0, 120.0),
            step=(3.0, 6.0),
            drift_deg=14.0,
            zig_deg=(5.0, 25.0),
        )
        width = self._crack_width()
        if not self._clear(
            path, rivet_gap=self.rivet_radius_mm + _CLEARANCE_FROM_RIVETS_MM, seam_gap=_CLEARANCE_FROM_SEAMS_MM
        ):
            return None
        return Defect("crack", path, width, False, CRACK_COLOUR), path

    def scratch(self):
        length = self.rng.uniform(80.0, 250.0)
        middle = self.rng.uniform(self.region_low, self.region_high)
        half = length / 2 * _direction(self.rng.uniform(0.0, np.pi))
        path = np.array([middle - half, middle + half])
        if not self._clear(path, rivet_gap=None, seam_gap=None):
            return None
        return Defect("scratch", path, float(self.rng.uniform(0.7, 1.1)), False, SCRATCH_COLOUR), path

    def bright_scratch(self):
        """A shallow tool scratch: thin, straight-ish, clear of the defects, free to cross rivet rows and seams."""
        length = self.rng.uniform(40.0, 220.0)
        middle = self.rng.uniform(self.region_low, self.region_high)
        heading = self.rng.uniform(0.0, np.pi)
        bend = np.radians(self.rng.normal(0.0, 2.0, 3))
        path = [middle - length / 2 * _direction(heading)]
        for turn in bend:
            heading += turn
            path.append(path[-1] + length / 3 * _direction(heading))
        path = np.array(path)
        if not self._clear(path, rivet_gap=None, seam_gap=None):
            return None
        return Defect("scratch", path, float(self.rng.uniform(0.3, 0.9)), False, SCRATCH_COLOUR), path

    def paint_chip(self):
        centre = self.rng.uniform(self.region_low, self.region_high)
        radius = self.rng.uniform(2.5, 10.0)
        angles = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
        wobble = 1.0 + 0.25 * self.rng.uniform(-1.0, 1.0, 16)
        wobble = (wobble + np.roll(wobble, 1) + np.roll(wobble, -1)) / 3
        shape = np.column_stack([np.cos(angles), self.rng.uniform(0.5, 1.0) * np.sin(angles)]) * wobble[:, None]
        turn = self.rng.uniform(0.0, np.pi)
        rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
        outline = centre + radius * shape @ rotation.T
        closed = np.vstack([outline, outline[:1]])
        if not self._clear(closed, rivet_gap=self.rivet_radius_mm + 2.0, seam_gap=2.0):
            return None
        axis = _longest_axis(outline)
        colour = BARE_METAL_COLOUR if self.rng.random() < 0.5 else PRIMER_COLOUR
        width = float(np.ptp(outline @ np.array([-axis[1], axis[0]])))
        along = (outline - outline.mean(axis=0)) @ axis
        polyline = outline.mean(axis=0) + np.outer([along.min(), along.max()], axis)
        return Defect("paint-chip", polyline, width, False, colour, outline), closed


def _longest_axis(points: np.ndarray) -> np.ndarray:
    """(2,) unit principal axis of a point set."""
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return vt[0]
