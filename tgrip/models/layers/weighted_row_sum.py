"""``out[n] = sum_t weights[n, t] * table[index[n, t]]`` with a faster backward than the built-in.

The forward is ``F.embedding_bag(mode='sum', per_sample_weights=...)`` (one fused gather). Its
built-in CPU backward for the table (``aten::sort`` + ``_embedding_bag_dense_backward``) is a
large part of a demo training step (``tools/benchmark.py --gather-backward`` times the
backwards against each other). Here, on the CPU in float32 / float64:

* the table gradient sorts the flat indices once and sums the weighted output gradients of each
  row's readers with a second ``F.embedding_bag`` (one bag per table row), which runs in
  parallel, where an ``index_add_`` of the (bags x taps, D) products runs on one thread;
* the weight gradient ``<table[index[n, t]], grad_out[n]>`` is a sampled dense-dense product,
  ``torch.sparse.sampled_addmm`` on the CSR pattern that ``index`` already is (row n holds the
  columns ``index[n]``), instead of gathering the rows for a batched dot product.

Other devices and dtypes (``sampled_addmm`` takes no bfloat16 / float16 on the CPU) keep the
chunked ``index_add_`` / gather + ``bmm`` formulation, in chunks of bags so that the
(bags, taps, D) intermediate stays small at the paper's grid. Used by
:func:`tgrip.models.layers.gather_pixels`.
"""
import contextlib
import warnings

import torch
import torch.nn.functional as F
from torch.autograd.function import once_differentiable

__all__ = ['weighted_row_sum', 'WeightedRowSum', 'builtin_backward', 'chunked_backward']

# elements of one chunk's (bags, taps, D) intermediate: 4 M float32 = 16 MB
_CHUNK_ELEMENTS = 1 << 22
_BUILTIN = False  # True inside ``builtin_backward()``
_SORTED = True  # False inside ``chunked_backward()``: the chunked formulation on the CPU too
_SPARSE_DTYPES = (torch.float32, torch.float64)  # what sampled_addmm takes on the CPU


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
        grad_out = grad_out.contiguous()
        if _SORTED and grad_out.device.type == 'cpu' and grad_out.dtype in _SPARSE_DTYPES:
            grad_table = (_table_grad_sorted(index, weights, grad_out, table.shape[0])
                          if need_table else None)
            grad_weights = _weight_grad_sampled(table, index, grad_out) if need_weights else None
        else:
            grad_table, grad_weights = _grads_chunked(table, index, weights, grad_out,
                                                      need_table, need_weights)
        return grad_table, None, grad_weights


def _table_grad_sorted(index, weights, grad_out, rows):
    """(R, D) table gradient: row r sums ``weights[n, t] * grad_out[n]`` over the taps (n, t)
    that read it. The sorted flat indices give each row its run of readers; one embedding_bag
    with these runs as bags sums them (an empty run gives a zero row)."""
    taps = index.shape[1]
    sorted_rows, order = torch.sort(index.reshape(-1))
    counts = torch.bincount(sorted_rows, minlength=rows)
    starts = counts.cumsum(0) - counts  # (R,) int64: where each row's run begins
    readers = torch.div(order, taps, rounding_mode='floor')  # the bag n of each sorted tap
    return F.embedding_bag(readers, grad_out, starts, mode='sum',
                           per_sample_weights=weights.reshape(-1).index_select(0, order))


def _weight_grad_sampled(table, index, grad_out):
    """(N, T) weight gradient ``<table[index[n, t]], grad_out[n]>``: the entries of
    ``grad_out @ table.T`` at the (n, index[n, t]) of a CSR pattern (duplicates allowed)."""
    bags, taps = index.shape
    cols = index.reshape(-1)
    crow = torch.arange(0, bags * taps + 1, taps, dtype=cols.dtype, device=cols.device)
    # zeros, not the weights: sampled_addmm with beta=0 still propagates NaN from the values
    values = torch.zeros(cols.numel(), dtype=grad_out.dtype, device=grad_out.device)
    with warnings.catch_warnings():  # some torch versions call sparse CSR beta
        warnings.simplefilter('ignore', UserWarning)
        pattern = torch.sparse_csr_tensor(crow, cols, values, (bags, table.shape[0]),
                                          check_invariants=False)
        out = torch.sparse.sampled_addmm(pattern, grad_out, table.t(), beta=0.0)
    return out.values().view(bags, taps)


def _grads_chunked(table, index, weights, grad_out, need_table, need_weights):
    """Both gradients by ``index_add_`` and a row gather + ``bmm``, in chunks of bags."""
    bags, taps = index.shape
    dims = table.shape[1]
    grad_table = torch.zeros_like(table) if need_table else None
    grad_weights = torch.empty_like(weights) if need_weights else None
    step = max(1, _CHUNK_ELEMENTS // max(1, taps * dims))
    for start in range(0, bags, step):
        stop = min(bags, start + step)
        g = grad_out[start:stop]  # (c, D)
        # int64 indices: index_add_ is slower with int32 ones on the CPU
        rows = index[start:stop].reshape(-1).long()  # (c taps,)
        if need_table:
            src = weights[start:stop, :, None] * g[:, None, :]  # (c, taps, D)
            grad_table.index_add_(0, rows, src.view(-1, dims))
        if need_weights:
            picked = table.index_select(0, rows).view(stop - start, taps, dims)
            grad_weights[start:stop] = torch.bmm(picked, g[:, :, None]).squeeze(-1)
    return grad_table, grad_weights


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


@contextlib.contextmanager
def chunked_backward():
    """Within this context the CPU runs the chunked ``index_add_`` / gather + ``bmm`` backward
    of other devices (``tools/benchmark.py --gather-backward`` times it beside the default)."""
    global _SORTED
    previous, _SORTED = _SORTED, False
    try:
        yield
    finally:
        _SORTED = previous
