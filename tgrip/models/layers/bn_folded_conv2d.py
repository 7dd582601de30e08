"""Batch norm folded into the convolution before it, at inference only.

At inference a batch norm is a fixed per-channel affine map, ``y = s (x - mean) + beta`` with
``s = gamma / sqrt(var + eps)``, so ``bn(conv(x))`` is one convolution with weights
``s * W`` and bias ``s (b - mean) + beta``: one pass over the activation instead of two.
:func:`fold_batch_norms` finds the (conv, batch norm) pairs of a model and changes only their
classes (:class:`BNFoldedConv2d`, :class:`~tgrip.models.layers.FoldedBatchNorm2d`): parameters,
buffers and state-dict keys stay, a checkpoint loads as before, and the folded weights are
computed from the current parameters at every call, so training (gradients on, where both run
unchanged) and later weight updates need nothing else. The folded result differs from the
unfolded one by float rounding only (~1e-6 of the output's std on the paper backbone; tested).
"""
from collections import Counter
from typing import Optional, Tuple

import torch
from torch import Tensor, nn

from tgrip.registry import MODELS

from .folded_batch_norm2d import FoldedBatchNorm2d, bn_folding_active
from .winograd_conv2d import WinogradConv2d, nnpack_convolution, winograd_eligible

__all__ = ['BNFoldedConv2d', 'fold_batch_norms']


@MODELS.register_module()
class BNFoldedConv2d(WinogradConv2d):
    """``nn.Conv2d`` that applies the batch norm after it (a
    :class:`~tgrip.models.layers.FoldedBatchNorm2d`, then the identity) through folded weights
    where :func:`~tgrip.models.layers.bn_folding_active` holds; an ordinary convolution
    elsewhere. ``nnpack`` (set by :func:`~tgrip.models.layers.use_winograd_convs` for eligible
    layers) also runs it through NNPACK's Winograd kernels where those apply.

    Shapes: ``(B, C_in, H, W) -> (B, C_out, H', W')``, as the convolution.
    """

    nnpack = False  # a class default: a layer converted from nn.Conv2d keeps NNPACK off

    @property
    def folded_bn(self) -> Optional[nn.BatchNorm2d]:
        """The batch norm this layer applies (a plain reference, not a child module: it stays
        its parent's child, so the state-dict keys do not change)."""
        return self.__dict__.get('_folded_bn')

    def folded_parameters(self) -> Tuple[Tensor, Optional[Tensor]]:
        """(weight, bias) of the convolution followed by its batch norm, in eval mode."""
        bn = self.folded_bn
        scale = torch.rsqrt(bn.running_var + bn.eps)
        if bn.weight is not None:
            scale = scale * bn.weight
        bias = -bn.running_mean if self.bias is None else self.bias - bn.running_mean
        bias = bias * scale
        if bn.bias is not None:
            bias = bias + bn.bias
        scale = scale.to(self.weight.dtype)
        return self.weight * scale.view(-1, 1, 1, 1), bias.to(self.weight.dtype)

    def forward(self, x: Tensor) -> Tensor:
        weight, bias = self.weight, self.bias
        if self.folded_bn is not None and bn_folding_active(self.folded_bn):
            weight, bias = self.folded_parameters()
        if self.nnpack and self._use_nnpack(x):
            return nnpack_convolution(x, weight, bias, self.padding)
        return self._conv_forward(x, weight, bias)


def _pairs(module: nn.Module):
    """(parent, conv, batch norm) where the batch norm's only input is the convolution's
    output: consecutive children of an ``nn.Sequential``; ``conv`` + ``norm`` of timm's
    ConvNormAct; ``conv`` + the norm of an mmcv ConvModule whose order starts with ('conv',
    'norm')."""
    for parent in module.modules():
        name = type(parent).__name__
        if isinstance(parent, nn.Sequential):
            children = list(parent)
            for conv, bn in zip(children[:-1], children[1:]):
                yield parent, conv, bn
        elif name == 'ConvNormAct' and hasattr(parent, 'conv') and hasattr(parent, 'norm'):
            yield parent, parent.conv, parent.norm
        elif name == 'ConvModule' and tuple(getattr(parent, 'order', ()))[:2] == ('conv', 'norm') \
                and getattr(parent, 'with_norm', False):
            yield parent, parent.conv, getattr(parent, parent.norm_name)


def fold_batch_norms(module: nn.Module) -> int:
    """Fold, at inference, every batch norm of ``module`` that directly follows a plain
    ``nn.Conv2d`` (or :class:`WinogradConv2d`) in one of the patterns of :func:`_pairs`
    (class changes only, in place; see the module docstring).

    Returns:
        int: how many batch norms were folded.
    """
    # how often each module is reachable: a convolution or batch norm that is also used outside
    # this parent (a shared module) is left alone, since elsewhere no batch norm may follow it
    uses = Counter(id(m) for _, m in module.named_modules(remove_duplicate=False))
    count = 0
    for parent, conv, bn in list(_pairs(module)):
        if type(bn) is not nn.BatchNorm2d or type(conv) not in (nn.Conv2d, WinogradConv2d):
            continue
        if not uses[id(conv)] == uses[id(bn)] == uses[id(parent)]:
            continue
        if conv.padding_mode != 'zeros' or conv.out_channels != bn.num_features:
            continue
        nnpack = type(conv) is WinogradConv2d and winograd_eligible(conv)
        conv.__class__ = BNFoldedConv2d
        conv.nnpack = nnpack
        conv.__dict__['_folded_bn'] = bn
        bn.__class__ = FoldedBatchNorm2d
        count += 1
    return count
