"""TGRIP end to end: preprocessor, shapes, modes, gradients, determinism, configs.

Tiny config (EfficientViT-b0, C = 32) on the generated demo data where the real pipeline matters,
hand-made windows elsewhere; one test builds the PAPER config and runs a CPU forward.
"""
import os
import os.path as osp
import re

import numpy as np
import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope

from conftest import REPO_ROOT
from tests.fixtures.bev_batch import (PAPER_CFG, TINY_CFG, add_semantic_targets,
                                      collate, make_window, tiny_model_cfg)
from tgrip.geometry.egomotion import mat_to_pose_vec as np_pose_vec
from tgrip.geometry.egomotion import pose_vec_to_mat
from tgrip.models import BEVDataPreprocessor
from tgrip.models.utils import ego_motion_vectors, mat_to_pose_vec
from tgrip.registry import DATASETS, MODELS
from tgrip.utils import resolve_config_refs

DEMO_CFG = osp.join(REPO_ROOT, 'configs', '_base_', 'datasets', 'nus_bev_demo.py')
TEACHER_DIM = 16


def build(cfg, seed=0):
    torch.manual_seed(seed)
    return MODELS.build(cfg.model)


def dead_parameters(model):
    return [n for n, p in model.named_parameters()
            if p.requires_grad and (p.grad is None or not bool(p.grad.abs().sum() > 0))]


def semantic_cfg(**overrides):
    """Tiny config + semantic head, out_channels taken from a teacher variable (as a user
    writes)."""
    return tiny_model_cfg(
        semantic_head=dict(Config.fromfile(TINY_CFG).semantic_head, out_channels=TEACHER_DIM),
        **overrides)


@pytest.fixture(scope='module')
def demo_batch(demo_dataroot):
    """Two windows of the demo train split through the real demo pipeline."""
    np.random.seed(0)
    init_default_scope('tgrip')
    cfg = resolve_config_refs(Config.fromfile(DEMO_CFG))
    cfg.train_dataloader.dataset.data_root = demo_dataroot
    ds = DATASETS.build(cfg.train_dataloader.dataset)
    return cfg.bev_grid, collate([ds[0], ds[1]])


# --------------------------------------------------------------------------- preprocessor
def test_preprocessor_stacks_normalises_and_accepts_layouts():
    windows = [make_window(seed=i) for i in range(2)]
    pre = BEVDataPreprocessor()
    out = pre(collate(windows))
    inputs = out['inputs']
    assert inputs['imgs'].shape == (2, 3, 6, 3, 56, 100) and inputs['imgs'].dtype == torch.float32
    assert inputs['cam2img'].shape == (2, 3, 6, 3, 3)
    assert inputs['cam2ego'].shape == (2, 3, 6, 4, 4)
    assert inputs['ego2present'].shape == (2, 3, 4, 4)
    assert inputs['ego_prev2cur'].shape == (2, 3, 4, 4)
    assert inputs['bev_aug'].shape == (2, 4, 4)
    raw = windows[1]['inputs']['imgs'][2, 4, 1].float()  # sample 1, frame 2, camera 4, G
    torch.testing.assert_close(inputs['imgs'][1, 2, 4, 1], (raw - 116.28) / 57.12)
    assert out['data_samples'][0].gt_flow.shape == (6, 2, 40, 40)
    # a list of per-sample dicts and an already batched dict give the same batch
    listed = pre(dict(inputs=[w['inputs'] for w in windows]))['inputs']
    stacked = {k: torch.stack([w['inputs'][k] for w in windows]) for k in windows[0]['inputs']}
    batched = pre(dict(inputs=stacked))['inputs']
    for key in inputs:
        torch.testing.assert_close(listed[key], inputs[key])
        torch.testing.assert_close(batched[key], inputs[key])
    # channel flip for BGR pipelines
    flipped = BEVDataPreprocessor(bgr_to_rgb=True)(collate(windows))['inputs']['imgs']
    raw_b = windows[0]['inputs']['imgs'][0, 0, 2].float()
    torch.testing.assert_close(flipped[0, 0, 0, 0], (raw_b - 123.675) / 58.395)
    with pytest.raises(KeyError, match='imgs'):
        pre(dict(inputs=[dict(cam2img=torch.eye(3))]))


