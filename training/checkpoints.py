"""Resumable training runs: checkpoints that hold everything a run needs to go on, a JSONL log of its curves,
and a PNG plot of them. Shared by train_crackseg.py and train_detector.py.

A checkpoint holds the model, the optimiser, the step reached, the seconds spent and the state of both random
generators (numpy's, which draws the batches and augmentations, and torch's), so a resumed run on the CPU draws
exactly the batches an uninterrupted one would have drawn. Files are written to a temporary name and renamed,
so a run killed while saving leaves the previous checkpoint intact.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

LAST = "last.pt"
BEST = "best.pt"
LOG = "log.jsonl"
PLOT = "curves.png"


@dataclass
class RunState:
    """Where a run stands: the next step to take, the seconds spent so far, the best validation score."""

    step: int = 0
    seconds: float = 0.0
    best_score: float = -math.inf


def save_checkpoint(
    path: Path,
    *,
    model: torch.nn.Module,
    optimiser: torch.optim.Optimizer,
    state: RunState,
    rng: np.random.Generator,
    config: dict,
) -> None:
    """Write everything needed to resume (atomically: a temporary file renamed over `path`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".partial")
    torch.save(
        {
            "model": model.state_dict(),
            "optimiser": optimiser.state_dict(),
            "step": state.step,
            "seconds": state.seconds,
            "best_score": state.best_score,
            "numpy_rng": rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "config": config,
        },
        temporary,
    )
    os.replace(temporary, path)


def load_checkpoint(
    path: Path, *, model: torch.nn.Module, optimiser: torch.optim.Optimizer | None, rng: np.random.Generator | None
) -> tuple[RunState, dict]:
    """Restore model (and optimiser and random generators where given) from `path`; the run's state and config."""
    saved = torch.load(path, map_location="cpu", weights_only=False)
    model.load_state_dict(saved["model"])
    if optimiser is not None:
        optimiser.load_state_dict(saved["optimiser"])
    if rng is not None:
        rng.bit_generator.state = saved["numpy_rng"]
        torch.set_rng_state(saved["torch_rng"])
    return RunState(saved["step"], saved["seconds"], saved["best_score"]), saved["config"]


def saved_config(path: Path) -> dict:
    """The config a checkpoint was trained with (to rebuild its model before loading it)."""
    return torch.load(path, map_location="cpu", weights_only=False)["config"]


def read_log(folder: Path) -> list[dict]:
    """The rows of a run's log.jsonl (none where there is no log yet)."""
    path = folder / LOG
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


class CurveLog:
    """Appends one JSON object per line (training loss rows and validation rows) to `log.jsonl` in a run's
    folder; on resume the rows after the checkpoint's step are dropped, so the curves never hold a step twice."""

    def __init__(self, folder: Path, *, resume_step: int | None):
        self.path = folder / LOG
        folder.mkdir(parents=True, exist_ok=True)
        kept = [row for row in read_log(folder) if resume_step is not None and row["step"] <= resume_step]
        self.path.write_text("".join(json.dumps(row) + "\n" for row in kept))

    def add(self, **row) -> None:
        with self.path.open("a") as file:
            file.write(json.dumps(row) + "\n")


