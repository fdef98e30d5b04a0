"""Train the crack-mask U-Net on the train part of every shared crack-mask set (and, with --flights, on frames of
randomised sample flights, masks drawn from their ground truth) and export it to ONNX.

    nice -n 19 .venv/bin/python -m training.train_crackseg --checkpoint-dir /work/train/crackseg \\
        --steps 3000 --time-budget 3000 --out /work/train/crackseg.onnx          # a run, in the background
    nice -n 19 .venv/bin/python -m training.train_crackseg --checkpoint-dir /work/train/crackseg \\
        --steps 3000 --resume --out /work/train/crackseg.onnx                    # goes on where it stopped
    .venv/bin/python -m training.train_crackseg --checkpoint-dir /work/train/crackseg --export-only \\
        --out pipelines/models/crackseg.onnx                                     # the best checkpoint, exported

Each step draws a batch of random crops: a set chosen uniformly (so the big sets do not drown the small ones; the
sample flights are one set, so photos stay most of what the net sees),
an image of it, a crop (a share --crack-centred of them around a crack pixel, a share --look-alike-centred around
a labelled look-alike: UAV75's planking joints) at a random scale, random flips and 90-degree turns,
brightness/contrast jitter, and on a share --joints of the crops one or two straight dark joints drawn across
the crop and labelled background (UAV75's thin cracks run beside planking joints, which the net must not call
cracks). Loss: pixel BCE with positive weight (cracks are a few per cent of the pixels) plus
soft Dice. Learning rate: linear warm-up, then cosine to 2 % over --steps (a function of the step alone, so a
resumed run follows the same schedule; a resumed run may be given another --steps or other sampling, and then
goes on as a continuation from its checkpoint).

The checkpoint folder holds last.pt (every --checkpoint-every steps, at a time-budget stop, on SIGTERM/SIGINT
and at the end; everything needed to resume: model, optimiser, step, random generators), best.pt (the best mean
validation F1 so far), log.jsonl (loss and validation rows) and curves.png. Validation uses a share of the train
photos (--validation-fraction, by a hash of the photo name); the test part of each set (training/crack_sets.py)
is never read here.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from iiw.pipelines.detect.evaluation import PixelScore
from iiw.server.config import Settings
from training.checkpoints import (
    BEST,
    LAST,
    Run,
    RunState,
    add_run_arguments,
    load_checkpoint,
    pick_device,
    run_training_command,
    saved_config,
    warmup_cosine,
)
from training.crack_net import WIDTHS, CrackUNet
from training.crack_sets import CrackItem, crack_sets
from training.iiw_sets import flight_frames
from training.onnx_export import export_onnx

# A resumed run must keep its checkpoint's network; its sampling and schedule may change (the run then goes on as
# a continuation, and the checkpoint records the new settings). Only an unchanged run repeats the uninterrupted one.
MODEL_KEYS = ("widths",)
SAMPLING_KEYS = (
    "crop",
    "batch",
    "lr",
    "pos_weight",
    "crack_centred",
    "look_alike_centred",
    "joints",
    "scale",
    "seed",
    "validation_fraction",
    "flights",
    "flight_frames",
)
# Randomised sample flights for --flights take seeds from here: past the evidence model's fit and check seeds
# (1-40, training/fit_calibration.py) and far below the held-out 9001+.
FIRST_FLIGHT_SEED = 41


def load_sets(shared_data: Path, part: str, args: argparse.Namespace) -> dict[str, list[tuple]]:
    """{set name: [(image, mask, crack pixel rows/columns, look-alike pixel rows/columns), ...]} of one part
    ("train" or "validation"); small images padded (reflecting) to at least the crop. With --flights, the frames
    of that many randomised sample flights are one more set ("sample_flights"), split by flight."""
    sets = {}
    for name, split in crack_sets(shared_data, validation_fraction=args.validation_fraction).items():
        items = []
        for item in split[part]:
            image, mask = _padded(item, args.crop)
            distractors = item.distractors()
            look_alikes = np.zeros((0, 2), np.int64) if distractors is None else np.argwhere(distractors)
            items.append((image, mask, np.argwhere(mask), look_alikes))
        if items:
            sets[name] = items
    if args.flights:
        seeds = range(FIRST_FLIGHT_SEED, FIRST_FLIGHT_SEED + args.flights)
        validating = math.ceil(args.flights * args.validation_fraction)
        seeds = seeds[:validating] if part == "validation" else seeds[validating:]
        no_look_alikes = np.zeros((0, 2), np.int64)
        items = [
            (example.image, example.cracks, np.argwhere(example.cracks), no_look_alikes)
            for example, _ in flight_frames(seeds, frames=args.flight_frames, randomised=True)
        ]
        if items:
            sets["sample_flights"] = items
    return sets


def _padded(item: CrackItem, side: int) -> tuple[np.ndarray, np.ndarray]:
    image, mask = item.load()
    pad_y, pad_x = max(0, side - image.shape[0]), max(0, side - image.shape[1])
    if pad_y or pad_x:
        image = np.pad(image, ((0, pad_y), (0, pad_x), (0, 0)), mode="reflect")
        mask = np.pad(mask, ((0, pad_y), (0, pad_x)), mode="reflect")
    return image, mask


def draw_joint(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> None:
    """Darken a straight, nearly axis-aligned band across `image` (in place) where `mask` has no crack: a
    planking or panel joint, 1-5 px wide, the kind of line a crack runs beside but is not."""
    side = image.shape[0]
    band = np.zeros(image.shape[:2], np.uint8)
    angle = rng.choice([0.0, np.pi / 2]) + rng.uniform(-0.1, 0.1)
    offset = rng.uniform(0.1, 0.9) * side
    direction = np.array([np.cos(angle), np.sin(angle)])
    normal = np.array([-direction[1], direction[0]])
    centre = np.full(2, side / 2) + normal * (offset - side / 2)
    a, b = centre - direction * side, centre + direction * side
    cv2.line(band, tuple(int(v) for v in a), tuple(int(v) for v in b), 1, int(rng.integers(1, 6)), cv2.LINE_AA)
    band = band.astype(bool) & ~mask
    image[band] = (image[band] * rng.uniform(0.3, 0.7)).astype(np.uint8)


def batch(
    sets: list[list[tuple]], args: argparse.Namespace, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """`args.batch` augmented (crop x crop) crops: (B, 3, crop, crop) RGB in 0..1 and (B, 1, crop, crop) 0/1."""
    crop = args.crop
    images = np.zeros((args.batch, crop, crop, 3), dtype=np.uint8)
    masks = np.zeros((args.batch, crop, crop), dtype=np.float32)
    for i in range(args.batch):
        items = sets[rng.integers(len(sets))]
        image, mask, cracks, look_alikes = items[rng.integers(len(items))]
        # Scale 2 ** U(-s, s): a source window of crop / scale pixels, resized to the crop.
        window = int(np.clip(round(crop / 2 ** rng.uniform(-args.scale, args.scale)), 16, min(image.shape[:2])))
        centre = None
        if args.crack_centred > 0 and len(cracks) and rng.random() < args.crack_centred:
            # A crop around a random crack pixel: thin, sparse cracks (UAV75: 0.3 % of the pixels) are then seen
            # often enough to be told apart from the joints and texture around them.
            centre = cracks[rng.integers(len(cracks))]
        elif args.look_alike_centred > 0 and len(look_alikes) and rng.random() < args.look_alike_centred:
            # A crop around a labelled look-alike (UAV75's planking joints): the hard negatives.
            centre = look_alikes[rng.integers(len(look_alikes))]
        if centre is not None:
            cy, cx = centre
            y = int(np.clip(cy - rng.integers(window), 0, image.shape[0] - window))
            x = int(np.clip(cx - rng.integers(window), 0, image.shape[1] - window))
        else:
            y = int(rng.integers(image.shape[0] - window + 1))
            x = int(rng.integers(image.shape[1] - window + 1))
        crop_image = image[y : y + window, x : x + window]
        crop_mask = mask[y : y + window, x : x + window]
        if window != crop:
            crop_image = cv2.resize(crop_image, (crop, crop), interpolation=cv2.INTER_AREA)
            # A crack pixel stays one where a quarter of its area is crack, so thin cracks survive down-scaling.
            crop_mask = cv2.resize(crop_mask.astype(np.float32), (crop, crop), interpolation=cv2.INTER_AREA) >= 0.25
        crop_image = crop_image.copy()  # joints are drawn on it; never on the loaded image
        for _ in range(int(rng.random() < args.joints) * int(rng.integers(1, 3))):
            draw_joint(crop_image, crop_mask, rng)
        turns = int(rng.integers(4))
        crop_image, crop_mask = np.rot90(crop_image, turns), np.rot90(crop_mask, turns)
        if rng.random() < 0.5:
            crop_image, crop_mask = crop_image[:, ::-1], crop_mask[:, ::-1]
        images[i], masks[i] = crop_image, crop_mask
    x = torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255.0
    gain = torch.from_numpy(rng.uniform(0.7, 1.3, (args.batch, 1, 1, 1)).astype(np.float32))
    bias = torch.from_numpy(rng.uniform(-0.1, 0.1, (args.batch, 1, 1, 1)).astype(np.float32))
    return ((x - 0.5) * gain + 0.5 + bias).clamp(0, 1), torch.from_numpy(masks)[:, None]


def loss_of(logits: torch.Tensor, target: torch.Tensor, pos_weight: float) -> torch.Tensor:
    weight = torch.tensor(pos_weight, device=logits.device)
    bce = nn.functional.binary_cross_entropy_with_logits(logits, target, pos_weight=weight)
    p = logits.sigmoid()
    dice = 1 - (2 * (p * target).sum() + 1) / (p.sum() + target.sum() + 1)
    return bce + dice


@torch.no_grad()
def validate(model: CrackUNet, sets: dict[str, list[tuple]], device: torch.device) -> dict[str, float]:
    """Pixel F1 (2 px tolerance, threshold 0.5) per validation set on whole images, and their mean."""
    model.eval()
    scores = {}
    for name, items in sets.items():
        score = PixelScore()
        for image, mask, _, _ in items:
            height, width = mask.shape
            pad_h, pad_w = -height % model.stride, -width % model.stride
            padded = cv2.copyMakeBorder(image, 0, pad_h, 0, pad_w, cv2.BORDER_REFLECT_101)
            x = torch.from_numpy(padded).permute(2, 0, 1)[None].float().to(device) / 255.0
            probability = model(x)[0, 0, :height, :width].cpu().numpy()
            score.add(probability >= 0.5, mask, tolerance_px=2)
        p, r = score.precision, score.recall
        scores[f"val_f1_{name}"] = 2 * p * r / (p + r) if p + r else 0.0
    model.train()
    if scores:
        scores["val_f1_mean"] = float(np.mean(list(scores.values())))
    return scores


def config_of(args: argparse.Namespace) -> dict:
    return {key: getattr(args, key) for key in (*MODEL_KEYS, *SAMPLING_KEYS)} | {"steps": args.steps}


def train(args: argparse.Namespace) -> RunState:
    """Run (or resume) the training described by `args` until --steps, --steps-this-run, --time-budget or a
    stop signal; returns where it stopped. The checkpoint folder then holds last.pt, best.pt and the curves."""
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    device = pick_device(args.device)
    rng = np.random.default_rng(args.seed)
    model = CrackUNet(tuple(args.widths))
    optimiser = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    config = config_of(args)
    run = Run(
        args,
        script="train_crackseg",
        model=model,
        optimiser=optimiser,
        rng=rng,
        config=config,
        fixed=MODEL_KEYS,
    )
    model.to(device)
    training = list(load_sets(args.data, "train", args).values())
    validation = load_sets(args.data, "validation", args)
    if not training:
        raise SystemExit(f"train_crackseg: error: no crack-mask set under {args.data}")
    running, counted = 0.0, 0
    with run:
        model.train()
        while run.go_on():
            lr = warmup_cosine(run.state.step, args.steps, args.lr)
            for group in optimiser.param_groups:
                group["lr"] = lr
            x, target = batch(training, args, rng)
            loss = loss_of(model.logits(x.to(device)), target.to(device), args.pos_weight)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            run.state.step += 1
            step = run.state.step
            running, counted = running + loss.item(), counted + 1
            if step % args.log_every == 0 or step == args.steps:
                run.record(loss=running / counted, lr=lr)
                print(f"step {step}/{args.steps} loss {running / counted:.4f} {run.seconds:.0f}s", flush=True)
                running, counted = 0.0, 0
            if validation and (step % args.val_every == 0 or step == args.steps):
                scores = validate(model, validation, device)
                run.record(**scores)
                print(" ".join(f"{k} {v:.3f}" for k, v in scores.items()), flush=True)
                run.validated(scores["val_f1_mean"])
            if step % args.checkpoint_every == 0:
                run.checkpoint(LAST)
    return run.state


def export(folder: Path, out: Path) -> None:
    """Export best.pt (last.pt where no validation ran) of a checkpoint folder to ONNX at `out`."""
    path = folder / BEST if (folder / BEST).is_file() else folder / LAST
    config = saved_config(path)
    model = CrackUNet(tuple(config["widths"]))
    state, _ = load_checkpoint(path, model=model, optimiser=None, rng=None)
    model.eval()
    metadata = {
        "task": "segment-crack",
        "names": str({0: "crack"}),
        "stride": str(model.stride),
        "description": "IIW crack-mask U-Net: per-pixel crack probability of an RGB image in 0..1",
        "training": json.dumps(
            config
            | {"checkpoint": path.name, "step": state.step, "seconds": round(state.seconds)}
            | {"validation_f1_mean": round(state.best_score, 4) if math.isfinite(state.best_score) else None}
        ),
    }
    export_onnx(
        model,
        torch.zeros(1, 3, 256, 256),
        out,
        metadata,
        dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "height", 3: "width"}},
    )
    print(f"exported {path} (step {state.step}) to {out} ({out.stat().st_size / 1e6:.2f} MB)")


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Settings().shared_data_dir)
    add_run_arguments(parser)
    parser.add_argument("--steps", type=int, default=3000, help="length of the schedule (the whole run)")
    parser.add_argument("--widths", type=int, nargs="+", default=list(WIDTHS), help="channels per U-Net level")
    parser.add_argument("--crop", type=int, default=128, help="training crop side (px, a multiple of the stride)")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--pos-weight", type=float, default=5.0)
    parser.add_argument("--crack-centred", type=float, default=0.3, help="share of crops around a crack pixel")
    parser.add_argument(
        "--look-alike-centred", type=float, default=0.15, help="share of crops around a labelled look-alike"
    )
    parser.add_argument("--joints", type=float, default=0.3, help="share of crops given drawn joints")
    parser.add_argument("--scale", type=float, default=0.5, help="crops are scaled by 2 ** U(-scale, scale)")
    parser.add_argument("--validation-fraction", type=float, default=0.25, help="share of train photos held out")
    parser.add_argument(
        "--flights",
        type=int,
        default=0,
        help="randomised sample flights (0.5-2 m, line and zigzag) whose frames, masks drawn from ground truth, "
        "are one more set; the same share of them validates",
    )
    parser.add_argument("--flight-frames", type=int, default=4, help="frames of each flight's line and zigzag")
    parser.add_argument("--log-every", type=int, default=25)
    parser.add_argument("--val-every", type=int, default=250)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--export-only", action="store_true", help="export the folder's best checkpoint and stop")
    parser.add_argument("--out", type=Path, help="ONNX file written from the best checkpoint when the run stops")
    return parser


def main() -> None:
    run_training_command("train_crackseg", parser(), train, export)


if __name__ == "__main__":
    main()
