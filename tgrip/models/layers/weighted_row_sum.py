"""``out[n] = sum_t weights[n, t] * table[index[n, t]]`` with a faster backward than the built-in.

The forward is ``F.embedding_bag(mode='sum', per_sample_weights=...)`` (one fused gather). Its
built-in CPU backward for the table (``aten::sort`` + ``_embedding_bag_dense_backward``) is a
large part of a demo training step (``tools/benchmark.py --gather-backward`` times the
backwards against each other). The backward is chosen by the ``backward`` argument
(:data:`GATHER_BACKWARDS`):

* ``'auto'`` (default): on the CPU in float32 / float64 the sorted formulation, elsewhere the
  chunked one;
* sorted: the table gradient sorts the flat indices once and sums the weighted output
  gradients of each row's readers with a second ``F.embedding_bag`` (one bag per table row),
  which runs in parallel, where an ``index_add_`` of the (bags x taps, D) products runs on one
  thread; the weight gradient ``<table[index[n, t]], grad_out[n]>`` is a sampled dense-dense
  product, ``torch.sparse.sampled_addmm`` on the CSR pattern that ``index`` already is (row n
  holds the columns ``index[n]``), instead of gathering the rows for a batched dot product;
* ``'chunked'``: ``index_add_`` / row gather + ``bmm``, in chunks of bags of at most
  ``chunk_elements`` (bags, taps, D) elements, so the intermediate stays small at the paper's
  grid (the formulation of other devices and of half precision: ``sampled_addmm`` takes no
  bfloat16 / float16 on the CPU);
* ``'builtin'``: plain ``F.embedding_bag`` with its own backward (the benchmark's baseline).

Used by :func:`tgrip.models.layers.ms_deform_attn_gather.gather_pixels`.
"""
import warnings

import torch
import torch.nn.functional as F
from torch.autograd.function import once_differentiable

__all__ = ['weighted_row_sum', 'WeightedRowSum', 'GATHER_BACKWARDS', 'CHUNK_ELEMENTS',
           'check_backward']

GATHER_BACKWARDS = ('auto', 'chunked', 'builtin')
# elements of one chunk's (bags, taps, D) intermediate of the chunked backward: 16 MB in float32
CHUNK_ELEMENTS = 1 << 22
_SPARSE_DTYPES = (torch.float32, torch.float64)  # what sampled_addmm takes on the CPU


def check_backward(backward: str) -> str:
    """``backward`` if it is one of :data:`GATHER_BACKWARDS`, else ValueError."""
    if backward not in GATHER_BACKWARDS:
        raise ValueError(f'gather backward must be one of {GATHER_BACKWARDS}, got {backward!r}')
    return backward


class WeightedRowSum(torch.autograd.Function):
    """Autograd function of :func:`weighted_row_sum` (first-order gradients only); ``backward``
    ``'auto'`` or ``'chunked'``, ``chunk_elements`` as there."""

    @staticmethod
    def forward(ctx, table, index, weights, backward='auto', chunk_elements=CHUNK_ELEMENTS):
        ctx.save_for_backward(table, index, weights)
        ctx.backward_mode, ctx.chunk_elements = backward, chunk_elements
        return F.embedding_bag(index, table, mode='sum', per_sample_weights=weights)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out):
        table, index, weights = ctx.saved_tensors
        need_table, _, need_weights = ctx.needs_input_grad[:3]
        grad_out = grad_out.contiguous()
        if (ctx.backward_mode == 'auto' and grad_out.device.type == 'cpu'
                and grad_out.dtype in _SPARSE_DTYPES):
            grad_table = (_table_grad_sorted(index, weights, grad_out, table.shape[0])
                          if need_table else None)
            grad_weights = _weight_grad_sampled(table, index, grad_out) if need_weights else None
        else:
            grad_table, grad_weights = _grads_chunked(table, index, weights, grad_out,
                                                      need_table, need_weights,
                                                      ctx.chunk_elements)
        return grad_table, None, grad_weights, None, None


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


def _grads_chunked(table, index, weights, grad_out, need_table, need_weights,
                   chunk_elements=CHUNK_ELEMENTS):
    """Both gradients by ``index_add_`` and a row gather + ``bmm``, in chunks of bags of at
    most ``chunk_elements`` (bags, taps, D) elements (at least one bag)."""
    bags, taps = index.shape
    dims = table.shape[1]
    grad_table = torch.zeros_like(table) if need_table else None
    grad_weights = torch.empty_like(weights) if need_weights else None
    step = max(1, chunk_elements // max(1, taps * dims))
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


def weighted_row_sum(table: torch.Tensor, index: torch.Tensor, weights: torch.Tensor,
                     backward: str = 'auto',
                     chunk_elements: int = CHUNK_ELEMENTS) -> torch.Tensor:
    """Weighted sums of table rows.

    Args:
        table (Tensor): (R, D) rows.
        index (Tensor): (N, T) int32 / int64 row indices in [0, R).
        weights (Tensor): (N, T) weights, the dtype of ``table``.
        backward (str): the gradient's formulation, one of :data:`GATHER_BACKWARDS` (see the
            module docstring); the forward is the same ``F.embedding_bag`` for all.
        chunk_elements (int): ``'chunked'`` backward: (bags, taps, D) elements per chunk.

    Returns:
        Tensor: (N, D), ``out[n] = sum_t weights[n, t] * table[index[n, t]]``; gradients flow
        to ``table`` and ``weights`` (not twice differentiable).
    """
    if check_backward(backward) != 'builtin' and (table.requires_grad or weights.requires_grad):
        # without autograd recording (no_grad) the function only runs its forward
        return WeightedRowSum.apply(table, index, weights, backward, chunk_elements)
    return F.embedding_bag(index, table, mode='sum', per_sample_weights=weights)
