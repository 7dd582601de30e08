"""Multi-scale deformable attention: the pure-PyTorch core against a slow hand-written loop
(bilinear interpolation per sample point), gradients, the implementations of
``ms_deform_attn(impl=...)`` and the MSDeformAttn / MSDeformAttn3D modules (their mode
arguments: test_ms_deform_attn_modes.py)."""
import copy
import importlib
import math
import types

import pytest
import torch

from tgrip.models.layers import (MSDeformAttn, MSDeformAttn3D, ms_deform_attn,
                                 ms_deform_attn_pytorch)
from tgrip.registry import MODELS

# The package re-exports the function ``ms_deform_attn``, which shadows the submodule's name.
msda_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn')  # the module class
fn_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn_function')
gather_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn_gather')
ref_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn_reference')

SHAPES = [(3, 4), (2, 3)]  # (H, W) per level; non-square on purpose


def bilinear_zeros(img, x, y):
    """Sample img (D, H, W) at normalised (x, y) (align_corners=False, zeros outside)."""
    _, h, w = img.shape
    px = x * w - 0.5
    py = y * h - 0.5
    x0 = torch.floor(px).detach()
    y0 = torch.floor(py).detach()
    fx, fy = px - x0, py - y0
    out = img.new_zeros(img.shape[0])
    for dx, wx in ((0, 1 - fx), (1, fx)):
        for dy, wy in ((0, 1 - fy), (1, fy)):
            xi, yi = int(x0) + dx, int(y0) + dy
            if 0 <= xi < w and 0 <= yi < h:
                out = out + wx * wy * img[:, yi, xi]
    return out


def loop_reference(value, shapes, locs, weights):
    """Explicit loop over batch, query, head, level and point."""
    bs, _, heads, dims = value.shape
    _, nq, _, nl, npts, _ = locs.shape
    starts = [0]
    for h, w in shapes:
        starts.append(starts[-1] + h * w)
    out = value.new_zeros(bs, nq, heads * dims)
    rows = []
    for b in range(bs):
        for q in range(nq):
            head_out = []
            for m in range(heads):
                acc = value.new_zeros(dims)
                for lvl, (h, w) in enumerate(shapes):
                    img = value[b, starts[lvl]:starts[lvl + 1], m].t().reshape(dims, h, w)
                    for p in range(npts):
                        x, y = locs[b, q, m, lvl, p]
                        acc = acc + weights[b, q, m, lvl, p] * bilinear_zeros(img, x, y)
                head_out.append(acc)
            rows.append(torch.cat(head_out))
    return torch.stack(rows).view_as(out)


def random_inputs(bs=2, nq=3, heads=2, dims=3, npts=2, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    num_value = sum(h * w for h, w in SHAPES)
    value = torch.randn(bs, num_value, heads, dims, generator=g, dtype=dtype)
    # Some locations fall outside [0, 1] to exercise the zero padding.
    locs = torch.rand(bs, nq, heads, len(SHAPES), npts, 2, generator=g, dtype=dtype) * 1.3 - 0.15
    weights = torch.rand(bs, nq, heads, len(SHAPES) * npts, generator=g, dtype=dtype)
    weights = weights.softmax(-1).view(bs, nq, heads, len(SHAPES), npts)
    return value, locs, weights


def test_matches_loop_reference_values():
    value, locs, weights = random_inputs()
    out = ms_deform_attn(value, torch.tensor(SHAPES), locs, weights)
    ref = loop_reference(value, SHAPES, locs, weights)
    assert out.shape == (2, 3, 2 * 3)
    torch.testing.assert_close(out, ref, atol=1e-10, rtol=1e-10)
    # float32 too, within 1e-5
    out32 = ms_deform_attn(value.float(), SHAPES, locs.float(), weights.float())
    assert out32.dtype == torch.float32
    torch.testing.assert_close(out32, ref.float(), atol=1e-5, rtol=1e-5)


def test_gradients_match_loop_reference():
    value, locs, weights = random_inputs(seed=1)
    grad_out = torch.randn(2, 3, 6, dtype=torch.float64)
    grads = []
    for fn in (lambda *a: ms_deform_attn(a[0], SHAPES, a[1], a[2]),
               lambda *a: loop_reference(a[0], SHAPES, a[1], a[2])):
        inputs = [t.clone().requires_grad_() for t in (value, locs, weights)]
        (fn(*inputs) * grad_out).sum().backward()
        grads.append([t.grad for t in inputs])
    for ours, ref in zip(*grads):
        torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-5)
        assert ours.abs().sum() > 0


