"""tools/export.py: a deployable checkpoint without the semantic head and the training state,
whose model gives exactly the full model's predictions."""
import os.path as osp
import subprocess
import sys

import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope

from conftest import REPO_ROOT
from tests.fixtures.bev_batch import (TINY_CFG, add_semantic_targets, collate, make_window,
                                      tiny_model_cfg)
from tgrip.registry import MODELS
from tgrip.utils import safe_torch_load

EXPORT = osp.join(REPO_ROOT, 'tools', 'export.py')
TEACHER_DIM = 16


def run_export(*args):
    out = subprocess.run([sys.executable, EXPORT, *map(str, args)], capture_output=True,
                         text=True, timeout=300)
    return out.returncode, out.stdout + out.stderr


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    """A tiny TGRIP with a semantic head after one optimiser step, saved like the Runner does."""
    tmp = tmp_path_factory.mktemp('export')
    cfg = tiny_model_cfg(semantic_head=dict(Config.fromfile(TINY_CFG).semantic_head,
                                            out_channels=TEACHER_DIM))
    cfg.default_scope = 'tgrip'
    # training-only top-level settings the deploy config must not keep
    cfg.train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=1)
    cfg.optim_wrapper = dict(type='OptimWrapper', optimizer=dict(type='AdamW', lr=1e-3))
    cfg_path = tmp / 'tiny_semantic.py'
    cfg.dump(str(cfg_path))
    torch.manual_seed(0)
    model = MODELS.build(cfg.model).train()
    windows = [make_window(seed=i) for i in range(2)]
    for i, w in enumerate(windows):
        add_semantic_targets(w['data_samples'], TEACHER_DIM, seed=i)
    optim = torch.optim.AdamW(model.parameters(), lr=1e-3)
    data = model.data_preprocessor(collate(windows), True)
    total, _ = model.parse_losses(model(**data, mode='loss'))
    total.backward()
    optim.step()  # moves the batch-norm statistics and weights off their init
    ckpt = tmp / 'epoch_1.pth'
    torch.save(dict(meta=dict(cfg=cfg.pretty_text, epoch=1, iter=1, seed=0),
                    state_dict=model.state_dict(), optimizer=optim.state_dict(),
                    message_hub=dict(log_scalars={}, runtime_info={'epoch': 1}),
                    param_schedulers=[]), str(ckpt))
    return model.eval(), cfg_path, ckpt, tmp


@pytest.mark.parametrize('with_config', [True, False])
def test_export_drops_training_parts_and_predicts_identically(trained, with_config):
    model, cfg_path, ckpt, tmp = trained
    out = tmp / f'deploy_{with_config}.pth'
    args = [ckpt, '--out', out] + (['--config', cfg_path] if with_config else [])
    code, log = run_export(*args)
    assert code == 0, log[-4000:]

    exported = safe_torch_load(str(out), map_location='cpu')
    assert set(exported) == {'meta', 'state_dict'}  # no optimizer / schedulers / message hub
    keys = list(exported['state_dict'])
    assert not [k for k in keys if k.startswith(('semantic_head.', 'loss_weighting.', 'losses.'))]
    assert any(k.startswith('semantic_head.') for k in model.state_dict())  # it had them
    assert set(keys) == {k for k in model.state_dict()
                         if not k.startswith(('semantic_head.', 'loss_weighting.'))}
    assert exported['meta']['epoch'] == 1
    assert {'semantic_head', 'loss_weighting'} <= set(exported['meta']['dropped_modules'])

    deploy_cfg = Config.fromfile(osp.splitext(str(out))[0] + '.py')
    assert deploy_cfg.model.semantic_head is None and deploy_cfg.model.loss_weighting is None
    assert 'train_cfg' not in deploy_cfg and 'optim_wrapper' not in deploy_cfg
    init_default_scope('tgrip')
    deploy = MODELS.build(deploy_cfg.model)
    deploy.load_state_dict(exported['state_dict'], strict=True)
    deploy.eval()
    assert deploy.semantic_head is None
    assert sum(p.numel() for p in deploy.parameters()) < sum(p.numel() for p in model.parameters())

    batch = collate([make_window(seed=7), make_window(seed=8)])
    full = model.predict(**model.data_preprocessor(batch))
    mine = deploy.predict(**deploy.data_preprocessor(batch))
    for a, b in zip(full, mine):
        for field in ('pred_instance', 'pred_segmentation', 'pred_flow', 'pred_centerness'):
            assert torch.equal(a.get(field), b.get(field)), field


def test_export_errors_are_clear(trained, tmp_path):
    _, _, ckpt, _ = trained
    bare = tmp_path / 'no_meta.pth'
    torch.save(dict(state_dict=safe_torch_load(str(ckpt))['state_dict']),
               str(bare))
    code, log = run_export(bare, '--out', tmp_path / 'x.pth')
    assert code != 0 and 'pass the training config with --config' in log
    # a config of another model: the strict check refuses to write a broken file
    other = tiny_model_cfg()
    other.model.backbone.model_name = 'efficientvit_b1'
    other.model.neck.in_channels = (64, 128)
    other_path = tmp_path / 'other.py'
    other.dump(str(other_path))
    code, log = run_export(ckpt, '--config', other_path, '--out', tmp_path / 'y.pth')
    assert code != 0 and 'does not match the deploy model' in log
    assert not osp.exists(tmp_path / 'y.pth')