def test_torch_pose_vectors_match_numpy_and_oldest_frame_is_zero():
    rng = np.random.default_rng(0)
    vec = np.concatenate([rng.normal(size=(2, 3, 3)), rng.uniform(-0.4, 0.4, (2, 3, 3))], -1)
    mats = pose_vec_to_mat(vec)
    ours = mat_to_pose_vec(torch.from_numpy(mats))
    np.testing.assert_allclose(ours.numpy(), np_pose_vec(mats), atol=1e-10)
    ego = ego_motion_vectors(torch.from_numpy(mats).float())
    assert ego.shape == (2, 3, 6) and ego.dtype == torch.float32
    assert torch.equal(ego[:, 0], torch.zeros(2, 6))  # no motion into the oldest frame
    np.testing.assert_allclose(ego[:, 1:].numpy(), vec[:, 1:], atol=1e-5)


# --------------------------------------------------------------------------- shapes / modes
def test_tiny_model_shapes_and_modes_on_demo_data(demo_batch):
    bev_grid, batch = demo_batch
    cfg = Config.fromfile(TINY_CFG)
    cfg.model.bev_grid = bev_grid  # the dataset's one grid dict (80 x 80 cells of 1 m)
    model = build(cfg).eval()
    assert model.bev_encoder.bev_shape == (80, 80) and model.temporal.bev_size == (80, 80)
    data = model.data_preprocessor(batch, False)
    out = model(**data, mode='tensor')
    assert set(out) == {'segmentation', 'flow', 'centerness'}
    assert out['segmentation'].shape == (2, 6, 2, 80, 80)
    assert out['flow'].shape == (2, 6, 2, 80, 80)
    assert out['centerness'].shape == (2, 6, 1, 80, 80)
    assert 0 <= out['centerness'].min() and out['centerness'].max() <= 1  # sigmoid applied

    samples = model(**data, mode='predict')
    assert len(samples) == 2
    for sample in samples:
        assert sample.pred_instance.shape == (6, 80, 80)
        assert sample.pred_instance.dtype == torch.long
        assert sample.pred_segmentation.shape == (6, 80, 80)
        assert sample.pred_flow.shape == (6, 2, 80, 80)
        assert sample.pred_centerness.shape == (6, 80, 80)
        assert not sample.pred_instance[0].any()  # t = -1 carries no ids (post-processing)
        assert sample.gt_segmentation.shape == (6, 80, 80)  # targets stay with the sample
    torch.testing.assert_close(samples[1].pred_flow, out['flow'][1])

    with pytest.raises(ValueError, match='invalid mode'):
        model(**data, mode='nope')


def test_semantic_head_runs_in_training_only():
    model = build(semantic_cfg())
    data = model.data_preprocessor(collate([make_window()]), True)
    model.train()
    out = model(**data, mode='tensor')
    assert out['semantic'].shape == (1, TEACHER_DIM, 40, 40)
    model.eval()
    assert 'semantic' not in model(**data, mode='tensor')
    calls = []
    model.semantic_head.register_forward_hook(lambda *a: calls.append(1))
    model.train()
    samples = model(**data, mode='predict')  # even in training mode
    assert not calls and samples[0].pred_instance.shape == (6, 40, 40)
    assert 'pred_semantic' not in samples[0]


def test_predict_runs_the_semantic_head_with_test_cfg_semantic():
    """test_cfg.semantic: one forward gives the instances and the head's map (what the semantic
    metric and the query tool read); the same map as the training-mode head in eval."""
    model = build(semantic_cfg(test_cfg=dict(semantic=True))).eval()
    data = model.data_preprocessor(collate([make_window()]), False)
    sample = model(**data, mode='predict')[0]
    assert sample.pred_semantic.shape == (TEACHER_DIM, 40, 40)
    assert sample.pred_instance.shape == (6, 40, 40)
    ref = model._forward(data['inputs'], with_semantic=True)['semantic'][0]
    assert torch.allclose(sample.pred_semantic, ref)
    baseline = build(tiny_model_cfg(test_cfg=dict(semantic=True))).eval()
    with pytest.raises(ValueError, match='no semantic head'):
        baseline(**data, mode='predict')


