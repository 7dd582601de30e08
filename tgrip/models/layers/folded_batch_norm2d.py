"""A batch norm whose inference is folded into the convolution before it."""
import torch
from torch import Tensor, nn

from tgrip.registry import MODELS

__all__ = ['FoldedBatchNorm2d', 'bn_folding_active']


def bn_folding_active(bn: nn.Module) -> bool:
    """Whether ``bn`` is applied by its convolution in this call: gradients off, eval mode and
    running statistics present (in training, or without running statistics, a batch norm
    normalises with the batch's own statistics, which no fixed weight can express)."""
    return (not torch.is_grad_enabled() and not bn.training and bn.track_running_stats
            and bn.running_mean is not None and bn.running_var is not None)


@MODELS.register_module()
class FoldedBatchNorm2d(nn.BatchNorm2d):
    """``nn.BatchNorm2d`` that is the identity where :func:`bn_folding_active` holds, because
    its preceding :class:`~tgrip.models.layers.BNFoldedConv2d` has applied it already; an
    ordinary batch norm everywhere else (training, gradients on). Made only by
    :func:`~tgrip.models.layers.fold_batch_norms`, never on its own: alone it would skip the
    normalisation. Same parameters, buffers and state-dict keys.

    Shapes: ``(B, C, H, W) -> (B, C, H, W)``.
    """

    def forward(self, x: Tensor) -> Tensor:
        if bn_folding_active(self):
            return x
        return super().forward(x)