def test_gradcheck_pure_function():
    value, locs, weights = random_inputs(bs=1, nq=2, heads=2, dims=2, seed=2)
    inputs = tuple(t.clone().requires_grad_() for t in (value, locs, weights))
    assert torch.autograd.gradcheck(
        lambda v, loc, w: ms_deform_attn_pytorch(v, SHAPES, loc, w), inputs, eps=1e-6,
        atol=1e-5)


def test_cell_centre_convention():
    """((col + 0.5) / W, (row + 0.5) / H) reads exactly cell (row, col); outside reads 0."""
    h, w = 3, 5
    value = torch.zeros(1, h * w, 1, 1)
    value[0, 1 * w + 3] = 7.0  # row 1, col 3
    locs = torch.tensor([[(3 + 0.5) / w, (1 + 0.5) / h], [(1 + 0.5) / w, (3 + 0.5) / h],
                         [1.5, 0.5]]).view(1, 3, 1, 1, 1, 2)
    out = ms_deform_attn(value, [(h, w)], locs, torch.ones(1, 3, 1, 1, 1))
    assert out.flatten().tolist() == [7.0, 0.0, 0.0]


def test_cpu_never_dispatches_to_mmcv(monkeypatch):
    class Boom:
        @staticmethod
        def apply(*args):
            raise AssertionError('mmcv kernel must not be used for CPU tensors')

    monkeypatch.setattr(fn_mod, 'mmcv_kernel', lambda: Boom)
    value, locs, weights = random_inputs()
    torch.testing.assert_close(ms_deform_attn(value, SHAPES, locs, weights),
                               ms_deform_attn_pytorch(value, SHAPES, locs, weights))
    attn = MSDeformAttn(embed_dims=4, num_heads=2, num_levels=2, num_points=2).double()
    attn(torch.randn(1, 3, 4, dtype=torch.float64), torch.rand(1, 3, 2, dtype=torch.float64),
         torch.randn(1, 18, 4, dtype=torch.float64), SHAPES)
    # 'auto' picks the kernel for CUDA tensors only, and only where it imports
    cuda_like = types.SimpleNamespace(is_cuda=True)
    assert fn_mod.resolve_impl('auto', cuda_like) == 'mmcv'
    assert fn_mod.resolve_impl('auto', value) == 'gather'
    with pytest.raises(ValueError, match='CUDA tensors only'):
        ms_deform_attn(value, SHAPES, locs, weights, impl='mmcv')
    monkeypatch.setattr(fn_mod, 'mmcv_kernel', lambda: None)
    assert fn_mod.resolve_impl('auto', cuda_like) == 'gather'
    with pytest.raises(ImportError, match='mmcv-lite'):
        MSDeformAttn(embed_dims=4, num_heads=2, impl='mmcv')


def test_bf16_values_keep_float32_locations():
    """Mixed precision: bf16 values with float32 locations compute in float32 (locations are
    not rounded to bf16)."""
    value, locs, weights = random_inputs(dtype=torch.float32)
    out = ms_deform_attn(value.bfloat16(), SHAPES, locs, weights)
    assert out.dtype == torch.float32
    ref = ms_deform_attn(value.bfloat16().float(), SHAPES, locs, weights)
    torch.testing.assert_close(out, ref, atol=1e-6, rtol=1e-6)


