"""OneCycle learning-rate schedule that keeps the per-group ratios of ``paramwise_cfg``.

mmengine's ``OneCycleLR`` gives every parameter group the same peak ``eta_max`` when it is a
number, so an ``optim_wrapper.paramwise_cfg`` ``lr_mult`` (e.g. a fresh head at 10x the
fine-tuned trunk) is lost at the first step; a list would have to name every group, and the
default constructor makes one group per parameter tensor.
"""
from mmengine.optim import OneCycleLR
from mmengine.optim.optimizer import OptimWrapper

from tgrip.registry import PARAM_SCHEDULERS

__all__ = ['ParamwiseOneCycleLR']


@PARAM_SCHEDULERS.register_module()
class ParamwiseOneCycleLR(OneCycleLR):
    """``OneCycleLR`` whose peak for a parameter group is ``eta_max * group_lr / base_lr``.

    ``base_lr`` is the optimizer's ``lr`` (``optim_wrapper.optimizer.lr``) and ``group_lr`` the
    group's learning rate when the schedule is built, i.e. ``base_lr * lr_mult`` of the
    ``paramwise_cfg`` key that matched the group. The whole cycle (start ``peak / div_factor``,
    end ``start / final_div_factor``) is scaled alike. Takes the arguments of ``OneCycleLR``.
    """

    def __init__(self, optimizer, eta_max, *args, **kwargs):
        inner = optimizer.optimizer if isinstance(optimizer, OptimWrapper) else optimizer
        base = inner.defaults.get('lr')
        if not base:
            raise ValueError('ParamwiseOneCycleLR needs the optimizer lr '
                             '(optim_wrapper.optimizer.lr) to be a positive number')
        if isinstance(eta_max, (list, tuple)):
            raise TypeError('ParamwiseOneCycleLR: eta_max is the peak of the groups at the base '
                            'lr (one number); the groups follow their lr_mult')
        # the wrapper's param_groups (what the parent schedules) may add a base-lr group for logging
        peaks = [eta_max * group['lr'] / base for group in optimizer.param_groups]
        super().__init__(optimizer, peaks, *args, **kwargs)
