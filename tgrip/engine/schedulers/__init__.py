from .paramwise_one_cycle_lr import ParamwiseOneCycleLR

__all__ = ['ParamwiseOneCycleLR']
