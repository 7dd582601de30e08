"""Batch norms folded into the convolution before them, for inference.

In eval mode a batch norm is a fixed per-channel affine map, ``y = s (x - mean) + beta`` with
``s = gamma / sqrt(var + eps)``, so ``bn(conv(x))`` is one convolution with weights ``s * W``
and bias ``s (b - mean) + beta``: one pass over the activation instead of two.
:func:`fold_batch_norms` (``tgrip.apis.optimize_for_inference(model, fold_bn=True)``) gives each
such convolution these new weights and puts an ``nn.Identity`` in the batch norm's place, on a
model whose weights are loaded. The folded model differs from the plain one by float rounding
only (the fold is computed in float64; tested), has no batch-norm keys in its state dict (a
checkpoint loads into the plain model, before the fold) and is for inference only: trained, it
would lack its batch norms.
"""
from collections import Counter
from typing import Iterator, List, Tuple

import torch
from torch import Tensor, nn

__all__ = ['fold_batch_norms', 'folded_conv_parameters']


def folded_conv_parameters(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> Tuple[Tensor, Tensor]:
    """(weight, bias) of ``bn(conv(x))`` in eval mode as one convolution, computed in float64
    and returned in the convolution's dtype: weight (C_out, C_in / groups, kH, kW), bias
    (C_out, )."""
    weight = conv.weight.detach()
    scale = torch.rsqrt(bn.running_var.detach().double() + bn.eps)
    if bn.weight is not None:
        scale = scale * bn.weight.detach().double()
    bias = -bn.running_mean.detach().double()
    if conv.bias is not None:
        bias = bias + conv.bias.detach().double()
    bias = bias * scale
    if bn.bias is not None:
        bias = bias + bn.bias.detach().double()
    folded = weight.double() * scale.view(-1, *([1] * (weight.dim() - 1)))
    return folded.to(weight.dtype), bias.to(weight.dtype)


def _pairs(module: nn.Module) -> Iterator[Tuple[str, nn.Module, str, str]]:
    """(parent name, parent, conv name, batch-norm name) where the batch norm's only input is
    the convolution's output: consecutive children of an ``nn.Sequential``; ``conv`` +
    ``norm`` of timm's ConvNormAct; ``conv`` + the norm of an mmcv ConvModule whose order
    starts with ('conv', 'norm')."""
    for parent_name, parent in module.named_modules():
        kind = type(parent).__name__
        if isinstance(parent, nn.Sequential):
            names = [name for name, _ in parent.named_children()]
            for conv, bn in zip(names[:-1], names[1:]):
                yield parent_name, parent, conv, bn
        elif kind == 'ConvNormAct' and hasattr(parent, 'conv') and hasattr(parent, 'norm'):
            yield parent_name, parent, 'conv', 'norm'
        elif kind == 'ConvModule' and tuple(getattr(parent, 'order', ()))[:2] == ('conv', 'norm') \
                and getattr(parent, 'with_norm', False):
            yield parent_name, parent, 'conv', parent.norm_name


def _foldable(conv: nn.Module, bn: nn.Module) -> bool:
    return (type(conv) is nn.Conv2d and type(bn) is nn.BatchNorm2d and not bn.training
            and bn.track_running_stats and bn.running_mean is not None
            and bn.running_var is not None and conv.out_channels == bn.num_features)


def fold_batch_norms(module: nn.Module) -> List[str]:
    """Fold every eval-mode batch norm (with running statistics) of ``module`` that directly
    follows a plain ``nn.Conv2d`` in one of the patterns of :func:`_pairs` into that
    convolution, in place (see the module docstring): the convolution gets new weight and bias
    parameters, the batch norm's place an ``nn.Identity``.

    A convolution, batch norm or parent that is also used elsewhere (a shared module) is left
    alone: elsewhere no batch norm may follow the convolution.

    Returns:
        list[str]: the names of the folded batch norms.
    """
    uses = Counter(id(m) for _, m in module.named_modules(remove_duplicate=False))
    folded = []
    for parent_name, parent, conv_name, bn_name in list(_pairs(module)):
        conv, bn = getattr(parent, conv_name), getattr(parent, bn_name)
        if not _foldable(conv, bn) or not uses[id(conv)] == uses[id(bn)] == uses[id(parent)]:
            continue
        weight, bias = folded_conv_parameters(conv, bn)
        conv.weight = nn.Parameter(weight, requires_grad=conv.weight.requires_grad)
        conv.bias = nn.Parameter(bias, requires_grad=conv.weight.requires_grad)
        setattr(parent, bn_name, nn.Identity())
        folded.append(f'{parent_name}.{bn_name}' if parent_name else bn_name)
    return folded
