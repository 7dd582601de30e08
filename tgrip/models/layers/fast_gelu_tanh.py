"""The tanh-approximated GELU of inference in fewer operations.

``0.5 x (1 + tanh(u)) = x * sigmoid(2 u)``, ``u = sqrt(2 / pi) (x + 0.044715 x^3)``: the same
function, computed with a sigmoid (an exponential) instead of a tanh, in four passes
(``addcmul`` for ``C1 + C3 x^2``, then ``* x``, ``sigmoid``, ``* x``). On CPU the passes run
over slices of 2^18 elements, so a slice and its output stay in cache between them and the
tensor is read from memory once. Max error against a float64 GELU 5e-7 (the ATen kernel's:
4e-7; tested). EfficientViT's activation is this GELU. Speed: ``tools/benchmark.py --fast-cpu``
(docs/benchmarks.md).

:func:`use_fast_gelu` puts a :class:`FastGELUTanh` in place of each tanh GELU of a model
(``tgrip.apis.optimize_for_inference(model, fast_gelu=True)``). It is an inference module: it
writes into preallocated outputs, which autograd cannot follow, and refuses training mode.
"""
import math
from typing import List, Optional

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from tgrip.registry import MODELS

from .replace_modules import replace_modules

__all__ = ['FastGELUTanh', 'use_fast_gelu']

_C1 = 2.0 * math.sqrt(2.0 / math.pi)  # 2 u = x (C1 + C3 x^2)
_C3 = _C1 * 0.044715


@MODELS.register_module()
class FastGELUTanh(nn.Module):
    """GELU, tanh approximation, for inference: the sigmoid form above for float32 / float64
    tensors; ``F.gelu(x, approximate='tanh')`` for other dtypes (bf16 autocast). Eval mode
    only, and without autograd (an input that requires gradients fails in the ``out=`` ops).

    Args:
        chunk (int): elements per slice of the CPU loop. Default 2^18 (1 MiB of float32).

    Shapes: any -> the same.
    """

    def __init__(self, chunk: int = 1 << 18):
        super().__init__()
        if int(chunk) < 1:
            raise ValueError(f'FastGELUTanh: chunk must be >= 1, got {chunk!r}')
        self.chunk = int(chunk)

    def forward(self, x: Tensor) -> Tensor:
        if self.training:
            raise RuntimeError('FastGELUTanh is an inference module (made by '
                               'tgrip.apis.optimize_for_inference): it does not run in training '
                               'mode; train the plain model')
        if x.dtype not in (torch.float32, torch.float64):
            return F.gelu(x, approximate='tanh')
        x = x.contiguous()
        out = torch.empty_like(x)
        c1 = torch.tensor(_C1, dtype=x.dtype, device=x.device)
        # one slice on accelerators: a Python loop of small kernels would only add launches
        step = self.chunk if x.device.type == 'cpu' else max(x.numel(), 1)
        flat_x, flat_out = x.view(-1), out.view(-1)
        for start in range(0, flat_x.numel(), step):
            xs, outs = flat_x[start:start + step], flat_out[start:start + step]
            torch.addcmul(c1, xs, xs, value=_C3, out=outs)  # 2u / x = C1 + C3 x^2
            outs.mul_(xs).sigmoid_().mul_(xs)
        return out


def _is_tanh_gelu(module: nn.Module) -> bool:
    if type(module) is nn.GELU:
        return module.approximate == 'tanh'
    # timm's GELUTanh (its forward is F.gelu(x, approximate='tanh'))
    return type(module).__name__ == 'GELUTanh' and type(module).__module__.startswith('timm.')


def _fast_or_none(module: nn.Module) -> Optional[FastGELUTanh]:
    return FastGELUTanh().train(module.training) if _is_tanh_gelu(module) else None


def use_fast_gelu(module: nn.Module) -> List[str]:
    """Replace every tanh GELU inside ``module`` (``nn.GELU(approximate='tanh')``, timm's
    ``GELUTanh``) by a new :class:`FastGELUTanh`, in place (they have no parameters;
    ``module`` itself is not replaced).

    Returns:
        list[str]: the names of the replaced modules.
    """
    return replace_modules(module, _fast_or_none)