def test_module_init():
    attn = MSDeformAttn(embed_dims=8, num_heads=4, num_levels=2, num_points=3)
    bias = attn.sampling_offsets.bias.view(4, 2, 3, 2)
    assert torch.all(attn.sampling_offsets.weight == 0)
    assert torch.all(attn.attention_weights.weight == 0)
    assert torch.all(attn.attention_weights.bias == 0)
    for m in range(4):
        theta = 2 * math.pi * m / 4
        d = torch.tensor([math.cos(theta), math.sin(theta)])
        d = d / d.abs().max()
        for p in range(3):
            torch.testing.assert_close(bias[m, 1, p], d * (p + 1))
    assert isinstance(MODELS.build(dict(type='MSDeformAttn', embed_dims=8, num_heads=2)),
                      MSDeformAttn)


def _randomise(module, seed):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g, dtype=p.dtype) * 0.3)


def _compare_with_loop(monkeypatch, module, args, kwargs=None):
    """Module output and gradients (inputs and parameters) on its default path (the gather on
    the CPU) vs a copy with impl='reference' whose sampling is the loop."""
    kwargs = kwargs or {}
    results = []
    looped = []

    def loop(v, s, loc, w, step=64, impl=None):
        looped.append(impl)
        return loop_reference(v, s, loc, w)
    monkeypatch.setattr(msda_mod, 'ms_deform_attn', loop)
    twin = copy.deepcopy(module)
    twin.impl = 'reference'
    for form in (module, twin):
        inputs = [a.clone().requires_grad_() if a.is_floating_point() else a for a in args]
        out = form(*inputs[:3], SHAPES, *inputs[3:], **kwargs)
        g = torch.Generator().manual_seed(5)
        (out * torch.randn(out.shape, generator=g, dtype=out.dtype)).sum().backward()
        grads = [a.grad for a in inputs if a.is_floating_point()]
        grads += [p.grad.clone() for p in form.parameters()]
        results.append((out.detach(), grads))
    assert looped == ['reference']  # the default path did not loop, the twin did
    (out_a, grads_a), (out_b, grads_b) = results
    torch.testing.assert_close(out_a, out_b, atol=1e-5, rtol=1e-5)
    for a, b in zip(grads_a, grads_b):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_module_matches_loop_reference(monkeypatch):
    attn = MSDeformAttn(embed_dims=4, num_heads=2, num_levels=2, num_points=2,
                        query_dims=6).double()
    _randomise(attn, 3)
    g = torch.Generator().manual_seed(4)
    num_value = sum(h * w for h, w in SHAPES)
    query = torch.randn(1, 3, 6, generator=g, dtype=torch.float64)
    ref = torch.rand(1, 3, 2, 2, generator=g, dtype=torch.float64)  # per level
    value = torch.randn(1, num_value, 4, generator=g, dtype=torch.float64)
    _compare_with_loop(monkeypatch, attn, [query, ref, value])


def test_module_3d_matches_loop_reference(monkeypatch):
    attn = MSDeformAttn3D(embed_dims=4, num_heads=2, num_levels=2, num_z_anchors=3,
                          points_per_anchor=2, output_proj=True).double()
    _randomise(attn, 6)
    g = torch.Generator().manual_seed(7)
    num_value = sum(h * w for h, w in SHAPES)
    query = torch.randn(2, 3, 4, generator=g, dtype=torch.float64)
    ref = torch.rand(2, 3, 3, 2, generator=g, dtype=torch.float64)  # per anchor
    value = torch.randn(2, num_value, 4, generator=g, dtype=torch.float64)
    mask = torch.rand(2, 3, 3, generator=g) > 0.3
    mask[:, :, 0] = True
    _compare_with_loop(monkeypatch, attn, [query, ref, value, mask])


