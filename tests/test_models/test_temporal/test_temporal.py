"""PredFormerTemporal and its parts (motion prior, positional buffer, TripletTST blocks)."""
import inspect
import math

import pytest
import torch

from tgrip.models.temporal import DiffMotionModule, PredFormerTemporal, sinusoidal_embedding
from tgrip.registry import MODELS

TINY = dict(in_channels=16, bev_size=(16, 16), num_frames=3, ego_channels=6, embed_dim=32,
            depth=2, num_heads=4, patch_size=4)


def num_params(module):
    return sum(p.numel() for p in module.parameters())


def inputs(b=2, h=16, w=16, c=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, 3, c, h, w, generator=g), torch.randn(b, 3, 6, generator=g)


def test_shapes_square_and_non_square():
    torch.manual_seed(0)
    module = MODELS.build(dict(type='PredFormerTemporal', **TINY))
    bev, ego = inputs()
    assert module(bev, ego).shape == (2, 3, 16, 16, 16)
    module = PredFormerTemporal(**dict(TINY, bev_size=(12, 20), out_channels=8))
    bev, ego = inputs(h=12, w=20)
    assert module(bev, ego).shape == (2, 3, 8, 12, 20)


@pytest.mark.parametrize('motion', [True, False])
def test_every_parameter_gets_gradient(motion):
    torch.manual_seed(0)
    # dropout / DropPath off so no branch is dropped by chance; train mode otherwise
    module = PredFormerTemporal(**TINY, use_motion_module=motion, drop_rate=0.0,
                                attn_drop_rate=0.0, drop_path_rate=0.0).train()
    bev, ego = inputs()
    out = module(bev, ego)
    ((out - torch.randn_like(out))**2).sum().backward()
    dead = [n for n, p in module.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not dead, dead
    # the ego-motion slice of the patch embedding is trained too
    assert module.patch_embed.weight.grad[:, -6:].abs().sum() > 0


def test_drop_path_and_dropout_configured():
    from timm.layers import DropPath
    module = PredFormerTemporal(**TINY)
    drop_paths = [m for m in module.modules() if isinstance(m, DropPath)]
    assert len(drop_paths) == 6 and all(m.drop_prob == 0.1 for m in drop_paths)


def test_positional_embedding_is_vectorised_buffer():
    module = PredFormerTemporal(**TINY)
    assert 'pos_embed' in dict(module.named_buffers())
    assert 'pos_embed' not in dict(module.named_parameters())
    assert 'pos_embed' not in module.state_dict()  # grid-size independent checkpoints
    pe = module.pos_embed
    assert pe.shape == (1, 3, 16, 32)
    flat = pe.view(-1, 32)
    for n, i in [(0, 0), (5, 3), (47, 30), (20, 31)]:
        angle = n / 10000**((i - i % 2) / 32)
        assert flat[n, i].item() == pytest.approx(math.sin(angle) if i % 2 == 0 else
                                                  math.cos(angle), abs=1e-6)
    source = inspect.getsource(sinusoidal_embedding)
    assert 'for ' not in source and 'while ' not in source
    assert sinusoidal_embedding(30_000, 256).shape == (30_000, 256)

    module = module.to(torch.float64)
    assert module.pos_embed.dtype == torch.float64
    bev, ego = inputs()
    assert module(bev.double(), ego.double()).dtype == torch.float64


def test_determinism():
    bev, ego = inputs()
    outs = []
    for _ in range(2):
        torch.manual_seed(11)
        module = PredFormerTemporal(**TINY).train()
        outs.append(module(bev, ego))  # same seed: same init and same dropout masks
    assert torch.equal(*outs)


def test_input_skip():
    module = PredFormerTemporal(**TINY, input_skip=True).eval()
    torch.nn.init.zeros_(module.unpatch.weight)
    torch.nn.init.zeros_(module.unpatch.bias)
    bev, ego = inputs()
    with torch.no_grad():
        assert torch.equal(module(bev, ego), bev)
    with pytest.raises(ValueError, match='input_skip'):
        PredFormerTemporal(**TINY, input_skip=True, out_channels=8)


def test_shape_errors():
    with pytest.raises(ValueError, match='divisible'):
        PredFormerTemporal(**dict(TINY, bev_size=(18, 16)))
    with pytest.raises(ValueError, match='divisible'):
        PredFormerTemporal(**dict(TINY, bev_size=(16, 14)))
    module = PredFormerTemporal(**TINY)
    bev, ego = inputs(h=18)
    with pytest.raises(ValueError, match='divisible'):
        module(bev, ego)
    bev, ego = inputs(h=20)
    with pytest.raises(ValueError, match='bev_size'):
        module(bev, ego)
    bev, _ = inputs()
    with pytest.raises(ValueError, match='ego_motion'):
        module(bev)


def test_motion_module_formula_without_transpose():
    torch.manual_seed(0)
    motion = DiffMotionModule(4, 3).eval()
    x = torch.randn(1, 3, 4, 8, 8)

    def reference(transpose):
        dt = motion.act(motion.diff_conv((x[:, 1:] - x[:, :-1]).reshape(1, 8, 8, 8)))
        logits = motion.logit_conv(dt)
        logits = logits.mT if transpose else logits  # the authors' (unintended) H/W swap
        logits = logits * motion.scale_conv(dt).amax(dim=(2, 3), keepdim=True)
        attn = logits.flatten(1).softmax(1).view_as(logits)
        gain = motion.gain_conv(dt).amax(dim=(2, 3), keepdim=True)
        return torch.nn.functional.interpolate(motion.out_conv(attn * gain) + dt, size=(8, 8))

    with torch.no_grad():
        prior = motion(x)
        assert prior.shape == (1, 1, 8, 8)
        assert torch.allclose(prior, reference(False))
        assert not torch.allclose(prior, reference(True))
    # odd / non-square grids: the half-resolution map is resized back exactly
    assert DiffMotionModule(4, 3)(torch.randn(1, 3, 4, 9, 13)).shape == (1, 1, 9, 13)


def test_paper_config_parameter_count():
    with torch.device('meta'):  # counting only: no memory, no init
        module = PredFormerTemporal(in_channels=128, bev_size=(200, 200))
    assert num_params(module) == 9_851_261  # as theirs (docs/authors_model.md §5)
