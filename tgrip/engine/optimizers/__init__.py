from .frozen_aware_optim_wrapper_constructor import FrozenAwareOptimWrapperConstructor

__all__ = ['FrozenAwareOptimWrapperConstructor']
