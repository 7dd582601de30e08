"""``OptimWrapper`` that stops (or skips) a step whose loss or gradients are not finite."""
from mmengine.optim import OptimWrapper

from tgrip.registry import OPTIM_WRAPPERS

from .non_finite_guard import NonFiniteGuard

__all__ = ['FiniteOptimWrapper']


@OPTIM_WRAPPERS.register_module()
class FiniteOptimWrapper(NonFiniteGuard, OptimWrapper):
    """mmengine's ``OptimWrapper`` with the check of :class:`NonFiniteGuard` (arguments
    ``non_finite='stop'|'skip'``, ``max_skips=10`` beside ``OptimWrapper``'s)."""
