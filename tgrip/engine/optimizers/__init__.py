from .finite_amp_optim_wrapper import FiniteAmpOptimWrapper
from .finite_optim_wrapper import FiniteOptimWrapper
from .frozen_aware_optim_wrapper_constructor import FrozenAwareOptimWrapperConstructor
from .non_finite_guard import NonFiniteTrainingError

__all__ = ['FrozenAwareOptimWrapperConstructor', 'FiniteOptimWrapper', 'FiniteAmpOptimWrapper',
           'NonFiniteTrainingError']