def plot_curves(rows: list[dict], out: Path, *, width: int = 900, panel_height: int = 260) -> None:
    """A PNG of a run's curves against the step: above, the training loss (scaled to its largest value); below,
    every validation score (keys starting `val_`) on a fixed 0..1 axis. The legend gives each last value."""
    panels = (
        ("loss", lambda key: key == "loss", None),
        ("validation F1 (0..1)", lambda key: key.startswith("val_"), 1.0),
    )
    last_step = max((row["step"] for row in rows), default=1) or 1
    margin = 40
    colours = [
        (200, 60, 30),
        (30, 140, 30),
        (30, 30, 200),
        (160, 30, 160),
        (30, 150, 170),
        (100, 100, 100),
        (0, 120, 255),
        (0, 0, 0),
    ]
    images = []
    for title, wanted, fixed_top in panels:
        image = np.full((panel_height, width, 3), 255, np.uint8)
        series: dict[str, list[tuple[int, float]]] = {}
        for row in rows:
            for key, value in row.items():
                if wanted(key) and isinstance(value, (int, float)) and math.isfinite(value):
                    series.setdefault(key, []).append((row["step"], float(value)))
        top = fixed_top or max((v for points in series.values() for _, v in points), default=1.0) or 1.0
        cv2.rectangle(image, (margin, margin // 2), (width - margin, panel_height - margin), (0, 0, 0), 1)
        caption = f"{title}, top {top:.3g}; step 0..{last_step}"
        cv2.putText(image, caption, (margin, panel_height - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        for index, (name, points) in enumerate(sorted(series.items())):
            colour = colours[index % len(colours)]
            pixels = [
                (
                    margin + step / last_step * (width - 2 * margin),
                    panel_height - margin - value / top * (panel_height - 1.5 * margin),
                )
                for step, value in points
            ]
            cv2.polylines(image, [np.array(pixels, np.int32)], False, colour, 1, cv2.LINE_AA)
            if len(pixels) < 50:  # sparse series (validations) get a dot per point, so a single one shows
                for x, y in np.array(pixels, np.int32):
                    cv2.circle(image, (int(x), int(y)), 2, colour, -1)
            label = f"{name} {points[-1][1]:.3f}"
            cv2.putText(image, label, (margin + 8, margin + 16 * index), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
        images.append(image)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.vstack(images))


class Run:
    """One invocation of a resumable training run in `args.checkpoint_dir`: resumes from last.pt with --resume
    (refusing a checkpoint whose `fixed` config keys differ), refuses to overwrite one without it, keeps the
    curve log, and says when to stop: --steps reached, --steps-this-run taken, --time-budget seconds spent in this
    invocation, or SIGTERM/SIGINT (the step in progress finishes and is checkpointed). Use as a context manager;
    on leaving, last.pt is written, the curves plotted, and the signal handlers restored."""

    def __init__(
        self,
        args: argparse.Namespace,
        *,
        script: str,
        model: torch.nn.Module,
        optimiser: torch.optim.Optimizer,
        rng: np.random.Generator,
        config: dict,
        fixed: tuple[str, ...],
    ):
        self.args, self.model, self.optimiser, self.rng, self.config = args, model, optimiser, rng, config
        self.folder: Path = args.checkpoint_dir
        self.state = RunState()
        last = self.folder / LAST
        if args.resume and last.is_file():
            stored = saved_config(last)
            changed = [key for key in fixed if stored.get(key) != config[key]]
            if changed:
                raise SystemExit(f"{script}: error: --resume with other {', '.join(changed)} than {last}")
            self.state, _ = load_checkpoint(last, model=model, optimiser=optimiser, rng=rng)
            print(f"resumed at step {self.state.step} ({self.state.seconds:.0f} s spent)", flush=True)
            for key in sorted(set(config) | set(stored)):
                if stored.get(key) != config.get(key):
                    print(f"  {key}: {stored.get(key)!r} -> {config.get(key)!r}", flush=True)
        elif last.is_file():
            raise SystemExit(f"{script}: error: {last} exists; pass --resume or another --checkpoint-dir")
        self.log = CurveLog(self.folder, resume_step=self.state.step if args.resume else None)
        self._signalled = False
        self._previous: dict = {}

    def __enter__(self) -> Run:
        def on_signal(signum, frame):
            self._signalled = True

        self._previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
        self._started, self._seconds_before, self._first_step = time.time(), self.state.seconds, self.state.step
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        if exc[0] is None:
            self.checkpoint(LAST)
            plot_curves(read_log(self.folder), self.folder / PLOT)
            print(
                f"stopped at step {self.state.step}/{self.args.steps}; checkpoints, curves in {self.folder}", flush=True
            )

    @property
    def seconds(self) -> float:
        """Seconds spent by the whole run, earlier invocations included."""
        return self._seconds_before + time.time() - self._started

    def go_on(self) -> bool:
        """Whether to take another step."""
        args = self.args
        return not (
            self.state.step >= args.steps
            or self._signalled
            or (args.time_budget and time.time() - self._started >= args.time_budget)
            or (args.steps_this_run and self.state.step - self._first_step >= args.steps_this_run)
        )

    def record(self, **row) -> None:
        self.log.add(step=self.state.step, seconds=round(self.seconds, 1), **row)

    def checkpoint(self, name: str) -> None:
        self.state.seconds = self.seconds
        save_checkpoint(
            self.folder / name,
            model=self.model,
            optimiser=self.optimiser,
            state=self.state,
            rng=self.rng,
            config=self.config,
        )

    def validated(self, score: float) -> None:
        """Keep best.pt: the checkpoint with the highest validation `score` so far."""
        if score > self.state.best_score:
            self.state.best_score = score
            self.checkpoint(BEST)


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every resumable training script takes."""
    parser.add_argument("--checkpoint-dir", type=Path, required=True, help="last.pt, best.pt, log.jsonl, curves.png")
    parser.add_argument("--resume", action="store_true", help="go on from last.pt in --checkpoint-dir")
    parser.add_argument("--steps-this-run", type=int, default=0, help="stop after this many steps (0: no limit)")
    parser.add_argument("--time-budget", type=float, default=0, help="stop after this many seconds (0: no limit)")
    parser.add_argument("--checkpoint-every", type=int, default=100, help="steps between writes of last.pt")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"))
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on a shared machine)")


def warmup_cosine(step: int, steps: int, peak: float) -> float:
    """Learning rate at `step` of `steps`: linear warm-up over the first 3 %, then cosine down to 2 % of `peak`.
    A function of the step alone, so a resumed run follows the same schedule with no scheduler state."""
    warm = max(1, int(0.03 * steps))
    if step < warm:
        return peak * (step + 1) / warm
    progress = min(1.0, (step - warm) / max(1, steps - warm))
    return peak * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * progress)))


def pick_device(name: str) -> torch.device:
    """`cpu`, `cuda` (must be available), or `auto` (cuda where available)."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise SystemExit("train: error: --device cuda: no CUDA device is available")
    return torch.device(name)


if __name__ == "__main__":
    import sys

    # Re-draw a run's curves while it goes on: python -m training.checkpoints CHECKPOINT_DIR
    folder = Path(sys.argv[1])
    plot_curves(read_log(folder), folder / PLOT)


def run_training_command(name: str, arguments: argparse.ArgumentParser, train, export) -> None:
    """A training script's command line: train into `--checkpoint-dir` (resuming with `--resume`) and export the
    best checkpoint to `--out` when the run stops, or with `--export-only` just export it."""
    args = arguments.parse_args()
    if args.export_only:
        if args.out is None:
            raise SystemExit(f"{name}: error: --export-only needs --out")
        export(args.checkpoint_dir, args.out)
        return
    train(args)
    if args.out is not None:
        export(args.checkpoint_dir, args.out)
