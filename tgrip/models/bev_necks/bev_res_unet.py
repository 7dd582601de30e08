"""A dense residual UNet on the per-frame BEV maps: the authors' "SparseUNet" decoder stage.

The released checkpoints run a spconv SparseUNet between the view transform and the temporal
module. Its input (a LayerNorm output) is non-zero in every cell, so every site is active and the
sparse network equals this dense one: a submanifold conv on a full grid is a zero-padded Conv2d,
a sparse max-pool (3, stride 2, pad 1) is ``MaxPool2d(3, 2, 1)``, the inverse conv of a pool is a
``ConvTranspose2d(3, stride 2, pad 1, output_padding 1)`` onto the pooled map's input sites, and a
BatchNorm1d over active sites is a BatchNorm2d.

Layout (C = ``in_channels``, m = ``mid_channels``; sizes for a 200x200 grid):
    stem Conv7x7 C -> m + BN + ReLU;
    enc1: 2 blocks m, pool -> 100^2 (skip s2);  enc2: m -> 2m, 2m, pool -> 50^2 (skip s3);
    enc3: 2m -> 4m, 4m, pool -> 25^2;
    up3: ConvT 4m -> 2m + BN, + s3;  up2: 2m -> m + BN, + s2;  up1: m -> C + BN, + the input.
No activation after the last sum. Odd sizes work (the transposed conv output is cropped to the
skip's size).
"""
from typing import Optional

from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.registry import MODELS

from .bev_res_block import BEVResBlock

__all__ = ['BEVResUNet']


def _up(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(
        nn.ConvTranspose2d(in_channels, out_channels, 3, stride=2, padding=1, output_padding=1,
                           bias=False),
        nn.BatchNorm2d(out_channels))


@MODELS.register_module()
class BEVResUNet(BaseModule):
    """Per-frame BEV refinement, (B, T, C, H, W) -> (B, T, C, H, W).

    Args:
        in_channels (int): C. Default 128.
        mid_channels (int): m. Default 64.
    """

    def __init__(self, in_channels: int = 128, mid_channels: int = 64,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        m = mid_channels
        self.in_channels = in_channels
        self.stem = ConvModule(in_channels, m, 7, padding=3, norm_cfg=dict(type='BN'),
                               act_cfg=dict(type='ReLU'))
        self.enc1 = nn.Sequential(BEVResBlock(m, m), BEVResBlock(m, m))
        self.enc2 = nn.Sequential(BEVResBlock(m, 2 * m), BEVResBlock(2 * m, 2 * m))
        self.enc3 = nn.Sequential(BEVResBlock(2 * m, 4 * m), BEVResBlock(4 * m, 4 * m))
        self.pool = nn.MaxPool2d(3, stride=2, padding=1)
        self.up3 = _up(4 * m, 2 * m)
        self.up2 = _up(2 * m, m)
        self.up1 = _up(m, in_channels)

    @staticmethod
    def _add(up: Tensor, skip: Tensor) -> Tensor:
        return up[..., :skip.shape[-2], :skip.shape[-1]] + skip

    def forward(self, bev: Tensor) -> Tensor:
        """
        Args:
            bev (Tensor): (B, T, C, H, W).

        Returns:
            Tensor: (B, T, C, H, W).
        """
        b, t, c, h, w = bev.shape
        if c != self.in_channels:
            raise ValueError(f'BEVResUNet: expected {self.in_channels} channels, got {c}')
        x0 = bev.reshape(b * t, c, h, w)
        x1 = self.pool(self.enc1(self.stem(x0)))
        x2 = self.pool(self.enc2(x1))
        x3 = self.pool(self.enc3(x2))
        out = self._add(self.up3(x3), x2)
        out = self._add(self.up2(out), x1)
        out = self._add(self.up1(out), x0)
        return out.view(b, t, c, h, w)