def test_test_cfg_semantic_auto_follows_the_teacher_targets():
    """semantic='auto' (the stage-2 recipe): the head runs for a batch whose samples carry
    teacher targets (the test pipeline) and not for one without (validation); same map as
    semantic=True; any other value is refused."""
    model = build(semantic_cfg(test_cfg=dict(semantic='auto'))).eval()
    calls = []
    model.semantic_head.register_forward_hook(lambda *a: calls.append(1))
    data = model.data_preprocessor(collate([make_window()]), False)
    plain = model(**data, mode='predict')[0]
    assert not calls and 'pred_semantic' not in plain
    data = model.data_preprocessor(collate([make_window()]), False)
    add_semantic_targets(data['data_samples'][0], TEACHER_DIM)
    sample = model(**data, mode='predict')[0]
    assert calls == [1] and sample.pred_semantic.shape == (TEACHER_DIM, 40, 40)
    assert torch.equal(sample.pred_instance, plain.pred_instance)
    forced = build(semantic_cfg(test_cfg=dict(semantic=True))).eval()
    assert torch.allclose(forced(**data, mode='predict')[0].pred_semantic,
                          sample.pred_semantic)
    # a baseline under 'auto' never runs a head it does not have (fresh samples: predict
    # writes its fields into the samples it is given)
    baseline = build(tiny_model_cfg(test_cfg=dict(semantic='auto'))).eval()
    data = model.data_preprocessor(collate([make_window()]), False)
    add_semantic_targets(data['data_samples'][0], TEACHER_DIM)
    assert 'pred_semantic' not in baseline(**data, mode='predict')[0]
    bad = build(semantic_cfg(test_cfg=dict(semantic='yes'))).eval()
    with pytest.raises(ValueError, match="True, False or 'auto'"):
        bad(**data, mode='predict')


# --------------------------------------------------------------------------- gradients
def _train_step_grads(model, batch):
    model.train()
    data = model.data_preprocessor(batch, True)
    losses = model(**data, mode='loss')
    total, log_vars = model.parse_losses(losses)
    total.backward()
    return losses, total, log_vars


def test_every_parameter_gets_a_gradient_on_demo_data(demo_batch):
    bev_grid, batch = demo_batch
    cfg = Config.fromfile(TINY_CFG)
    cfg.model.bev_grid = bev_grid
    model = build(cfg)
    losses, total, log_vars = _train_step_grads(model, batch)
    assert torch.isfinite(total)
    assert {'loss_segmentation', 'loss_flow', 'loss_centerness'} <= set(losses)
    assert 'raw_flow' in log_vars and 'loss_semantic' not in losses  # baseline: no semantic
    dead = dead_parameters(model)
    assert not dead, f'{len(dead)} trainable parameters without gradient: {dead}'


def test_every_parameter_gets_a_gradient_with_semantic_head_and_offsets():
    cfg = semantic_cfg()
    cfg.model.head.tasks = dict(segmentation=2, flow=2, centerness=1, offsets=2)
    model = build(cfg)
    windows = [make_window(seed=i) for i in range(2)]
    for i, w in enumerate(windows):
        add_semantic_targets(w['data_samples'], TEACHER_DIM, seed=i)
    windows[1]['data_samples'].gt_semantic_table = \
        windows[1]['data_samples'].gt_semantic_table[:2]  # tables of different K in one batch
    windows[1]['data_samples'].gt_semantic_index.clamp_(max=1)
    losses, total, _ = _train_step_grads(model, collate(windows))
    assert {'loss_semantic', 'loss_offsets', 'loss_semantic_uncertainty'} <= set(losses)
    # parse_losses optimises exactly the 'loss' keys: 5 tasks x (weighted + uncertainty term)
    torch.testing.assert_close(total, sum(v for k, v in losses.items() if 'loss' in k))
    assert len([k for k in losses if 'loss' in k]) == 10
    dead = dead_parameters(model)
    assert not dead, f'{len(dead)} trainable parameters without gradient: {dead}'


def test_frozen_modules_get_no_gradient_and_keep_their_statistics():
    frozen = ('backbone', 'neck', 'bev_encoder')
    model = build(semantic_cfg(frozen_modules=frozen))
    windows = [make_window(seed=i) for i in range(2)]
    for i, w in enumerate(windows):
        add_semantic_targets(w['data_samples'], TEACHER_DIM, seed=i)
    stats = {k: v.clone() for k, v in model.backbone.state_dict().items()
             if 'running_mean' in k}
    assert stats
    _train_step_grads(model, collate(windows))
    for name in frozen:
        part = getattr(model, name)
        assert not part.training and all(not m.training for m in part.modules())
        assert all(p.grad is None and not p.requires_grad for p in part.parameters())
    assert model.training and model.temporal.training and model.head.training
    assert model.semantic_head.training
    for k, v in model.backbone.state_dict().items():
        if k in stats:  # eval mode: batch norm used, did not update, its running statistics
            torch.testing.assert_close(v, stats[k], rtol=0, atol=0)
    dead = dead_parameters(model)  # everything else still learns
    assert not dead, f'{len(dead)} trainable parameters without gradient: {dead}'
    with pytest.raises(ValueError, match=r"model.frozen_modules names \['backbon'\]"):
        build(semantic_cfg(frozen_modules=['backbon']))


