"""A small anchor-free one-stage detector (strides 8, 16, 32), optionally with squeeze-and-excitation blocks.

Like the ACIS paper's YOLOv4-SE, the SE blocks sit in the backbone, at the three places whose features feed
the detection head. The forward pass ends in YOLOv8's export layout, so the `yolo` detector runs it as it
runs any YOLOv8/11 export: (1, 4 + C, N) with rows cx, cy, w, h in input pixels, then C class scores in 0..1.
"""

from __future__ import annotations

import torch
from torch import nn

STRIDES = (8, 16, 32)


class ConvBnAct(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, k: int = 3, s: int = 1):
        super().__init__(nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False), nn.BatchNorm2d(c_out), nn.SiLU())


class Bottleneck(nn.Module):
    """x + conv3x3(conv1x1(x)) at half width in the middle."""

    def __init__(self, c: int):
        super().__init__()
        self.body = nn.Sequential(ConvBnAct(c, c // 2, 1), ConvBnAct(c // 2, c, 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class SqueezeExcitation(nn.Module):
    """Hu et al.'s SE: global average pool, two 1x1 layers (reduction 4), sigmoid, channel-wise scale."""

    def __init__(self, c: int, reduction: int = 4):
        super().__init__()
        self.gate = nn.Sequential(
            nn.AdaptiveAvgPool2d(1),
            nn.Conv2d(c, c // reduction, 1),
            nn.ReLU(),
            nn.Conv2d(c // reduction, c, 1),
            nn.Sigmoid(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gate(x)


def stage(c_in: int, c_out: int, se: bool) -> nn.Sequential:
    layers = [ConvBnAct(c_in, c_out, 3, 2), Bottleneck(c_out)]
    if se:
        layers.append(SqueezeExcitation(c_out))
    return nn.Sequential(*layers)


class SkinDetector(nn.Module):
    def __init__(self, num_classes: int, *, se: bool, widths: tuple[int, ...] = (8, 16, 32, 64, 96), neck: int = 48):
        super().__init__()
        w = widths
        self.num_classes = num_classes
        self.stem = nn.Sequential(ConvBnAct(3, w[0], 3, 2), ConvBnAct(w[0], w[1], 3, 2), Bottleneck(w[1]))
        self.p3, self.p4, self.p5 = stage(w[1], w[2], se), stage(w[2], w[3], se), stage(w[3], w[4], se)
        self.lateral = nn.ModuleList([ConvBnAct(c, neck, 1) for c in (w[2], w[3], w[4])])
        self.smooth = nn.ModuleList([ConvBnAct(neck, neck, 3) for _ in STRIDES])
        self.heads = nn.ModuleList([nn.Conv2d(neck, 4 + num_classes, 1) for _ in STRIDES])
        prior = 0.01  # initial class score, so the many background cells do not swamp the first steps
        for head in self.heads:
            nn.init.constant_(head.bias[4:], float(-torch.log(torch.tensor((1 - prior) / prior))))
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1) * 255)
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1) * 255)

    def raw(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Per stride, (B, 4 + C, H/s, W/s): softplus-able ltrb distances in strides, then class logits.
        x: (B, 3, H, W) RGB in 0..1 (the export's input convention)."""
        x = (x * 255 - self.mean) / self.std
        c3 = self.p3(self.stem(x))
        c4 = self.p4(c3)
        c5 = self.p5(c4)
        f5 = self.lateral[2](c5)
        f4 = self.lateral[1](c4) + nn.functional.interpolate(f5, size=c4.shape[2:], mode="nearest")
        f3 = self.lateral[0](c3) + nn.functional.interpolate(f4, size=c3.shape[2:], mode="nearest")
        return [head(smooth(f)) for head, smooth, f in zip(self.heads, self.smooth, (f3, f4, f5), strict=False)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4 + C, N): cx, cy, w, h in input pixels and class scores, N = cells over all strides."""
        boxes, scores = [], []
        for out, stride in zip(self.raw(x), STRIDES, strict=False):
            ltrb, centres = decode_level(out)
            boxes.append(ltrb_to_cxcywh(ltrb, centres, stride))
            scores.append(out[:, 4:].flatten(2).sigmoid())
        return torch.cat([torch.cat(boxes, 2), torch.cat(scores, 2)], 1)


def decode_level(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 4, HW) ltrb distances in strides (>= 0) and (2, HW) cell centres in cells, from a raw level output."""
    h, w = out.shape[2], out.shape[3]
    ys = torch.arange(h, dtype=out.dtype, device=out.device) + 0.5
    xs = torch.arange(w, dtype=out.dtype, device=out.device) + 0.5
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    centres = torch.stack([grid_x.reshape(-1), grid_y.reshape(-1)])
    return nn.functional.softplus(out[:, :4].flatten(2)), centres


def ltrb_to_cxcywh(ltrb: torch.Tensor, centres: torch.Tensor, stride: int) -> torch.Tensor:
    x0 = centres[0] - ltrb[:, 0]
    y0 = centres[1] - ltrb[:, 1]
    x1 = centres[0] + ltrb[:, 2]
    y1 = centres[1] + ltrb[:, 3]
    return torch.stack([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0], 1) * stride
