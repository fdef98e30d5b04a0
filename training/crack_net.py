"""A U-Net for crack masks: len(widths) - 1 down-sampling steps, skip connections, one logit per pixel.

The shipped model uses five levels (8-16-32-64-128 channels, 0.4 M parameters): its 16x down-sampled bottom
sees about 100 px around each pixel, enough to tell a long straight joint from a crack beside it, while its
full-resolution layers (most of the CPU time) stay as narrow as the earlier 3-level net's. Fully
convolutional: any input whose sides are multiples of `stride` (2 ** down-sampling steps)."""

from __future__ import annotations

import torch
from torch import nn

from training.skin_net import ConvBnAct

WIDTHS = (8, 16, 32, 64, 128)


def double(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(ConvBnAct(c_in, c_out), ConvBnAct(c_out, c_out))


class CrackUNet(nn.Module):
    def __init__(self, widths: tuple[int, ...] = WIDTHS):
        super().__init__()
        w = widths
        self.stride = 2 ** (len(w) - 1)
        self.enc = nn.ModuleList([double(3 if i == 0 else w[i - 1], w[i]) for i in range(len(w))])
        self.pool = nn.MaxPool2d(2)
        self.up = nn.ModuleList([nn.ConvTranspose2d(w[i + 1], w[i], 2, 2) for i in range(len(w) - 1)])
        self.dec = nn.ModuleList([double(2 * w[i], w[i]) for i in range(len(w) - 1)])
        self.out = nn.Conv2d(w[0], 1, 1)
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) crack logits of (B, 3, H, W) RGB in 0..1."""
        x = (x - self.mean) / self.std
        skips = []
        for i, block in enumerate(self.enc):
            x = block(x if i == 0 else self.pool(x))
            skips.append(x)
        for i in reversed(range(len(self.dec))):
            x = self.dec[i](torch.cat([self.up[i](x), skips[i]], 1))
        return self.out(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) crack probability (the exported graph)."""
        return self.logits(x).sigmoid()
