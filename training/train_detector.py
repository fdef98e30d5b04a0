"""Train the aircraft-skin defect detector (with or without SE blocks) on the CPU and export it to ONNX.

    nice -n 10 .venv/bin/python -m training.train_detector --se --epochs 4 --size 224 --out pipelines/models/skin_defects_se.onnx

Training set: aircraft_skin_ih_train only (the validation set is for the benchmark). Assignment is FCOS-like:
each ground-truth box goes to the stride that suits its size; cells whose centre lies inside the box and
within 1.5 strides of its centre are its positives. Losses: sigmoid focal loss on the class scores, GIoU on
the positives' boxes. A checkpoint is written after every epoch; --export-only turns the last one into ONNX.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iiw.server.config import Settings
from training.onnx_export import export_onnx
from training.skin_data import CLASS_NAMES, load_set
from training.skin_net import STRIDES, SkinDetector, decode_level

# Largest box side (input pixels) handled by each stride; larger boxes go to the next one.
SIZE_LIMITS = (64.0, 128.0, math.inf)
CENTRE_RADIUS_STRIDES = 1.5


def assign(boxes: list[np.ndarray], size: int, num_classes: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Targets for a batch: class (B, N, C) 0/1, box (B, N, 4) x0 y0 x1 y1 px, positive (B, N) bool."""
    centres, strides_per_cell, level_of_cell = [], [], []
    for level, stride in enumerate(STRIDES):
        n = size // stride
        ys, xs = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5, indexing="ij")
        centres.append(np.stack([xs.ravel(), ys.ravel()], 1) * stride)
        strides_per_cell.append(np.full(n * n, stride, dtype=np.float32))
        level_of_cell.append(np.full(n * n, level))
    centres = np.concatenate(centres)
    cell_stride = np.concatenate(strides_per_cell)
    cell_level = np.concatenate(level_of_cell)
    lower = np.array((0.0,) + SIZE_LIMITS[:-1])
    upper = np.array(SIZE_LIMITS)
    cells = len(centres)
    cls_t = np.zeros((len(boxes), cells, num_classes), dtype=np.float32)
    box_t = np.zeros((len(boxes), cells, 4), dtype=np.float32)
    positive = np.zeros((len(boxes), cells), dtype=bool)
    for b, labels in enumerate(boxes):
        if len(labels) == 0:
            continue
        xyxy = labels[:, 1:] * size
        side = np.maximum(xyxy[:, 2] - xyxy[:, 0], xyxy[:, 3] - xyxy[:, 1])
        area = (xyxy[:, 2] - xyxy[:, 0]) * (xyxy[:, 3] - xyxy[:, 1])
        level = np.searchsorted(upper, side, side="right").clip(0, len(STRIDES) - 1)
        level = np.where(side < lower[level], level - 1, level).clip(0)
        gx = (xyxy[:, 0] + xyxy[:, 2]) / 2
        gy = (xyxy[:, 1] + xyxy[:, 3]) / 2
        cx, cy = centres[:, :1], centres[:, 1:]
        inside = (cx > xyxy[:, 0]) & (cx < xyxy[:, 2]) & (cy > xyxy[:, 1]) & (cy < xyxy[:, 3])
        radius = CENTRE_RADIUS_STRIDES * cell_stride[:, None]
        near = (np.abs(cx - gx) < radius) & (np.abs(cy - gy) < radius)
        match = inside & near & (cell_level[:, None] == level[None, :])
        # A box too thin to hold a cell centre still gets the cell nearest its centre on its own level.
        for k in range(len(xyxy)):
            if not match[:, k].any():
                on_level = np.flatnonzero(cell_level == level[k])
                nearest = on_level[np.argmin((cx[on_level, 0] - gx[k]) ** 2 + (cy[on_level, 0] - gy[k]) ** 2)]
                match[nearest, k] = True
        cost = np.where(match, area[None, :], np.inf)
        owner = cost.argmin(1)
        has = np.isfinite(cost.min(1))
        positive[b] = has
        box_t[b, has] = xyxy[owner[has]]
        cls_t[b, has, labels[owner[has], 0].astype(int)] = 1.0
    return torch.from_numpy(cls_t), torch.from_numpy(box_t), torch.from_numpy(positive)


