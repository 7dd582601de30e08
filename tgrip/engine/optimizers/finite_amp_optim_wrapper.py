"""``AmpOptimWrapper`` that stops (or skips) a step whose loss is not finite."""
from typing import Optional

import torch
from mmengine.optim import AmpOptimWrapper

from tgrip.registry import OPTIM_WRAPPERS

from .non_finite_guard import NonFiniteGuard

__all__ = ['FiniteAmpOptimWrapper']


@OPTIM_WRAPPERS.register_module()
class FiniteAmpOptimWrapper(NonFiniteGuard, AmpOptimWrapper):
    """mmengine's ``AmpOptimWrapper`` with the non-finite check of :class:`NonFiniteGuard`:
    overflowing gradients are the grad scaler's to skip (logged); a non-finite loss, or
    ``max_skips`` scaler skips in a row, stop the run.

    Args:
        non_finite (str): ``'stop'`` (default) or ``'skip'``.
        max_skips (int): skipped steps in a row that stop the run. Default 10.
        **kwargs: ``AmpOptimWrapper``'s (loss_scale, dtype, ...).
    """

    def __init__(self, *args, non_finite: str = 'stop', max_skips: int = 10, **kwargs):
        super().__init__(*args, **kwargs)
        self._init_guard(non_finite, max_skips)

    def update_params(self, loss: torch.Tensor, step_kwargs: Optional[dict] = None,
                      zero_kwargs: Optional[dict] = None) -> None:
        self.guarded_update(loss, step_kwargs, zero_kwargs, amp=True)
