"""Activation checkpointing (mmdet's ``with_cp``) that leaves batch-norm statistics alone.

``torch.utils.checkpoint`` runs a segment's forward a second time in the backward pass. A
training-mode batch norm inside the segment would then update its running mean / variance (and
``num_batches_tracked``) twice per step, so a checkpointed model would drift from the plain one.
The recomputation therefore runs with the norms' buffers saved before and written back after
it: the same activations (training mode normalises with the batch statistics), the buffers as
after one update.
"""
from contextlib import contextmanager, nullcontext

import torch
from torch import nn
from torch.utils.checkpoint import checkpoint

__all__ = ['checkpoint_module', 'use_checkpoint']


@contextmanager
def _frozen_norm_stats(module: nn.Module):
    buffers = [b for m in module.modules() if isinstance(m, nn.modules.batchnorm._NormBase)
               for b in m.buffers()]
    saved = [b.clone() for b in buffers]
    try:
        yield
    finally:
        with torch.no_grad():
            for b, s in zip(buffers, saved):
                b.copy_(s)


def use_checkpoint(module: nn.Module, enabled: bool) -> bool:
    """Whether to checkpoint now: enabled and the module training (under ``no_grad`` a
    checkpointed segment only runs its forward, as the plain module)."""
    return bool(enabled) and module.training


def checkpoint_module(module: nn.Module, *args, **kwargs):
    """``module(*args, **kwargs)`` with its activations recomputed in the backward pass
    (non-reentrant checkpoint, RNG state preserved, batch-norm statistics updated once)."""
    return checkpoint(module, *args, use_reentrant=False,
                      context_fn=lambda: (nullcontext(), _frozen_norm_stats(module)), **kwargs)
