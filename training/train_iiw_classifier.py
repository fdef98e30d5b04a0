"""Train the IIW crack classifiers (the paper's 6-4-1 net and the extended 14-12-1 net) and write their weights.

    nice -n 10 .venv/bin/python training/train_iiw_classifier.py [--shared-data DIR] [--per-set N]

Examples: every scale-1 edge the detector finds in the "train" half of each real crack set in the shared data
(training/iiw_sets.py; scope 'image'), in sample light sweeps of seeds 100-103 and in 4 frames of each sample
flight of seeds 100-101 (scope 'rivets'); an edge is a crack when at least half of its pixels lie within 2 px
of the ground-truth crack mask. Each source (a real set, the sweeps, the flight frames) weighs the same in the
loss. Writes pipelines/detect/iiw/classifier_weights.json. Numpy only; a few minutes
on 2 cores (--features-cache FILE.npz keeps the edge features, so a rerun only retrains).
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from iiw.pipelines.detect.evaluation import within  # noqa: E402
from iiw.pipelines.detect.iiw.classifier import WEIGHTS_PATH, Net, train  # noqa: E402
from iiw.pipelines.detect.iiw.detector import IIWParams, analyse  # noqa: E402
from iiw.pipelines.detect.iiw.features import EXTENDED_FEATURES, PAPER_FEATURES  # noqa: E402
from iiw.server.config import Settings  # noqa: E402
from training.iiw_sets import REAL_SETS, Example, flight_frames, real_examples, sweep_examples  # noqa: E402

TOLERANCE_PX = 2
SWEEP_SEEDS = (100, 101, 102, 103)
FLIGHT_SEEDS = (100, 101)
# Within each source the crack edges weigh this share of its loss: less than half, since a missed crack pixel
# costs F1 less than the many texture edges a balanced net would let through, more than their few per cent of
# the pixels.
CRACK_SHARE = 0.3


def save_nets(nets: dict[str, Net], path: Path = WEIGHTS_PATH, *, provenance: dict | None = None) -> None:
    """Write the named nets (and how they were trained) as one small JSON file, the layout
    pipelines.detect.iiw.classifier.load_net reads."""
    data = {"provenance": provenance or {}, "nets": {name: net.to_json() for name, net in nets.items()}}
    path.write_text(json.dumps(data, indent=1) + "\n")


def edge_samples(example: Example) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(count, F) extended features, (count,) 0/1 labels and (count,) pixel counts of one example's edges."""
    analysis = analyse(example.image, IIWParams(scope=example.scope, classifier="extended"), classify=False)
    labels = analysis.edges.labels
    on = labels > 0
    near = within(example.cracks, TOLERANCE_PX)
    size = np.bincount(labels[on], minlength=analysis.edges.count + 1)[1:]
    hits = np.bincount(labels[on], near[on], minlength=analysis.edges.count + 1)[1:]
    return analysis.features, (hits >= 0.5 * np.maximum(size, 1)).astype(np.float64), size.astype(np.float64)


def collect(shared: Path, per_set: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """Features, labels, pixel counts and source names of every training edge, and how many images each source
    gave."""
    groups = {name: list(real_examples(shared, name, half="train", limit=per_set)) for name in REAL_SETS}
    groups["sample light sweeps"] = list(sweep_examples(SWEEP_SEEDS))
    groups["sample flight frames"] = [example for example, _ in flight_frames(FLIGHT_SEEDS, frames=4)]
    rows, labels, counts, names = [], [], [], []
    for name, examples in groups.items():
        for example in examples:
            x, y, n = edge_samples(example)
            rows.append(x)
            labels.append(y)
            counts.append(n)
            names.append(np.full(len(y), name))
        print(f"{name:36} {len(examples):3} images", file=sys.stderr)
    sources = {name: len(examples) for name, examples in groups.items()}
    return np.concatenate(rows), np.concatenate(labels), np.concatenate(counts), np.concatenate(names), sources


def loss_weights(pixels: np.ndarray, y: np.ndarray, source: np.ndarray) -> np.ndarray:
    """(N,) loss weight of each edge: every source weighs the same, within a source its crack edges weigh
    CRACK_SHARE and its other edges the rest, and within those each edge weighs its pixel count.

    Weighting by pixels alone let the sets of large photos drown the small patches (GAPs384's 133 px asphalt
    patches were 2 % of the loss), so the net never learnt their faint cracks; the benchmark scores each set on
    its own, so each set gets an equal say.
    """
    weight = np.zeros(len(y))
    names = np.unique(source)
    for name in names:
        for crack, share in ((True, CRACK_SHARE), (False, 1 - CRACK_SHARE)):
            rows = (source == name) & ((y > 0) == crack)
            if rows.any():
                weight[rows] = share * pixels[rows] / pixels[rows].sum() / len(names)
    return weight


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shared-data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--per-set", type=int, default=None, help="at most this many images of each real set")
    parser.add_argument("--out", type=Path, default=WEIGHTS_PATH)
    parser.add_argument("--features-cache", type=Path, help="keep the edge features in this .npz (read it if present)")
    args = parser.parse_args()
    if args.features_cache is not None and args.features_cache.exists():
        cached = np.load(args.features_cache, allow_pickle=False)
        x, y, pixels, source = cached["x"], cached["y"], cached["pixels"], cached["source"]
        sources = json.loads(str(cached["sources"]))
    else:
        x, y, pixels, source, sources = collect(args.shared_data, args.per_set)
        if args.features_cache is not None:
            np.savez(args.features_cache, x=x, y=y, pixels=pixels, source=source, sources=json.dumps(sources))
    print(f"{len(y)} edges, {int(y.sum())} cracks", file=sys.stderr)
    weight = loss_weights(pixels, y, source)
    paper = train(x[:, : len(PAPER_FEATURES)], y, features=PAPER_FEATURES, hidden=4, sample_weight=weight)
    # With every source weighing the same, 8 hidden units cannot serve them all: the net trades UAV75's pores for
    # GAPs384's faint cracks and misses cracks on the light sweeps; 12 serve every set and the sweeps.
    extended = train(x, y, features=EXTENDED_FEATURES, hidden=12, sample_weight=weight)
    for name, net, columns in (("paper", paper, len(PAPER_FEATURES)), ("extended", extended, x.shape[1])):
        p = net.probability(x[:, :columns]) >= 0.5
        print(
            f"{name:9} training edges: cracks found {p[y > 0].mean():.3f}, non-cracks called cracks "
            f"{p[y == 0].mean():.3f}",
            file=sys.stderr,
        )
    save_nets(
        {"paper": paper, "extended": extended},
        args.out,
        provenance={
            "trained": date.today().isoformat(),
            "script": "training/train_iiw_classifier.py",
            "images": sources,
            "edges": int(len(y)),
            "crack_edges": int(y.sum()),
            "method": "backpropagation with momentum 0.9, learning rate 0.5, 1000 full-batch epochs; every source "
            f"weighted the same, within it crack edges {CRACK_SHARE:.0%}, each edge by its pixel count",
        },
    )


if __name__ == "__main__":
    main()
