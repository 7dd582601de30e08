"""weighted_row_sum: the deformable attention's gather with its own backward equals
``F.embedding_bag``'s forward and gradients: the CPU's sorted / sampled formulation and the
chunked one of other devices, with duplicate rows and rows nobody reads; each ``backward``
argument runs its own formulation."""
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


def spy_formulations(monkeypatch):
    """Record which backward formulation runs: 'sorted' or 'chunked' (with its chunk)."""
    ran = []
    sorted_grad, chunked_grads = wrs._table_grad_sorted, wrs._grads_chunked

    def sorted_spy(*args):
        ran.append('sorted')
        return sorted_grad(*args)

    def chunked_spy(*args):
        ran.append(('chunked', args[-1]))
        return chunked_grads(*args)
    monkeypatch.setattr(wrs, '_table_grad_sorted', sorted_spy)
    monkeypatch.setattr(wrs, '_grads_chunked', chunked_spy)
    return ran


# auto: the CPU path (sort + embedding_bag, sampled_addmm); chunked in one chunk / many (64
# elements: 1 bag each), the path of other devices and half precision
@pytest.mark.parametrize('backward,chunk', [('auto', 1 << 22), ('chunked', 1 << 22),
                                            ('chunked', 64)])
@pytest.mark.parametrize('index_dtype', [torch.int32, torch.int64])
def test_matches_embedding_bag_forward_and_gradients(monkeypatch, backward, chunk, index_dtype):
    ran = spy_formulations(monkeypatch)
    table, index, weights, grad = case(index_dtype=index_dtype)
    index[index == 7] = 8  # row 7 is read by no tap: its gradient is zero
    out = weighted_row_sum(table, index, weights, backward, chunk)
    ref = F.embedding_bag(index, table, mode='sum', per_sample_weights=weights)
    assert out.grad_fn is not None and 'WeightedRowSum' in type(out.grad_fn).__name__
    assert torch.equal(out, ref)
    got = torch.autograd.grad(out, (table, weights), grad)
    want = torch.autograd.grad(ref, (table, weights), grad)
    assert ran == (['sorted'] if backward == 'auto' else [('chunked', chunk)])
    for g, w in zip(got, want):
        assert torch.allclose(g, w, rtol=0, atol=1e-12)
    # by hand: row r collects sum of w * grad over its taps; weight (n, t) gets <table row, grad>
    by_hand = torch.zeros_like(table).index_add_(
        0, index.reshape(-1).long(), (weights[..., None] * grad[:, None]).reshape(-1, 5))
    assert torch.allclose(got[0], by_hand, atol=1e-12)
    assert not got[0][7].any() and got[0][8].abs().sum() > 0


def test_sorted_path_float32(monkeypatch):
    """float32 (the dtype training uses) through the CPU path against the chunked one."""
    ran = spy_formulations(monkeypatch)
    table, index, weights, grad = case(rows=300, dims=32, bags=2000, taps=16,
                                       dtype=torch.float32)
    grads = {}
    for backward in ('auto', 'chunked'):
        out = weighted_row_sum(table, index, weights, backward)
        grads[backward] = torch.autograd.grad(out, (table, weights), grad)
    assert ran == ['sorted', ('chunked', wrs.CHUNK_ELEMENTS)]
    for a, b in zip(grads['auto'], grads['chunked']):
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-5)


def test_auto_takes_the_chunked_formulation_in_half_precision(monkeypatch):
    """sampled_addmm takes no bfloat16 on the CPU: 'auto' runs the chunked backward there."""
    ran = spy_formulations(monkeypatch)
    table, index, weights, grad = case(dtype=torch.bfloat16)
    out = weighted_row_sum(table, index, weights)
    torch.autograd.grad(out, (table, weights), grad)
    assert ran == [('chunked', wrs.CHUNK_ELEMENTS)]


def test_gradcheck_and_partial_gradients(monkeypatch):
    table, index, weights, _ = case(rows=6, dims=3, bags=5, taps=4)
    for backward in ('auto', 'chunked'):
        assert torch.autograd.gradcheck(
            lambda t, w, b=backward: WeightedRowSum.apply(t, index, w, b, 8), (table, weights))
    # only the weights need a gradient (frozen values): no table gradient is built
    frozen = table.detach()
    out = weighted_row_sum(frozen, index, weights)
    (gw, ) = torch.autograd.grad(out.sum(), (weights, ))
    assert torch.allclose(gw, frozen[index.long()].sum(-1))
    # the benchmark's baseline: F.embedding_bag's own backward, same values, ours never runs
    ran = spy_formulations(monkeypatch)
    out = weighted_row_sum(table, index, weights, 'builtin')
    assert 'EmbeddingBag' in type(out.grad_fn).__name__
    builtin = torch.autograd.grad(out.sum(), (table, weights))
    ours = torch.autograd.grad(weighted_row_sum(table, index, weights).sum(), (table, weights))
    assert ran == ['sorted']
    for a, b in zip(builtin, ours):
        assert torch.allclose(a, b, rtol=0, atol=1e-12)
    # no gradient recorded (no_grad): the same forward values, no autograd node
    with torch.no_grad():
        plain = weighted_row_sum(table, index, weights)
        assert plain.grad_fn is None and torch.equal(plain, out)
    with pytest.raises(ValueError, match='gather backward'):
        weighted_row_sum(table, index, weights, 'sorted')
