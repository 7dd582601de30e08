"""WinogradConv2d: NNPACK's Winograd 3x3 convolution at CPU inference, the ordinary one elsewhere.

The fast path must equal the reference (oneDNN) convolution within float error, refuse training
mode, replace only the layers it can run (new instances on the same weights), and give a whole
model's predictions within a stated tolerance.
"""
import copy

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from tests.fixtures.bev_batch import (assert_optimized_keeps_the_model, collate, make_window,
                                     tiny_model_cfg)
from tgrip.apis import init_model, optimize_for_inference
from tgrip.models.layers import winograd_conv2d
from tgrip.models.layers.winograd_conv2d import (WinogradConv2d, nnpack_available,
                                                 use_winograd_convs, winograd_eligible)
from tgrip.registry import MODELS


def test_nnpack_is_available_here():
    # NNPACK is part of the PyTorch wheels this project installs (x86-64 with AVX2, ARM)
    assert nnpack_available()


def _rel_err(out, ref):
    """Largest absolute difference over the reference's standard deviation."""
    out, ref = out.detach().double(), ref.detach().double()
    return float((out - ref).abs().max() / ref.std())


@pytest.mark.parametrize('bias', [True, False])
def test_one_layer_equals_the_double_precision_convolution(bias):
    torch.manual_seed(0)
    conv = nn.Conv2d(48, 40, 3, padding=1, bias=bias)
    x = torch.randn(2, 48, 37, 53)  # odd sizes: partial Winograd tiles at the borders
    ref64 = F.conv2d(x.double(), conv.weight.double(),
                     None if conv.bias is None else conv.bias.double(), padding=1)
    with torch.no_grad():
        plain = conv(x)
    net = nn.Sequential(copy.deepcopy(conv)).eval()
    assert use_winograd_convs(net) == ['0'] and type(net[0]) is WinogradConv2d
    fast = net[0]
    with torch.no_grad():
        out = fast(x)
    assert out.shape == plain.shape
    # Winograd's error is of the order of oneDNN's own (both float32)
    assert _rel_err(out, ref64) < 2e-4
    assert _rel_err(plain, ref64) < 2e-4
    assert not torch.equal(out, plain)  # it really took the other kernel
    with torch.no_grad():  # an empty batch (NNPACK fails on it) and a 1x1 map
        assert fast(x[:0]).shape == (0, 40, 37, 53)
        assert _rel_err(fast(x[:, :, :1, :1]), conv(x[:, :, :1, :1])) < 2e-4
    # padding 0 too
    fast.padding = (0, 0)
    with torch.no_grad():
        out0 = fast(x)
    assert out0.shape == (2, 40, 35, 51)
    assert _rel_err(out0, F.conv2d(x, conv.weight, conv.bias)) < 2e-4


def test_training_mode_is_refused_and_other_inputs_take_the_ordinary_convolution():
    torch.manual_seed(0)
    conv = nn.Conv2d(8, 8, 3, padding=1)
    fast = WinogradConv2d.from_conv(conv)
    assert fast.weight is conv.weight and fast.bias is conv.bias  # the same tensors
    x = torch.randn(1, 8, 20, 20)
    with pytest.raises(RuntimeError, match='inference layer'):
        fast(x)  # conv is in training mode, and so is the new layer
    fast.eval()
    with torch.no_grad(), torch.autocast('cpu', dtype=torch.bfloat16):
        assert torch.equal(fast(x), conv(x))
    fast64, conv64 = copy.deepcopy(fast).double(), copy.deepcopy(conv).double()
    with torch.no_grad():  # float64: the ordinary convolution
        assert torch.equal(fast64(x.double()), conv64(x.double()))
    with pytest.raises(ValueError, match='not a 3x3'):
        WinogradConv2d.from_conv(nn.Conv2d(8, 8, 3, stride=2))


