"""3x3 convolutions through NNPACK's Winograd kernels, for inference on a CPU.

PyTorch's CPU convolutions run on oneDNN, whose Winograd algorithm exists for AVX-512 machines
only; on an AVX2 CPU a 3x3 convolution is a direct / GEMM convolution (9 multiply-adds per
tap). PyTorch also ships NNPACK (``torch.backends.nnpack``), whose F(6x6, 3x3) Winograd
transform needs about a quarter of the multiplications, but ATen's convolution dispatch does
not choose it here (under torch.profiler a 3x3 convolution of batch 1, 15 or 16 ran oneDNN or
ATen's slow convolution). :class:`WinogradConv2d` calls it directly
(``torch._nnpack_spatial_convolution``).

A :class:`WinogradConv2d` is made from a loaded ``nn.Conv2d`` (:meth:`WinogradConv2d.from_conv`,
the same parameter tensors) by :func:`use_winograd_convs`, which
``tgrip.apis.optimize_for_inference(model, winograd=True)`` runs on a model whose weights are
loaded. It is an inference module: in training mode it refuses to run. NNPACK runs for float32
CPU tensors outside autocast and a non-empty 4-D input; elsewhere (a GPU, bf16 autocast,
float64, an empty batch, a CPU without NNPACK) the layer is the ordinary convolution. Eligible
layers: 3x3, stride 1, dilation 1, one group, zero padding below the kernel size
(:func:`winograd_eligible`).

Accuracy: Winograd reorders the arithmetic; against a float64 convolution its largest error is
a few 1e-5 of the output's standard deviation where oneDNN's is about 2e-5 (a 384-channel
3x3 convolution of a 200 x 200 map). The equality of a converted model with the plain one,
within a stated tolerance, is a test (tests/test_models/test_layers/test_winograd_conv2d.py).
"""
import functools
from typing import List, Optional, Tuple

import torch
from torch import Tensor, nn

from tgrip.registry import MODELS

from .replace_modules import replace_modules

__all__ = ['WinogradConv2d', 'winograd_eligible', 'use_winograd_convs', 'nnpack_available',
           'nnpack_convolution']


@functools.lru_cache(maxsize=None)
def nnpack_available() -> bool:
    """Whether this PyTorch build has NNPACK and it initialises on this CPU (x86-64 with AVX2
    and FMA3, or ARM with NEON); asked once per process. Asking also initialises it, which its
    convolution needs (before that it fails with "NNPACK SpatialConvolution_updateOutput
    failed")."""
    backend = getattr(torch.backends, 'nnpack', None)
    return bool(backend is not None and backend.is_available())


def _pair(value) -> Tuple[int, int]:
    return tuple(value) if isinstance(value, (tuple, list)) else (value, value)


def nnpack_convolution(x: Tensor, weight: Tensor, bias, padding) -> Tensor:
    """NNPACK's Winograd convolution (stride 1): (B, C_in, H, W) -> (B, C_out, H', W')."""
    if bias is None:  # NNPACK wants a bias vector
        bias = x.new_zeros(weight.shape[0])
    return torch._nnpack_spatial_convolution(x.contiguous(), weight, bias,
                                             list(_pair(padding)), [1, 1])


def winograd_eligible(conv: nn.Module) -> bool:
    """Whether a layer is a plain ``nn.Conv2d`` (not a subclass, which has its own
    ``forward``) of kernel 3x3, stride 1, dilation 1, one group and zero padding of at most 2."""
    if type(conv) is not nn.Conv2d:
        return False
    return (tuple(conv.kernel_size) == (3, 3) and _pair(conv.stride) == (1, 1)
            and _pair(conv.dilation) == (1, 1) and conv.groups == 1
            and conv.padding_mode == 'zeros' and not isinstance(conv.padding, str)
            and all(0 <= p < 3 for p in _pair(conv.padding)))  # NNPACK: padding < kernel


@MODELS.register_module()
class WinogradConv2d(nn.Conv2d):
    """A 3x3 / stride-1 convolution for inference whose CPU float32 calls run NNPACK's
    Winograd convolution (the ordinary one elsewhere, see the module docstring); results equal
    the ordinary convolution's within float error. Build it with :meth:`from_conv`.

    Shapes: ``(B, C_in, H, W) -> (B, C_out, H', W')`` (the layer's padding, usually 1: H, W).
    """

    @classmethod
    def from_conv(cls, conv: nn.Conv2d) -> 'WinogradConv2d':
        """A new layer on the parameter tensors of ``conv`` (shared, not copied), in its mode.

        Raises:
            ValueError: ``conv`` is not :func:`winograd_eligible`.
        """
        if not winograd_eligible(conv):
            raise ValueError(f'WinogradConv2d.from_conv: not a 3x3 / stride-1 / one-group '
                             f'zero-padded nn.Conv2d: {conv}')
        layer = cls(conv.in_channels, conv.out_channels, 3, padding=conv.padding,
                    bias=conv.bias is not None, device='meta')  # no storage for the weights
        layer.weight = conv.weight
        layer.bias = conv.bias
        return layer.train(conv.training)

    def _nnpack_applies(self, x: Tensor) -> bool:
        return (x.device.type == 'cpu' and x.dtype == torch.float32 and x.dim() == 4
                and x.numel() > 0  # NNPACK fails on an empty batch
                and self.weight.dtype == torch.float32
                and not torch.is_autocast_enabled('cpu')
                and nnpack_available())  # e.g. a converted model moved to a CPU without AVX2

    def forward(self, x: Tensor) -> Tensor:
        if self.training:
            raise RuntimeError('WinogradConv2d is an inference layer (made by '
                               'tgrip.apis.optimize_for_inference): it does not run in training '
                               'mode; train the plain model')
        if not self._nnpack_applies(x):
            return self._conv_forward(x, self.weight, self.bias)
        return nnpack_convolution(x, self.weight, self.bias, self.padding)


def _winograd_or_none(module: nn.Module) -> Optional[WinogradConv2d]:
    return WinogradConv2d.from_conv(module) if winograd_eligible(module) else None


def use_winograd_convs(module: nn.Module) -> List[str]:
    """Replace every eligible ``nn.Conv2d`` inside ``module`` by a :class:`WinogradConv2d` on
    the same parameters (new instances, in place; ``module`` itself is not replaced).

    Returns:
        list[str]: the names of the replaced layers.

    Raises:
        RuntimeError: this PyTorch has no NNPACK, or it does not run on this CPU.
    """
    if not nnpack_available():
        raise RuntimeError('WinogradConv2d needs NNPACK (torch.backends.nnpack.is_available() '
                           'is False here: a PyTorch built without it, or a CPU without AVX2 / '
                           'NEON); leave winograd out of the inference optimisation')
    return replace_modules(module, _winograd_or_none)
