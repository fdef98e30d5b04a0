"""The baseline crack detector on images drawn here with known answers, on the sample flight's ground truth and
on real crack photos (CrackForest, skipped when ../shared/data is absent)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.baseline import PHOTO_PARAMS, BaselineParams, detect_baseline
from iiw.pipelines.detect.evaluation import PixelScore, within
from iiw.pipelines.errors import ParameterError
from tests.conftest import shared_data

SURFACE = 150.0


def _detect(image: np.ndarray, **changes) -> list:
    """The detections with the defaults, but `changes`; the output carries no rivets."""
    output = detect_baseline(image, params=BaselineParams(**changes))
    assert output.rivets == ()
    return list(output.detections)


def _surface(shape=(240, 320), *, noise=2.5, seed=0) -> np.ndarray:
    """(H, W) float32 painted surface: SURFACE grey, a mild vignette and Gaussian noise."""
    height, width = shape
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[:height, :width]
    vignette = 1.0 - 0.2 * (((x - width / 2) / width) ** 2 + ((y - height / 2) / height) ** 2)
    return (SURFACE * vignette + rng.normal(0.0, noise, shape)).astype(np.float32)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _drawn_line(shape, start, end, thickness) -> np.ndarray:
    """(H, W) bool pixels that cv2.line covers; the reference the detector's boxes and masks are checked on."""
    canvas = np.zeros(shape, dtype=np.uint8)
    cv2.line(canvas, start, end, 1, thickness)
    return canvas.astype(bool)


def _darken(image: np.ndarray, where: np.ndarray, by: float) -> np.ndarray:
    out = image.copy()
    out[where] -= by
    return out


