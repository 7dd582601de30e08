"""The deformable attention modules' mode arguments: ``impl`` runs its own implementation
(spied) and all agree in float64 with their gradients, eval mode chunks the gather's queries
(``gather_chunk_points``) with the one pass's result, and ``gather_backward`` reaches the
gather's row sum."""
import copy
import importlib

import pytest
import torch

from tgrip.models.layers import MSDeformAttn, MSDeformAttn3D

msda_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn')  # the module class
msda3d_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn_3d')
fn_mod = importlib.import_module('tgrip.models.layers.ms_deform_attn_function')
wrs_mod = importlib.import_module('tgrip.models.layers.weighted_row_sum')


def _randomise(module, seed):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g, dtype=p.dtype) * 0.3)


def _twin(mod, impl='grid_sample', **attrs):
    """A copy of ``mod`` (same weights, dtype and mode) with ``impl`` and ``attrs`` as their
    constructor arguments set them."""
    twin = copy.deepcopy(mod)
    twin.impl = fn_mod.check_impl(impl)
    for name, value in attrs.items():
        setattr(twin, name, value)
    return twin


@pytest.mark.parametrize('shapes,ref_levels', [([(6, 8), (6, 8)], False),
                                               ([(6, 8), (3, 5)], True)])
def test_modules_gather_path_equal_reference(shapes, ref_levels):
    """MSDeformAttn / MSDeformAttn3D compute pixel coordinates straight from their offsets on
    the gather path; outputs and parameter gradients equal the same weights with
    impl='grid_sample' (normalised locations -> grid_sample), in float64."""
    gen = torch.Generator().manual_seed(5)
    num_value = sum(h * w for h, w in shapes)
    attn2d = MSDeformAttn(embed_dims=8, num_heads=2, num_levels=len(shapes), num_points=3)
    attn3d = MSDeformAttn3D(embed_dims=8, num_heads=2, num_levels=len(shapes), num_z_anchors=3,
                            points_per_anchor=2)
    for mod in (attn2d, attn3d):
        mod.double()
        with torch.no_grad():  # non-trivial offsets / weights (the init has zero weights)
            for p in mod.parameters():
                p.add_(0.3 * torch.randn(p.shape, generator=gen, dtype=p.dtype))
    query = torch.randn(2, 7, 8, generator=gen, dtype=torch.float64)
    value = torch.randn(2, num_value, 8, generator=gen, dtype=torch.float64)
    ref2d = torch.rand(2, 7, *((len(shapes),) if ref_levels else ()), 2, generator=gen,
                       dtype=torch.float64)
    ref3d = torch.rand(2, 7, 3, 2, generator=gen, dtype=torch.float64) * 1.2 - 0.1
    mask = torch.rand(2, 7, 3, generator=gen) > 0.3
    twins = {attn2d: _twin(attn2d), attn3d: _twin(attn3d)}
    calls = [(attn2d, lambda m: m(query, ref2d, value, shapes)),
             (attn3d, lambda m: m(query, ref3d, value, shapes, point_mask=mask))]
    for mod, call in calls:
        results = []
        for form in (mod, twins[mod]):
            form.zero_grad()
            out = call(form)
            out.square().sum().backward()
            results.append((out.detach(), [p.grad.clone() for p in form.parameters()]))
        (out, grads), (ref_out, ref_grads) = results
        torch.testing.assert_close(out, ref_out, rtol=1e-10, atol=1e-10)
        for g, rg in zip(grads, ref_grads):
            torch.testing.assert_close(g, rg, rtol=1e-8, atol=1e-10)
        assert grads[0].abs().sum() > 0  # the offsets' weights get a gradient


