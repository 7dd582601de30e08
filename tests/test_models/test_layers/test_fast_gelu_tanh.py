"""FastGELUTanh: the tanh GELU computed as x * sigmoid(2u) at inference."""
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from tgrip.models.layers import FastGELUTanh, use_fast_gelu


def _gelu64(x):
    return F.gelu(x.double(), approximate='tanh')


def test_equals_the_double_precision_tanh_gelu():
    torch.manual_seed(0)
    x = torch.cat([torch.randn(100000) * 3, torch.linspace(-30, 30, 2001),
                   torch.tensor([0.0, -0.0, 1e-30, -1e-30, 1e4, -1e4])])
    act = FastGELUTanh().eval()
    with torch.no_grad():
        out = act(x)
        aten = F.gelu(x, approximate='tanh')
    ref = _gelu64(x)
    assert out.dtype == torch.float32 and not torch.equal(out, aten)  # the other formula ran
    # float32 rounding of either formula: ~4 ulp of the value, 1e-6 absolute near 1
    assert float(((out.double() - ref).abs() / ref.abs().clamp(min=1.0)).max()) < 2e-6
    assert float(((aten.double() - ref).abs() / ref.abs().clamp(min=1.0)).max()) < 2e-6
    x_before = x.clone()
    with torch.no_grad():
        act(x)
    assert torch.equal(x, x_before)  # the input is not overwritten
    with torch.no_grad():  # float64 input: the same formula in float64
        assert float((act(x.double()) - ref).abs().max()) < 1e-12


def test_training_mode_is_refused_and_low_precision_uses_the_aten_gelu():
    torch.manual_seed(0)
    x = torch.randn(1000)
    with pytest.raises(RuntimeError, match='inference module'):
        FastGELUTanh()(x)  # a new module is in training mode
    act = FastGELUTanh().eval()
    xb = x.bfloat16()
    with torch.no_grad():
        assert torch.equal(act(xb), F.gelu(xb, approximate='tanh'))
    # autograd on and an input without gradients (a frozen model): the fast formula runs
    assert not torch.equal(act(x), F.gelu(x, approximate='tanh'))
    assert torch.allclose(act(x), F.gelu(x, approximate='tanh'), rtol=3e-6, atol=1e-6)


def test_conversion_takes_tanh_gelus_only():
    from timm.layers import activations as timm_layers  # timm: the backbone's library
    net = nn.Sequential(nn.GELU(approximate='tanh'), nn.GELU(), timm_layers.GELUTanh(),
                        nn.Sequential(nn.GELU(approximate='tanh')), nn.SiLU()).eval()
    assert use_fast_gelu(net) == ['0', '2', '3.0']
    assert [type(m).__name__ for m in net] == ['FastGELUTanh', 'GELU', 'FastGELUTanh',
                                               'Sequential', 'SiLU']
    assert type(net[3][0]) is FastGELUTanh and not net[3][0].training
    assert use_fast_gelu(net) == []


def test_sliced_passes_equal_one_pass():
    """The CPU loop over slices: any slice size, the last slice short, strided inputs."""
    torch.manual_seed(0)
    x = torch.randn(7, 13, 31) * 4  # 2821 elements: 2 full slices of 1000 and one of 821
    whole, sliced = FastGELUTanh().eval(), FastGELUTanh(chunk=1000).eval()
    with pytest.raises(ValueError, match='chunk must be >= 1'):
        FastGELUTanh(chunk=0)
    ref = _gelu64(x)
    with torch.no_grad():
        out_whole, out_sliced = whole(x), sliced(x)
        strided = sliced(x.transpose(0, 2))  # not contiguous: computed on a contiguous copy
        empty = sliced(torch.empty(0, 5))
    for out in (out_whole, out_sliced):
        assert out.shape == x.shape
        assert float(((out.double() - ref).abs() / ref.abs().clamp(min=1.0)).max()) < 2e-6
    # elementwise: slicing changes at most the vector / scalar split of a pass (1 ulp)
    assert torch.allclose(out_sliced, out_whole, rtol=3e-7, atol=1e-7)
    assert torch.allclose(strided, out_sliced.transpose(0, 2), rtol=3e-7, atol=1e-7)
    assert empty.shape == (0, 5)