def _box_of(mask: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


CRACK_START, CRACK_END = (60, 80), (110, 112)


@pytest.fixture(scope="module")
def crack_scene():
    """A 2 px dark line about 59 px long on a noisy surface, and the pixels it was drawn on."""
    surface = _surface()
    line = _drawn_line(surface.shape, CRACK_START, CRACK_END, 2)
    return _to_uint8(_darken(surface, line, 50.0)), line


def test_a_dark_line_is_found_with_its_box_and_pixels(crack_scene):
    image, line = crack_scene
    detections = _detect(image)
    assert len(detections) == 1
    found = detections[0]
    assert found.kind == "crack"
    assert 0.0 < found.confidence <= 1.0
    assert np.allclose(found.bbox, _box_of(line), atol=2), (found.bbox, _box_of(line))
    assert found.mask.shape == (found.bbox[3] - found.bbox[1], found.bbox[2] - found.bbox[0])
    assert found.mask.dtype == bool
    pixels = found.full_mask(*image.shape)
    # Nearly every reported pixel is on the line, and the line's drawn pixels are nearly all reported.
    assert (pixels & within(line, 1)).sum() >= 0.95 * pixels.sum()
    assert (line & within(pixels, 1)).sum() >= 0.9 * line.sum()


def test_the_input_is_not_modified(crack_scene):
    image, _ = crack_scene
    before = image.copy()
    _detect(image)
    assert np.array_equal(image, before)


def test_a_bright_scratch_is_not_a_crack():
    surface = _surface()
    scratch = _drawn_line(surface.shape, (60, 60), (120, 100), 2)
    assert _detect(_to_uint8(_darken(surface, scratch, -60.0))) == []
    # The same stroke, dark, is a crack.
    assert len(_detect(_to_uint8(_darken(surface, scratch, 60.0)))) == 1


def test_a_compact_dark_blob_is_not_a_crack():
    surface = _surface()
    blob = np.zeros(surface.shape, dtype=np.uint8)
    cv2.ellipse(blob, (160, 120), (9, 6), 30.0, 0, 360, 1, -1)
    assert _detect(_to_uint8(_darken(surface, blob.astype(bool), 60.0))) == []


@pytest.mark.parametrize("start, end", [((0, 100), (319, 100)), ((0, 30), (319, 200)), ((150, 0), (152, 239))])
def test_a_seam_across_the_image_is_not_a_crack(start, end):
    surface = _surface()
    seam = _drawn_line(surface.shape, start, end, 2)
    assert _detect(_to_uint8(_darken(surface, seam, 45.0))) == []


def test_a_crack_beside_a_seam_is_still_found():
    surface = _surface()
    seam = _drawn_line(surface.shape, (0, 40), (319, 40), 2)
    crack = _drawn_line(surface.shape, (200, 90), (230, 150), 2)
    image = _to_uint8(_darken(_darken(surface, seam, 45.0), crack, 50.0))
    detections = _detect(image)
    assert len(detections) == 1
    assert np.allclose(detections[0].bbox, _box_of(crack), atol=2)


def _dashed(shape, *, row: int, dash: int, gap: int, run: int, run_gap: int) -> np.ndarray:
    """(H, W) bool: a horizontal line 2 px thick on `row` across the image, drawn as runs of `run` dashes `dash`
    px long `gap` apart, the runs `run_gap` px apart (a seam faint in places, a row of shaded rivet heads)."""
    line = np.zeros(shape, dtype=bool)
    x = 0
    while x < shape[1]:
        for k in range(run):
            start = x + k * (dash + gap)
            line[row : row + 2, start : min(start + dash, shape[1])] = True
        x += run * (dash + gap) - gap + run_gap
    return line


def test_a_line_broken_into_stretches_across_the_image_is_not_a_crack_but_a_crack_beside_it_is():
    surface = _surface()
    # Stretches 46 px long, 12 px apart: each one alone looks like a straight crack; the line they make goes on.
    broken = _dashed(surface.shape, row=60, dash=7, gap=3, run=5, run_gap=12)
    crack = _drawn_line(surface.shape, (200, 110), (235, 170), 2)
    image = _to_uint8(_darken(_darken(surface, broken, 45.0), crack, 50.0))
    detections = _detect(image)
    assert len(detections) == 1
    assert np.allclose(detections[0].bbox, _box_of(crack), atol=2)
    # Without following the line beyond its stretches, they are reported (the test above is what removes them).
    assert len(_detect(image, continuation_px=0.0)) > 1


def test_a_straight_crack_on_its_own_is_kept_by_the_continuation_test():
    surface = _surface()
    crack = _drawn_line(surface.shape, (60, 120), (140, 120), 2)
    detections = _detect(_to_uint8(_darken(surface, crack, 50.0)))
    assert len(detections) == 1
    assert np.allclose(detections[0].bbox, _box_of(crack), atol=2)


def test_a_scratch_with_bright_edges_is_not_a_crack():
    surface = _surface()
    # A tool scratch: the groove itself at the paint's own level, its raised edges 2 px either side bright.
    edges = _drawn_line(surface.shape, (60, 57), (140, 97), 2) | _drawn_line(surface.shape, (60, 63), (140, 103), 2)
    groove = _drawn_line(surface.shape, (60, 60), (140, 100), 2) & ~edges
    assert _detect(_to_uint8(_darken(surface, edges, -45.0))) == []
    # The same edges around a groove darker than the paint: that is a crack.
    assert len(_detect(_to_uint8(_darken(_darken(surface, edges, -45.0), groove, 40.0)))) == 1


def test_a_blank_or_noise_only_image_gives_nothing():
    assert _detect(np.full((120, 160), 128, dtype=np.uint8)) == []
    assert _detect(np.zeros((120, 160, 3), dtype=np.uint8)) == []
    assert _detect(_to_uint8(_surface(noise=6.0, seed=5))) == []
    assert _detect(np.zeros((1, 1), dtype=np.uint8)) == []
    assert _detect(np.zeros((0, 7), dtype=np.uint8)) == []


def test_a_line_shorter_than_the_minimum_length_is_dropped():
    surface = _surface()
    short = _drawn_line(surface.shape, (100, 100), (108, 104), 2)
    image = _to_uint8(_darken(surface, short, 50.0))
    assert _detect(image) == []
    assert len(_detect(image, min_length_px=6.0)) == 1


def test_fragments_across_a_gap_up_to_merge_gap_are_one_crack():
    surface = _surface()
    first = _drawn_line(surface.shape, (40, 120), (90, 120), 2)
    second = _drawn_line(surface.shape, (100, 120), (150, 121), 2)
    image = _to_uint8(_darken(surface, first | second, 50.0))
    merged = _detect(image, merge_gap_px=12.0)
    assert len(merged) == 1
    assert np.allclose(merged[0].bbox, _box_of(first | second), atol=2)
    apart = sorted(d.bbox for d in _detect(image, merge_gap_px=0.0))
    assert len(apart) == 2
    assert np.allclose(apart, [_box_of(first), _box_of(second)], atol=2)


def test_detections_are_sorted_by_confidence_deeper_first():
    surface = _surface()
    faint = _drawn_line(surface.shape, (30, 60), (90, 90), 2)
    deep = _drawn_line(surface.shape, (180, 150), (260, 190), 2)
    detections = _detect(_to_uint8(_darken(_darken(surface, faint, 20.0), deep, 70.0)))
    assert len(detections) == 2
    assert detections[0].confidence > detections[1].confidence
    assert np.allclose(detections[0].bbox, _box_of(deep), atol=2)


def test_a_dim_exposure_finds_the_same_crack(crack_scene):
    image, line = crack_scene
    dim = _to_uint8(image.astype(np.float32) * 0.35)
    detections = _detect(dim)
    assert len(detections) == 1
    assert np.allclose(detections[0].bbox, _box_of(line), atol=2)


def test_grey_colour_and_uint16_inputs_agree(crack_scene):
    image, _ = crack_scene
    grey = _detect(image)
    colour = _detect(np.dstack([image, image, image]))
    deep = _detect(image.astype(np.uint16) * 257)
    for other in (colour, deep):
        assert [d.bbox for d in other] == [d.bbox for d in grey]
        assert all(np.array_equal(a.mask, b.mask) for a, b in zip(other, grey, strict=False))
        assert np.allclose([d.confidence for d in other], [d.confidence for d in grey], atol=1e-3)


@pytest.mark.parametrize(
    "image, problem",
    [
        (np.zeros((20, 20), dtype=np.float32), "dtype"),
        (np.zeros((20, 20, 4), dtype=np.uint8), "(H, W, 3)"),
        ([[0, 1], [2, 3]], "numpy array"),
    ],
)
def test_bad_images_raise_a_parameter_error(image, problem):
    with pytest.raises(ParameterError, match=problem.replace("(", r"\(").replace(")", r"\)")):
        _detect(image)


def test_the_registry_validates_and_runs_the_parameters(crack_scene):
    entry = registry.get("detector", "baseline")
    assert entry.params_model is BaselineParams
    assert entry.validate({"min_length_px": 20}).min_length_px == 20
    for bad in (
        {"min_length_px": 0.5},
        {"contrast_threshold": 0.9},
        {"scale_count": 0},
        {"no_such": 1},
        {"ridge_sigma_min_px": 3.0, "ridge_sigma_max_px": 1.5},
    ):
        with pytest.raises(ParameterError):
            entry.validate(bad)
    image, line = crack_scene
    assert [d.bbox for d in entry.run(image).detections] == [d.bbox for d in _detect(image)]
    schema = entry.schema()["properties"]["min_length_px"]
    assert schema["widget"] == "slider" and schema["unit"] == "px"


def _project(points_world: np.ndarray, frame, camera) -> np.ndarray:
    """(N, 2) pixels of (N, 3) world points: world -> body -> camera -> intrinsics."""
    world_to_camera = np.linalg.inv(camera.camera_to_body) @ np.linalg.inv(frame.body_to_world)
    in_camera = points_world @ world_to_camera[:3, :3].T + world_to_camera[:3, 3]
    pixels = in_camera @ camera.matrix.T
    return pixels[:, :2] / pixels[:, 2:]


def _densified(polyline: np.ndarray, step: float = 0.5) -> np.ndarray:
    pieces = [polyline[:1]]
    for a, b in zip(polyline[:-1], polyline[1:], strict=False):
        count = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        pieces.append(a + (b - a) * np.linspace(0.0, 1.0, count + 1)[1:, None])
    return np.concatenate(pieces)


def test_sample_flight_cracks_are_found_and_little_else():
    """Seed 0, both trajectories, 3 frames each: ground-truth cracks fully in view must be found (a detection
    covers at least 30 % of the crack's projected polyline within 3 px), and detections touching no crack
    are false. Measured while tuning (seeds 0-3, 10 frames each): recall 0.98, 0.01 false per frame."""
    from iiw.pipelines.sample import generate_flight

    cracks = found = false = frames = 0
    for trajectory in ("line", "zigzag"):
        flight = generate_flight(trajectory=trajectory, seed=0, frames=3)
        for frame in flight.frames():
            height, width = frame.colour.shape[:2]
            detected = np.zeros((height, width), dtype=bool)
            near_any_crack = np.zeros((height, width), dtype=bool)
            detections = _detect(frame.colour)
            for detection in detections:
                detected |= detection.full_mask(height, width)
            near_detected = within(detected, 3)
            for defect in flight.ground_truth["defects"]:
                if defect["kind"] != "crack":
                    continue
                pixels = np.rint(_densified(_project(np.array(defect["polyline"]), frame, flight.camera)))
                inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < width) & (pixels[:, 1] >= 0) & (pixels[:, 1] < height)
                columns, rows = pixels[inside, 0].astype(int), pixels[inside, 1].astype(int)
                near_any_crack[rows, columns] = True
                if inside.all():
                    cracks += 1
                    found += near_detected[rows, columns].mean() >= 0.3
            near_any_crack = within(near_any_crack, 3)
            false += sum(not (d.full_mask(height, width) & near_any_crack).any() for d in detections)
            frames += 1
    assert cracks > 20
    assert found / cracks >= 0.9, (found, cracks)
    assert false / frames <= 0.5, (false, frames)