def test_3d_points_follow_their_anchor_and_mask():
    """Zero offsets: anchor z samples at its own reference; masked anchors get no weight."""
    h, w = 4, 4
    attn = MSDeformAttn3D(embed_dims=2, num_heads=1, num_levels=1, num_z_anchors=2,
                          value_proj=False)
    assert attn.num_points == 2
    with torch.no_grad():
        attn.sampling_offsets.bias.zero_()
    value = torch.zeros(1, h * w, 2)
    value[0, 0 * w + 1] = 1.0  # cell (0, 1)
    value[0, 2 * w + 3] = 5.0  # cell (2, 3)
    ref = torch.tensor([[(1.5 / w, 0.5 / h), (3.5 / w, 2.5 / h)]]).view(1, 1, 2, 2)
    out = attn(torch.zeros(1, 1, 2), ref, value, [(h, w)])
    torch.testing.assert_close(out, torch.full((1, 1, 2), 3.0))  # uniform over the 2 anchors
    only_first = torch.tensor([[[True, False]]])
    out = attn(torch.zeros(1, 1, 2), ref, value, [(h, w)], point_mask=only_first)
    torch.testing.assert_close(out, torch.full((1, 1, 2), 1.0))


@pytest.mark.parametrize('dtype', [torch.float32, torch.float64])
def test_module_dtype_follows_inputs(dtype):
    attn = MSDeformAttn(embed_dims=4, num_heads=2, num_levels=1, num_points=2).to(dtype)
    out = attn(torch.randn(1, 5, 4, dtype=dtype), torch.rand(1, 5, 2, dtype=dtype),
               torch.randn(1, 12, 4, dtype=dtype), [(3, 4)])
    assert out.dtype == dtype and out.shape == (1, 5, 4)


