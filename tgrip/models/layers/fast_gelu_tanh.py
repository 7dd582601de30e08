"""The tanh-approximated GELU of inference in fewer operations.

``0.5 x (1 + tanh(u)) = x * sigmoid(2 u)``, ``u = sqrt(2 / pi) (x + 0.044715 x^3)``: the same
function, computed with a sigmoid (an exponential) instead of a tanh. On a 2-core AMD EPYC
(AVX2), 1 thread, a (6, 512, 112, 200) float32 tensor took 0.18-0.20 s against 0.26 s for
``F.gelu(approximate='tanh')`` (scratch micro-timing, medians of 3); max error against a float64
GELU 5e-7, as the ATen kernel's 4e-7. EfficientViT's activation is this GELU.
"""
import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from tgrip.registry import MODELS

__all__ = ['FastGELUTanh', 'use_fast_gelu']

_C1 = 2.0 * math.sqrt(2.0 / math.pi)  # 2 u = x (C1 + C3 x^2)
_C3 = _C1 * 0.044715


@MODELS.register_module()
class FastGELUTanh(nn.Module):
    """GELU, tanh approximation: the sigmoid form above for float32 / float64 tensors with
    gradients off; ``F.gelu(x, approximate='tanh')`` otherwise (training is unchanged).

    Shapes: any -> the same.
    """

    def forward(self, x: Tensor) -> Tensor:
        if torch.is_grad_enabled() or x.dtype not in (torch.float32, torch.float64):
            return F.gelu(x, approximate='tanh')
        out = x * x
        out.mul_(_C3).add_(_C1).mul_(x).sigmoid_()
        return out.mul_(x)


def _is_tanh_gelu(module: nn.Module) -> bool:
    if type(module) is nn.GELU:
        return module.approximate == 'tanh'
    # timm's GELUTanh (its forward is F.gelu(x, approximate='tanh'))
    return type(module).__name__ == 'GELUTanh' and type(module).__module__.startswith('timm.')


def use_fast_gelu(module: nn.Module) -> int:
    """Turn every tanh GELU inside ``module`` (``nn.GELU(approximate='tanh')``, timm's
    ``GELUTanh``) into a :class:`FastGELUTanh`, in place (they have no parameters).

    Returns:
        int: how many were converted.
    """
    count = 0
    for sub in module.modules():
        if _is_tanh_gelu(sub):
            sub.__class__ = FastGELUTanh
            count += 1
    return count
