"""Basic residual block of :class:`BEVResUNet` (two 3x3 conv + BN, ReLU after the sum)."""
from typing import Optional

from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

__all__ = ['BEVResBlock']


class BEVResBlock(BaseModule):
    """``ReLU(BN(Conv3x3(ReLU(BN(Conv3x3(x))))) + x)``; the identity is added only when the
    width does not change (a widening block has no shortcut at all, as in the authors' SparseUNet,
    whose declared 1x1 shortcut is never used).

    Args:
        in_channels (int), out_channels (int): widths.
        kernel_size (int): of both convs. Default 3.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        pad = kernel_size // 2
        self.conv1 = ConvModule(in_channels, out_channels, kernel_size, padding=pad,
                                norm_cfg=dict(type='BN'), act_cfg=dict(type='ReLU'))
        self.conv2 = ConvModule(out_channels, out_channels, kernel_size, padding=pad,
                                norm_cfg=dict(type='BN'), act_cfg=None)
        self.identity = in_channels == out_channels
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        """(N, C_in, H, W) -> (N, C_out, H, W)."""
        out = self.conv2(self.conv1(x))
        return self.act(out + x if self.identity else out)
