"""TimmBackbone (truncated timm EfficientViT), alone and with the AGPNeck after it."""
import os.path as osp

import pytest
import timm
import torch

from tgrip.models.backbones import TimmBackbone
from tgrip.models.necks import AGPNeck
from tgrip.registry import MODELS


def num_params(module):
    return sum(p.numel() for p in module.parameters())


def assert_all_grads(module):
    dead = [n for n, p in module.named_parameters()
            if p.requires_grad and (p.grad is None or not p.grad.abs().sum() > 0)]
    assert not dead, f'parameters without gradient: {dead[:10]}'


@pytest.fixture(scope='module')
def b0():
    torch.manual_seed(0)
    return TimmBackbone('efficientvit_b0')


def test_b0_shapes(b0):
    assert b0.out_channels == (32, 64) and b0.strides == (8, 16)
    feats = b0(torch.randn(2, 3, 64, 128))
    assert [tuple(f.shape) for f in feats] == [(2, 32, 8, 16), (2, 64, 4, 8)]
    with pytest.raises(ValueError, match='B\\*N, 3, H, W'):
        b0(torch.randn(1, 2, 3, 64, 128))


def test_b0_init_equals_timm_build():
    # meta build + reset_parameters() must reproduce timm's own random init bit for bit
    torch.manual_seed(3)
    ref = timm.create_model('efficientvit_b0', pretrained=False, features_only=True,
                            out_indices=(1, 2)).state_dict()
    torch.manual_seed(3)
    ours = TimmBackbone('efficientvit_b0').model.state_dict()
    assert list(ref) == list(ours)
    assert all(torch.equal(ref[k], ours[k]) for k in ref)


def test_l2_stride32_stage_never_built(monkeypatch):
    from timm.models import efficientvit_mit
    devices = []
    original = efficientvit_mit.EfficientVitLargeStage.__init__

    def spy(self, *args, **kwargs):
        devices.append(torch.empty(0).device.type)  # the default device during construction
        original(self, *args, **kwargs)

    monkeypatch.setattr(efficientvit_mit.EfficientVitLargeStage, '__init__', spy)
    backbone = TimmBackbone('efficientvit_l2')
    monkeypatch.undo()
    assert devices and set(devices) == {'meta'}  # stage 3 (and the rest) never hit real memory
    assert backbone.out_channels == (128, 256) and backbone.strides == (8, 16)
    names = {n for n, _ in backbone.model.named_children()}
    assert not any('stages_3' in n or 'head' in n for n in names), names
    assert all(p.device.type == 'cpu' for p in backbone.parameters())

    with torch.device('meta'):
        full = timm.create_model('efficientvit_l2', pretrained=False)
    stage3, head = num_params(full.stages[3]), num_params(full.head)
    assert stage3 == 41_425_920  # docs/authors_model.md §5
    assert num_params(backbone) == num_params(full) - stage3 - head == 7_664_288

    feats = backbone(torch.randn(1, 3, 32, 64))
    assert [tuple(f.shape) for f in feats] == [(1, 128, 4, 8), (1, 256, 2, 4)]


@pytest.mark.parametrize('suffix', ['.pth', '.safetensors'])
def test_pretrained_round_trip(b0, tmp_path, suffix):
    path = str(tmp_path / f'b0{suffix}')
    if suffix == '.safetensors':
        from safetensors.torch import save_file
        save_file({k: v.contiguous() for k, v in b0.state_dict().items()}, path)
    else:
        torch.save(b0.state_dict(), path)
    torch.manual_seed(123)  # a different random init that the checkpoint must overwrite
    loaded = TimmBackbone('efficientvit_b0', pretrained=path)
    report = loaded.load_pretrained(path)
    assert not report['missing'] and not report['unexpected'] and not report['mismatched']
    x = torch.randn(1, 3, 64, 128)
    b0.eval(), loaded.eval()
    with torch.no_grad():
        for a, b in zip(b0(x), loaded(x)):
            assert torch.equal(a, b)


def test_pretrained_from_full_timm_checkpoint(tmp_path):
    torch.manual_seed(5)
    full = timm.create_model('efficientvit_b0', pretrained=False).eval()
    path = str(tmp_path / 'full.pth')
    torch.save({'state_dict': full.state_dict()}, path)
    backbone = TimmBackbone('efficientvit_b0', pretrained=path).eval()
    report = backbone.load_pretrained(path)
    assert not report['missing'] and not report['unexpected'] and not report['mismatched']
    assert any(k.startswith('stages.3') for k in report['dropped'])
    assert any(k.startswith('head') for k in report['dropped'])
    x = torch.randn(1, 3, 64, 128)
    with torch.no_grad():
        s8 = full.stages[1](full.stages[0](full.stem(x)))
        s16 = full.stages[2](s8)
        ours = backbone(x)
    assert torch.equal(ours[0], s8) and torch.equal(ours[1], s16)


def test_pretrained_missing_file(tmp_path):
    path = str(tmp_path / 'nope' / 'efficientvit_l2.safetensors')
    with pytest.raises(FileNotFoundError) as err:
        TimmBackbone('efficientvit_b0', pretrained=path)
    assert path in str(err.value) and 'pretrained=None' in str(err.value)
    assert not osp.exists(path)


def test_backbone_neck_gradients_and_registry():
    torch.manual_seed(0)
    backbone = MODELS.build(dict(type='TimmBackbone', model_name='efficientvit_b0'))
    neck = MODELS.build(dict(type='AGPNeck', in_channels=backbone.out_channels, out_channels=16))
    backbone.train(), neck.train()
    out = neck(backbone(torch.randn(2, 3, 64, 128)))
    assert out.shape == (2, 16, 8, 16)
    ((out - torch.randn_like(out))**2).sum().backward()
    assert_all_grads(backbone)
    assert_all_grads(neck)


def test_determinism():
    x = torch.randn(1, 3, 64, 128)
    outs = []
    for _ in range(2):
        torch.manual_seed(7)
        backbone, neck = TimmBackbone('efficientvit_b0'), AGPNeck((32, 64), 16)
        with torch.no_grad():
            outs.append(neck(backbone.eval()(x)))
    assert torch.equal(*outs)
