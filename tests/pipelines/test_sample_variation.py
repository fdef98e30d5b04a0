"""The randomised sample flights: reproducible, the default flight when every knob is off, each knob doing what
it says (checked against the default flight's own frames and hand-computed geometry)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.sample import PanelEdge, Seam, Variation, generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.pipelines.sample.render import render_depth
from iiw.pipelines.sample.scene import render_surface_depth

FRAMES = 3


def _frames(**variation):
    flight = generate_flight(trajectory="line", seed=3, frames=FRAMES, variation=Variation(**variation))
    return flight, list(flight.frames())


@pytest.fixture(scope="module")
def default():
    return _frames()


def _project(point, pose, camera):
    c2w = pose @ camera.camera_to_body
    p = c2w[:3, :3].T @ (np.asarray(point) - c2w[:3, 3])
    return camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy


def test_same_seed_same_flight_and_another_seed_another():
    assert Variation.draw(7) == Variation.draw(7) and Variation.draw(7) != Variation.draw(8)
    first = generate_flight(trajectory="zigzag", seed=7, frames=2, variation=Variation.draw(7))
    again = generate_flight(trajectory="zigzag", seed=7, frames=2, variation=Variation.draw(7))
    assert first.ground_truth == again.ground_truth and first.name == "sample-zigzag-s7-varied"
    for a, b in zip(first.frames(), again.frames(), strict=True):
        assert a.colour.tobytes() == b.colour.tobytes() and a.depth.tobytes() == b.depth.tobytes()
        assert a.body_to_world.tobytes() == b.body_to_world.tobytes()
    other = generate_flight(trajectory="zigzag", seed=8, frames=2, variation=Variation.draw(8))
    assert other.ground_truth != first.ground_truth


def test_every_knob_off_is_the_default_flight(default):
    flight, frames = default
    plain = generate_flight(trajectory="line", seed=3, frames=FRAMES)
    assert flight.name == plain.name == "sample-line-s3" and flight.ground_truth == plain.ground_truth
    assert "variation" not in flight.ground_truth
    for a, b in zip(frames, plain.frames(), strict=True):
        assert a.colour.tobytes() == b.colour.tobytes() and a.depth.tobytes() == b.depth.tobytes()
        assert a.body_to_world.tobytes() == b.body_to_world.tobytes()


def test_an_added_seam_is_in_ground_truth_and_darkens_its_line(default):
    flight, frames = _frames(seams=(Seam("horizontal", 1.02, 2.0, 0.4),))
    seams = [n for n in flight.ground_truth["non_defects"] if n["kind"] == "seam"]
    added = [s for s in seams if np.allclose(np.array(s["polyline"])[:, 2], 1.02)]
    assert len(seams) == 5 and len(added) == 1 and added[0]["depth_step_mm"] == 0
    grey = [cv2.cvtColor(f.colour, cv2.COLOR_RGB2GRAY).astype(float) for f in (frames[1], default[1][1])]
    pose, camera = frames[1].body_to_world, flight.camera
    on, off = [], []
    for y in np.linspace(0.3, -0.3, 25):
        u, v = _project([1.0, y, 1.02], pose, camera)
        _, v_off = _project([1.0, y, 1.035], pose, camera)
        col = int(round(u))
        on.append(grey[0][int(round(v)), col] / grey[1][int(round(v)), col])
        off.append(grey[0][int(round(v_off)), col] / grey[1][int(round(v_off)), col])
    assert np.median(on) < 0.65 and abs(np.median(off) - 1.0) < 0.05
    # Cracks keep clear of it, as of the default seams.
    for crack in (d for d in flight.ground_truth["defects"] if d["kind"] == "crack"):
        assert np.abs(np.array(crack["polyline"])[:, 2] - 1.02).min() > 0.004


def test_a_lap_joint_step_raises_the_skin_below_it():
    flight, frames = _frames(seams=(Seam("horizontal", 1.02, 1.0, 0.5, step_mm=2.0),))
    for defect in flight.ground_truth["defects"]:
        xs = np.array(defect["polyline"])[:, 0]
        below = np.array(defect["polyline"])[:, 2] < 1.02
        np.testing.assert_allclose(xs, np.where(below, 0.998, 1.0), atol=1e-9)
    camera, c2w = flight.camera, flight.body_poses[1] @ flight.camera.camera_to_body
    stepped, flat = render_surface_depth(flight.surface, camera, c2w), render_depth(camera, c2w)
    _, seam_row = _project([1.0, 0.0, 1.02], flight.body_poses[1], camera)
    rows = np.arange(camera.height)[:, None]
    difference = (stepped - flat).astype(np.float64)
    assert np.median(difference[(rows > seam_row + 3).repeat(camera.width, 1)]) == pytest.approx(-0.002, abs=1e-4)
    assert np.abs(difference[(rows < seam_row - 3).repeat(camera.width, 1)]).max() < 1e-6


def test_depth_bias_shifts_mean_depth_by_the_drawn_bias(default):
    flight, frames = _frames(depth_bias_per_m2=0.004)
    biases = [k.depth_bias_per_m2 for k in flight.knobs]
    assert len(set(biases)) == FRAMES and max(map(abs, biases)) > 0.0005
    for frame, plain, bias in zip(frames, default[1], biases, strict=True):
        valid = (frame.depth > 0) & (plain.depth > 0)
        shift = np.mean(frame.depth[valid].astype(np.float64) - plain.depth[valid])
        expected = bias * np.mean(plain.depth[valid].astype(np.float64) ** 2)
        assert shift == pytest.approx(expected, abs=0.00015)
        assert frame.colour.tobytes() == plain.colour.tobytes()


def test_dropouts_zero_the_drawn_fraction_beyond_the_default_holes(default):
    _, frames = _frames(dropout=0.2)
    for frame, plain in zip(frames, default[1], strict=True):
        lost, holes = frame.depth == 0, plain.depth == 0
        assert np.all(lost[holes])
        assert np.mean(lost & ~holes) == pytest.approx(0.2 * (1 - holes.mean()), abs=0.01)
        count, _ = cv2.connectedComponents((lost & ~holes).astype(np.uint8))
        assert count < 2000  # patches, not scattered pixels


def test_correlated_depth_noise_is_smooth(default):
    _, frames = _frames(correlated_depth_noise_per_m2=0.01)
    error = frames[0].depth.astype(np.float64) - default[1][0].depth
    valid = (frames[0].depth > 0) & (default[1][0].depth > 0)
    error[~valid] = np.nan
    # Neighbouring pixels share the field: their errors correlate far above the independent noise's.
    a, b = error[:, :-4].ravel(), error[:, 4:].ravel()
    keep = np.isfinite(a) & np.isfinite(b)
    assert np.corrcoef(a[keep], b[keep])[0, 1] > 0.9
    assert np.nanstd(error) == pytest.approx(0.01, rel=0.3)


def test_pose_error_changes_the_recorded_pose_not_the_view(default):
    flight, frames = _frames(pose_error=(0.002, 0.1))
    offsets = []
    for frame, plain, true in zip(frames, default[1], flight.true_body_poses, strict=True):
        assert frame.colour.tobytes() == plain.colour.tobytes()
        assert true.tobytes() == plain.body_to_world.tobytes()
        offsets.append(frame.body_to_world[:3, 3] - true[:3, 3])
    assert 0.0003 < np.abs(offsets).max() < 0.01


def test_exposure_scales_the_image(default):
    _, frames = _frames(exposure=0.5)
    ratio = frames[0].colour.astype(float).mean() / default[1][0].colour.astype(float).mean()
    assert ratio == pytest.approx(0.5, abs=0.01)


def test_motion_blur_smears_along_the_motion(default):
    flight, frames = _frames(motion_blur_px=12.0)
    assert all(abs(np.cos(k.blur_angle_rad)) > 0.95 for k in flight.knobs)  # the line flight moves along image x
    index = int(np.argmax([k.blur_px for k in flight.knobs]))
    assert flight.knobs[index].blur_px > 4
    # Smoothed a little so that the sensor noise (added after the blur) does not swamp the gradients.
    grey = [
        cv2.GaussianBlur(cv2.cvtColor(f.colour, cv2.COLOR_RGB2GRAY).astype(float), (0, 0), 1.5)
        for f in (frames[index], default[1][index])
    ]
    along = [np.abs(np.diff(g, axis=1)).mean() for g in grey]
    across = [np.abs(np.diff(g, axis=0)).mean() for g in grey]
    assert along[0] / along[1] < 0.75 * across[0] / across[1]


def test_an_edge_cuts_the_panel_and_a_wall_stands_behind_it():
    flight = generate_flight(
        trajectory="zigzag", seed=3, frames=3, variation=Variation(edge=PanelEdge("top", 1.36, 3.0))
    )
    truth = flight.ground_truth
    assert max(r["position"][2] for r in truth["rivets"]) <= 1.36
    edges = [np.array(n["polyline"]) for n in truth["non_defects"] if n["kind"] == "edge"]
    assert any(np.allclose(e[:, 2], 1.36, atol=0.001) for e in edges)
    frame = next(flight.frames())
    camera, pose = flight.camera, frame.body_to_world
    c2w = pose @ camera.camera_to_body
    u, v = _project([1.0, c2w[1, 3], 1.45], pose, camera)
    assert frame.depth[int(round(v)), int(round(u))] == pytest.approx(4.0 - c2w[0, 3], abs=0.15)
    u, v = _project([1.0, c2w[1, 3], 1.25], pose, camera)
    assert frame.depth[int(round(v)), int(round(u))] == pytest.approx(1.0 - c2w[0, 3], abs=0.02)


def test_frame_rate_and_image_size_options():
    flight = generate_flight(frames=4, options=RenderOptions(frame_rate_hz=30.0, image_size=(640, 480)))
    frames = list(flight.frames())
    assert flight.name == "sample-line-s0-30hz-640x480"
    np.testing.assert_allclose([f.timestamp for f in frames], np.arange(4) / 30.0, atol=1e-6)
    assert frames[0].colour.shape == (480, 640, 3) and flight.camera.cx == 320


@pytest.mark.parametrize(
    "build",
    [
        lambda: Variation(dropout=0.9),
        lambda: Variation(paint_rgb=(300, 0, 0)),
        lambda: Variation(edge=PanelEdge("top", 1.0, 3.0)),
        lambda: Variation.draw(1, no_such_knob=1),
        lambda: Variation.draw(-1),
        lambda: RenderOptions(image_size=(1920, 1080)),
    ],
)
def test_bad_knobs_raise_parameter_error(build):
    with pytest.raises(ParameterError):
        build()


@pytest.mark.slow
def test_sample_flight_command_randomises_from_its_seed(tmp_path, capsys):
    import json

    from iiw.server.cli import main

    out = tmp_path / "flight"
    assert main(["sample-flight", str(out), "--randomise", "--seed", "5", "--frames", "2", "--frame-rate", "30"]) == 0
    truth = json.loads((out / "ground_truth.json").read_text())
    flight = generate_flight(seed=5, frames=2, options=RenderOptions(frame_rate_hz=30.0), variation=Variation.draw(5))
    assert truth == flight.ground_truth and "variation" in truth
    assert json.loads((out / "manifest.json").read_text())["name"] == "sample-line-s5-30hz-varied"
    assert main(["sample-flight", str(tmp_path / "bad"), "--frame-rate", "100"]) == 2
    assert "frame_rate_hz must be between 1 and 60" in capsys.readouterr().err
