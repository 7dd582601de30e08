"""Reading the training targets of a batch from its data samples (used by the heads' ``loss``)."""
from typing import Sequence

import torch
from torch import Tensor

__all__ = ['check_target_keys', 'stack_target']


def check_target_keys(data_samples: Sequence, keys: Sequence[str], owner: str,
                      hint: str) -> None:
    """Raise a KeyError naming the keys some sample lacks, the head (``owner``) and ``hint``
    (which transform writes them)."""
    if not data_samples:
        raise ValueError(f'{owner}.loss needs the data samples with the targets')
    absent = [k for k in keys if any(k not in s for s in data_samples)]
    if absent:
        raise KeyError(f'{owner}.loss needs {list(keys)} in every data sample; missing '
                       f'{absent}. {hint}')


def stack_target(data_samples: Sequence, key: str, device: torch.device) -> Tensor:
    """Stack one per-sample target field into a (B, ...) tensor on ``device``."""
    return torch.stack([torch.as_tensor(s.get(key)) for s in data_samples]).to(device)
