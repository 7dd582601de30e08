"""The residual unit of the pyramid predictor (PowerBEV-style "Residual").

Hand-written (the authors' design): one 3x3 conv (no bias) + BN + LeakyReLU, plus an identity or
a projection shortcut (resample + Conv1x1 + BN) when the channels or the resolution change. The
up-sampling variant uses a stride-2 3x3 transposed conv. With these choices a pyramid has exactly
the authors' 20 547 696 parameters at the paper config.
"""
from typing import Optional

import torch.nn.functional as F
from mmcv.cnn import ConvModule, build_activation_layer, build_norm_layer
from mmengine.model import BaseModule
from torch import Tensor, nn

__all__ = ['PyramidResBlock']


class PyramidResBlock(BaseModule):
    """``out = act(norm(conv(x))) + shortcut(x)``.

    Args:
        in_channels (int), out_channels (int): channels.
        resample (str, optional): ``None`` (same size), ``'down'`` (stride-2 conv, max-pool
            shortcut: ceil(H/2), so odd sizes work) or ``'up'`` (stride-2 transposed conv,
            bilinear shortcut: exactly 2H).
        norm_cfg (dict): default BN. act_cfg (dict): default LeakyReLU(0.01).
        down_shortcut (str): resampling of the ``'down'`` shortcut: ``'maxpool3'`` (default,
            MaxPool(3, 2, 1), the main path's sampling grid) or ``'pad_maxpool2'`` (zero-pad odd
            sizes at the bottom / right, then MaxPool(2, 2): PowerBEV's and the authors' block).
    """

    def __init__(self,
                 in_channels: int,
                 out_channels: int,
                 resample: Optional[str] = None,
                 norm_cfg: dict = dict(type='BN'),
                 act_cfg: dict = dict(type='LeakyReLU', negative_slope=0.01),
                 down_shortcut: str = 'maxpool3',
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if down_shortcut not in ('maxpool3', 'pad_maxpool2'):
            raise ValueError("PyramidResBlock: down_shortcut must be 'maxpool3' or "
                             f"'pad_maxpool2', got {down_shortcut!r}")
        self.down_shortcut = down_shortcut
        if resample not in (None, 'down', 'up'):
            raise ValueError(f"PyramidResBlock: resample must be None, 'down' or 'up', got "
                             f'{resample!r}')
        self.resample = resample
        if resample == 'up':
            self.main = nn.Sequential(
                nn.ConvTranspose2d(in_channels, out_channels, 3, stride=2, padding=1,
                                   output_padding=1, bias=False),
                build_norm_layer(norm_cfg, out_channels)[1], build_activation_layer(act_cfg))
        else:
            self.main = ConvModule(in_channels, out_channels, 3,
                                   stride=2 if resample == 'down' else 1, padding=1,
                                   norm_cfg=norm_cfg, act_cfg=act_cfg)
        self.shortcut = None
        if resample is not None or in_channels != out_channels:
            # same sampling grid as the main path's stride-2 conv (k3, p1)
            self.pool = None
            if resample == 'down':
                self.pool = nn.MaxPool2d(3, stride=2, padding=1) \
                    if down_shortcut == 'maxpool3' else nn.MaxPool2d(2, stride=2)
            self.shortcut = ConvModule(in_channels, out_channels, 1, norm_cfg=norm_cfg,
                                       act_cfg=None)

    def forward(self, x: Tensor) -> Tensor:
        """(N, in_channels, H, W) -> (N, out_channels, H', W'), H' = H, ceil(H/2) or 2H."""
        out = self.main(x)
        if self.shortcut is None:
            return out + x
        if self.resample == 'down':
            if self.down_shortcut == 'pad_maxpool2':
                x = F.pad(x, (0, x.shape[-1] % 2, 0, x.shape[-2] % 2))
            x = self.pool(x)
        elif self.resample == 'up':
            x = F.interpolate(x, scale_factor=2.0, mode='bilinear', align_corners=False)
        return out + self.shortcut(x)
