"""The report's location diagram: the structure and its findings as the camera saw them, in structure coordinates.

Of the frame's three axes the diagram draws the one most along the camera's image right across and the one most
along its image up upright, each with the sign the camera gives it: an axis whose values grow to the image's left
grows to the diagram's left. So a finding left of another in the photos is left of it in the diagram (never the
mirror image), and the axes, ticks and orientation arrows say which way the structure's coordinates run. Both
directions share one scale (metres on the structure), so the scale bar holds across and up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from iiw.server.structures.frame import StructureFrame

WIDTH, HEIGHT = 640.0, 400.0
LEFT, RIGHT, TOP, BOTTOM = 62.0, 16.0, 14.0, 40.0
MIN_SPAN_M = 0.1
CLOUD_POINTS = 50_000  # drawn as one picture (server.reports.images.points_png)


@dataclass(frozen=True)
class CameraView:
    """The flight's mean camera directions in the world (unit vectors): image right, image up, and forward."""

    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray

    @classmethod
    def of(cls, camera_to_world: np.ndarray) -> CameraView:
        """(N, 4, 4) camera-to-world poses (OpenCV camera: x right, y down, z forward) -> their mean view; the
        world's x right, y down and z forward without any."""
        poses = np.asarray(camera_to_world, float).reshape(-1, 4, 4)
        if not len(poses):
            poses = np.eye(4)[None]
        mean = poses[:, :3, :3].mean(axis=0)

        def unit(v: np.ndarray) -> np.ndarray:
            return v / (np.linalg.norm(v) or 1.0)

        return cls(right=unit(mean[:, 0]), up=unit(-mean[:, 1]), forward=unit(mean[:, 2]))


def nice_step(span: float, *, ticks: int = 6, integer: bool = False) -> float:
    """A 1, 2 or 5 times a power of ten step that cuts `span` into about `ticks` pieces (at least 1 if integer)."""
    raw = max(span, 1e-12) / ticks
    power = 10 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    return max(1.0, round(step)) if integer else step


def _label(value: float, step: float) -> str:
    decimals = max(0, -math.floor(math.log10(step))) if step < 1 else 0
    return f"{value:.{decimals}f}"


def location_diagram(
    frame: StructureFrame,
    view: CameraView,
    *,
    findings: list[dict[str, Any]],
    cloud: np.ndarray,
) -> dict[str, Any]:
    """The diagram's layout in SVG units (WIDTH x HEIGHT, y down).

    findings: [{"id", "status", "world": (x, y, z) metres}]; cloud: (N, 3) world points of the structure. Returns
    markers [{"id", "status", "x", "y"}], cloud [(x, y)], the two drawn axes (label, unit, direction on the page,
    ticks), the axis seen end-on, and a scale bar; every position is computed here and the template only draws it.
    """
    directions = frame.directions
    across = int(np.argmax(np.abs(directions @ view.right)))
    rest = [i for i in range(3) if i != across]
    upright = max(rest, key=lambda i: abs(float(directions[i] @ view.up)))
    end_on = next(i for i in rest if i != upright)
    sign_across = 1.0 if directions[across] @ view.right >= 0 else -1.0
    sign_up = 1.0 if directions[upright] @ view.up >= 0 else -1.0

    def page_metres(world: np.ndarray) -> np.ndarray:
        """(N, 3) world -> (N, 2) metres to the right and up on the page."""
        offsets = frame.offsets_m(world)
        return np.stack([sign_across * offsets[:, across], sign_up * offsets[:, upright]], axis=1)

    cloud = np.asarray(cloud, float).reshape(-1, 3)
    if len(cloud) > CLOUD_POINTS:
        cloud = cloud[np.linspace(0, len(cloud) - 1, CLOUD_POINTS).astype(int)]
    flat_cloud = page_metres(cloud)
    flat_findings = page_metres(np.array([f["world"] for f in findings], float).reshape(-1, 3))
    extent = [flat_findings]
    if len(flat_cloud):  # the cloud's stray points do not stretch the page
        extent.append(np.percentile(flat_cloud, [1, 99], axis=0))
    both = np.concatenate(extent) if sum(map(len, extent)) else np.zeros((1, 2))
    low, high = both.min(axis=0), both.max(axis=0)
    centre, span = (low + high) / 2, np.maximum(high - low, MIN_SPAN_M) * 1.1
    low, high = centre - span / 2, centre + span / 2
    plot_w, plot_h = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM
    scale = min(plot_w / span[0], plot_h / span[1])  # SVG units per metre, the same both ways
    origin_x = LEFT + (plot_w - span[0] * scale) / 2 - low[0] * scale
    origin_y = TOP + plot_h - (plot_h - span[1] * scale) / 2 + low[1] * scale

    def to_page(uv: np.ndarray) -> list[tuple[float, float]]:
        return [(float(origin_x + u * scale), float(origin_y - v * scale)) for u, v in uv]

    inside = (flat_cloud >= low).all(axis=1) & (flat_cloud <= high).all(axis=1) if len(flat_cloud) else []
    markers = [
        {"id": f["id"], "status": f["status"], "x": x, "y": y}
        for f, (x, y) in zip(findings, to_page(flat_findings), strict=True)
    ]
    return {
        "width": WIDTH,
        "height": HEIGHT,
        "plot": {"x0": LEFT, "y0": TOP, "x1": WIDTH - RIGHT, "y1": HEIGHT - BOTTOM},
        "cloud": to_page(flat_cloud[inside]) if len(flat_cloud) else [],
        "markers": markers,
        "across": _axis_ticks(frame, across, sign_across, low[0], high[0], lambda m: origin_x + m * scale),
        "upright": _axis_ticks(frame, upright, sign_up, low[1], high[1], lambda m: origin_y - m * scale),
        "end_on": {
            "label": frame.axes[end_on].label,
            # The axis seen end-on points at the camera when it runs against the camera's forward direction.
            "toward_camera": bool(directions[end_on] @ view.forward < 0),
        },
        "scale_bar": _scale_bar(span[0], scale),
    }


def _axis_ticks(frame: StructureFrame, index: int, sign: float, low_m: float, high_m: float, to_page) -> dict:
    """An axis drawn across or upright: its label, which way its values grow on the page (+1 right or up, -1 left or
    down) and ticks at round values of it [(page position, text)]."""
    axis = frame.axes[index]
    values = sorted(axis.at_origin + sign * m / axis.unit_m for m in (low_m, high_m))
    step = nice_step(values[1] - values[0], integer=axis.unit == "count")
    first = math.ceil(values[0] / step) * step
    ticks = []
    for k in range(int((values[1] - first) / step) + 1):
        value = first + k * step
        page_m = sign * (value - axis.at_origin) * axis.unit_m
        ticks.append((float(to_page(page_m)), _label(value, step)))
    unit = "" if axis.unit == "count" else f" ({axis.unit})"
    return {"label": axis.label, "name": axis.name, "title": f"{axis.label}{unit}", "grows": int(sign), "ticks": ticks}


def _scale_bar(span_m: float, scale: float) -> dict[str, Any]:
    """A bar of a round length, at most about a quarter of the page across: its length in SVG units and its label."""
    metres = nice_step(span_m, ticks=8)
    label = f"{metres * 1000:g} mm" if metres < 1 else f"{metres:g} m"
    return {"length": float(metres * scale), "label": label, "metres": float(metres)}