def _image_grads(model, batch):
    """Train-mode outputs and d(loss)/d(images), the children in eval mode (batch norm,
    dropout, drop path as at inference), so that one and two backbone calls compute the same
    values."""
    model.train()
    for child in model.children():
        child.eval()
    inputs = model.data_preprocessor(batch, True)['inputs']
    imgs = inputs['imgs'].detach().requires_grad_(True)
    outputs = model._forward(dict(inputs, imgs=imgs))
    sum(v.square().mean() for v in outputs.values()).backward()
    return outputs, imgs.grad


def test_history_no_grad_trains_the_trunk_through_the_present_frame_only():
    batch = collate([make_window(seed=0)])
    plain = build(tiny_model_cfg())
    fast = build(tiny_model_cfg(history_no_grad=True))
    assert fast.bev_encoder.history_no_grad and not plain.bev_encoder.history_no_grad
    fast.load_state_dict(plain.state_dict())
    calls = []  # (images, grad mode) of every backbone call
    for model in (plain, fast):
        model.backbone.register_forward_hook(
            lambda m, args, out: calls.append((args[0].shape[0], torch.is_grad_enabled())))
    out_plain, grad_plain = _image_grads(plain, batch)
    assert calls == [(18, True)]  # 3 frames x 6 cameras, one call
    out_fast, grad_fast = _image_grads(fast, batch)
    assert calls[1:] == [(12, False), (6, True)]  # the past frames build no graph
    for key in out_plain:  # the same forward, in two backbone calls
        torch.testing.assert_close(out_fast[key], out_plain[key], rtol=1e-4, atol=1e-5)
    # the past frames' images get no gradient, the present frame's the same one
    assert bool(grad_plain[:, :-1].abs().sum() > 0)
    assert bool((grad_fast[:, :-1] == 0).all())
    torch.testing.assert_close(grad_fast[:, -1], grad_plain[:, -1], rtol=1e-3, atol=1e-7)
    # every network parameter still learns (through the present frame)
    dead = [n for n in dead_parameters(fast) if not n.startswith('loss_weighting.')]
    assert not dead, f'{len(dead)} trainable parameters without gradient: {dead}'
    # eval mode runs the batched forward; a contradicting encoder setting is refused
    fast.eval()
    with torch.no_grad():
        inputs = fast.data_preprocessor(batch, False)['inputs']
        torch.testing.assert_close(fast._forward(inputs)['segmentation'],
                                   plain.eval()._forward(inputs)['segmentation'])
    with pytest.raises(ValueError, match='bev_encoder.history_no_grad=False'):
        build(tiny_model_cfg(history_no_grad=True, bev_encoder=dict(history_no_grad=False)))


def test_semantic_targets_missing_or_mismatched_is_a_clear_error():
    model = build(semantic_cfg()).train()
    data = model.data_preprocessor(collate([make_window()]), True)
    with pytest.raises(KeyError, match='gt_semantic_index.*LoadSemanticTargets'):
        model(**data, mode='loss')
    sample = data['data_samples'][0]
    add_semantic_targets(sample, TEACHER_DIM + 1)
    with pytest.raises(ValueError, match='same teacher'):
        model(**data, mode='loss')
    # LoadSemanticTargets' ignore mask reaches the loss: everything ignored -> no semantic loss
    add_semantic_targets(sample, TEACHER_DIM)
    assert model(**data, mode='loss')['raw_semantic'] > 0
    sample.gt_semantic_ignore = torch.ones(40, 40, dtype=torch.bool)
    assert model(**data, mode='loss')['raw_semantic'] == 0


# --------------------------------------------------------------------------- determinism
def test_deterministic_with_fixed_seed():
    cfg = tiny_model_cfg()
    batch = collate([make_window()])
    outs = []
    for _ in range(2):
        model = build(cfg, seed=123).eval()
        outs.append((model.state_dict(), model(**model.data_preprocessor(batch), mode='tensor')))
    (sd_a, out_a), (sd_b, out_b) = outs
    assert sd_a.keys() == sd_b.keys()
    assert all(torch.equal(sd_a[k], sd_b[k]) for k in sd_a)
    for key in out_a:
        assert torch.equal(out_a[key], out_b[key]), key
    other = build(cfg, seed=124)
    assert not torch.equal(other.bev_encoder.bev_queries, model.bev_encoder.bev_queries)