def test_only_eligible_layers_are_converted():
    net = nn.Sequential(
        nn.Conv2d(4, 8, 3, padding=1),              # yes
        nn.Conv2d(8, 8, 1),                         # 1x1: no
        nn.Conv2d(8, 8, 3, padding=1, groups=8),    # depthwise: no
        nn.Conv2d(8, 8, 3, stride=2, padding=1),    # stride 2: no
        nn.Conv2d(8, 8, 3, padding=2, dilation=2),  # dilated: no
        nn.Conv2d(8, 8, 3, padding=1, padding_mode='reflect'),  # no
        nn.Conv2d(8, 8, 3, padding='same'),         # string padding: no
        nn.Conv2d(8, 8, 3, padding=3),              # padding >= kernel (NNPACK fails): no
        nn.Sequential(nn.Conv2d(8, 8, 3, padding=1)))  # nested: yes
    keys = list(net.state_dict())
    assert use_winograd_convs(net) == ['0', '8.0']
    assert [type(m) is WinogradConv2d for m in net[:8]] == [True] + [False] * 7
    assert type(net[8][0]) is WinogradConv2d and not winograd_eligible(net[8][0])
    assert list(net.state_dict()) == keys
    assert use_winograd_convs(net) == []  # idempotent
    # a convolution held twice (shared) becomes one layer, held twice
    shared = nn.Conv2d(4, 4, 3, padding=1)
    net = nn.Sequential(shared, nn.Sequential(shared))
    assert use_winograd_convs(net) == ['0'] and net[1][0] is net[0]


def test_no_nnpack_is_a_clear_error_and_a_converted_layer_falls_back(monkeypatch):
    torch.manual_seed(0)
    conv = nn.Conv2d(6, 6, 3, padding=1)
    fast = WinogradConv2d.from_conv(conv).eval()
    monkeypatch.setattr(winograd_conv2d, 'nnpack_available', lambda: False)
    with pytest.raises(RuntimeError, match='leave winograd out'):
        use_winograd_convs(nn.Sequential(nn.Conv2d(2, 2, 3)))
    x = torch.randn(1, 6, 9, 9)
    with torch.no_grad():  # e.g. a converted model on a CPU without AVX2: the ordinary conv
        assert torch.equal(fast(x), conv(x))


def test_a_model_with_winograd_predicts_what_the_plain_one_does():
    """The step with winograd alone on the tiny model loaded with the plain one's state dict:
    the same weight tensors, outputs within 1e-4 of their std, training mode refused."""
    cfg = tiny_model_cfg()
    torch.manual_seed(0)
    plain = MODELS.build(cfg.model).eval()
    fast = MODELS.build(cfg.model)
    fast.load_state_dict(plain.state_dict())
    keys = list(fast.state_dict())
    optimize_for_inference(fast, fold_bn=False, winograd=True)
    converted = [n for n, m in fast.named_modules() if type(m) is WinogradConv2d]
    assert converted == fast.inference_optimizations['winograd']
    # the tiny backbone (EfficientViT-b0) has depthwise 3x3s only; EfficientViT-L's fused
    # MBConvs are plain 3x3s
    assert len(converted) >= 10 and any(n.startswith('neck') for n in converted) \
        and any(n.startswith('head') for n in converted)
    assert list(fast.state_dict()) == keys
    inputs = plain.data_preprocessor(collate([make_window(seed=3)]), False)['inputs']
    assert_optimized_keeps_the_model(plain, fast, inputs)


def test_init_model_applies_the_step_after_loading(tmp_path):
    """init_model(..., optimize='winograd'): the checkpoint of the plain model loads, then the
    layers are replaced; the demo config carries no rewrite key."""
    import os.path as osp

    from conftest import REPO_ROOT
    from tgrip.utils import load_config
    config = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
    assert 'winograd' not in load_config(config).model.test_cfg
    torch.manual_seed(0)
    plain = init_model(config, None)
    with torch.no_grad():
        for p in plain.parameters():
            p.add_(0.01)  # weights the model's own initialisation does not give
    ckpt = tmp_path / 'plain.pth'
    torch.save(dict(state_dict=plain.state_dict()), ckpt)
    model = init_model(config, str(ckpt), optimize='winograd')
    layers = [m for m in model.modules() if type(m) is WinogradConv2d]
    assert layers and model.inference_optimizations == dict(winograd=[
        n for n, m in model.named_modules() if type(m) is WinogradConv2d])
    name = model.inference_optimizations['winograd'][0]
    assert torch.equal(model.get_submodule(name).weight, plain.get_submodule(name).weight)
    assert not hasattr(init_model(config, str(ckpt)), 'inference_optimizations')  # default
