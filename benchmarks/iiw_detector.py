"""The IIW crack detector against the baseline detector, scored the same way on the same images.

    nice -n 10 .venv/bin/python benchmarks/iiw_detector.py [--shared-data DIR] [--per-set N] [--sweeps N]

- Real crack sets (training/iiw_sets.py; the IIW detector with scope 'image'): pixel precision, recall and F1
  with a 2 px tolerance (pipelines/detect/evaluation.py), over all images and over the half of each set the
  classifier was not trained on. The baseline at its defaults and with its seam limits lifted.
- Sample light sweeps (seeds 0..N-1; the classifier trained on 100-103): a crack is found, or a scratch called
  a crack, when detections cover at least 30 % of its pixels within 2 px; once on the sweep and once on its
  first image alone. Rivet recall (a found centre within 2 px) and centroid error.
- Sample flight frames (line and zigzag, seed 0): crack pixel scores against the ground-truth polylines drawn at
  their widths, and rivet recall (a found centre within 2 px of a projected ground-truth centre) and error.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
from machine import machine_description

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from iiw.pipelines import registry  # noqa: E402
from iiw.pipelines.detect.baseline import PHOTO_PARAMS  # noqa: E402
from iiw.pipelines.detect.evaluation import PixelScore, within  # noqa: E402
from iiw.pipelines.detect.iiw.detector import IIWParams, find_image_rivets  # noqa: E402
from iiw.server.config import Settings  # noqa: E402
from training.iiw_sets import REAL_SETS, flight_frames, half_of, polyline_mask, real_examples  # noqa: E402

BASELINE_SETTINGS = {
    "defaults": {},
    "seam limits lifted": PHOTO_PARAMS,
}
# Seeds the classifier never saw (it trained on flights 100-101 and sweeps 100-103).
FLIGHT_SEEDS = (0,)
IIW_SETTINGS = {
    "paper net": {"scope": "image", "classifier": "paper"},
    "extended net": {"scope": "image", "classifier": "extended"},
}


def predicted_mask(detector: registry.Entry, params: dict, image: np.ndarray) -> np.ndarray:
    shape = image.shape[-3:-1] if image.ndim == 4 or (image.ndim == 3 and image.shape[2] == 3) else image.shape[-2:]
    mask = np.zeros(shape, dtype=bool)
    for detection in detector.run(image, params).detections:
        mask |= detection.full_mask(*shape)
    return mask


def f1(score: PixelScore) -> float:
    total = score.precision + score.recall
    return 2 * score.precision * score.recall / total if total else 0.0


def score_row(score: PixelScore, **fields) -> dict:
    return {
        **fields,
        "precision": round(score.precision, 4),
        "recall": round(score.recall, 4),
        "f1": round(f1(score), 4),
    }


def real_sets(shared: Path, per_set: int | None) -> list[dict]:
    detectors = [("baseline", name, params) for name, params in BASELINE_SETTINGS.items()]
    detectors += [("iiw", name, params) for name, params in IIW_SETTINGS.items()]
    rows = []
    for set_name in REAL_SETS:
        examples = list(real_examples(shared, set_name, limit=per_set))
        if not examples:
            print(f"{set_name}: absent, skipped", file=sys.stderr)
            continue
        for detector_name, setting, params in detectors:
            entry = registry.get("detector", detector_name)
            scores = {"all": PixelScore(), "unseen half": PixelScore()}
            started = time.perf_counter()
            for example in examples:
                predicted = predicted_mask(entry, params, example.image)
                scores["all"].add(predicted, example.cracks, tolerance_px=2)
                if half_of(example.name.split("/", 1)[1]) == "test":
                    scores["unseen half"].add(predicted, example.cracks, tolerance_px=2)
            seconds = (time.perf_counter() - started) / len(examples)
            for subset, score in scores.items():
                rows.append(
                    score_row(
                        score,
                        set=set_name,
                        images=len(examples),
                        detector=detector_name,
                        setting=setting,
                        subset=subset,
                        seconds_per_image=round(seconds, 3),
                    )
                )
            print(
                f"{set_name:32} {detector_name:8} {setting:18} F1 all {f1(scores['all']):.3f} "
                f"unseen {f1(scores['unseen half']):.3f}",
                file=sys.stderr,
            )
    return rows


def _covered(predicted: np.ndarray, truth: np.ndarray) -> bool:
    return truth.any() and (within(predicted, 2)[truth]).mean() >= 0.3


def rivet_match(found: list, truth: np.ndarray) -> tuple[int, list[float]]:
    """Rivets of `truth` ((R, 2) pixels) with a found centre within 2 px, and their centre errors."""
    if not len(found) or not len(truth):
        return 0, []
    centres = np.array([[r.x, r.y] for r in found])
    distance = np.hypot(*(truth[:, None] - centres[None]).transpose(2, 0, 1)).min(axis=1)
    return int((distance <= 2.0).sum()), distance[distance <= 2.0].tolist()


def sweeps(count: int) -> dict:
    from iiw.pipelines.sample.sweep import generate_sweep

    entry = registry.get("detector", "iiw")
    tallies = {
        mode: {"cracks": 0, "cracks_found": 0, "scratches": 0, "scratches_called_cracks": 0}
        for mode in ("sweep", "single image")
    }
    rivets, rivets_found, errors = 0, 0, []
    for seed in range(count):
        sample = generate_sweep(seed=seed)
        for mode, image in (("sweep", sample.images), ("single image", sample.images[0])):
            predicted = predicted_mask(entry, {}, image)
            tally = tallies[mode]
            for kind, lines in (("cracks", sample.cracks), ("scratches", sample.scratches)):
                for points, width in lines:
                    truth = polyline_mask(predicted.shape, [(points, width)])
                    tally[kind] += 1
                    hit = _covered(predicted, truth)
                    tally["cracks_found" if kind == "cracks" else "scratches_called_cracks"] += int(hit)
        found = find_image_rivets(sample.images, IIWParams())
        matched, error = rivet_match(found, sample.rivets)
        rivets += len(sample.rivets)
        rivets_found += matched
        errors += error
    for tally in tallies.values():
        tally["crack_recall"] = round(tally["cracks_found"] / max(tally["cracks"], 1), 4)
        tally["scratch_false_alarm"] = round(tally["scratches_called_cracks"] / max(tally["scratches"], 1), 4)
    print(f"sweeps: {tallies}", file=sys.stderr)
    return {
        "sweeps": count,
        "confusion": tallies,
        "rivets": rivets,
        "rivet_recall": round(rivets_found / rivets, 4),
        "rivet_centre_error_px": round(float(np.mean(errors)), 3) if errors else None,
    }


def flights(frames: int) -> list[dict]:
    settings = [
        ("baseline", "defaults", {}),
        ("iiw", "rivet ROIs", {"scope": "rivets"}),
        ("iiw", "whole image", {"scope": "image"}),
    ]
    scores = {key[:2]: PixelScore() for key in settings}
    rivets, rivets_found, errors, count = 0, 0, [], 0
    for example, centres in flight_frames(FLIGHT_SEEDS, frames=frames):
        count += 1
        for detector, setting, params in settings:
            scores[(detector, setting)].add(
                predicted_mask(registry.get("detector", detector), params, example.image),
                example.cracks,
                tolerance_px=2,
            )
        matched, error = rivet_match(find_image_rivets(example.image), centres)
        rivets += len(centres)
        rivets_found += matched
        errors += error
    rows = [score_row(score, detector=d, setting=s, frames=count) for (d, s), score in scores.items()]
    rows.append(
        {
            "rivets": rivets,
            "rivet_recall": round(rivets_found / max(rivets, 1), 4),
            "rivet_centre_error_px": round(float(np.mean(errors)), 3) if errors else None,
        }
    )
    print(f"flights: {rows}", file=sys.stderr)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shared-data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--per-set", type=int, default=None, help="at most this many images per real set")
    parser.add_argument("--sweeps", type=int, default=20, help="number of sample light sweeps (default 20)")
    parser.add_argument("--flight-frames", type=int, default=5, help="frames per sample flight (default 5)")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "iiw_detector.json")
    args = parser.parse_args()
    result = {
        "date": date.today().isoformat(),
        "machine": machine_description(),
        "paper": {"cracks_found": 0.715, "false_alarms": 0.27, "test_edges": "7 cracks, 15 non-cracks"},
        "sweeps": sweeps(args.sweeps),
        "flights": flights(args.flight_frames),
        "real_sets": real_sets(args.shared_data, args.per_set),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