def test_no_hardcoded_cuda_in_the_package():
    pattern = re.compile(r"'cuda'|\"cuda\"")
    offenders = []
    pkg = osp.join(REPO_ROOT, 'tgrip')
    for root, _, files in os.walk(pkg):
        for name in files:
            if not name.endswith('.py'):
                continue
            path = osp.join(root, name)
            with open(path, encoding='utf-8') as f:
                for lineno, line in enumerate(f, 1):
                    if pattern.search(line):
                        offenders.append(f'{osp.relpath(path, REPO_ROOT)}:{lineno}: '
                                         f'{line.strip()}')
    # the only allowed place: the guarded compiled-kernel dispatch of the deformable attention
    allowed = [o for o in offenders if o.startswith(osp.join('tgrip', 'models', 'layers'))]
    assert len(allowed) == len(offenders), f'hard-coded CUDA device: {offenders}'


# --------------------------------------------------------------------------- configuration
def test_bev_grid_is_one_dict_shared_with_the_model():
    cfg = tiny_model_cfg(bev_grid=dict(xbound=(-12, 12, 1.0), ybound=(-16, 16, 1.0)))
    model = build(cfg)
    assert model.bev_encoder.bev_shape == (24, 32) and model.temporal.bev_size == (24, 32)
    cfg.model.bev_grid = None
    with pytest.raises(ValueError, match='bev_grid is not set'):
        MODELS.build(cfg.model)
    cfg = tiny_model_cfg()
    cfg.model.temporal.bev_size = (80, 80)
    with pytest.raises(ValueError, match='temporal.bev_size is set.*leave it unset'):
        MODELS.build(cfg.model)


def test_semantic_embed_dim_flows_from_the_teacher_config(tmp_path):
    """A user config names the teacher once; the head's width follows it."""
    config = tmp_path / 'tgrip_teacher_demo.py'
    config.write_text(
        f"_base_ = ['{DEMO_CFG}', '{TINY_CFG}']\n"
        "semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16', "
        "pretrained=None, embed_dim=24)\n"
        "model = dict(semantic_head=dict(_base_.semantic_head, "
        "out_channels=semantic_teacher['embed_dim']))\n")
    cfg = resolve_config_refs(Config.fromfile(str(config)))
    model = build(cfg)
    # one grid dict: the dataset's, read by the model
    assert cfg.model.bev_grid == cfg.train_dataloader.dataset.bev_grid == cfg.bev_grid
    assert model.temporal.bev_size == (80, 80)
    assert model.semantic_head.out_layer.out_channels == cfg.semantic_teacher.embed_dim == 24
    assert 'semantic' in model.loss_weighting.names
    cfg.model.semantic_head.out_channels = None
    with pytest.raises(ValueError, match='out_channels is not set'):
        MODELS.build(cfg.model)
    # the baseline drops the semantic loss but keeps every produced output's loss
    assert list(build(tiny_model_cfg()).head.losses) == ['segmentation', 'flow', 'centerness']
    bad = tiny_model_cfg()
    bad.model.head.losses.pop('flow')
    with pytest.raises(ValueError, match=r"\['flow'\] have no loss"):
        MODELS.build(bad.model)


def test_paper_config_builds_and_runs_a_cpu_forward():
    """PAPER config (EfficientViT-L2, 6 BEVFormer layers, 3 pyramids) at the full 200 x 200
    long-range grid; only the images are reduced (64 x 128 instead of 448 x 800) to keep this
    one CPU forward well under two minutes on 2 cores. The slowest test of the suite."""
    cfg = Config.fromfile(PAPER_CFG)
    cfg.model.bev_grid = Config.fromfile(
        osp.join(REPO_ROOT, 'configs', '_base_', 'ranges', 'long.py')).bev_grid
    model = build(cfg).eval()
    counts = model.log_num_params()
    assert 87e6 < counts['total'] < 88e6, counts  # see the report: 152 M minus stage 3 etc.
    assert len(model.bev_encoder.layers) == 6 and model.temporal.bev_size == (200, 200)
    assert len(model.head.task_heads) == 3 and not model.head.shared_pyramid
    window = make_window(bev_hw=(200, 200), img_hw=(64, 128))
    with torch.no_grad():
        out = model(**model.data_preprocessor(collate([window])), mode='tensor')
    assert out['segmentation'].shape == (1, 6, 2, 200, 200)
    assert out['flow'].shape == (1, 6, 2, 200, 200)
    assert out['centerness'].shape == (1, 6, 1, 200, 200)
    assert all(torch.isfinite(v).all() for v in out.values())
