"""weighted_row_sum: the deformable attention's gather with its own (sort-free) backward equals
``F.embedding_bag``'s forward and gradients, in chunks and with duplicate rows."""
import pytest
import torch
import torch.nn.functional as F

import tgrip.models.layers.weighted_row_sum as wrs
from tgrip.models.layers.weighted_row_sum import WeightedRowSum, weighted_row_sum


def case(rows=50, dims=5, bags=300, taps=7, dtype=torch.float64, index_dtype=torch.int32):
    gen = torch.Generator().manual_seed(0)
    table = torch.randn(rows, dims, dtype=dtype, generator=gen, requires_grad=True)
    # few rows, many taps: every row is hit many times (the duplicates a sort would group)
    index = torch.randint(0, rows, (bags, taps), generator=gen).to(index_dtype)
    weights = torch.randn(bags, taps, dtype=dtype, generator=gen, requires_grad=True)
    grad = torch.randn(bags, dims, dtype=dtype, generator=gen)
    return table, index, weights, grad


@pytest.mark.parametrize('chunk', [1 << 22, 64])  # one chunk / many (64 elements: 1 bag each)
@pytest.mark.parametrize('index_dtype', [torch.int32, torch.int64])
def test_matches_embedding_bag_forward_and_gradients(monkeypatch, chunk, index_dtype):
    monkeypatch.setattr(wrs, '_CHUNK_ELEMENTS', chunk)
    table, index, weights, grad = case(index_dtype=index_dtype)
    out = weighted_row_sum(table, index, weights)
    ref = F.embedding_bag(index, table, mode='sum', per_sample_weights=weights)
    assert out.grad_fn is not None and 'WeightedRowSum' in type(out.grad_fn).__name__
    assert torch.equal(out, ref)
    got = torch.autograd.grad(out, (table, weights), grad)
    want = torch.autograd.grad(ref, (table, weights), grad)
    for g, w in zip(got, want):
        assert torch.allclose(g, w, rtol=0, atol=1e-12)
    # by hand: row r collects sum of w * grad over its taps; weight (n, t) gets <table row, grad>
    by_hand = torch.zeros_like(table).index_add_(
        0, index.reshape(-1).long(), (weights[..., None] * grad[:, None]).reshape(-1, 5))
    assert torch.allclose(got[0], by_hand, atol=1e-12)


def test_gradcheck_and_partial_gradients():
    table, index, weights, _ = case(rows=6, dims=3, bags=5, taps=4)
    assert torch.autograd.gradcheck(WeightedRowSum.apply, (table, index, weights))
    # only the weights need a gradient (frozen values): no table gradient is built
    frozen = table.detach()
    out = weighted_row_sum(frozen, index, weights)
    (gw, ) = torch.autograd.grad(out.sum(), (weights, ))
    assert torch.allclose(gw, frozen[index.long()].sum(-1))
    # the benchmark's baseline: F.embedding_bag's own backward, same values
    with wrs.builtin_backward():
        out = weighted_row_sum(table, index, weights)
        assert 'EmbeddingBag' in type(out.grad_fn).__name__
    assert not wrs._BUILTIN
    # no gradient needed: the plain gather, no autograd node
    with torch.no_grad():
        assert weighted_row_sum(table, index, weights).grad_fn is None
