"""``AmpOptimWrapper`` that stops (or skips) a step whose loss is not finite."""
from mmengine.optim import AmpOptimWrapper

from tgrip.registry import OPTIM_WRAPPERS

from .non_finite_guard import NonFiniteGuard

__all__ = ['FiniteAmpOptimWrapper']


@OPTIM_WRAPPERS.register_module()
class FiniteAmpOptimWrapper(NonFiniteGuard, AmpOptimWrapper):
    """mmengine's ``AmpOptimWrapper`` with the check of :class:`NonFiniteGuard`: overflowing
    gradients are the grad scaler's to skip (logged); a non-finite loss, or ``max_skips`` scaler
    skips in a row, stop the run."""

    amp = True
