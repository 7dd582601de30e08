"""Batch norm folded into its convolution at inference (BNFoldedConv2d + FoldedBatchNorm2d).

Folded inference must equal conv -> batch norm within float rounding, follow the current
parameters (no stale copy), leave training and anything with gradients bit-for-bit alone, keep
the state-dict keys, fold only the patterns whose batch norm reads the convolution alone, and
combine with the Winograd convolution in either order.
"""
import copy

import pytest
import torch
from torch import nn

from tests.fixtures.bev_batch import (assert_rewrite_keeps_the_model, collate, make_window,
                                     tiny_model_cfg)
from tgrip.models.layers import (BNFoldedConv2d, FastGELUTanh, FoldedBatchNorm2d,
                                 WinogradConv2d, fold_batch_norms, use_winograd_convs)
from tgrip.registry import MODELS


def _rel_err(out, ref):
    out, ref = out.detach().double(), ref.detach().double()
    return float((out - ref).abs().max() / ref.std())


def _randomise_bn(module, seed=0):
    """Non-trivial running statistics and affine parameters (a fresh BN is the identity)."""
    gen = torch.Generator().manual_seed(seed)
    for bn in module.modules():
        if isinstance(bn, nn.BatchNorm2d):
            n = bn.num_features
            bn.running_mean.copy_(torch.randn(n, generator=gen))
            bn.running_var.copy_(torch.rand(n, generator=gen) * 2 + 0.2)
            if bn.affine:
                with torch.no_grad():
                    bn.weight.copy_(torch.randn(n, generator=gen))
                    bn.bias.copy_(torch.randn(n, generator=gen))


@pytest.mark.parametrize('bias,stride,kernel', [(False, 1, 3), (True, 2, 3), (False, 1, 1)])
def test_folded_inference_equals_conv_then_batch_norm(bias, stride, kernel):
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(12, 20, kernel, stride, kernel // 2, bias=bias),
                        nn.BatchNorm2d(20), nn.ReLU())
    _randomise_bn(net)
    net.eval()
    fast = copy.deepcopy(net)
    keys = list(net.state_dict())
    assert fold_batch_norms(fast) == 1
    assert type(fast[0]) is BNFoldedConv2d and type(fast[1]) is FoldedBatchNorm2d
    assert list(fast.state_dict()) == keys
    fast.load_state_dict(net.state_dict())  # a checkpoint loads as before
    x = torch.randn(2, 12, 17, 23)
    with torch.no_grad():
        ref, out = net(x), fast(x)
        # the batch norm really is skipped: the convolution alone gives the folded result
        assert _rel_err(fast[0](x), net[1](net[0](x))) < 1e-5
        assert torch.equal(fast[1](ref), ref)
    assert _rel_err(out, ref) < 1e-5
    assert not torch.equal(out, ref) or kernel == 1  # other arithmetic, same function
    # gradients on (eval mode too): the ordinary conv + batch norm, bit for bit
    assert torch.equal(fast(x), net(x))


def test_folded_weights_follow_the_current_parameters():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(4, 6, 3, padding=1), nn.BatchNorm2d(6)).eval()
    fast = copy.deepcopy(net)
    fold_batch_norms(fast)
    x = torch.randn(1, 4, 9, 9)
    for seed in (1, 2):  # e.g. a checkpoint loaded after the model was built
        _randomise_bn(net, seed)
        with torch.no_grad():
            net[0].weight.mul_(1.5)
        fast.load_state_dict(net.state_dict())
        with torch.no_grad():
            assert _rel_err(fast(x), net(x)) < 1e-5


def test_training_is_unchanged():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(4, 6, 3, padding=1), nn.BatchNorm2d(6), nn.ReLU())
    _randomise_bn(net)
    fast = copy.deepcopy(net)
    fold_batch_norms(fast)
    x = torch.randn(2, 4, 9, 9)
    out_ref, out = net(x), fast(x)  # train mode: batch statistics, running stats updated
    assert torch.equal(out, out_ref)
    assert torch.equal(fast[1].running_mean, net[1].running_mean)
    out.sum().backward()
    out_ref.sum().backward()
    assert torch.equal(fast[0].weight.grad, net[0].weight.grad)
    with torch.no_grad():  # train mode without gradients: still the batch statistics
        assert torch.equal(fast(x), net(x))
    # a batch norm without running statistics normalises with the batch's: never folded
    net2 = nn.Sequential(nn.Conv2d(4, 6, 1), nn.BatchNorm2d(6, track_running_stats=False))
    fast2 = copy.deepcopy(net2).eval()
    fold_batch_norms(fast2)
    with torch.no_grad():
        assert torch.equal(fast2(x), net2.eval()(x))