@pytest.mark.parametrize('shapes', [[(7, 9)], [(6, 8), (6, 8)], [(6, 8), (3, 4), (6, 8)]])
def test_grid_form_equals_reference(shapes):
    """ms_deform_attn_grid (the exported form: point-major grid, plane multiply-adds) equals the
    per-level reference, and with camera_index (N maps stacked into one, each query reading its
    own) equals the reference run on each query's own map: in float64 to 1e-12, samples far
    outside and on the border included, NaN as the reference on one map and zeros with
    camera_index; gradients agree in float32."""
    from tgrip.models.layers.ms_deform_attn_grid import ms_deform_attn_grid
    gen = torch.Generator().manual_seed(0)
    bs, num_cams, num_query, heads, dims, points = 2, 3, 11, 3, 5, 4
    num_value = sum(h * w for h, w in shapes)
    value = torch.randn(bs, num_cams, num_value, heads, dims, generator=gen,
                        dtype=torch.float64)
    loc = torch.rand(bs, num_query, heads, len(shapes), points, 2, generator=gen,
                     dtype=torch.float64) * 1.6 - 0.3
    loc[0, 1, 0, 0, 0] = float('nan')
    loc[1, 2, 1, 0, 1] = torch.tensor([0.0, 1.0], dtype=torch.float64)  # on the border
    weights = torch.rand(bs, num_query, heads, len(shapes), points, generator=gen,
                         dtype=torch.float64)
    ref_loc = loc.nan_to_num(nan=-1.0)  # NaN reads zeros, as far outside
    plain = ms_deform_attn_grid(value[:, 0], shapes, loc, weights)
    ref = ref_mod.ms_deform_attn_pytorch(value[:, 0], shapes, loc, weights)
    assert plain.shape == (bs, num_query, heads * dims)
    torch.testing.assert_close(plain, ref, rtol=1e-12, atol=1e-12, equal_nan=True)
    torch.testing.assert_close(ms_deform_attn_grid(value[:, 0], shapes, ref_loc, weights),
                               ref_mod.ms_deform_attn_pytorch(value[:, 0], shapes, ref_loc,
                                                               weights), rtol=1e-12, atol=1e-12)
    cams = torch.randint(0, num_cams, (bs, num_query), generator=gen)
    stacked = ms_deform_attn_grid(value, shapes, loc, weights, camera_index=cams)
    own = value[torch.arange(bs)[:, None], cams]  # (B, Q, S, M, D): each query's map
    ref_cams = torch.stack([ref_mod.ms_deform_attn_pytorch(
        own[:, q], shapes, ref_loc[:, q:q + 1], weights[:, q:q + 1])[:, 0]
        for q in range(num_query)], 1)
    torch.testing.assert_close(stacked, ref_cams, rtol=1e-12, atol=1e-12)
    v, lo, wt = (t[:, 0].float().clone().requires_grad_() if t is value else
                 t.float().clone().requires_grad_() for t in (value, ref_loc, weights))
    ms_deform_attn_grid(v, shapes, lo, wt).square().sum().backward()
    v2, lo2, wt2 = (t.detach().clone().requires_grad_() for t in (v, lo, wt))
    ref_mod.ms_deform_attn_pytorch(v2, shapes, lo2, wt2).square().sum().backward()
    for a, b in ((v, v2), (lo, lo2), (wt, wt2)):
        torch.testing.assert_close(a.grad, b.grad, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize('shapes', [[(7, 9)], [(6, 8), (6, 8)], [(6, 8), (3, 4), (6, 8)]])
def test_gather_path_equals_reference(shapes):
    """The default path (ms_deform_attn_gather: corner weights x attention, one embedding_bag
    over a zero-bordered table) equals the per-level grid_sample reference: values in float32
    and float64, samples far outside / on the border / NaN read zeros, and the gradients of
    values, locations and weights agree."""
    gen = torch.Generator().manual_seed(3)
    bs, num_query, heads, dims, points = 2, 13, 3, 5, 4
    num_value = sum(h * w for h, w in shapes)
    value = torch.randn(bs, num_value, heads, dims, generator=gen)
    loc = torch.rand(bs, num_query, heads, len(shapes), points, 2, generator=gen) * 1.6 - 0.3
    loc[0, 0, 0, 0, 0] = torch.tensor([-5.0, 7.0])  # far outside
    loc[0, 1, 0, 0, 0] = torch.tensor([1.0, 0.0])  # the map's corner
    loc[1, 2, 1, -1, 1] = torch.tensor([0.999, 1.02])  # just outside the last row
    weights = torch.rand(bs, num_query, heads, len(shapes), points, generator=gen)
    ref = ref_mod.ms_deform_attn_pytorch(value, shapes, loc, weights)
    out = ms_deform_attn(value, shapes, loc, weights)
    assert torch.equal(out, gather_mod.ms_deform_attn_gather(value, shapes, loc, weights))
    # float32: grid_sample rounds the pixel coordinate ((x + 1) / 2 W - 0.5) differently
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)
    out64 = gather_mod.ms_deform_attn_gather(value.double(), shapes, loc.double(),
                                           weights.double())
    ref64 = ref_mod.ms_deform_attn_pytorch(value.double(), shapes, loc.double(),
                                            weights.double())
    torch.testing.assert_close(out64, ref64, rtol=1e-12, atol=1e-12)
    grads = []
    for fn in (gather_mod.ms_deform_attn_gather, ref_mod.ms_deform_attn_pytorch):
        inputs = [t.double().requires_grad_() for t in (value, loc, weights)]
        fn(inputs[0], shapes, inputs[1], inputs[2]).square().sum().backward()
        grads.append([t.grad for t in inputs])
    for ours, theirs in zip(*grads):
        torch.testing.assert_close(ours, theirs, rtol=1e-9, atol=1e-9)
        assert ours.abs().sum() > 0
    # a NaN location reads zeros (no index error), the other samples are unchanged
    nan_loc = loc.clone()
    nan_loc[0, 3, 0, 0, 0, 0] = float('nan')
    w_nan = weights.clone()
    w_nan[0, 3, 0, 0, 0] = 0.0
    torch.testing.assert_close(gather_mod.ms_deform_attn_gather(value, shapes, nan_loc, weights),
                               ref_mod.ms_deform_attn_pytorch(value, shapes, loc, w_nan),
                               rtol=1e-5, atol=1e-5)


def test_function_impls_agree():
    """ms_deform_attn(impl=...) on normalised locations: every implementation equals the
    reference in float64 (samples outside the map included)."""
    value, locs, weights = random_inputs(seed=3)
    ref = ms_deform_attn_pytorch(value, SHAPES, locs, weights)
    for impl in ('auto', 'gather', 'grid_sample', 'reference'):
        torch.testing.assert_close(ms_deform_attn(value, SHAPES, locs, weights, impl=impl), ref,
                                   rtol=1e-12, atol=1e-12, msg=impl)
