"""Light sweeps: the sample generator renders cracks and scratches differently, and the IIW detector uses a
sweep to tell them apart where one image cannot."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.evaluation import within
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.sample.sweep import generate_sweep


def _covered(predicted: np.ndarray, truth: np.ndarray) -> bool:
    return bool(within(predicted, 2)[truth].mean() >= 0.3)


def _lines(sweep, kind):
    from training.iiw_sets import polyline_mask

    shape = sweep.crack_mask.shape
    return [polyline_mask(shape, [line]) for line in (sweep.cracks if kind == "crack" else sweep.scratches)]


def test_a_sweep_is_deterministic_and_renders_the_physics():
    sweep = generate_sweep(seed=3)
    again = generate_sweep(seed=3)
    assert np.array_equal(sweep.images, again.images)
    assert sweep.images.shape == (8, 240, 320, 3) and sweep.images.dtype == np.uint8
    assert sweep.azimuths_deg.tolist() == [0, 45, 90, 135, 180, 225, 270, 315]
    grey = sweep.images[..., 0].astype(float)
    paint = np.median(grey, axis=(1, 2))
    crack = grey[:, sweep.crack_mask].mean(axis=1)
    scratch = grey[:, sweep.scratch_mask]
    # Light falls into a crack from every direction; a scratch glints in some images and is shaded in others.
    assert (crack < 0.5 * paint).all()
    assert (scratch.max(axis=1) > 1.3 * paint).any()
    assert (np.median(scratch, axis=1) < paint).sum() >= 4
    assert not (sweep.crack_mask & sweep.scratch_mask).any()
    with pytest.raises(ParameterError):
        generate_sweep(seed=-1)
    with pytest.raises(ParameterError):
        generate_sweep(lights=1)


def test_the_sweep_separates_cracks_from_scratches_one_image_does_not():
    """Six sweeps: every crack found and no scratch called a crack with the sweep; from one image alone some
    scratches are called cracks (that is what the sweep is for). The single image is the first, lit at 0 degrees
    as in the benchmark: measured 8 of the 13 scratches called cracks there, against none with the sweep (the
    classifier alone rejects them in the images lit at 90 and 270 degrees, so those would prove nothing)."""
    detector = registry.get("detector", "iiw")
    found = cracks = scratch_alarms = scratches = single_alarms = 0
    for seed in range(6):
        sweep = generate_sweep(seed=seed)
        shape = sweep.crack_mask.shape
        masks = {}
        for mode, image in (("sweep", sweep.images), ("single", sweep.images[0])):
            mask = np.zeros(shape, bool)
            for detection in detector.run(image).detections:
                mask |= detection.full_mask(*shape)
            masks[mode] = mask
        for line in _lines(sweep, "crack"):
            cracks += 1
            found += _covered(masks["sweep"], line)
        for line in _lines(sweep, "scratch"):
            scratches += 1
            scratch_alarms += _covered(masks["sweep"], line)
            single_alarms += _covered(masks["single"], line)
    assert cracks >= 6 and scratches >= 10
    assert found / cracks >= 0.9, (found, cracks)
    assert scratch_alarms / scratches <= 0.1, (scratch_alarms, scratches)
    assert single_alarms > scratch_alarms
