"""A diverging run stops with a message naming the iteration and the loss terms, exits non-zero,
and never writes a checkpoint with NaN / inf; ``--resume auto`` continues from a finite one."""
import glob
import os.path as osp
import subprocess
import sys

import pytest
import torch

from conftest import REPO_ROOT
from tgrip.utils.checkpoint import (NonFiniteCheckpointError, atomic_save_checkpoint,
                                    find_resumable_checkpoint, non_finite_tensors,
                                    safe_torch_load)

TOY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'toy_train.py')
TINY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
# AdamW moves every weight by ~lr in its first step: 1e30 sends the next loss to inf
DIVERGE = 'optim_wrapper.optimizer.lr=1e30'


def train(config, work_dir, *options, cwd=None):
    cmd = [sys.executable, osp.join(REPO_ROOT, 'tools', 'train.py'), config, '--work-dir',
           str(work_dir), '--cfg-options', DIVERGE, 'param_scheduler=[]', *options]
    out = subprocess.run(cmd, cwd=str(cwd or work_dir.parent), capture_output=True, text=True,
                         timeout=600)
    return out.returncode, out.stdout + out.stderr


def checkpoints(work_dir):
    return sorted(glob.glob(osp.join(str(work_dir), '*.pth')))


def assert_all_finite(work_dir):
    for path in checkpoints(work_dir):
        ckpt = safe_torch_load(path, map_location='cpu')
        assert not non_finite_tensors(ckpt['state_dict']), path


def test_diverging_run_stops_and_saves_only_finite_weights(tmp_path):
    work = tmp_path / 'toy'
    code, log = train(TOY, work, 'default_hooks.checkpoint.interval=1')
    assert code != 0, log[-3000:]
    assert 'NonFiniteTrainingError' in log and 'training stopped at iteration 2' in log, log[-3000:]
    assert 'the loss is inf' in log or 'the loss is nan' in log
    assert [osp.basename(p) for p in checkpoints(work)] == ['iter_1.pth']
    assert_all_finite(work)
    # resume picks the last finite checkpoint
    assert find_resumable_checkpoint(str(work)).endswith('iter_1.pth')


def test_skip_mode_skips_a_bounded_number_of_steps(tmp_path):
    work = tmp_path / 'skip'
    code, log = train(TOY, work, "optim_wrapper.type=FiniteOptimWrapper",
                      "optim_wrapper.non_finite=skip", 'optim_wrapper.max_skips=2',
                      'train_cfg.max_iters=6')
    assert code != 0, log[-3000:]
    assert 'step skipped (1 in a row' in log, log[-3000:]
    assert '2 such steps in a row (optim_wrapper.max_skips=2)' in log
    assert_all_finite(work)


def test_tgrip_run_names_the_non_finite_loss_terms(demo_dataroot, tmp_path):
    work = tmp_path / 'tiny'
    roots = [f'{split}_dataloader.dataset.data_root={demo_dataroot}'
             for split in ('train', 'val', 'test')]
    code, log = train(TINY, work, *roots, 'custom_hooks=[]')
    assert code != 0, log[-3000:]
    line = next(line for line in log.splitlines() if 'training stopped at iteration' in line)
    assert 'non-finite terms:' in line and 'loss_' in line, line
    assert not osp.exists(work / 'stage1.pth')
    assert_all_finite(work)


def test_a_checkpoint_with_nan_is_never_written(tmp_path):
    out = tmp_path / 'epoch_1.pth'
    with pytest.raises(NonFiniteCheckpointError, match='w.*NaN'):
        atomic_save_checkpoint(dict(meta={}, state_dict={'w': torch.tensor([1.0, float('nan')])}),
                               str(out))
    assert not out.exists() and not glob.glob(str(tmp_path / '.*'))


def test_resume_auto_passes_over_an_old_nan_checkpoint(tmp_path):
    """Files of a run that diverged before the guard existed: --resume auto skips them."""
    good, bad = tmp_path / 'iter_1.pth', tmp_path / 'iter_2.pth'
    torch.save(dict(meta={}, state_dict={'w': torch.ones(2)}), good)
    torch.save(dict(meta={}, state_dict={'w': torch.tensor([float('inf'), 0.0])}), bad)
    (tmp_path / 'last_checkpoint').write_text(str(bad))
    messages = []
    assert find_resumable_checkpoint(str(tmp_path), log=messages.append) == str(good)
    assert 'NaN / inf' in messages[0]
