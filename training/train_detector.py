"""Train the aircraft-skin defect detector (with or without SE blocks) and export it to ONNX.

    nice -n 19 .venv/bin/python -m training.train_detector --se --epochs 4 --size 224 \
        --checkpoint-dir /work/train/skin_se --out pipelines/models/skin_defects_se.onnx
    ... the same with --resume                       # goes on from the last checkpoint (same batches, same schedule)
    .venv/bin/python -m training.train_detector --checkpoint-dir /work/train/skin_se --export-only --out X.onnx
    python -m training.train_detector --device cuda --epochs 60 --size 640 --batch 32 \
        --checkpoint-dir runs/skin --out skin_defects_se.onnx              # on a GPU: one command trains and exports

Training set: aircraft_skin_ih_train only. Assignment is FCOS-like: each ground-truth box goes to the stride that
suits its size; cells whose centre lies inside the box and within 1.5 strides of its centre are its positives.
Losses: sigmoid focal loss on the class scores, GIoU on the positives' boxes. Learning rate: warm-up then cosine
over all --epochs, a function of the step alone. Each epoch's order is drawn from (seed, epoch), the
augmentations from the generator the checkpoint keeps, so a resumed run repeats the uninterrupted one.

The checkpoint folder holds last.pt (every --checkpoint-every steps, at a stop and at the end), best.pt (best
validation mAP50), log.jsonl and curves.png. Validation after every epoch: mAP50 and crack AP50 on the first
--val-images photos of aircraft_skin_ih_valid at the training size (the benchmark scores them all).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iiw.pipelines.detect.box_evaluation import BoxScorer
from iiw.pipelines.detect.yolo import nms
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
from training.onnx_export import export_onnx
from training.skin_data import CLASS_NAMES, load_set
from training.skin_net import STRIDES, SkinDetector, decode_level

# Largest box side (input pixels) handled by each stride; larger boxes go to the next one.
SIZE_LIMITS = (64.0, 128.0, math.inf)
CENTRE_RADIUS_STRIDES = 1.5
# The configuration a resumed run must share with its checkpoint (the schedule's length, --epochs, may change).
FIXED = ("se", "size", "batch", "lr", "seed")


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


def validate(model: SkinDetector, images: np.ndarray, boxes: list, device: torch.device) -> dict[str, float]:
    """mAP50 over the labelled classes and crack AP50 on (N, size, size, 3) images with normalised labels."""
    model.eval()
    size = images.shape[1]
    scorer = BoxScorer(num_classes=len(CLASS_NAMES))
    with torch.no_grad():
        for start in range(0, len(images), 16):
            x = torch.from_numpy(np.ascontiguousarray(images[start : start + 16])).permute(0, 3, 1, 2)
            output = model(x.float().to(device) / 255.0).cpu().numpy()
            for rows, labels in zip(output, boxes[start : start + 16], strict=True):
                xywh, class_scores = rows[:4].T, rows[4:].T
                classes = class_scores.argmax(1)
                scores = class_scores[np.arange(len(classes)), classes]
                keep = np.flatnonzero(scores >= 0.01)
                xyxy = np.concatenate([xywh[keep, :2] - xywh[keep, 2:] / 2, xywh[keep, :2] + xywh[keep, 2:] / 2], 1)
                kept = nms(xyxy, scores[keep], classes[keep], iou_threshold=0.5)[:300]
                scorer.add(
                    xyxy[kept], scores[keep][kept], classes[keep][kept], labels[:, 1:] * size, labels[:, 0].astype(int)
                )
    model.train()
    per_class = scorer.score()
    present = [score.ap for score in per_class if score.labelled]
    return {
        "val_map50": float(np.mean(present)) if present else 0.0,
        "val_ap50_crack": per_class[CLASS_NAMES.index("crack")].ap,
    }


def train(args: argparse.Namespace) -> RunState:
    """Run (or resume) the training described by `args`; returns where it stopped."""
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    device = pick_device(args.device)
    rng = np.random.default_rng(args.seed)
    images, boxes = load_set(args.data / "aircraft_skin_ih_train", args.size)
    valid_images, valid_boxes = load_set(args.data / "aircraft_skin_ih_valid", args.size)
    valid_images, valid_boxes = valid_images[: args.val_images], valid_boxes[: args.val_images]
    model = SkinDetector(len(CLASS_NAMES), se=args.se)
    if args.init:
        # Weights only: a further run with its own schedule, on top of an earlier one.
        load_checkpoint(args.init, model=model, optimiser=None, rng=None)
    optimiser = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=5e-4)
    steps_per_epoch = math.ceil(len(images) / args.batch)
    args.steps = steps_per_epoch * args.epochs
    config = {key: getattr(args, key) for key in FIXED} | {"epochs": args.epochs, "init": str(args.init or "")}
    run = Run(args, script="train_detector", model=model, optimiser=optimiser, rng=rng, config=config, fixed=FIXED)
    model.to(device)
    with run:
        model.train()
        while run.go_on():
            epoch, within_epoch = divmod(run.state.step, steps_per_epoch)
            order = np.random.default_rng([args.seed, epoch]).permutation(len(images))
            chosen = order[within_epoch * args.batch : (within_epoch + 1) * args.batch]
            lr = warmup_cosine(run.state.step, args.steps, args.lr)
            for group in optimiser.param_groups:
                group["lr"] = lr
            batch_images, batch_boxes = augment(images[chosen], [boxes[i] for i in chosen], rng)
            x = to_tensor(batch_images, rng).to(device)
            cls_t, box_t, positive = (t.to(device) for t in assign(batch_boxes, args.size, len(CLASS_NAMES)))
            logits, pred_boxes = predictions(model, x)
            count = max(int(positive.sum()), 1)
            cls_loss = torchvision_free_focal(logits, cls_t) / count
            box_loss = giou_loss(pred_boxes[positive], box_t[positive]) if positive.any() else logits.sum() * 0
            loss = cls_loss + 2.0 * box_loss
            optimiser.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            optimiser.step()
            run.state.step += 1
            step = run.state.step
            if step % args.log_every == 0:
                run.record(loss=loss.item(), cls_loss=cls_loss.item(), box_loss=box_loss.item(), lr=lr)
                print(
                    f"epoch {epoch} step {step}/{args.steps} cls {cls_loss.item():.3f} box {box_loss.item():.3f} "
                    f"{run.seconds:.0f}s",
                    flush=True,
                )
            if len(valid_images) and (step % steps_per_epoch == 0 or step == args.steps):
                scores = validate(model, valid_images, valid_boxes, device)
                run.record(**scores)
                print(f"epoch {epoch} done: " + " ".join(f"{k} {v:.4f}" for k, v in scores.items()), flush=True)
                run.validated(scores["val_map50"])
            if step % args.checkpoint_every == 0:
                run.checkpoint(LAST)
    return run.state


def torchvision_free_focal(logits: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0):
    """Sigmoid focal loss (Lin et al.), summed."""
    p = logits.sigmoid()
    ce = nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p_t = p * target + (1 - p) * (1 - target)
    weight = (alpha * target + (1 - alpha) * (1 - target)) * (1 - p_t) ** gamma
    return (weight * ce).sum()


def export(folder: Path, out: Path) -> None:
    """Export best.pt (last.pt where no validation ran) of a checkpoint folder to ONNX at `out`."""
    path = folder / BEST if (folder / BEST).is_file() else folder / LAST
    config = saved_config(path)
    model = SkinDetector(len(CLASS_NAMES), se=config["se"])
    state, _ = load_checkpoint(path, model=model, optimiser=None, rng=None)
    model.eval()
    size = config["size"]
    metadata = {
        "imgsz": str([size, size]),
        "names": str(dict(enumerate(CLASS_NAMES))),
        "stride": str(max(STRIDES)),
        "task": "detect",
        "description": f"IIW aircraft-skin defect detector ({'with' if config['se'] else 'without'} SE blocks)",
        "training": json.dumps(
            config
            | {"checkpoint": path.name, "step": state.step, "seconds": round(state.seconds)}
            | {"validation_map50": round(state.best_score, 4) if math.isfinite(state.best_score) else None}
        ),
    }
    export_onnx(
        model,
        torch.zeros(1, 3, size, size),
        out,
        metadata,
        dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "anchors"}},
    )
    print(f"exported {path} (step {state.step}) to {out} ({out.stat().st_size / 1e6:.2f} MB)")


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Settings().shared_data_dir)
    add_run_arguments(parser)
    parser.add_argument("--se", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--epochs", type=int, default=10, help="length of the schedule (the whole run)")
    parser.add_argument("--size", type=int, default=256, help="training input size (px, square)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--lr", type=float, default=4e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--val-images", type=int, default=200, help="validation photos scored after each epoch")
    parser.add_argument("--log-every", type=int, default=20)
    parser.add_argument("--init", type=Path, help="start from this checkpoint's weights (a further run)")
    parser.add_argument("--export-only", action="store_true", help="export the folder's best checkpoint and stop")
    parser.add_argument("--out", type=Path, help="ONNX file written from the best checkpoint when the run stops")
    return parser


def main() -> None:
    run_training_command("train_detector", parser(), train, export)


if __name__ == "__main__":
    main()
