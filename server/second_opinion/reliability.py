"""Each detector's measured reliability at finding cracks, shown beside its second-opinion verdicts.

The figures are the project's own benchmark results (benchmarks/results/neural.json, `make bench`): for the
detectors that draw crack masks, their pixel F1 on the CrackForest test images; for the YOLO defect model, its
crack-class AP50 on the aircraft-skin validation set. `reliability_from_benchmarks` derives them from that file;
the console reads the copy shipped beside this module (reliability.json, rewritten with
`python -m iiw.server.second_opinion.reliability benchmarks/results`), which the tests keep equal to the benchmarks.
"""

from __future__ import annotations

import json
import sys
from functools import cache
from pathlib import Path
from typing import Any

SHIPPED = Path(__file__).with_name("reliability.json")
CRACK_MASK_SET = "cfd_crackforest"
# detector -> its row in neural.json's crack_masks (the setting the second opinion runs: its defaults)
MASK_ROWS = {"baseline": "baseline (defaults)", "crackseg": "crackseg (shipped)", "iiw": "iiw (defaults)"}
YOLO_MODEL = "skin_defects_se.onnx"


def reliability_from_benchmarks(results_dir: Path) -> dict[str, dict[str, Any]]:
    """{detector: {metric, value, source}} from `results_dir`/neural.json; value in [0, 1]."""
    path = results_dir / "neural.json"
    results = json.loads(path.read_text())
    figures: dict[str, dict[str, Any]] = {}
    for detector, row_name in MASK_ROWS.items():
        row = next(r for r in results["crack_masks"] if r["set"] == CRACK_MASK_SET and r["detector"] == row_name)
        figures[detector] = {
            "metric": "crack pixel F1",
            "value": row["f1"],
            "source": f"benchmarks/results/{path.name} ({row.get('date', results['date'])}): {row_name} on "
            f"{row['test_images']} {CRACK_MASK_SET} "
            "test images",
        }
    yolo = next(r for r in results["defects"] if r["model"] == YOLO_MODEL)
    crack = yolo["classes"]["crack"]
    figures["yolo"] = {
        "metric": "crack AP50",
        "value": crack["AP50"],
        "source": f"benchmarks/results/{path.name} ({yolo.get('date', results['date'])}): {YOLO_MODEL} on "
        f"{crack['labelled']} labelled cracks of the "
        "aircraft-skin validation set",
    }
    return figures


@cache
def shipped_reliability() -> dict[str, dict[str, Any]]:
    """The figures shipped with the server (reliability.json)."""
    return json.loads(SHIPPED.read_text())


if __name__ == "__main__":
    SHIPPED.write_text(json.dumps(reliability_from_benchmarks(Path(sys.argv[1])), indent=2) + "\n")
