"""Batch norms folded into their convolutions (fold_batch_norms, optimize_for_inference).

The folded convolution must equal conv -> batch norm within float rounding, with new weights
and the batch norm gone (nn.Identity); a checkpoint of the plain model loads before the fold;
only the patterns whose batch norm reads the convolution alone are folded; and the fold
combines with the Winograd convolution.
"""
import copy

import pytest
import torch
from torch import nn

from tests.fixtures.bev_batch import (assert_optimized_keeps_the_model, collate, make_window,
                                     tiny_model_cfg)
from tgrip.apis import optimize_for_inference
from tgrip.models.layers import FastGELUTanh, WinogradConv2d, fold_batch_norms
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
def test_folded_convolution_equals_conv_then_batch_norm(bias, stride, kernel):
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(12, 20, kernel, stride, kernel // 2, bias=bias),
                        nn.BatchNorm2d(20), nn.ReLU())
    _randomise_bn(net)
    net.eval()
    fast = copy.deepcopy(net)
    assert fold_batch_norms(fast) == ['1']
    assert type(fast[0]) is nn.Conv2d and type(fast[1]) is nn.Identity
    # the weights really are new: the batch norm's scale and shift are in them
    assert not torch.equal(fast[0].weight, net[0].weight) and fast[0].bias is not None
    assert sorted(fast.state_dict()) == ['0.bias', '0.weight']
    x = torch.randn(2, 12, 17, 23)
    with torch.no_grad():
        ref, out = net(x), fast(x)
        # the convolution alone gives conv -> batch norm
        assert _rel_err(fast[0](x), net[1](net[0](x))) < 1e-5
    assert _rel_err(out, ref) < 1e-5
    assert not torch.equal(out, ref) or kernel == 1  # other arithmetic, same function


def test_a_checkpoint_of_the_plain_model_loads_before_the_fold():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(4, 6, 3, padding=1), nn.BatchNorm2d(6)).eval()
    x = torch.randn(1, 4, 9, 9)
    for seed in (1, 2):  # e.g. two checkpoints of the same architecture
        trained = copy.deepcopy(net)
        _randomise_bn(trained, seed)
        with torch.no_grad():
            trained[0].weight.mul_(1.5)
        fast = copy.deepcopy(net)
        fast.load_state_dict(trained.state_dict())  # the plain keys, before the step
        optimize_for_inference(fast)  # the default step folds the batch norms
        assert fast.inference_optimizations == dict(fold_bn=['1'])
        with torch.no_grad():
            assert _rel_err(fast(x), trained(x)) < 1e-5
    with pytest.raises(RuntimeError, match='Unexpected key'):  # afterwards: no BN keys
        fast.load_state_dict(net.state_dict())


def test_batch_norms_that_normalise_with_batch_statistics_are_not_folded():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(4, 6, 3, padding=1), nn.BatchNorm2d(6), nn.ReLU())
    assert fold_batch_norms(net) == []  # training mode: the batch's statistics
    assert type(net[1]) is nn.BatchNorm2d
    # without running statistics a batch norm normalises with the batch's, also in eval mode
    net2 = nn.Sequential(nn.Conv2d(4, 6, 1), nn.BatchNorm2d(6, track_running_stats=False))
    fast2 = copy.deepcopy(net2).eval()
    assert optimize_for_inference(fast2).inference_optimizations == dict(fold_bn=[])
    x = torch.randn(2, 4, 9, 9)
    with torch.no_grad():
        assert torch.equal(fast2(x), net2.eval()(x))
    # the step puts the model in eval mode, then folds
    assert optimize_for_inference(net).inference_optimizations == dict(fold_bn=['1'])
    assert not net.training and not any(p.requires_grad for p in net.parameters())


def test_only_safe_pairs_are_folded():
    net = nn.Sequential(
        nn.Conv2d(4, 4, 3, padding=1), nn.ReLU(), nn.BatchNorm2d(4),  # BN after an act: no
        nn.ConvTranspose2d(4, 4, 2, 2), nn.BatchNorm2d(4),            # transposed conv: no
        nn.Conv2d(4, 4, 1), nn.BatchNorm2d(4)).eval()                 # yes
    assert fold_batch_norms(net) == ['6']
    assert [type(m).__name__ for m in net] == [
        'Conv2d', 'ReLU', 'BatchNorm2d', 'ConvTranspose2d', 'BatchNorm2d', 'Conv2d', 'Identity']
    assert fold_batch_norms(net) == []  # idempotent
    # a convolution also used elsewhere (shared) is left alone: there no batch norm follows it
    shared = nn.Conv2d(4, 4, 1)
    net = nn.Sequential(nn.Sequential(shared, nn.BatchNorm2d(4)), shared).eval()
    assert fold_batch_norms(net) == [] and type(net[0][1]) is nn.BatchNorm2d
    # a shared parent is fine: every use of the convolution is followed by the batch norm
    block = nn.Sequential(nn.Conv2d(4, 4, 1), nn.BatchNorm2d(4))
    net = nn.Sequential(block, block).eval()
    assert fold_batch_norms(net) == ['0.1'] and net[1][1] is net[0][1]


