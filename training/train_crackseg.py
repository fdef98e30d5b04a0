"""Train the crack-mask U-Net on the train part of every shared crack-mask set and export it to ONNX.

    nice -n 10 .venv/bin/python -m training.train_crackseg --threads 1 --steps 600 --out pipelines/models/crackseg.onnx

Each step draws a batch of random 96 x 96 crops: a set chosen uniformly (so the big sets do not drown the
small ones), an image of it, a crop (a share --crack-centred of them around a crack pixel), random flips and 90-degree turns, brightness/contrast jitter. Loss: pixel
BCE with positive weight (cracks are a few per cent of the pixels) plus soft Dice. The test part of each set
(training/crack_sets.py) is never read here.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iiw.server.config import Settings
from training.crack_net import CrackUNet
from training.crack_sets import crack_sets
from training.onnx_export import export_onnx

CROP = 96


def load_training(shared_data: Path) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """Per set, its training (image, mask, crack pixel rows/columns) triples, small images padded to the crop."""
    sets = []
    for name, split in crack_sets(shared_data).items():
        pairs = []
        for item in split["train"]:
            image, mask = item.load()
            pad_y, pad_x = max(0, CROP - image.shape[0]), max(0, CROP - image.shape[1])
            if pad_y or pad_x:
                image = np.pad(image, ((0, pad_y), (0, pad_x), (0, 0)), mode="reflect")
                mask = np.pad(mask, ((0, pad_y), (0, pad_x)), mode="reflect")
            pairs.append((image, mask, np.argwhere(mask)))
        print(f"{name}: {len(pairs)} training images")
        if pairs:
            sets.append(pairs)
    return sets


def batch(sets, size: int, rng: np.random.Generator, crack_centred: float) -> tuple[torch.Tensor, torch.Tensor]:
    """`size` augmented crops; a share `crack_centred` of them around a crack pixel, the rest anywhere."""
    images = np.zeros((size, CROP, CROP, 3), dtype=np.uint8)
    masks = np.zeros((size, CROP, CROP), dtype=np.float32)
    for i in range(size):
        pairs = sets[rng.integers(len(sets))]
        image, mask, cracks = pairs[rng.integers(len(pairs))]
        if crack_centred > 0 and len(cracks) and rng.random() < crack_centred:
            # A crop around a random crack pixel: thin, sparse cracks (UAV75: 0.3 % of the pixels) are then seen
            # often enough to be told apart from the joints and texture around them.
            cy, cx = cracks[rng.integers(len(cracks))]
            y = int(np.clip(cy - rng.integers(CROP), 0, image.shape[0] - CROP))
            x = int(np.clip(cx - rng.integers(CROP), 0, image.shape[1] - CROP))
        else:
            y = rng.integers(image.shape[0] - CROP + 1)
            x = rng.integers(image.shape[1] - CROP + 1)
        crop_image, crop_mask = image[y : y + CROP, x : x + CROP], mask[y : y + CROP, x : x + CROP]
        turns = int(rng.integers(4))
        crop_image, crop_mask = np.rot90(crop_image, turns), np.rot90(crop_mask, turns)
        if rng.random() < 0.5:
            crop_image, crop_mask = crop_image[:, ::-1], crop_mask[:, ::-1]
        images[i], masks[i] = crop_image, crop_mask
    x = torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255.0
    gain = torch.from_numpy(rng.uniform(0.7, 1.3, (size, 1, 1, 1)).astype(np.float32))
    bias = torch.from_numpy(rng.uniform(-0.1, 0.1, (size, 1, 1, 1)).astype(np.float32))
    return ((x - 0.5) * gain + 0.5 + bias).clamp(0, 1), torch.from_numpy(masks)[:, None]


def loss_of(logits: torch.Tensor, target: torch.Tensor, pos_weight: float) -> torch.Tensor:
    bce = nn.functional.binary_cross_entropy_with_logits(logits, target, pos_weight=torch.tensor(pos_weight))
    p = logits.sigmoid()
    dice = 1 - (2 * (p * target).sum() + 1) / (p.sum() + target.sum() + 1)
    return bce + dice


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--pos-weight", type=float, default=5.0)
    parser.add_argument("--crack-centred", type=float, default=0.0, help="share of crops around a crack pixel")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on a shared machine)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--export-only", action="store_true", help="export the checkpoint beside --out and stop")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    model = CrackUNet()
    checkpoint = args.out.with_suffix(".pt")
    if args.export_only:
        state = torch.load(checkpoint)
        model.load_state_dict(state["model"])
        export(model, args, state["step"] + 1, state["seconds"])
        return
    rng = np.random.default_rng(args.seed)
    sets = load_training(args.data)
    optimiser = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=args.lr, total_steps=args.steps, pct_start=0.05)
    started = time.time()
    running = 0.0
    for step in range(args.steps):
        model.train()
        x, target = batch(sets, args.batch, rng, args.crack_centred)
        loss = loss_of(model.logits(x), target, args.pos_weight)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        running += loss.item()
        if (step + 1) % 50 == 0:
            print(f"step {step + 1}/{args.steps} loss {running / 50:.3f} {time.time() - started:.0f}s", flush=True)
            running = 0.0
        if (step + 1) % 250 == 0 or step + 1 == args.steps:
            torch.save({"model": model.state_dict(), "step": step, "seconds": time.time() - started}, checkpoint)
    export(model, args, args.steps, time.time() - started)


def export(model: CrackUNet, args: argparse.Namespace, steps: int, seconds: float) -> None:
    model.eval()
    metadata = {
        "task": "segment-crack",
        "names": str({0: "crack"}),
        "stride": "8",
        "description": "IIW crack-mask U-Net: per-pixel crack probability of an RGB image in 0..1",
        "training": json.dumps(
            {
                "steps": steps,
                "batch": args.batch,
                "crop": CROP,
                "lr": args.lr,
                "pos_weight": args.pos_weight,
                "crack_centred": args.crack_centred,
                "seed": args.seed,
                "seconds": round(seconds),
            }
        ),
    }
    export_onnx(
        model,
        torch.zeros(1, 3, 256, 256),
        args.out,
        metadata,
        dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "height", 3: "width"}},
    )
    print(f"exported {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
