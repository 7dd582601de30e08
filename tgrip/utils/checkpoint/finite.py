"""Finite values: a checkpoint with NaN / inf weights or optimizer state is never written."""
from typing import Any, List

import torch

from .errors import NonFiniteCheckpointError

__all__ = ['non_finite_tensors', 'check_finite_checkpoint']


def non_finite_tensors(obj: Any, prefix: str = '') -> List[str]:
    """Names of the floating-point tensors (anywhere in nested dicts / lists) with a NaN / inf."""
    out = []
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() and obj.numel() and not bool(torch.isfinite(obj).all()):
            out.append(prefix or '<tensor>')
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out += non_finite_tensors(v, f'{prefix}.{k}' if prefix else str(k))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out += non_finite_tensors(v, f'{prefix}[{i}]')
    return out


def check_finite_checkpoint(checkpoint: dict, filename: str = '<checkpoint>') -> None:
    """Raise :class:`NonFiniteCheckpointError` when the weights or optimizer state of
    ``checkpoint`` hold a NaN / inf (names the first tensors)."""
    bad = non_finite_tensors({k: checkpoint.get(k) for k in ('state_dict', 'optimizer')
                              if isinstance(checkpoint, dict) and k in checkpoint})
    if bad:
        raise NonFiniteCheckpointError(
            f'checkpoint "{filename}" not written: {len(bad)} tensors hold NaN / inf values '
            f'(e.g. {bad[:5]}); the run diverged')
