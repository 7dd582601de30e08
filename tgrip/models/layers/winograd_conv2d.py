"""3x3 convolutions through NNPACK's Winograd kernels at inference on a CPU.

PyTorch's CPU convolutions run on oneDNN, whose Winograd algorithm exists for AVX-512 machines
only; on an AVX2 CPU a 3x3 convolution is a direct / GEMM convolution (9 multiply-adds per
tap). PyTorch also ships NNPACK (``torch.backends.nnpack``), whose F(6x6, 3x3) Winograd
transform needs about a quarter of the multiplications, but ATen's convolution dispatch does
not choose it here (under torch.profiler a 3x3 convolution of batch 1, 15 or 16 ran oneDNN or
ATen's slow convolution). :class:`WinogradConv2d` calls it directly
(``torch._nnpack_spatial_convolution``)
where it applies and is an ordinary ``nn.Conv2d`` everywhere else.

Where it applies (checked on every call, so one model serves training, GPUs and bf16): float32
CPU tensors with gradients off (``torch.no_grad`` / ``inference_mode``, as the test loops and
the streaming predictor run), a non-empty 4-D input; the layer itself must be
3x3, stride 1, dilation 1, one group, zero padding below the kernel size
(:func:`winograd_eligible`, tested once when a model is converted with
:func:`use_winograd_convs`).

Accuracy: Winograd reorders the arithmetic; against a float64 convolution its largest error is
a few 1e-5 of the output's standard deviation where oneDNN's is about 2e-5 (a 384-channel
3x3 convolution of a 200 x 200 map). The equality of a converted model with the plain one,
within a stated tolerance, is a test (tests/test_models/test_winograd_conv2d.py).
"""
from typing import Tuple

import torch
from torch import Tensor, nn

from tgrip.registry import MODELS

__all__ = ['WinogradConv2d', 'winograd_eligible', 'use_winograd_convs', 'nnpack_available',
           'nnpack_convolution']


_READY = None  # whether NNPACK initialised in this process (None: not asked yet)


def nnpack_available() -> bool:
    """Whether this PyTorch build has NNPACK and it initialises on this CPU (x86-64 with AVX2
    and FMA3, or ARM with NEON). Asking also initialises it, which its convolution needs
    (before that it fails with "NNPACK SpatialConvolution_updateOutput failed")."""
    global _READY
    if _READY is None:
        backend = getattr(torch.backends, 'nnpack', None)
        _READY = bool(backend is not None and backend.is_available())
    return _READY


def _pair(value) -> Tuple[int, int]:
    return tuple(value) if isinstance(value, (tuple, list)) else (value, value)


def nnpack_convolution(x: Tensor, weight: Tensor, bias, padding) -> Tensor:
    """NNPACK's Winograd convolution (stride 1): (B, C_in, H, W) -> (B, C_out, H', W')."""
    if bias is None:  # NNPACK wants a bias vector
        bias = x.new_zeros(weight.shape[0])
    return torch._nnpack_spatial_convolution(x.contiguous(), weight, bias,
                                             list(_pair(padding)), [1, 1])


def winograd_eligible(conv: nn.Module) -> bool:
    """Whether a layer is a plain 3x3 / stride 1 / dilation 1 / one-group ``nn.Conv2d`` (or
    one of ours: :class:`WinogradConv2d` and its subclasses) with zero padding of at most 2 (any
    other subclass, with its own ``forward``, is left alone)."""
    if not (type(conv) is nn.Conv2d or isinstance(conv, WinogradConv2d)):
        return False
    return (tuple(conv.kernel_size) == (3, 3) and _pair(conv.stride) == (1, 1)
            and _pair(conv.dilation) == (1, 1) and conv.groups == 1
            and conv.padding_mode == 'zeros' and not isinstance(conv.padding, str)
            and all(0 <= p < 3 for p in _pair(conv.padding)))  # NNPACK: padding < kernel


@MODELS.register_module()
class WinogradConv2d(nn.Conv2d):
    """``nn.Conv2d`` (3x3, stride 1) whose CPU float32 inference runs NNPACK's Winograd
    convolution; the same parameters, state-dict keys and results within float error.

    Shapes: ``(B, C_in, H, W) -> (B, C_out, H, W)`` (with the layer's padding, usually 1).

    Attributes:
        nnpack (bool): whether the layer takes the NNPACK path where it applies (a class
            default; :class:`~tgrip.models.layers.BNFoldedConv2d` starts with it off and
            :func:`use_winograd_convs` switches it on for eligible layers).
    """

    nnpack = True

    def _use_nnpack(self, x: Tensor) -> bool:
        if x.device.type != 'cpu' or x.dtype != torch.float32 or x.dim() != 4 \
                or x.numel() == 0:  # NNPACK fails on an empty batch
            return False
        if not nnpack_available():  # e.g. a converted model moved to a CPU without AVX2
            return False
        if self.weight.dtype != torch.float32 or torch.is_autocast_enabled('cpu'):
            return False
        if torch.is_grad_enabled():
            return False  # training (frozen parts too): the ordinary convolution
        return True

    def forward(self, x: Tensor) -> Tensor:
        if not (self.nnpack and self._use_nnpack(x)):
            return super().forward(x)
        return nnpack_convolution(x, self.weight, self.bias, self.padding)


def use_winograd_convs(module: nn.Module) -> int:
    """Turn every eligible ``nn.Conv2d`` inside ``module`` into a :class:`WinogradConv2d` in
    place (same parameters and buffers; only the class changes).

    A :class:`WinogradConv2d` subclass with its NNPACK path off (a
    :class:`~tgrip.models.layers.BNFoldedConv2d` of :func:`~tgrip.models.layers.fold_batch_norms`)
    that is eligible keeps its class and has the path switched on (``nnpack = True``).

    Returns:
        int: how many layers were converted.

    Raises:
        RuntimeError: this PyTorch has no NNPACK, or it does not run on this CPU.
    """
    if not nnpack_available():
        raise RuntimeError('WinogradConv2d needs NNPACK (torch.backends.nnpack.is_available() '
                           'is False here: a PyTorch built without it, or a CPU without AVX2 / '
                           'NEON); set model.test_cfg.winograd=False')
    count = 0
    for sub in module.modules():
        if type(sub) is nn.Conv2d and winograd_eligible(sub):
            sub.__class__ = WinogradConv2d
            count += 1
        elif isinstance(sub, WinogradConv2d) and not sub.nnpack and winograd_eligible(sub):
            sub.nnpack = True
            count += 1
    return count

