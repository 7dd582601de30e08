"""Difference-guided motion prior (DMP-style), the optional first step of the temporal module.

Hand-written from the authors' temporal step 1, with one deliberate change: the
authors transpose the 1x1-conv attention-logit map in H and W (``.mT``) before the spatial softmax,
which pairs the logit of cell (i, j) with the motion map at (j, i). That looks unintended (it is a
no-op only for symmetric maps) and is not reproduced here. Non-square and odd grids work (the
stride-2 map is resized back to the exact input size).

The prior is a single-channel (B, 1, H, W) map, the same for every frame and channel, that the
caller adds to the whole input sequence.
"""
from typing import Optional

import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor, nn

__all__ = ['DiffMotionModule']


class DiffMotionModule(BaseModule):
    """Motion prior from consecutive-frame differences.

    ``dt = LeakyReLU(Conv3x3_s2(concat_t(x_{t+1} - x_t)))`` (1 channel, half resolution);
    ``w = max_hw Conv3x3(dt)``, ``a = softmax_hw(Conv1x1(dt) * w)``, ``g = max_hw Conv1x1(dt)``;
    ``prior = nearest_resize(Conv1x1(a * g) + dt, (H, W))``.

    Args:
        in_channels (int): channels per frame C (incl. any ego-motion channels).
        num_frames (int): T (>= 2).
        negative_slope (float): LeakyReLU slope of ``dt``. Default 0.1.
        transpose_logits (bool): transpose the logit map in H and W before the softmax (the
            authors' ``.mT``; needs a square grid). Default False.
    """

    def __init__(self,
                 in_channels: int,
                 num_frames: int,
                 negative_slope: float = 0.1,
                 transpose_logits: bool = False,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if num_frames < 2:
            raise ValueError(f'DiffMotionModule needs >= 2 frames, got {num_frames}')
        self.num_frames = num_frames
        self.transpose_logits = transpose_logits
        self.diff_conv = nn.Conv2d((num_frames - 1) * in_channels, 1, 3, stride=2, padding=1)
        self.act = nn.LeakyReLU(negative_slope)
        self.scale_conv = nn.Conv2d(1, 1, 3, padding=1)
        self.logit_conv = nn.Conv2d(1, 1, 1)
        self.gain_conv = nn.Conv2d(1, 1, 1)
        self.out_conv = nn.Conv2d(1, 1, 1)

    def forward(self, x: Tensor) -> Tensor:
        """Args:
            x (Tensor): (B, T, C, H, W).

        Returns:
            Tensor: (B, 1, H, W) motion prior.
        """
        b, t, c, h, w = x.shape
        dt = self.act(self.diff_conv((x[:, 1:] - x[:, :-1]).reshape(b, (t - 1) * c, h, w)))
        scale = self.scale_conv(dt).amax(dim=(2, 3), keepdim=True)
        logits = self.logit_conv(dt)
        if self.transpose_logits:
            if logits.shape[-1] != logits.shape[-2]:
                raise ValueError('DiffMotionModule: transpose_logits needs a square grid, got '
                                 f'{tuple(logits.shape[-2:])}')
            logits = logits.mT
        logits = logits * scale
        attn = logits.flatten(1).softmax(dim=1).view_as(logits)
        gain = self.gain_conv(dt).amax(dim=(2, 3), keepdim=True)
        prior = self.out_conv(attn * gain) + dt
        return F.interpolate(prior, size=(h, w), mode='nearest')