def predictions(model: SkinDetector, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Class logits (B, N, C) and boxes x0 y0 x1 y1 in pixels (B, N, 4) over all strides."""
    logits, boxes = [], []
    for out, stride in zip(model.raw(x), STRIDES, strict=False):
        ltrb, centres = decode_level(out)
        x0y0 = centres[None] - ltrb[:, :2]
        x1y1 = centres[None] + ltrb[:, 2:]
        boxes.append(torch.cat([x0y0, x1y1], 1) * stride)
        logits.append(out[:, 4:].flatten(2))
    return torch.cat(logits, 2).transpose(1, 2), torch.cat(boxes, 2).transpose(1, 2)


def giou_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """1 - generalised IoU of (K, 4) x0 y0 x1 y1 boxes, averaged."""
    lt = torch.maximum(pred[:, :2], target[:, :2])
    rb = torch.minimum(pred[:, 2:], target[:, 2:])
    inter = (rb - lt).clamp(min=0).prod(1)
    area_p = (pred[:, 2:] - pred[:, :2]).clamp(min=0).prod(1)
    area_t = (target[:, 2:] - target[:, :2]).clamp(min=0).prod(1)
    union = area_p + area_t - inter + 1e-6
    enclose = (torch.maximum(pred[:, 2:], target[:, 2:]) - torch.minimum(pred[:, :2], target[:, :2])).prod(1) + 1e-6
    giou = inter / union - (enclose - union) / enclose
    return (1 - giou).mean()


def augment(images: np.ndarray, boxes: list[np.ndarray], rng: np.random.Generator) -> tuple[np.ndarray, list]:
    """Random flips (both axes) and brightness/contrast jitter; boxes follow the flips."""
    images = images.copy()
    out = []
    for i, labels in enumerate(boxes):
        labels = labels.copy()
        if rng.random() < 0.5:
            images[i] = images[i, :, ::-1]
            labels[:, [1, 3]] = 1 - labels[:, [3, 1]]
        if rng.random() < 0.5:
            images[i] = images[i, ::-1]
            labels[:, [2, 4]] = 1 - labels[:, [4, 2]]
        out.append(labels)
    return images, out


def to_tensor(images: np.ndarray, rng: np.random.Generator) -> torch.Tensor:
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 255.0
    gain = torch.from_numpy(rng.uniform(0.7, 1.3, (len(images), 1, 1, 1)).astype(np.float32))
    bias = torch.from_numpy(rng.uniform(-0.1, 0.1, (len(images), 1, 1, 1)).astype(np.float32))
    return ((x - 0.5) * gain + 0.5 + bias).clamp(0, 1)


def train(args: argparse.Namespace) -> None:
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    images, boxes = load_set(args.data / "aircraft_skin_ih_train", args.size)
    model = SkinDetector(len(CLASS_NAMES), se=args.se)
    if args.init:
        # Weights only: a further run with its own schedule, on top of an earlier one.
        model.load_state_dict(torch.load(args.init)["model"])
    optimiser = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=5e-4)
    steps_per_epoch = math.ceil(len(images) / args.batch)
    total = steps_per_epoch * args.epochs
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=args.lr, total_steps=total, pct_start=0.05)
    checkpoint = args.out.with_suffix(".pt")
    start_epoch = 0
    if args.resume and checkpoint.exists():
        state = torch.load(checkpoint)
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimiser"])
        schedule.load_state_dict(state["schedule"])
        start_epoch = state["epoch"] + 1
    started = time.time()
    for epoch in range(start_epoch, args.epochs):
        model.train()
        order = rng.permutation(len(images))
        totals = np.zeros(2)
        for step in range(steps_per_epoch):
            batch = order[step * args.batch : (step + 1) * args.batch]
            batch_images, batch_boxes = augment(images[batch], [boxes[i] for i in batch], rng)
            x = to_tensor(batch_images, rng)
            cls_t, box_t, positive = assign(batch_boxes, args.size, len(CLASS_NAMES))
            logits, pred_boxes = predictions(model, x)
            count = max(int(positive.sum()), 1)
            cls_loss = torchvision_free_focal(logits, cls_t) / count
            box_loss = giou_loss(pred_boxes[positive], box_t[positive]) if positive.any() else logits.sum() * 0
            loss = cls_loss + 2.0 * box_loss
            optimiser.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            optimiser.step()
            schedule.step()
            totals += (cls_loss.item(), box_loss.item())
            if step % 20 == 0:
                print(
                    f"epoch {epoch} step {step}/{steps_per_epoch} cls {cls_loss.item():.3f} box {box_loss.item():.3f} "
                    f"{time.time() - started:.0f}s",
                    flush=True,
                )
        print(
            f"epoch {epoch} done: cls {totals[0] / steps_per_epoch:.3f} box {totals[1] / steps_per_epoch:.3f} "
            f"{time.time() - started:.0f}s",
            flush=True,
        )
        torch.save(
            {
                "model": model.state_dict(),
                "optimiser": optimiser.state_dict(),
                "schedule": schedule.state_dict(),
                "epoch": epoch,
                "args": vars(args) | {"data": str(args.data), "out": str(args.out)},
                "seconds": time.time() - started,
            },
            checkpoint,
        )
    export(model, args, time.time() - started)


def torchvision_free_focal(logits: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0):
    """Sigmoid focal loss (Lin et al.), summed."""
    p = logits.sigmoid()
    ce = nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p_t = p * target + (1 - p) * (1 - target)
    weight = (alpha * target + (1 - alpha) * (1 - target)) * (1 - p_t) ** gamma
    return (weight * ce).sum()


def export(model: SkinDetector, args: argparse.Namespace, seconds: float) -> None:
    model.eval()
    metadata = {
        "imgsz": str([args.size, args.size]),
        "names": str(dict(enumerate(CLASS_NAMES))),
        "stride": str(max(STRIDES)),
        "task": "detect",
        "description": f"IIW aircraft-skin defect detector ({'with' if args.se else 'without'} SE blocks)",
        "training": json.dumps(
            {
                "epochs": args.epochs,
                "size": args.size,
                "batch": args.batch,
                "lr": args.lr,
                "seed": args.seed,
                "se": args.se,
                "seconds": round(seconds),
                "init": str(args.init) if getattr(args, "init", None) else None,
            }
        ),
    }
    export_onnx(
        model,
        torch.zeros(1, 3, args.size, args.size),
        args.out,
        metadata,
        dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "anchors"}},
    )
    print(f"exported {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--se", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--size", type=int, default=256, help="training input size (px, square)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--lr", type=float, default=4e-3)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on a shared machine)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint beside --out")
    parser.add_argument("--init", type=Path, help="start from this checkpoint's weights (a further run)")
    parser.add_argument("--export-only", action="store_true", help="export the checkpoint beside --out and stop")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.export_only:
        state = torch.load(args.out.with_suffix(".pt"))
        model = SkinDetector(len(CLASS_NAMES), se=state["args"]["se"])
        model.load_state_dict(state["model"])
        args.se, args.epochs = state["args"]["se"], state["epoch"] + 1
        export(model, args, state["seconds"])
        return
    train(args)


if __name__ == "__main__":
    main()
