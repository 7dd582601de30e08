"""--resume with the real (tiny) TGRIP: killed after epoch 1, resumed, equals an uninterrupted run.

tools/train.py in subprocesses on the conftest dataroot (tests/fixtures/tgrip_tiny_train.py):
2 epochs x 2 windows, BEV rigid + image augmentation (numpy), dropout / drop-path (torch),
validation after every epoch. Equality is exact (atol 0) because the RandomStateHook of
default_runtime.py stores the generators' states in the checkpoint and restores them on resume,
and keeps validation from perturbing the training stream; without it the dropout masks and
augmentation draws of epoch 2 would differ from the uninterrupted run's.
"""
import glob
import os.path as osp
import subprocess
import sys

import torch

from conftest import REPO_ROOT
from tgrip.utils.checkpoint import safe_torch_load

CONFIG = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
KILLED = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train_interrupted.py')


def data_options(root):
    return ['--cfg-options'] + [f'{loader}.dataset.data_root={root}'
                                for loader in ('train_dataloader', 'val_dataloader',
                                               'test_dataloader')]


def train(config, work_dir, root, *extra, expect_ok=True):
    cmd = [sys.executable, osp.join(REPO_ROOT, 'tools', 'train.py'), config, '--work-dir',
           str(work_dir), *extra, *data_options(root)]
    out = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    log = out.stdout + out.stderr
    assert (out.returncode == 0) == expect_ok, log[-5000:]
    return log


def state(path):
    # the weights-only loader of the tools: every real checkpoint (epoch, best, stage1, resumed)
    # must load through it
    return safe_torch_load(path, map_location='cpu')['state_dict']


TINY_GRID = dict(xbound=[-20.0, 20.0, 1.0], ybound=[-20.0, 20.0, 1.0])


def test_resumed_real_model_equals_uninterrupted(demo_dataroot, tmp_path):
    killed = tmp_path / 'killed'
    log = train(KILLED, killed, demo_dataroot, expect_ok=False)
    assert 'simulated interruption after 1 epochs' in log
    assert osp.isfile(killed / 'epoch_1.pth') and not osp.isfile(killed / 'epoch_2.pth')
    ckpt = safe_torch_load(killed / 'epoch_1.pth', map_location='cpu')
    assert ckpt['meta']['tgrip'] == dict(bev_grid=TINY_GRID, teacher=None, embed_dim=None)
    assert len(ckpt['rng_states']) == 1 and {'torch', 'numpy', 'python'} <= set(
        ckpt['rng_states'][0])

    log = train(CONFIG, killed, demo_dataroot, '--resume')
    assert 'resumed epoch: 1' in log and 'RandomStateHook: restored' in log
    assert osp.isfile(killed / 'epoch_2.pth')

    straight = tmp_path / 'straight'
    train(CONFIG, straight, demo_dataroot)

    resumed, uninterrupted = state(killed / 'epoch_2.pth'), state(straight / 'epoch_2.pth')
    assert resumed.keys() == uninterrupted.keys()
    for key in uninterrupted:
        torch.testing.assert_close(resumed[key], uninterrupted[key], rtol=0, atol=0,
                                   msg=lambda m: f'{key}: {m}')
    # epoch 2 did train (the comparison is not of two untouched copies)
    first = state(killed / 'epoch_1.pth')
    moved = [k for k in first if first[k].is_floating_point()
             and not torch.equal(first[k], uninterrupted[k])]
    assert len(moved) > 0.5 * len(first)
    # StageCheckpointHook published the best-by-VPQ weights without the loss weights. (The two
    # runs may pick different epochs: the killed run never validated epoch 1.)
    (best, ) = glob.glob(str(straight / 'best_bev_vpq_epoch_*.pth'))
    published, source = state(straight / 'stage1.pth'), state(best)
    assert not any(k.startswith(('loss_weighting.', 'semantic_head.')) for k in published)
    assert set(published) == {k for k in source if not k.startswith('loss_weighting.')}
    for key in published:
        assert torch.equal(published[key], source[key]), key
    assert osp.isfile(killed / 'stage1.pth')
    for path in (killed / 'stage1.pth', killed / 'epoch_2.pth', best):
        assert safe_torch_load(path)['meta']['tgrip']['bev_grid'] == TINY_GRID, path
