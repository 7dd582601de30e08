"""AGP-style neck: fuse the stride-8 and stride-16 backbone maps into one stride-8 map.

Hand-written from the authors' layer recipe (not their code): every input is
resized to the finest map, concatenated, then Conv3x3 (no bias) + InstanceNorm + ReLU twice and a
Conv1x1 tail with bias. 606 336 parameters at the paper config (384 -> 128), as the authors'.
"""
from typing import List, Optional, Sequence

import torch
import torch.nn.functional as F
from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.registry import MODELS

__all__ = ['AGPNeck']


@MODELS.register_module()
class AGPNeck(BaseModule):
    """Upsample-concat-convolve fusion of backbone feature maps.

    Args:
        in_channels (Sequence[int]): channels of each input map, finest first
            (EfficientViT-L2 strides 8/16: ``(128, 256)``).
        out_channels (int): channels of the fused map (and of the two 3x3 convs). Default 128.
        scales (Sequence[int]): nominal upsampling factor of each input to reach the first map
            (``(1, 2)``). Maps are resized to the first map's exact size, so odd image sizes
            (stride-16 map not exactly half the stride-8 one) work; a scale that disagrees with
            the actual sizes by more than one cell is an error.
        norm_cfg (dict): norm of the two 3x3 convs. Default InstanceNorm (affine=False).
        align_corners (bool): bilinear resize mode. Default False.
    """

    def __init__(self,
                 in_channels: Sequence[int] = (128, 256),
                 out_channels: int = 128,
                 scales: Sequence[int] = (1, 2),
                 norm_cfg: dict = dict(type='IN'),
                 align_corners: bool = False,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if len(in_channels) != len(scales):
            raise ValueError(f'AGPNeck: {len(in_channels)} in_channels but {len(scales)} scales')
        self.in_channels = tuple(in_channels)
        self.out_channels = out_channels
        self.scales = tuple(scales)
        self.align_corners = align_corners
        self.fuse = nn.Sequential(
            ConvModule(sum(in_channels), out_channels, 3, padding=1, norm_cfg=norm_cfg),
            ConvModule(out_channels, out_channels, 3, padding=1, norm_cfg=norm_cfg))
        self.tail = nn.Conv2d(out_channels, out_channels, 1)

    def forward(self, feats: Sequence[Tensor]) -> Tensor:
        """Args:
            feats (Sequence[Tensor]): ``len(in_channels)`` maps (B·N, in_channels[i], H_i, W_i),
                with ``H_i * scales[i] ~= H_0``.

        Returns:
            Tensor: (B·N, out_channels, H_0, W_0).
        """
        if len(feats) != len(self.in_channels):
            raise ValueError(f'AGPNeck expects {len(self.in_channels)} maps, got {len(feats)}')
        size = feats[0].shape[-2:]
        resized: List[Tensor] = []
        for feat, scale in zip(feats, self.scales):
            nominal = (feat.shape[-2] * scale, feat.shape[-1] * scale)
            if abs(nominal[0] - size[0]) > scale or abs(nominal[1] - size[1]) > scale:
                raise ValueError(f'AGPNeck: map {tuple(feat.shape[-2:])} x{scale} does not reach '
                                 f'the first map {tuple(size)}')
            if feat.shape[-2:] != size:
                feat = F.interpolate(feat, size=size, mode='bilinear',
                                     align_corners=self.align_corners)
            resized.append(feat)
        return self.tail(self.fuse(torch.cat(resized, dim=1)))
