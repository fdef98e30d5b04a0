"""ONNX export with metadata properties (the `yolo` and `crackseg` detectors read input size and names from them)."""

from __future__ import annotations

from pathlib import Path

import onnx
import torch


def export_onnx(
    model: torch.nn.Module, example: torch.Tensor, out: Path, metadata: dict[str, str], *, dynamic_axes: dict
) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        model,
        (example,),
        str(out),
        input_names=["images"],
        output_names=["output0"],
        dynamic_axes=dynamic_axes,
        opset_version=17,
        dynamo=False,
    )
    proto = onnx.load(str(out))
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    onnx.save(proto, str(out))
