"""Neural detectors on this machine: speed, aircraft-skin defect metrics, and crack-mask F1 beside the classical ones.

    .venv/bin/python benchmarks/neural.py [--shared-data DIR] [--skip-speed] [--skip-defects] [--skip-masks]

- Speed: frames per second of the `yolo` detector (shipped model; letterbox, onnxruntime, decode, NMS) at 640
  and 416 input on 2 threads, over validation photos, with the CPU time per frame and the machine's load (the
  machine is shared, so wall-clock FPS falls with the load); and of `crackseg` on a 640 x 480 image.
- Defects: per-class precision, recall (at the default confidence 0.25) and AP50 on aircraft_skin_ih_valid
  (never trained on) for the defect network with and without SE blocks, at their training input size.
- Crack masks: pixel precision, recall and F1 (2 px tolerance) on the test part of each shared crack-mask set
  (training/crack_sets.py; the crack model never saw it) for every registered crack detector, and for the
  crack-mask models the literature's ODS and OIS F-measures over thresholds 0.05..0.95 (same tolerance).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from datetime import date
from pathlib import Path

import cv2
import numpy as np
from machine import machine_description

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from iiw.pipelines import registry  # noqa: E402
from iiw.pipelines.detect.baseline import PHOTO_PARAMS  # noqa: E402
from iiw.pipelines.detect.box_evaluation import BoxScorer  # noqa: E402
from iiw.pipelines.detect.crackseg import SHIPPED_MODEL as SHIPPED_CRACK_MODEL  # noqa: E402
from iiw.pipelines.detect.crackseg import crack_probability  # noqa: E402
from iiw.pipelines.detect.evaluation import PixelScore  # noqa: E402
from iiw.pipelines.detect.onnx_model import (  # noqa: E402
    SHIPPED_MODELS,
    load_model,
    resolve_model_path,
    use_model_folders,
)
from iiw.pipelines.detect.threshold_sweep import ThresholdSweep, f_measure  # noqa: E402
from iiw.pipelines.recordings.images import load_still  # noqa: E402
from iiw.server.config import Settings  # noqa: E402
from training.crack_sets import crack_sets  # noqa: E402
from training.skin_data import CLASS_NAMES, image_paths, read_labels  # noqa: E402

MASK_DETECTORS = ("crackseg", "baseline", "iiw")
DEFECT_MODELS = {"with SE": "skin_defects_se.onnx", "without SE": "skin_defects_plain.onnx"}


def speed(valid: Path, runs: int) -> list[dict]:
    yolo = registry.get("detector", "yolo")
    images = [load_still(path) for path in image_paths(valid)[:runs]]
    rows = []
    for size in (640, 416):
        params = yolo.validate({"input_size_px": size, "threads": 2})
        yolo.run(images[0], params)  # warm-up: session creation
        started, cpu_started = time.perf_counter(), time.process_time()
        for image in images:
            yolo.run(image, params)
        fps = len(images) / (time.perf_counter() - started)
        cpu_ms = 1000 * (time.process_time() - cpu_started) / len(images)
        rows.append(
            {
                "detector": "yolo (shipped defect model)",
                "input": size,
                "threads": 2,
                "fps": round(fps, 1),
                "cpu_ms_per_frame": round(cpu_ms, 1),
                "load_average": round(os.getloadavg()[0], 1),
            }
        )
        print(
            f"yolo at {size}: {fps:.1f} FPS on 2 threads ({cpu_ms:.0f} CPU-ms per frame, load {os.getloadavg()[0]:.1f})"
        )
    crackseg = registry.get("detector", "crackseg")
    frame = cv2.resize(images[0], (640, 480))
    params = crackseg.validate({"threads": 2})
    crackseg.run(frame, params)
    started = time.perf_counter()
    for _ in range(10):
        crackseg.run(frame, params)
    fps = 10 / (time.perf_counter() - started)
    rows.append(
        {
            "detector": "crackseg",
            "input": "640x480",
            "threads": 2,
            "fps": round(fps, 1),
            "load_average": round(os.getloadavg()[0], 1),
        }
    )
    print(f"crackseg at 640x480: {fps:.1f} FPS on 2 threads")
    return rows


def defects(valid: Path, sizes: list[int], variants: list[str]) -> list[dict]:
    yolo = registry.get("detector", "yolo")
    paths = image_paths(valid)
    truths = []
    for path in paths:
        labels = read_labels(valid / "labels" / f"{path.stem}.txt")
        truths.append(labels)
    rows = []
    for variant in variants:
        name = DEFECT_MODELS[variant]
        model = SHIPPED_MODELS / name
        if not model.is_file():
            print(f"{variant}: {model} absent, skipped")
            continue
        for size in sizes:
            scorer = BoxScorer(num_classes=len(CLASS_NAMES), operating_confidence=0.25)
            params = yolo.validate(
                {"model": str(model), "confidence_threshold": 0.01, "max_detections": 300, "input_size_px": size}
            )
            for path, labels in zip(paths, truths, strict=False):
                image = load_still(path)
                height, width = image.shape[:2]
                detections = yolo.run(image, params).detections
                boxes = np.array([d.bbox for d in detections], dtype=np.float64).reshape(-1, 4)
                scores = np.array([d.confidence for d in detections])
                classes = np.array([CLASS_NAMES.index(d.kind) for d in detections], dtype=np.int64)
                true_boxes = labels[:, 1:] * [width, height, width, height]
                scorer.add(boxes, scores, classes, true_boxes, labels[:, 0].astype(np.int64))
            per_class = scorer.score()
            present = [s for s in per_class if s.labelled]
            row = {
                "variant": variant,
                "model": name,
                "input": size or "native",
                "mAP50": round(float(np.mean([s.ap for s in present])), 4),
                "precision": round(float(np.mean([s.precision for s in present])), 4),
                "recall": round(float(np.mean([s.recall for s in present])), 4),
                "classes": {
                    c: {
                        "labelled": s.labelled,
                        "precision": round(s.precision, 4),
                        "recall": round(s.recall, 4),
                        "AP50": round(s.ap, 4),
                    }
                    for c, s in zip(CLASS_NAMES, per_class, strict=False)
                },
            }
            rows.append(row)
            print(
                f"{variant} input {row['input']}: mAP50 {row['mAP50']:.3f} P {row['precision']:.3f} "
                f"R {row['recall']:.3f}; crack AP50 {row['classes']['crack']['AP50']:.3f}"
            )
    return rows


def masks(shared_data: Path, crack_models: list[str], kinds: list[str]) -> list[dict]:
    """Pixel F1 of the crack detectors of `kinds` on each set's test part; ODS/OIS too for the crack-mask models."""
    detectors = [("crackseg", {"model": model}, f"crackseg ({model or 'shipped'})") for model in crack_models]
    for entry in registry.entries("detector"):
        if entry.name in ("baseline", "iiw"):
            detectors.append((entry.name, {}, f"{entry.name} (defaults)"))
        if entry.name == "iiw":
            detectors.append(("iiw", {"scope": "image"}, "iiw (scope image)"))
        if entry.name == "baseline":
            detectors.append(("baseline", PHOTO_PARAMS, "baseline (seam limits lifted)"))
    detectors = [detector for detector in detectors if detector[0] in kinds]
    rows = []
    for set_name, split in crack_sets(shared_data).items():
        items = split["test"]
        loaded = [item.load() for item in items]
        for name, params, label in detectors:
            entry = registry.get("detector", name)
            validated = entry.validate(params)
            score = PixelScore()
            sweep = ThresholdSweep() if name == "crackseg" else None
            try:
                for image, expected in loaded:
                    predicted = np.zeros(expected.shape, dtype=bool)
                    for detection in entry.run(image, validated).detections:
                        predicted |= detection.full_mask(*expected.shape)
                    score.add(predicted, expected, tolerance_px=2)
                    if sweep is not None:
                        model = load_model(resolve_model_path(validated.model, SHIPPED_CRACK_MODEL), threads=2)
                        sweep.add(crack_probability(model, image, tile_px=validated.tile_px), expected)
            except Exception as error:  # another issue's detector still in the making must not stop the rest
                rows.append({"set": set_name, "detector": label, "error": f"{type(error).__name__}: {error}"})
                print(f"{set_name:18} {label:30}: failed ({type(error).__name__}: {error})")
                continue
            row = {
                "set": set_name,
                "test_images": len(items),
                "detector": label,
                "precision": round(score.precision, 4),
                "recall": round(score.recall, 4),
                "f1": round(f_measure(score), 4),
            }
            if sweep is not None:
                ods, threshold = sweep.ods()
                row |= {"ods": round(ods, 4), "ods_threshold": threshold, "ois": round(sweep.ois(), 4)}
            rows.append(row)
            extra = f" ODS {row['ods']:.3f} OIS {row['ois']:.3f}" if sweep is not None else ""
            print(
                f"{set_name:18} {len(items):3} test images, {label:30}: P {score.precision:.3f} "
                f"R {score.recall:.3f} F1 {row['f1']:.3f}{extra}",
                flush=True,
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shared-data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--speed-images", type=int, default=40)
    parser.add_argument(
        "--defect-sizes",
        type=int,
        nargs="+",
        default=[0],
        help="input sizes for the defect metrics (0: the model's own, its training size)",
    )
    parser.add_argument("--variants", nargs="+", choices=list(DEFECT_MODELS), default=list(DEFECT_MODELS))
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--skip-defects", action="store_true")
    parser.add_argument("--skip-masks", action="store_true")
    parser.add_argument(
        "--crack-models",
        nargs="+",
        default=[""],
        help="crack-mask models to score, by name in the model folders ('' is the shipped one)",
    )
    parser.add_argument("--models-dir", type=Path, help="a folder of further models (as IIW_MODELS_DIR)")
    parser.add_argument(
        "--mask-detectors",
        nargs="+",
        choices=MASK_DETECTORS,
        default=list(MASK_DETECTORS),
        help="crack detectors to score on the masks; the other detectors' rows are kept from --out",
    )
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "neural.json")
    args = parser.parse_args()
    if args.models_dir is not None:
        use_model_folders(args.models_dir)
    valid = args.shared_data / "aircraft_skin_ih_valid"
    previous = json.loads(args.out.read_text()) if args.out.is_file() else {}
    # A row kept from an earlier run keeps the date it was measured on; the file's date is this run's.
    for part in ("speed", "defects", "crack_masks"):
        for row in previous.get(part) or []:
            row.setdefault("date", previous["date"])
    result = {"date": date.today().isoformat(), "machine": machine_description()}
    result["speed"] = previous.get("speed") if args.skip_speed else speed(valid, args.speed_images)
    kept = [row for row in previous.get("defects") or [] if args.skip_defects or row["variant"] not in args.variants]
    result["defects"] = kept if args.skip_defects else kept + defects(valid, args.defect_sizes, args.variants)
    kept = [
        row
        for row in previous.get("crack_masks") or []
        if args.skip_masks or row["detector"].split(" ", 1)[0] not in args.mask_detectors
    ]
    result["crack_masks"] = (
        kept if args.skip_masks else kept + masks(args.shared_data, args.crack_models, args.mask_detectors)
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