def test_folded_convolutions_then_take_the_winograd_kernels():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(8, 16, 3, padding=1, bias=False), nn.BatchNorm2d(16),
                        nn.Conv2d(16, 16, 1), nn.BatchNorm2d(16), nn.Conv2d(16, 8, 3, padding=1))
    _randomise_bn(net)
    net.eval()
    fast = optimize_for_inference(copy.deepcopy(net), winograd=True)
    assert fast.inference_optimizations == dict(fold_bn=['1', '3'], winograd=['0', '4'])
    assert [type(m) for m in fast] == [WinogradConv2d, nn.Identity, nn.Conv2d, nn.Identity,
                                       WinogradConv2d]  # 1x1: not eligible
    assert not torch.equal(fast[0].weight, net[0].weight)  # the folded weights
    x = torch.randn(1, 8, 30, 30)
    with torch.no_grad():
        assert _rel_err(fast(x), net(x)) < 1e-4


def test_a_model_optimised_with_every_rewrite_predicts_what_the_plain_one_does():
    """fold_bn + winograd + fast_gelu on the tiny model, loaded with the plain model's state
    dict: the batch norms of the backbone (timm ConvNormAct) and the heads (mmcv ConvModule)
    are folded, the outputs stay within 1e-4 of their std, and training mode is refused."""
    cfg = tiny_model_cfg()
    torch.manual_seed(0)
    plain = MODELS.build(cfg.model)
    _randomise_bn(plain)
    plain.eval()
    fast = MODELS.build(cfg.model)
    fast.load_state_dict(plain.state_dict())
    optimize_for_inference(fast, fold_bn=True, winograd=True, fast_gelu=True)
    folded = fast.inference_optimizations['fold_bn']
    assert any(n.startswith('backbone') for n in folded)
    assert any(n.startswith('head') and '.bn' in n for n in folded)
    for name in folded:  # gone from the model and its state dict
        assert type(fast.get_submodule(name)) is nn.Identity
        assert f'{name}.running_mean' in plain.state_dict()
        assert f'{name}.running_mean' not in fast.state_dict()
    # left alone: only the batch norms after the up-sampling blocks' transposed convolutions
    left = [n for n, m in fast.named_modules() if isinstance(m, nn.BatchNorm2d)]
    assert left
    for name in left:
        parent_name, _, child = name.rpartition('.')
        parent = fast.get_submodule(parent_name)
        assert isinstance(parent, nn.Sequential), name
        assert isinstance(parent[int(child) - 1], nn.ConvTranspose2d), name
    inputs = plain.data_preprocessor(collate([make_window(seed=3)]), False)['inputs']
    assert_optimized_keeps_the_model(plain, fast, inputs)


def test_old_configs_with_the_switches_get_the_advice():
    """fold_bn / winograd / fast_gelu are no test_cfg keys any more: True is refused with the
    optimisation step named, False (what older configs carry) is dropped."""
    for key in ('fold_bn', 'winograd', 'fast_gelu'):
        with pytest.raises(ValueError, match=f'test_cfg.{key}=True is no model switch: '
                           f'remove it and use `--optimize {key}`'):
            MODELS.build(tiny_model_cfg(test_cfg={key: True}).model)
    model = MODELS.build(tiny_model_cfg(test_cfg=dict(fold_bn=False, winograd=False,
                                                      fast_gelu=False, semantic=False)).model)
    assert model.test_cfg == dict(semantic=False)


def test_the_paper_backbones_fold_and_take_the_fast_gelu():
    """The configs carry no rewrite keys; the step folds the batch norms of a config's model
    (EfficientViT-B, small here) and EfficientViT-L's GELUs become FastGELUTanh."""
    import os.path as osp

    import timm

    from conftest import REPO_ROOT
    from tgrip.utils import load_config
    cfg = load_config(osp.join(REPO_ROOT, 'configs', 'baseline_long.py'))
    assert not {'fold_bn', 'winograd', 'fast_gelu'} & set(cfg.model.test_cfg)
    cfg.model.backbone.model_name = 'efficientvit_b0'  # small: only the modules are checked
    cfg.model.neck.in_channels = (32, 64)
    model = optimize_for_inference(MODELS.build(cfg.model))
    assert any(n.startswith('backbone') for n in model.inference_optimizations['fold_bn'])
    assert not any(type(m) is nn.BatchNorm2d for m in model.backbone.modules())
    backbone = timm.create_model('efficientvit_l1', pretrained=False, features_only=True,
                                 out_indices=(1, ))
    optimize_for_inference(backbone, fold_bn=False, fast_gelu=True)
    assert backbone.inference_optimizations['fast_gelu']
    assert all(type(m).__name__ != 'GELUTanh' for m in backbone.modules())
    assert any(type(m) is FastGELUTanh for m in backbone.modules())
