"""The change-aware network (§4.2 of the paper): shallow, fully convolutional, objectness only.

Input: the stack of three aligned frames (9 channels: I_j, the warped I_{j-dt}, the warped
long-term I_k; or I_j alone, 3 channels, for the single-frame ablation), scaled to [0, 1].
Output: one objectness logit per ``cell_px`` x ``cell_px`` cell. Objects of one class have a
near-constant size from a nadir drone, so there is no box regression: a centre is a peak of
the objectness map, and the box is the class's size in metres.

The first layer sees the three frames together, so differences between them (motion, a
newly arrived object) are features from the start. Two stride-2 convolutions (the first is
the first layer) bring the map to cells of 4 px; two dilated layers widen the view to about
50 px (5 m at 0.1 m/px), enough for a pedestrian and its shadow or a car's outline, and a
1 x 1 layer gives the logit. About 1 GMAC per 1080p frame at 0.08 m/px.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def _block(c_in: int, c_out: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class ChangeAwareNet(nn.Module):
    """Objectness per cell from a stack of frames.

    Parameters
    ----------
    in_channels : int
        9 for the change-aware stack, 3 for the current frame alone.
    width : int
        Channels of the hidden layers.
    cell_px : int
        Output stride: 1, 2, 4 or 8 pixels per cell.

    Examples
    --------
    >>> net = ChangeAwareNet(9, width=8)
    >>> net(torch.zeros(1, 9, 64, 96)).shape
    torch.Size([1, 1, 16, 24])
    """

    def __init__(self, in_channels: int = 9, width: int = 24, cell_px: int = 4) -> None:
        super().__init__()
        n_down = round(math.log2(cell_px))
        # The first layer already strides when the cell allows it: at full resolution it
        # would cost as much as the rest of the network together.
        layers: list[nn.Module] = [_block(in_channels, width, stride=2 if n_down else 1)]
        c = width
        for _ in range(max(n_down - 1, 0)):
            layers.append(_block(c, 2 * width, stride=2))
            c = 2 * width
        layers += [_block(c, c, dilation=2), _block(c, c, dilation=3)]
        self.features = nn.Sequential(*layers)
        self.head = nn.Conv2d(c, 1, 1)
        # Objects are rare: start every cell near a probability of 1 %, as detectors do,
        # so the first steps do not spend themselves on the background.
        assert self.head.bias is not None  # Conv2d has a bias unless told otherwise
        nn.init.constant_(self.head.bias, -4.6)
        self.in_channels = in_channels
        self.cell_px = cell_px

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits (N, 1, H / cell_px, W / cell_px) of a (N, C, H, W) stack in [0, 1]."""
        if self.in_channels == 9:
            # The older frames enter as their differences from I_j: zero wherever nothing
            # changed, so change is an input the first layer sees, not one it must learn
            # to form from two raw frames (the same information, better conditioned).
            cur = x[:, :3]
            x = torch.cat([cur - 0.5, x[:, 3:6] - cur, x[:, 6:9] - cur], dim=1)
            return self.head(self.features(x))
        return self.head(self.features(x - 0.5))


def focal_loss(
    logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None = None
) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss on a Gaussian-splatted target in [0, 1].

    Cells at an object centre (target 1) pull towards 1; their neighbours are penalised
    less the closer they are, so a peak one cell off costs little. Normalised by the
    number of objects. ``weight`` (same shape, 0 or 1) leaves out the cells it zeroes:
    ignore zones, such as unlabelled cars baked into an orthophoto, where neither a peak
    nor its absence is known to be right.
    """
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.ge(0.999).float()
    neg_w = (1 - target).pow(4)
    if weight is not None:
        pos = pos * weight
        neg_w = neg_w * weight
    pos_loss = torch.log(p) * (1 - p).pow(2) * pos
    neg_loss = torch.log(1 - p) * p.pow(2) * neg_w * (1 - pos)
    n = pos.sum().clamp(min=1.0)
    return -(pos_loss.sum() + neg_loss.sum()) / n
