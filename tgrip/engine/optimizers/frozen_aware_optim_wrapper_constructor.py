"""mmengine's default optimizer-wrapper constructor, with one log line for frozen parameters.

With a ``paramwise_cfg`` (stage 2's ``lr_mult`` keys) mmengine's constructor logs a warning for
every parameter tensor that has ``requires_grad=False`` (e.g. each of the ~200 tensors of the
backbone and neck that ``TGRIP(frozen_modules=...)`` keeps fixed), which buries the training
log. This constructor builds the same optimizer and param groups and logs the count once.
"""
import logging

from mmengine.logging import MMLogger, print_log
from mmengine.optim import DefaultOptimWrapperConstructor

from tgrip.registry import OPTIM_WRAPPER_CONSTRUCTORS

__all__ = ['FrozenAwareOptimWrapperConstructor']

# the text of mmengine's per-tensor warning (default_constructor.add_params)
_FROZEN_WARNING = 'is skipped since its requires_grad=False'


def _not_frozen_warning(record: logging.LogRecord) -> bool:
    """Logger filter (a callable is one): drop mmengine's per-tensor warning."""
    return _FROZEN_WARNING not in record.getMessage()


@OPTIM_WRAPPER_CONSTRUCTORS.register_module()
class FrozenAwareOptimWrapperConstructor(DefaultOptimWrapperConstructor):
    """As ``DefaultOptimWrapperConstructor`` (same arguments, groups and optimizer); frozen
    parameters are reported in one line instead of one warning each. With a ``paramwise_cfg``
    mmengine leaves them out of the param groups; without one it passes all of
    ``model.parameters()`` and AdamW skips those whose gradient is None."""

    def __call__(self, model):
        frozen = [p for p in model.parameters() if not p.requires_grad]
        logger = MMLogger.get_current_instance()
        logger.addFilter(_not_frozen_warning)
        try:
            wrapper = super().__call__(model)
        finally:
            logger.removeFilter(_not_frozen_warning)
        if frozen:
            print_log(f'optimizer: {len(frozen)} parameter tensors '
                      f'({sum(p.numel() for p in frozen):,} values) have requires_grad=False '
                      '(frozen modules) and are not trained', logger='current',
                      level=logging.INFO)
        return wrapper
