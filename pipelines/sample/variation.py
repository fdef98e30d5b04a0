"""What real recordings vary in and the default sample flight holds fixed: one typed knob each, drawn from a seed.

Every knob left None keeps the default flight's behaviour, so Variation() renders the default flight byte for
byte; Variation.draw(seed) sets every knob from the seed alone. A knob can also be set by hand, e.g.
Variation(depth_bias_per_m2=0.003) to vary only the per-frame depth bias.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.sample.layout import RIVETED_Y_M, RIVETED_Z_M, SEAMS_Y_M, SEAMS_Z_M

# Random stream the draw of a Variation uses (the flight's own streams are numbered 1-5 in flight.py).
VARIATION_STREAM = 11

EdgeSide = Literal["top", "bottom", "left", "right"]

# Where an added edge may cut the panel: outside the region every defect lies in (layout.py), inside the view.
_EDGE_RANGE_M: dict[str, tuple[float, float]] = {
    "top": (1.34, 1.48),
    "bottom": (0.52, 0.66),
    "left": (0.93, 1.2),
    "right": (-1.2, -0.93),
}
_PAINTS = ((166, 170, 174), (196, 198, 200), (222, 222, 218), (150, 162, 178), (178, 172, 160), (120, 126, 132))


@dataclass(frozen=True)
class Seam:
    """A straight seam or lap joint across the whole panel, drawn as a dark line.

    axis: 'horizontal' (at world z = at_m) or 'vertical' (at world y = at_m). width_mm: the dark line's width.
    shade: the line's brightness as a fraction of the paint's (0.2-0.9). step_mm: how far the skin below a
    horizontal seam, or to the camera's right of a vertical one (higher panel u, v), stands out toward the
    camera (0: flush).
    """

    axis: Literal["horizontal", "vertical"]
    at_m: float
    width_mm: float
    shade: float
    step_mm: float = 0.0

    def __post_init__(self) -> None:
        if self.axis not in ("horizontal", "vertical"):
            raise ParameterError(f"a seam's axis is 'horizontal' or 'vertical', not {self.axis!r}")
        if not 0.2 <= self.width_mm <= 5.0 or not 0.1 <= self.shade <= 1.0 or not 0.0 <= self.step_mm <= 5.0:
            raise ParameterError(f"seam out of range (width 0.2-5 mm, shade 0.1-1, step 0-5 mm): {self}")


@dataclass(frozen=True)
class PanelEdge:
    """The panel ends on one side at world z (top, bottom) or y (left: +y, right: -y) = at_m; beyond it stands a
    textured hangar wall background_m metres behind the panel (1-5)."""

    side: EdgeSide
    at_m: float
    background_m: float

    def __post_init__(self) -> None:
        if self.side not in _EDGE_RANGE_M:
            raise ParameterError(f"an edge's side is one of {sorted(_EDGE_RANGE_M)}, not {self.side!r}")
        low, high = _EDGE_RANGE_M[self.side]
        if not low <= self.at_m <= high:
            raise ParameterError(f"a {self.side} edge lies at {low}-{high} m (clear of the defects), not {self.at_m}")
        if not 1.0 <= self.background_m <= 5.0:
            raise ParameterError(f"the background stands 1-5 m behind the panel, not {self.background_m}")


@dataclass(frozen=True)
class RivetPattern:
    """pitch_mm: spacing along a row (integer mm, 15-45). radius_mm: head radius (1.5-4.5). extra_rows_z_m: world z
    of rivet rows added to the default ones. light_azimuth_deg: where in the image plane the light shading the
    domes comes from (0: from the right, 90: from above). relief: dome height over radius (0.5-3)."""

    pitch_mm: int
    radius_mm: float
    extra_rows_z_m: tuple[float, ...]
    light_azimuth_deg: float
    relief: float

    def __post_init__(self) -> None:
        if not 15 <= self.pitch_mm <= 45 or not 1.5 <= self.radius_mm <= 4.5 or not 0.5 <= self.relief <= 3.0:
            raise ParameterError(f"rivet pattern out of range (pitch 15-45 mm, radius 1.5-4.5, relief 0.5-3): {self}")
        if any(not 0.5 <= z <= 1.5 for z in self.extra_rows_z_m):
            raise ParameterError(f"extra rivet rows lie at z 0.5-1.5 m, not {self.extra_rows_z_m}")


@dataclass(frozen=True)
class Variation:
    """The randomised knobs of a sample flight; None leaves a knob at the default flight's behaviour.

    Lighting and camera: exposure (gain on the whole flight, 0.4-1.8), exposure_flicker (std of the per-frame
    relative gain, auto exposure), lighting_gradient (linear gain change from the image centre to its side edge;
    default 0.08), vignette (gain lost at the corners; default 0.25), glare (number of specular spots, fixed in
    the image because the lamp rides with the camera), motion_blur_px (largest per-frame blur length along the
    image motion, pixels).
    Panel: paint_rgb (base colour), paint_texture (std of the paint's brushing and orange peel, grey levels;
    default 2.5), dirt (fraction of the panel under grime, 0-0.5), seams (added seams and lap joints), scratches
    (number of added bright-edged shallow scratches, non-defects), edge (the panel's edge in view), rivets
    (rivet pattern).
    Depth sensor: depth_bias_per_m2 (std of the per-frame bias b, depth += b z^2), correlated_depth_noise_per_m2
    (amplitude k of a spatially smooth noise field, k z^2 per unit field), dropout (fraction of pixels lost in
    patches, beyond the default holes).
    Navigation: pose_error (std of the recorded pose's position error in metres and of its angle error in
    degrees; the frames are rendered from the true pose).
    """

    exposure: float | None = None
    exposure_flicker: float | None = None
    lighting_gradient: float | None = None
    vignette: float | None = None
    glare: int | None = None
    motion_blur_px: float | None = None
    paint_rgb: tuple[int, int, int] | None = None
    paint_texture: float | None = None
    dirt: float | None = None
    seams: tuple[Seam, ...] | None = None
    scratches: int | None = None
    edge: PanelEdge | None = None
    rivets: RivetPattern | None = None
    depth_bias_per_m2: float | None = None
    correlated_depth_noise_per_m2: float | None = None
    dropout: float | None = None
    pose_error: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        checks = {
            "exposure": (0.2, 3.0),
            "exposure_flicker": (0.0, 0.3),
            "lighting_gradient": (0.0, 0.6),
            "vignette": (0.0, 0.8),
            "glare": (0, 6),
            "motion_blur_px": (0.0, 30.0),
            "paint_texture": (0.0, 20.0),
            "dirt": (0.0, 0.5),
            "scratches": (0, 10),
            "depth_bias_per_m2": (0.0, 0.02),
            "correlated_depth_noise_per_m2": (0.0, 0.05),
            "dropout": (0.0, 0.5),
        }
        for name, (low, high) in checks.items():
            value = getattr(self, name)
            if value is not None and not low <= value <= high:
                raise ParameterError(f"{name} must be between {low} and {high}, not {value!r}")
        if self.paint_rgb is not None and (len(self.paint_rgb) != 3 or not all(0 <= c <= 255 for c in self.paint_rgb)):
            raise ParameterError(f"paint_rgb must be three values 0-255, not {self.paint_rgb!r}")
        if self.pose_error is not None and not (0 <= self.pose_error[0] <= 0.05 and 0 <= self.pose_error[1] <= 2):
            raise ParameterError(f"pose_error is (0-0.05 m, 0-2 deg), not {self.pose_error!r}")

    @property
    def is_default(self) -> bool:
        return self == Variation()

    @property
    def step_seams(self) -> tuple[Seam, ...]:
        return tuple(s for s in self.seams or () if s.step_mm > 0)

    def to_json(self) -> dict:
        """The knobs as plain JSON values (ground truth records which were set)."""
        return {k: v for k, v in asdict(self).items() if v is not None}

    @classmethod
    def draw(cls, seed: int, **fixed) -> Variation:
        """Every knob drawn from `seed` (>= 0); keyword arguments fix the named knobs instead (None: leave off)."""
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, not {seed!r}")
        unknown = set(fixed) - set(cls.__dataclass_fields__)
        if unknown:
            raise ParameterError(f"no such variation knob: {', '.join(sorted(unknown))}")
        rng = np.random.default_rng([seed, VARIATION_STREAM])
        rivets = _draw_rivets(rng)
        drawn = cls(
            exposure=float(np.exp(rng.uniform(np.log(0.55), np.log(1.5)))),
            exposure_flicker=float(rng.uniform(0.0, 0.06)),
            lighting_gradient=float(rng.uniform(0.05, 0.35)),
            vignette=float(rng.uniform(0.1, 0.5)),
            glare=int(rng.integers(0, 3)),
            motion_blur_px=float(rng.uniform(0.0, 5.0)),
            paint_rgb=_draw_paint(rng),
            paint_texture=float(rng.uniform(1.5, 7.0)),
            dirt=float(rng.uniform(0.0, 0.25)),
            seams=_draw_seams(rng, rivets),
            scratches=int(rng.integers(2, 7)),
            edge=_draw_edge(rng) if rng.random() < 0.75 else None,
            rivets=rivets,
            depth_bias_per_m2=float(rng.uniform(0.0005, 0.004)),
            correlated_depth_noise_per_m2=float(rng.uniform(0.001, 0.006)),
            dropout=float(rng.uniform(0.0, 0.08)),
            pose_error=(float(rng.uniform(0.0005, 0.003)), float(rng.uniform(0.03, 0.15))),
        )
        return replace(drawn, **fixed)


def _draw_paint(rng: np.random.Generator) -> tuple[int, int, int]:
    base = np.array(_PAINTS[int(rng.integers(0, len(_PAINTS)))], dtype=np.float64)
    red, green, blue = (int(c) for c in np.clip(np.rint(base + rng.normal(0.0, 6.0, 3)), 0, 255))
    return red, green, blue


def _draw_rivets(rng: np.random.Generator) -> RivetPattern:
    rows: list[float] = []
    for _ in range(int(rng.integers(0, 3))):
        z = float(rng.uniform(0.55, 1.45))
        if min(abs(z - r) for r in (*RIVETED_Z_M, *SEAMS_Z_M, *rows)) > 0.06:
            rows.append(round(z, 3))
    return RivetPattern(
        pitch_mm=int(rng.integers(18, 41)),
        radius_mm=float(rng.uniform(2.0, 3.8)),
        extra_rows_z_m=tuple(rows),
        light_azimuth_deg=float(rng.uniform(0.0, 360.0)),
        relief=float(rng.uniform(0.8, 2.5)),
    )


def _draw_seams(rng: np.random.Generator, rivets: RivetPattern) -> tuple[Seam, ...]:
    """2-5 seams clear of the riveted lines and of each other, about a third of them a lap joint with a step."""
    seams: list[Seam] = []
    taken = {"horizontal": [*RIVETED_Z_M, *SEAMS_Z_M, *rivets.extra_rows_z_m], "vertical": [*RIVETED_Y_M, *SEAMS_Y_M]}
    for _ in range(int(rng.integers(2, 6))):
        axis: Literal["horizontal", "vertical"] = "horizontal" if rng.random() < 0.55 else "vertical"
        at = float(rng.uniform(0.58, 1.42) if axis == "horizontal" else rng.uniform(-1.1, 1.1))
        if min(abs(at - t) for t in taken[axis]) < 0.04:
            continue
        taken[axis].append(at)
        step = float(rng.uniform(0.8, 2.5)) if rng.random() < 0.35 else 0.0
        seams.append(Seam(axis, round(at, 4), float(rng.uniform(0.6, 2.5)), float(rng.uniform(0.35, 0.8)), step))
    return tuple(seams)


def _draw_edge(rng: np.random.Generator) -> PanelEdge:
    sides: tuple[EdgeSide, ...] = ("top", "bottom", "left", "right")
    side = sides[int(rng.integers(0, 4))]
    return PanelEdge(side, round(float(rng.uniform(*_EDGE_RANGE_M[side])), 4), float(rng.uniform(1.0, 5.0)))
