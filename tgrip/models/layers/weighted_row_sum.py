"""``out[n] = sum_t weights[n, t] * table[index[n, t]]`` with a backward that does not sort.

The forward is ``F.embedding_bag(mode='sum', per_sample_weights=...)`` (one fused gather). Its
built-in CPU backward for the table sorts the indices to group duplicates (``aten::sort`` +
``_embedding_bag_dense_backward``: 37 % of the self time in one torch.profiler run of a demo
training step on a 2-core Intel Xeon; ``tools/benchmark.py --gather-backward`` times both).
Here the table gradient is one ``index_add_`` of the weighted output gradients (duplicates
simply accumulate) and the weight gradient one gather and row-wise dot product, both in chunks
of bags so that the (bags, taps, D) intermediate stays small at the paper's grid. Used by
:func:`tgrip.models.layers.gather_pixels`.
"""
import contextlib

import torch
import torch.nn.functional as F
from torch.autograd.function import once_differentiable

__all__ = ['weighted_row_sum', 'WeightedRowSum', 'builtin_backward']

# elements of one chunk's (bags, taps, D) intermediate: 4 M float32 = 16 MB
_CHUNK_ELEMENTS = 1 << 22
_BUILTIN = False  # True inside ``builtin_backward()``


class WeightedRowSum(torch.autograd.Function):
    """Autograd function of :func:`weighted_row_sum` (first-order gradients only)."""

    @staticmethod
    def forward(ctx, table, index, weights):
        ctx.save_for_backward(table, index, weights)
        return F.embedding_bag(index, table, mode='sum', per_sample_weights=weights)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out):
        table, index, weights = ctx.saved_tensors
        need_table, _, need_weights = ctx.needs_input_grad
        bags, taps = index.shape
        dims = table.shape[1]
        grad_out = grad_out.contiguous()
        grad_table = torch.zeros_like(table) if need_table else None
        grad_weights = torch.empty_like(weights) if need_weights else None
        step = max(1, _CHUNK_ELEMENTS // max(1, taps * dims))
        for start in range(0, bags, step):
            stop = min(bags, start + step)
            g = grad_out[start:stop]  # (c, D)
            # int64: index_add_ with int32 indices took 3.5x as long (one micro-timing on the
            # Xeon, torch 2.14)
            rows = index[start:stop].reshape(-1).long()  # (c taps,)
            if need_table:
                src = weights[start:stop, :, None] * g[:, None, :]  # (c, taps, D)
                grad_table.index_add_(0, rows, src.view(-1, dims))
            if need_weights:
                picked = table.index_select(0, rows).view(stop - start, taps, dims)
                grad_weights[start:stop] = torch.bmm(picked, g[:, :, None]).squeeze(-1)
        return grad_table, None, grad_weights


def weighted_row_sum(table: torch.Tensor, index: torch.Tensor,
                     weights: torch.Tensor) -> torch.Tensor:
    """Weighted sums of table rows.

    Args:
        table (Tensor): (R, D) rows.
        index (Tensor): (N, T) int32 / int64 row indices in [0, R).
        weights (Tensor): (N, T) weights, the dtype of ``table``.

    Returns:
        Tensor: (N, D), ``out[n] = sum_t weights[n, t] * table[index[n, t]]``; gradients flow
        to ``table`` and ``weights`` (not twice differentiable).
    """
    if not _BUILTIN and torch.is_grad_enabled() and (table.requires_grad or
                                                     weights.requires_grad):
        return WeightedRowSum.apply(table, index, weights)
    return F.embedding_bag(index, table, mode='sum', per_sample_weights=weights)


@contextlib.contextmanager
def builtin_backward():
    """Within this context :func:`weighted_row_sum` is plain ``F.embedding_bag`` with its own
    (sorting) backward: the baseline of ``tools/benchmark.py --gather-backward``."""
    global _BUILTIN
    previous, _BUILTIN = _BUILTIN, True
    try:
        yield
    finally:
        _BUILTIN = previous
