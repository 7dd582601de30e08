"""Residual block of the semantic head (paper §III-C): Conv-BN-ReLU-Dropout-Conv-BN + identity.

Hand-written from the paper and the authors' design.
"""
from typing import Optional

from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

__all__ = ['SemanticResBlock']


class SemanticResBlock(BaseModule):
    """``relu(bn(conv(dropout(relu(bn(conv(x)))))) + x)``.

    Args:
        channels (int): width (in = out).
        dropout (float): Dropout2d probability between the two convs.
        norm_cfg (dict): default BN.
    """

    def __init__(self,
                 channels: int,
                 dropout: float = 0.1,
                 norm_cfg: dict = dict(type='BN'),
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.conv1 = ConvModule(channels, channels, 3, padding=1, norm_cfg=norm_cfg)
        self.drop = nn.Dropout2d(dropout)
        self.conv2 = ConvModule(channels, channels, 3, padding=1, norm_cfg=norm_cfg,
                                act_cfg=None)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        """(N, channels, H, W) -> (N, channels, H, W)."""
        return self.act(self.conv2(self.drop(self.conv1(x))) + x)