@pytest.mark.shared_data
def test_real_road_cracks_crackforest_pixel_precision_and_recall():
    """CrackForest's cracks cross the whole photo, so the seam limits (span, length, straight lines) are lifted.

    Pixel precision and recall with a 2 px tolerance over the first 20 images of the shared half; measured
    0.79 and 0.72 (all 59 images: 0.85 and 0.71; with the aircraft-panel defaults 0.79 and 0.48).
    """
    crackforest = shared_data("cfd_crackforest")
    params = BaselineParams(**PHOTO_PARAMS)
    score = PixelScore()
    for path in sorted((crackforest / "images").glob("*.jpg"))[:20]:
        image = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        expected = cv2.imread(str(crackforest / "masks" / f"{path.stem}.png"), cv2.IMREAD_GRAYSCALE) > 127
        predicted = np.zeros(expected.shape, dtype=bool)
        for detection in detect_baseline(image, params=params).detections:
            predicted |= detection.full_mask(*expected.shape)
        score.add(predicted, expected, tolerance_px=2)
    assert score.precision >= 0.65, score
    assert score.recall >= 0.6, score


def _rivet_row(shape, *, row: int, first: int, pitch: int, radius: float, count: int, shade: float) -> np.ndarray:
    """(H, W) float32 surface with a row of `count` rivet heads `pitch` px apart from x = `first` on `row`: a head
    25 grey levels brighter than the paint, its rim darker by `shade` on the side away from a light at the lower
    right (a crescent of a little over half the circle, 2 px wide), as a rivet looks from about 0.5 m."""
    surface = _surface(shape)
    rows, columns = np.mgrid[: shape[0], : shape[1]]
    for k in range(count):
        centre_x = first + k * pitch
        distance = np.hypot(columns - centre_x, rows - row)
        angle = np.arctan2(rows - row, columns - centre_x)
        surface[distance <= radius - 1] += 25.0
        surface[(np.abs(distance - radius) <= 1.0) & (np.cos(angle - np.radians(225)) > -0.3)] -= shade
    return surface