@pytest.mark.parametrize('dtype', [torch.float64, torch.float32])
def test_eval_gather_in_query_chunks_equals_one_pass(dtype):
    """In eval mode the gather path runs the queries in chunks of ``gather_chunk_points``
    over one pixel table (MSDeformAttn.gather): the same outputs as one pass (training mode)
    and as the reference, for chunks that do not divide the queries, with levels of two shapes
    and, in 3D, masked anchors; with autograd on too (the same gradients); training mode runs
    one pass also without autograd."""
    shapes = [(6, 8), (3, 5)]
    gen = torch.Generator().manual_seed(11)
    num_value = sum(h * w for h, w in shapes)
    attn2d = MSDeformAttn(embed_dims=8, num_heads=2, num_levels=2, num_points=3)
    attn3d = MSDeformAttn3D(embed_dims=8, num_heads=2, num_levels=2, num_z_anchors=3,
                            points_per_anchor=2)
    for mod in (attn2d, attn3d):
        mod.to(dtype)
        _randomise(mod, 12)
    query = torch.randn(2, 23, 8, generator=gen, dtype=dtype)
    value = torch.randn(2, num_value, 8, generator=gen, dtype=dtype)
    ref2d = torch.rand(2, 23, 2, generator=gen, dtype=dtype)
    ref3d = torch.rand(2, 23, 3, 2, generator=gen, dtype=dtype) * 1.2 - 0.1
    mask = torch.rand(2, 23, 3, generator=gen) > 0.3
    tol = dict(rtol=1e-12, atol=1e-12) if dtype == torch.float64 else dict(rtol=1e-5,
                                                                           atol=1e-6)

    def run(form, q):
        if isinstance(form, MSDeformAttn3D):
            return form(q, ref3d, value, shapes, point_mask=mask)
        return form(q, ref2d, value, shapes)

    def spied(form, q, grad):
        """Output, query gradient (or None) and the queries of each gather call."""
        seen = []
        original = msda_mod.gather_pixels

        def spy(value_, *args, **kwargs):
            seen.append(args[1].shape[1])  # queries of this chunk
            return original(value_, *args, **kwargs)
        q = q.clone().requires_grad_(grad)
        try:
            msda_mod.gather_pixels = spy
            with torch.set_grad_enabled(grad):
                out = run(form, q)
        finally:
            msda_mod.gather_pixels = original
        if grad:
            out.square().sum().backward()
        return out.detach(), q.grad, seen

    for mod in (attn2d, attn3d):
        per_query = 2 * mod.num_heads * mod.num_levels * mod.num_points
        chunked = _twin(mod, 'gather', gather_chunk_points=5 * per_query).train()
        one_pass, one_grad, seen = spied(chunked, query, True)  # training mode: one pass
        assert seen == [23]
        assert spied(chunked, query, False)[2] == [23]  # training without autograd: one pass
        with torch.no_grad():
            reference = run(_twin(mod).eval(), query)
        for step in (1, 5, 23):
            chunked = _twin(mod, 'gather', gather_chunk_points=step * per_query).eval()
            chunks = [step] * (23 // step) + ([23 % step] if 23 % step else [])
            for grad in (False, True):
                out, q_grad, seen = spied(chunked, query, grad)
                assert seen == chunks, (step, grad)
                torch.testing.assert_close(out, one_pass, **tol)
                torch.testing.assert_close(out, reference, **tol)
                if grad:  # the chunks are differentiable: the one pass's gradient
                    torch.testing.assert_close(q_grad, one_grad, **tol)
        one = _twin(mod, 'gather', gather_chunk_points=None).eval()
        assert spied(one, query, False)[2] == [23]  # None: one pass in eval mode too


def _impl_inputs(dim3):
    gen = torch.Generator().manual_seed(21)
    shapes = [(6, 8), (3, 5)]
    num_value = sum(h * w for h, w in shapes)
    query = torch.randn(2, 9, 8, generator=gen, dtype=torch.float64)
    value = torch.randn(2, num_value, 8, generator=gen, dtype=torch.float64)
    if dim3:
        ref = torch.rand(2, 9, 3, 2, generator=gen, dtype=torch.float64) * 1.2 - 0.1
        return query, ref, value, shapes, dict(point_mask=torch.rand(2, 9, 3, generator=gen) > .3)
    ref = torch.rand(2, 9, 2, 2, generator=gen, dtype=torch.float64) * 1.2 - 0.1
    return query, ref, value, shapes, {}


@pytest.mark.parametrize('dim3', [False, True])
def test_each_impl_runs_its_implementation_and_they_agree(monkeypatch, dim3):
    """impl='auto' / 'gather' / 'grid_sample' / 'reference': each module runs its own
    sampling function and no other (spied), and all give the same output and gradients in
    float64; 'mmcv' is refused where mmcv's kernel does not import, and the camera-index
    form takes the gather or grid_sample only."""
    ran = []
    for mod, name in ((msda_mod, 'gather_pixels'), (msda3d_mod, 'gather_pixels'),
                      (fn_mod, 'ms_deform_attn_gather'),
                      (fn_mod, 'ms_deform_attn_grid'), (fn_mod, 'ms_deform_attn_pytorch')):
        def spy(*args, _name=name, _fn=getattr(mod, name), **kwargs):
            ran.append(_name)
            return _fn(*args, **kwargs)
        monkeypatch.setattr(mod, name, spy)
    if dim3:
        base = MSDeformAttn3D(embed_dims=8, num_heads=2, num_levels=2, num_z_anchors=3,
                              points_per_anchor=2, output_proj=True)
    else:
        base = MSDeformAttn(embed_dims=8, num_heads=2, num_levels=2, num_points=3)
    base.double()
    _randomise(base, 22)
    query, ref, value, shapes, extra = _impl_inputs(dim3)
    expected = dict(auto='gather_pixels', gather='gather_pixels',
                    grid_sample='ms_deform_attn_grid', reference='ms_deform_attn_pytorch')
    results = {}
    for impl, function in expected.items():
        form = _twin(base, impl)
        ran.clear()
        out = form(query, ref, value, shapes, **extra)
        assert ran == [function], (impl, ran)
        out.square().sum().backward()
        results[impl] = out.detach(), [p.grad.clone() for p in form.parameters()]
    ref_out, ref_grads = results['reference']
    assert ref_grads[0].abs().sum() > 0
    for impl, (out, grads) in results.items():
        torch.testing.assert_close(out, ref_out, rtol=1e-10, atol=1e-10, msg=impl)
        for g, rg in zip(grads, ref_grads):
            torch.testing.assert_close(g, rg, rtol=1e-8, atol=1e-10, msg=impl)
    if fn_mod.mmcv_kernel() is None:
        with pytest.raises(ImportError, match='mmcv'):
            type(base)(embed_dims=8, num_heads=2, impl='mmcv')
    with pytest.raises(ValueError, match='impl must be one of'):
        type(base)(embed_dims=8, num_heads=2, impl='cuda')
    if dim3:
        cams = value.view(2, 1, *value.shape[1:])  # one camera per batch element
        index = torch.zeros(2, 9, dtype=torch.long)
        with pytest.raises(ValueError, match='camera_index needs impl'):
            _twin(base, 'reference')(query, ref, cams, shapes, camera_index=index, **extra)
        with torch.no_grad():
            ran.clear()
            by_camera = _twin(base, 'auto')(query, ref, cams, shapes, camera_index=index,
                                            **extra)
        assert ran == ['gather_pixels']
        torch.testing.assert_close(by_camera, ref_out, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize('backward,formulation', [('auto', '_table_grad_sorted'),
                                                  ('chunked', '_grads_chunked'),
                                                  ('builtin', None)])
def test_gather_backward_argument_selects_the_row_sum_backward(monkeypatch, backward,
                                                               formulation):
    """MSDeformAttn(gather_backward=...) reaches weighted_row_sum: its formulation runs in the
    backward ('builtin': none of ours, F.embedding_bag's own), with the same gradients."""
    ran = []
    for name in ('_table_grad_sorted', '_grads_chunked'):
        def spy(*args, _name=name, _fn=getattr(wrs_mod, name)):
            ran.append(_name)
            return _fn(*args)
        monkeypatch.setattr(wrs_mod, name, spy)
    query, ref, value, shapes, _ = _impl_inputs(False)
    base = MSDeformAttn(embed_dims=8, num_heads=2, num_levels=2, num_points=3).double()
    _randomise(base, 23)
    grads = []
    for mode in ('auto', backward):
        form = _twin(base, 'gather', gather_backward=mode)
        ran.clear()
        form(query, ref, value, shapes).square().sum().backward()
        grads.append([p.grad for p in form.parameters()])
    assert ran == ([formulation] if formulation else [])
    for a, b in zip(*grads):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match='gather backward'):
        MSDeformAttn(embed_dims=8, num_heads=2, gather_backward='sorted')