def test_only_safe_pairs_are_folded():
    net = nn.Sequential(
        nn.Conv2d(4, 4, 3, padding=1), nn.ReLU(), nn.BatchNorm2d(4),  # BN after an act: no
        nn.ConvTranspose2d(4, 4, 2, 2), nn.BatchNorm2d(4),            # transposed conv: no
        nn.Conv2d(4, 4, 1), nn.BatchNorm2d(4))                        # yes
    assert fold_batch_norms(net) == 1
    assert [type(m).__name__ for m in net] == [
        'Conv2d', 'ReLU', 'BatchNorm2d', 'ConvTranspose2d', 'BatchNorm2d', 'BNFoldedConv2d',
        'FoldedBatchNorm2d']
    assert fold_batch_norms(net) == 0  # idempotent
    # a convolution also used elsewhere (shared) is left alone: there no batch norm follows it
    shared = nn.Conv2d(4, 4, 1)
    net = nn.Sequential(nn.Sequential(shared, nn.BatchNorm2d(4)), shared)
    assert fold_batch_norms(net) == 0 and type(shared) is nn.Conv2d
    # a shared parent is fine: every use of the convolution is followed by the batch norm
    block = nn.Sequential(nn.Conv2d(4, 4, 1), nn.BatchNorm2d(4))
    assert fold_batch_norms(nn.Sequential(block, block)) == 1


@pytest.mark.parametrize('winograd_first', [True, False])
def test_combines_with_winograd_in_either_order(winograd_first):
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(8, 16, 3, padding=1, bias=False), nn.BatchNorm2d(16),
                        nn.Conv2d(16, 16, 1), nn.BatchNorm2d(16), nn.Conv2d(16, 8, 3, padding=1))
    _randomise_bn(net)
    net.eval()
    fast = copy.deepcopy(net)
    if winograd_first:
        assert use_winograd_convs(fast) == 2
        assert fold_batch_norms(fast) == 2
    else:
        assert fold_batch_norms(fast) == 2
        assert use_winograd_convs(fast) == 2  # one BNFoldedConv2d switched on, one plain conv
    assert type(fast[0]) is BNFoldedConv2d and fast[0].nnpack
    assert type(fast[2]) is BNFoldedConv2d and not fast[2].nnpack  # 1x1: not eligible
    assert type(fast[4]) is WinogradConv2d
    x = torch.randn(1, 8, 30, 30)
    with torch.no_grad():
        assert _rel_err(fast(x), net(x)) < 1e-4


def test_a_model_with_every_cpu_rewrite_predicts_what_the_plain_one_does():
    """test_cfg fold_bn / winograd / fast_gelu: the tiny model's batch norms are folded in the
    backbone (timm ConvNormAct) and the heads (mmcv ConvModule), the
    outputs stay within 1e-4 of their std, and training forwards are bit-identical."""
    cfg = tiny_model_cfg()
    torch.manual_seed(0)
    plain = MODELS.build(cfg.model)
    _randomise_bn(plain)
    plain.eval()
    fast = MODELS.build(tiny_model_cfg(
        test_cfg=dict(winograd=True, fold_bn=True, fast_gelu=True)).model).eval()
    fast.load_state_dict(plain.state_dict())
    folded = [n for n, m in fast.named_modules() if type(m) is FoldedBatchNorm2d]
    assert any(n.startswith('backbone') for n in folded)
    assert any(n.startswith('head') and '.bn' in n for n in folded)
    # left alone: only the batch norms after the up-sampling blocks' transposed convolutions
    for name, seq in fast.head.named_modules():
        if isinstance(seq, nn.Sequential):
            for prev, bn in zip(list(seq)[:-1], list(seq)[1:]):
                if type(bn) is nn.BatchNorm2d:
                    assert isinstance(prev, nn.ConvTranspose2d), name
    inputs = plain.data_preprocessor(collate([make_window(seed=3)]), False)['inputs']
    assert_rewrite_keeps_the_model(plain, fast, inputs)
    for key in ('fold_bn', 'fast_gelu'):
        with pytest.raises(ValueError, match=f'test_cfg.{key} must be True or False'):
            MODELS.build(tiny_model_cfg(test_cfg={key: 1}).model)


def test_every_config_takes_the_switches_from_the_command_line():
    import os.path as osp

    from conftest import REPO_ROOT
    from tgrip.utils import load_config
    config = osp.join(REPO_ROOT, 'configs', 'baseline_long.py')
    options = {'model.test_cfg.fold_bn': True, 'model.test_cfg.fast_gelu': True}
    assert load_config(config).model.test_cfg.fold_bn is False
    cfg = load_config(config, options)
    cfg.model.backbone.model_name = 'efficientvit_b0'  # small: only the classes are checked
    cfg.model.neck.in_channels = (32, 64)
    model = MODELS.build(cfg.model)
    assert any(type(m) is FoldedBatchNorm2d for m in model.modules())
    # EfficientViT-B has no GELU; the paper's EfficientViT-L has (checked on its own below)
    import timm
    backbone = timm.create_model('efficientvit_l1', pretrained=False, features_only=True,
                                 out_indices=(1, ))
    from tgrip.models.layers import use_fast_gelu
    assert use_fast_gelu(backbone) > 0
    assert all(type(m).__name__ != 'GELUTanh' for m in backbone.modules())
    assert any(type(m) is FastGELUTanh for m in backbone.modules())
