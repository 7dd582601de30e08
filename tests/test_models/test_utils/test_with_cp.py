"""Activation checkpointing (``with_cp``) of the backbone, the BEV encoder, the temporal
module and the heads' pyramids changes memory, not results: the same outputs and gradients in
training mode (dropout included, the RNG state is preserved through the recomputation)."""
import copy

import torch
from mmengine.registry import init_default_scope

from tests.fixtures.bev_batch import collate, make_window, tiny_model_cfg
from tgrip.registry import MODELS


def _run(model, inputs):
    torch.manual_seed(123)  # the same dropout masks in both runs
    outputs = model._forward(inputs, with_semantic=False)
    sum(v.float().square().mean() for v in outputs.values()).backward()
    return outputs, {n: p.grad.clone() for n, p in model.named_parameters()
                     if p.grad is not None}


def test_with_cp_gives_the_same_outputs_and_gradients(monkeypatch):
    init_default_scope('tgrip')
    cfg = tiny_model_cfg()
    torch.manual_seed(0)
    plain = MODELS.build(copy.deepcopy(cfg.model))
    cfg.model.backbone.with_cp = True
    cfg.model.bev_encoder.with_cp = True
    cfg.model.temporal.with_cp = True
    cfg.model.head.with_cp = True
    cp = MODELS.build(copy.deepcopy(cfg.model))
    cp.load_state_dict(plain.state_dict())
    assert cp.backbone.with_cp and cp.bev_encoder.with_cp and cp.temporal.with_cp
    pyramids = [m for m in cp.head.modules() if type(m).__name__ == 'PyramidPredictor']
    assert pyramids and all(p.with_cp for p in pyramids)
    inputs = plain.data_preprocessor(collate([make_window(seed=0)]), True)['inputs']
    plain.train()
    cp.train()
    from tgrip.models.predictors import pyramid_predictor
    calls = []

    def counted(module, *args, **kwargs):
        calls.append(type(module).__name__)
        return checkpoint_module(module, *args, **kwargs)
    checkpoint_module = pyramid_predictor.checkpoint_module
    monkeypatch.setattr(pyramid_predictor, 'checkpoint_module', counted)
    out_a, grad_a = _run(plain, inputs)
    assert not calls  # the plain model checkpoints nothing
    out_b, grad_b = _run(cp, inputs)
    assert calls and set(calls) == {'PyramidResBlock'}  # every pyramid block of the cp model
    for name in out_a:
        torch.testing.assert_close(out_b[name], out_a[name], rtol=1e-5, atol=1e-6)
    assert grad_a.keys() == grad_b.keys() and len(grad_a) > 100
    assert any(name.startswith('head.') for name in grad_a)
    for name in grad_a:
        torch.testing.assert_close(grad_b[name], grad_a[name], rtol=1e-4, atol=1e-6,
                                   msg=lambda m, n=name: f'{n}: {m}')
    # batch-norm statistics were updated once (not again in the recomputation): eval agrees
    with torch.no_grad():
        torch.testing.assert_close(cp.eval()._forward(inputs)['segmentation'],
                                   plain.eval()._forward(inputs)['segmentation'])


def test_checkpointing_follows_the_training_mode_and_runs_without_autograd():
    """use_checkpoint: enabled and training, whatever the autograd state; under no_grad a
    checkpointed segment computes what the plain one does (batch-norm statistics updated
    once)."""
    from torch import nn

    from tgrip.models.utils.checkpointing import checkpoint_module, use_checkpoint
    torch.manual_seed(0)
    block = nn.Sequential(nn.Linear(4, 4), nn.BatchNorm1d(4), nn.ReLU())
    plain = copy.deepcopy(block)
    with torch.no_grad():
        assert use_checkpoint(block.train(), True)
    assert not use_checkpoint(block.eval(), True) and not use_checkpoint(block.train(), False)
    x = torch.randn(8, 4)
    with torch.no_grad():
        out = checkpoint_module(block.train(), x)
        torch.testing.assert_close(out, plain.train()(x), rtol=0, atol=0)
    assert torch.equal(block[1].running_mean, plain[1].running_mean)
    assert int(block[1].num_batches_tracked) == 1
