"""What a training step does when its loss or gradients are not finite.

Without a guard a diverging run (a learning rate far too high) trains on with ``loss: nan`` for
every iteration and saves NaN weights. :class:`NonFiniteGuard` is mixed into the optimizer
wrappers (:class:`FiniteOptimWrapper`, :class:`FiniteAmpOptimWrapper`) and checks, in
``update_params``, the loss before the step and the gradient norm after the backward pass:

- ``non_finite='stop'`` (default): raise :class:`NonFiniteTrainingError` naming the iteration
  and the loss terms that went non-finite; nothing is stepped, so the weights in memory and every
  checkpoint stay finite.
- ``non_finite='skip'``: leave that step out (gradients zeroed, no optimizer step) and go on; after
  ``max_skips`` skipped steps in a row the run stops as with ``'stop'``.

Under AMP the grad scaler itself skips steps whose gradients overflow while it lowers the loss
scale: that is normal and only logged; ``max_skips`` scaler skips in a row stop the run. A
non-finite *loss* is handled as without AMP. With several processes the decision is all-reduced,
so every rank stops or skips together (the gradients are already the same on all ranks).
"""
import math
from typing import Dict, List, Optional

import torch
from mmengine.dist import all_reduce, get_world_size
from mmengine.logging import MessageHub, print_log

from tgrip.models.tgrip import LOSS_TERMS_ATTR

__all__ = ['NonFiniteGuard', 'NonFiniteTrainingError']

_MODES = ('stop', 'skip')


class NonFiniteTrainingError(FloatingPointError):
    """The loss or the gradient norm of a training step is NaN or infinite."""


class NonFiniteGuard:
    """Mixin for an mmengine ``OptimWrapper``: the non-finite check of ``update_params``.

    Args:
        non_finite (str): ``'stop'`` (default) or ``'skip'``.
        max_skips (int): skipped steps in a row (ours or the AMP scaler's) that stop the run.
            Default 10.
        *args, **kwargs: the wrapper's own (optimizer, clip_grad, accumulative_counts, ...).
    """

    amp = False  # True for a wrapper with a grad scaler (its skips are normal)

    def __init__(self, *args, non_finite: str = 'stop', max_skips: int = 10, **kwargs):
        super().__init__(*args, **kwargs)
        if non_finite not in _MODES:
            raise ValueError(f'optim_wrapper.non_finite must be one of {_MODES}, got '
                             f'{non_finite!r}')
        if isinstance(max_skips, bool) or not isinstance(max_skips, int) or max_skips < 1:
            raise ValueError(f'optim_wrapper.max_skips must be an int >= 1, got {max_skips!r}')
        self.non_finite = non_finite
        self.max_skips = max_skips
        self.skipped_in_a_row = 0
        self.skipped_total = 0

    # -- checks ---------------------------------------------------------------------------
    @staticmethod
    def _iteration() -> int:
        return int(MessageHub.get_current_instance().get_info('iter', 0))

    @staticmethod
    def _any_rank(flag: bool) -> bool:
        if get_world_size() <= 1:
            return flag
        value = torch.tensor([float(flag)])
        all_reduce(value, op='max')
        return bool(value.item())

    @staticmethod
    def _bad_terms(loss: torch.Tensor) -> List[str]:
        terms: Optional[Dict[str, torch.Tensor]] = getattr(loss, LOSS_TERMS_ATTR, None)
        if not terms:
            return []
        return [k for k, v in terms.items()
                if not bool(torch.isfinite(torch.as_tensor(v)).all())]

    def _grad_norm(self) -> float:
        grads = [p.grad for group in self.optimizer.param_groups for p in group['params']
                 if p.grad is not None]
        if not grads:
            return 0.0
        return float(torch.linalg.vector_norm(
            torch.stack([torch.linalg.vector_norm(g.detach().float()) for g in grads])))

    def _fail(self, what: str) -> None:
        raise NonFiniteTrainingError(
            f'training stopped at iteration {self._iteration() + 1}: {what}. The weights were '
            'not updated by this step and no checkpoint holds non-finite values; lower the '
            'learning rate (optim_wrapper.optimizer.lr) or tighten optim_wrapper.clip_grad, '
            'then resume (--resume auto) from the last checkpoint, or set '
            "optim_wrapper.non_finite='skip' to leave such steps out.")

    def _skip(self, what: str) -> None:
        self.skipped_in_a_row += 1
        self.skipped_total += 1
        if self.skipped_in_a_row >= self.max_skips:
            self._fail(f'{what}: {self.skipped_in_a_row} such steps in a row '
                       f'(optim_wrapper.max_skips={self.max_skips})')
        print_log(f'iteration {self._iteration() + 1}: {what}; step skipped '
                  f'({self.skipped_in_a_row} in a row, {self.skipped_total} in all, stop at '
                  f'{self.max_skips} in a row)', logger='current', level=30)
        self.zero_grad()

    def _check_loss(self, loss: torch.Tensor) -> Optional[str]:
        local_bad = not bool(torch.isfinite(loss.detach()).all())
        if not self._any_rank(local_bad):
            return None
        bad = self._bad_terms(loss) if local_bad else []
        if local_bad:
            return (f'the loss is {float(loss.detach().float().sum())}' +
                    (f' (non-finite terms: {", ".join(bad)})' if bad else ''))
        return 'the loss is non-finite on another process'

    # -- the step -------------------------------------------------------------------------
    def update_params(self, loss: torch.Tensor, step_kwargs: Optional[dict] = None,
                      zero_kwargs: Optional[dict] = None) -> None:
        amp = self.amp
        problem = self._check_loss(loss)
        # backward runs even for a bad loss: every rank takes part in the gradient all-reduce
        self.backward(self.scale_loss(loss))
        if not self.should_update():
            if problem is not None and self.non_finite == 'stop':
                self._fail(problem)
            return
        if problem is None and not amp:
            norm = self._any_rank(not math.isfinite(self._grad_norm()))
            problem = 'the gradient norm is non-finite' if norm else None
        if problem is not None:
            if self.non_finite == 'stop':
                self.zero_grad()
                self._fail(problem)
            self._skip(problem)
            return
        if amp:
            scale = self.loss_scaler.get_scale()
            self.step(**(step_kwargs or {}))
            if self.loss_scaler.get_scale() < scale:  # the scaler found inf / NaN gradients
                self.skipped_in_a_row += 1
                if self.skipped_in_a_row >= self.max_skips:
                    self._fail(f'the AMP grad scaler skipped {self.skipped_in_a_row} steps in a '
                               f'row (loss scale now {self.loss_scaler.get_scale():g})')
                print_log(f'iteration {self._iteration() + 1}: AMP grad scaler skipped the step '
                          f'(non-finite gradients at loss scale {scale:g}; it lowers the scale: '
                          'normal while the scale settles)', logger='current')
            else:
                self.skipped_in_a_row = 0
        else:
            self.step(**(step_kwargs or {}))
            self.skipped_in_a_row = 0
        self.zero_grad(**(zero_kwargs or {}))
