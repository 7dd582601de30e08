"""AGPNeck: the two backbone levels fused at the finer one."""
import pytest
import torch

from tgrip.models.necks import AGPNeck


def num_params(module):
    return sum(p.numel() for p in module.parameters())


def test_neck_shapes_odd_sizes_and_params():
    neck = AGPNeck(in_channels=(8, 12), out_channels=16)
    out = neck([torch.randn(2, 8, 9, 17), torch.randn(2, 12, 5, 9)])
    assert out.shape == (2, 16, 9, 17)
    with pytest.raises(ValueError):
        neck([torch.randn(2, 8, 16, 16), torch.randn(2, 12, 4, 4)])  # x2 does not reach 16
    assert num_params(AGPNeck()) == 606_336  # the authors' neck (docs/authors_model.md §5)
