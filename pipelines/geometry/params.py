"""The one parameter model of crack localization and fusion (which locator, how observations are placed, which
fuse into one finding), stored with every flight. Every default (the 150 mm gate included) is written here only:
the CLI, the API and live sessions read theirs from this model."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from iiw.pipelines.params import slider

# 'crack_line': the crack's centre line on a fitted surface plane, with covariance (multi-view fusion);
# 'box_centre': the detection box's centre at its median depth, as the ACIS system publishes it.
Locator = Literal["crack_line", "box_centre"]


class LocalizationParams(BaseModel):
    """How each detection is placed in the world and how observations of one crack are fused."""

    model_config = ConfigDict(extra="forbid")

    locator: Locator = Field(
        "crack_line",
        description="How a detection is placed: 'crack_line' (its centre line on the surface, with covariance; "
        "fused across views) or 'box_centre' (the box centre at the median depth, fused by ACIS duplicate "
        "rejection, as published)",
    )
    keep_same_frame_apart: bool = Field(
        True,
        description="Two detections of one frame never fuse into one finding (the detector told them apart); "
        "false gives the ACIS rule exactly as published",
    )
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
    max_depth_step_m: float = slider(
        0.05,
        ge=0.0,
        le=2.0,
        step=0.005,
        unit="m",
        help="A dark line with the depth either side of it (half surround_px away) differing by more than this is "
        "an edge against something at another depth (the panel's edge before the hangar), not a crack; far over "
        "a lap joint's step and the sensor's noise. 0 turns the test off",
    )
    max_beyond_scene_fraction: float = slider(
        0.5,
        ge=0.0,
        le=10.0,
        step=0.05,
        unit="fraction",
        help="A detection further away than the frame's median depth by more than this fraction of it lies on "
        "something seen past the structure the camera is aimed at (a hangar wall beyond the panel's edge), not "
        "on the structure. 0 turns the test off",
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
    view_margin_px: float = slider(
        8.0,
        ge=0.0,
        le=100.0,
        step=1.0,
        unit="px",
        help="A finding counts as in view of a frame when at least half its crack line projects this far inside "
        "the image border (the evidence of each finding: frames that could have seen it, frames that did)",
    )
    min_resolved_width_px: float = slider(
        1.5,
        ge=0.0,
        le=20.0,
        step=0.1,
        unit="px",
        help="The finest crack, in pixels across, the detector finds: a frame where a finding's measured width "
        "spans fewer pixels (seen from further away) could not have seen it. 0 turns the test off",
    )
    # The default is the threshold the shipped calibration's fit chose (pipelines/evidence/calibration.json,
    # training/fit_calibration.py; a test keeps the two equal).
    report_threshold: float = slider(
        0.46,
        ge=0.0,
        le=1.0,
        step=0.01,
        unit="probability",
        help="Findings whose calibrated confidence (the probability, from their evidence, that they are real) is "
        "at least this are reported; the rest are kept and listed on request as weak evidence",
    )


DEFAULT_LOCALIZATION = LocalizationParams()
