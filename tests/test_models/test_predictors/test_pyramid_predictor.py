"""PyramidPredictor (encoder / predictor / decoder over folded time) and its residual block."""
import pytest
import torch

from tgrip.models.predictors import PyramidPredictor, PyramidResBlock
from tgrip.registry import MODELS

TINY = dict(in_channels=16, out_channels=8, in_frames=3, out_frames=6,
            mid_channels=(4, 6, 8, 10, 12))


def num_params(module):
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize('size', [(16, 16), (20, 20), (20, 28), (25, 13)])
def test_shapes_including_odd_sizes(size):
    torch.manual_seed(0)
    module = MODELS.build(dict(type='PyramidPredictor', **TINY)).eval()
    with torch.no_grad():
        out = module(torch.randn(2, 3, 16, *size))
    assert out.shape == (2, 6, 8, *size)


def test_every_parameter_gets_gradient():
    torch.manual_seed(0)
    module = PyramidPredictor(**TINY).train()  # BN in train mode (batch statistics)
    x = torch.randn(2, 3, 16, 20, 28)
    out = module(x)
    ((out - torch.randn_like(out))**2).sum().backward()
    dead = [n for n, p in module.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not dead, dead


def test_determinism():
    x = torch.randn(2, 3, 16, 20, 20)
    outs = []
    for _ in range(2):
        torch.manual_seed(4)
        outs.append(PyramidPredictor(**TINY).train()(x))
    assert torch.equal(*outs)


def test_res_block_resampling():
    x = torch.randn(2, 6, 13, 7)
    assert PyramidResBlock(6, 6)(x).shape == (2, 6, 13, 7)
    assert PyramidResBlock(6, 6).shortcut is None  # identity
    assert PyramidResBlock(6, 4, 'down')(x).shape == (2, 4, 7, 4)  # ceil(H / 2)
    assert PyramidResBlock(6, 4, 'up')(x).shape == (2, 4, 26, 14)
    with pytest.raises(ValueError):
        PyramidResBlock(6, 4, 'sideways')


def test_input_checks():
    module = PyramidPredictor(**TINY)
    with pytest.raises(ValueError, match='expected'):
        module(torch.randn(1, 2, 16, 8, 8))


def test_paper_config_parameter_count():
    with torch.device('meta'):
        module = PyramidPredictor()
    assert (module.in_channels, module.out_channels, module.in_frames, module.out_frames) == (
        128, 64, 3, 6)
    assert num_params(module) == 20_547_696  # the authors' STconv, one per task head