RIVETS = {"row": 100, "first": 20, "pitch": 23, "radius": 4.0, "count": 13, "shade": 45.0}


def test_a_row_of_rivets_with_shaded_rims_gives_no_crack():
    image = _to_uint8(_rivet_row((240, 320), **RIVETS))
    assert _detect(image) == []
    # The rims are dark arcs a crack detector sees: only the rim and round-spot tests remove them.
    assert len(_detect(image, max_rim_radius_px=0.0, max_on_rivets_fraction=1.0)) >= RIVETS["count"] // 3


def test_a_radial_crack_from_one_of_those_rivets_is_still_found():
    surface = _rivet_row((240, 320), **RIVETS)
    # From the rim of the sixth rivet (centre x = 135), outwards and away from the row.
    crack = _drawn_line(surface.shape, (138, 103), (160, 140), 2)
    detections = _detect(_to_uint8(_darken(surface, crack, 50.0)))
    assert len(detections) == 1
    # The crack's box, which may take in the rim it starts from (up to the rivet's diameter up and left).
    x0, y0, x1, y1 = detections[0].bbox
    cx0, cy0, cx1, cy1 = _box_of(crack)
    assert abs(x1 - cx1) <= 2 and abs(y1 - cy1) <= 2
    assert cx0 - 2 * RIVETS["radius"] - 1 <= x0 <= cx0 + 1 and cy0 - 2 * RIVETS["radius"] - 1 <= y0 <= cy0 + 1


def test_a_crack_curving_round_no_rivet_is_not_taken_for_a_rim():
    surface = _surface()
    # A quarter circle of 40 px radius: it fits a circle, but one far larger than a rivet's rim.
    arc = np.zeros(surface.shape, dtype=np.uint8)
    cv2.ellipse(arc, (120, 160), (40, 40), 0.0, 270, 360, 1, 2)
    detections = _detect(_to_uint8(_darken(surface, arc.astype(bool), 50.0)))
    assert len(detections) == 1
    assert np.allclose(detections[0].bbox, _box_of(arc.astype(bool)), atol=2)
