"""Pyramid task heads and the semantic head."""
import pytest
import torch

from tgrip.models.heads import MultiTaskPyramidHead, PyramidTaskHead, SemanticHead
from tgrip.registry import MODELS

PYRAMID = dict(type='PyramidPredictor', in_channels=16, out_channels=8, in_frames=3,
               out_frames=6, mid_channels=(4, 6, 8, 10, 12))
TASKS = dict(segmentation=2, flow=2, centerness=1, offsets=2)


def num_params(module):
    return sum(p.numel() for p in module.parameters())


def backward_all(module, outputs):
    outputs = outputs.values() if isinstance(outputs, dict) else [outputs]
    sum(((o - torch.randn_like(o))**2).sum() for o in outputs).backward()
    dead = [n for n, p in module.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not dead, dead


@pytest.mark.parametrize('shared', [False, True])
def test_multi_task_head(shared):
    torch.manual_seed(0)
    head = MODELS.build(dict(type='MultiTaskPyramidHead', tasks=TASKS, pyramid=PYRAMID,
                             shared_pyramid=shared)).train()
    out = head(torch.randn(2, 3, 16, 12, 20))
    assert list(out) == list(TASKS)
    for name, channels in TASKS.items():
        assert out[name].shape == (2, 6, channels, 12, 20)
    assert out['centerness'].min() >= 0 and out['centerness'].max() <= 1  # sigmoid in the head
    assert out['segmentation'].min() < 0  # logits, no activation
    n_pyramids = sum(1 for m in head.modules() if type(m).__name__ == 'PyramidPredictor')
    assert n_pyramids == (1 if shared else len(TASKS))
    backward_all(head, out)


def test_single_task_head_and_precomputed_features():
    torch.manual_seed(0)
    head = PyramidTaskHead(1, pyramid=PYRAMID, sigmoid=True).train()
    out = head(torch.randn(2, 3, 16, 16, 16))
    assert out.shape == (2, 6, 1, 16, 16)
    backward_all(head, out)
    bare = PyramidTaskHead(2, pyramid=None, feat_channels=8)
    assert bare(torch.randn(2, 6, 8, 16, 16)).shape == (2, 6, 2, 16, 16)


def test_semantic_head():
    torch.manual_seed(0)
    cfg = dict(type='SemanticHead', in_channels=16, num_frames=3, hidden_channels=32,
               num_blocks=2, dropout=0.1, out_channels=32)
    head = MODELS.build(cfg).train()
    bev = torch.randn(2, 3, 16, 20, 28)
    out = head(bev)
    assert out.shape == (2, 32, 20, 28)
    backward_all(head, out)
    with pytest.raises(ValueError, match='expected'):
        head(torch.randn(2, 2, 16, 8, 8))

    torch.manual_seed(0)
    plain = SemanticHead(16, 3, 32, 2, 0.1, 32).eval()
    torch.manual_seed(0)
    outer = SemanticHead(16, 3, 32, 2, 0.1, 32, outer_residual=True).eval()
    with torch.no_grad():  # same weights, different forward
        assert not torch.allclose(plain(bev), outer(bev))


def test_determinism():
    bev = torch.randn(2, 3, 16, 16, 16)
    outs = []
    for _ in range(2):
        torch.manual_seed(9)
        head = MultiTaskPyramidHead(tasks=dict(segmentation=2), pyramid=PYRAMID).train()
        outs.append(head(bev)['segmentation'])
    assert torch.equal(*outs)


def test_paper_config_parameter_counts():
    with torch.device('meta'):
        one = PyramidTaskHead(2)
        three = MultiTaskPyramidHead()
        four = MultiTaskPyramidHead(tasks=TASKS)
        sem512, sem768 = SemanticHead(out_channels=512), SemanticHead(out_channels=768)
    assert num_params(one) == 20_584_690
    assert num_params(three) == 61_754_005
    assert num_params(four) == 82_338_695  # the authors' 4 heads (docs/authors_model.md §5)
    assert num_params(sem512) == 38_676_992 and num_params(sem768) == 38_939_392
