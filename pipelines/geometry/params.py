"""The one parameter model of crack localization (observation and fusion), stored with every flight."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from iiw.pipelines.params import slider


class LocalizationParams(BaseModel):
    """How each detection is placed in the world and how observations of one crack are fused."""

    model_config = ConfigDict(extra="forbid")

    depth_method: Literal["auto", "plane", "mask"] = Field(
        "auto",
        description="Where a detection's depth comes from: 'plane' fits a robust plane to the depth around the "
        "crack (smooth surfaces), 'mask' uses the depth of the crack's own pixels, 'auto' takes the plane "
        "when it fits well and the mask otherwise",
    )
    surround_px: int = slider(
        16, ge=4, le=80, step=1, unit="px", help="How far around the detection's box the surface plane is fitted"
    )
    crack_clearance_px: int = slider(
        3,
        ge=0,
        le=12,
        step=1,
        unit="px",
        help="Depth pixels this close to the crack are left out of the plane: the crack's edge is a depth "
        "discontinuity",
    )
    min_plane_inlier_fraction: float = slider(
        0.5,
        ge=0.1,
        le=1.0,
        step=0.05,
        unit="fraction",
        help="In 'auto', the plane is used only if at least this fraction of the surrounding depth fits it",
    )
    depth_noise_per_m2: float = slider(
        0.005,
        ge=0.0001,
        le=0.1,
        step=0.0001,
        unit="1/m",
        help="Depth noise model sigma_z = k z^2 (RealSense D455: about 0.005)",
    )
    rivet_radius_mm: float = slider(
        3.2,
        ge=0.0,
        le=10.0,
        step=0.1,
        unit="mm",
        help="Radius of the rivet heads cracks start from (MS20470 1/8 in: 3.2); a crack line that runs into a "
        "rivet head is cut at its rim. 0 turns the test off",
    )
    rivet_min_contrast: float = slider(
        0.03,
        ge=0.005,
        le=0.5,
        step=0.005,
        unit="fraction",
        help="How much brighter than its rim a rivet head at a crack's end must be (a fraction of the local "
        "brightness) before the line is cut there",
    )
    pixel_sigma_px: float = slider(
        1.0, ge=0.1, le=10.0, step=0.1, unit="px", help="Uncertainty of a crack's image position"
    )
    pose_position_sigma_m: float = slider(
        0.002, ge=0.0, le=0.5, step=0.001, unit="m", help="Uncertainty of the vehicle position from the tracker"
    )
    pose_rotation_sigma_deg: float = slider(
        0.25, ge=0.0, le=10.0, step=0.05, unit="deg", help="Uncertainty of the vehicle attitude from the tracker"
    )
    gate_m: float = slider(
        0.15,
        ge=0.01,
        le=1.0,
        step=0.01,
        unit="m",
        help="An observation joins a finding of its class whose position is closer than this (ACIS: 150 mm)",
    )
    shape_gate_m: float = slider(
        0.015,
        ge=0.001,
        le=0.2,
        step=0.001,
        unit="m",
        help="...and whose crack line its own line follows this closely (median distance), so two nearby cracks "
        "stay two findings",
    )
    depth_gate_m: float = slider(
        0.5,
        ge=0.01,
        le=5.0,
        step=0.01,
        unit="m",
        help="Along the viewing ray the gate is this wide: a wrong depth moves an observation along its ray, and "
        "the robust fusion then drops it instead of letting it become a finding of its own",
    )
