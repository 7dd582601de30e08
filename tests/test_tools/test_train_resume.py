"""tools/train.py end to end on a trivial registered model: train, interrupt, resume."""
import glob
import os.path as osp
import subprocess
import sys

import torch

from conftest import REPO_ROOT
from tgrip.utils import safe_torch_load

CONFIG = osp.join(REPO_ROOT, 'tests', 'fixtures', 'toy_train.py')
KILLED_CONFIG = osp.join(REPO_ROOT, 'tests', 'fixtures', 'toy_train_interrupted.py')


def train(work_dir, *extra, config=CONFIG, expect_ok=True):
    cmd = [sys.executable, osp.join(REPO_ROOT, 'tools', 'train.py'), config,
           '--work-dir', str(work_dir), *extra]
    # Run from another directory: the installed package and load_config find everything.
    out = subprocess.run(cmd, cwd=str(work_dir.parent), capture_output=True, text=True,
                         timeout=300)
    log = out.stdout + out.stderr
    assert (out.returncode == 0) == expect_ok, log[-5000:]
    return log


def weights(path):
    return safe_torch_load(path, map_location='cpu')['state_dict']


def test_train_then_resume_equals_uninterrupted(tmp_path):
    interrupted = tmp_path / 'interrupted'
    interrupted.mkdir()
    log = train(interrupted, config=KILLED_CONFIG, expect_ok=False)
    assert 'simulated interruption' in log
    assert osp.isfile(interrupted / 'iter_2.pth')
    assert not osp.isfile(interrupted / 'iter_4.pth')

    log = train(interrupted, '--resume')  # 'auto': latest checkpoint of the work dir
    assert 'resumed' in log.lower() and 'iter_2.pth' in log
    assert osp.isfile(interrupted / 'iter_4.pth')

    straight = tmp_path / 'straight'
    straight.mkdir()
    train(straight)

    resumed_w = weights(interrupted / 'iter_4.pth')
    straight_w = weights(straight / 'iter_4.pth')
    assert resumed_w.keys() == straight_w.keys()
    for key in straight_w:
        torch.testing.assert_close(resumed_w[key], straight_w[key], rtol=0, atol=0)
    # and training did move the weights away from the iteration-2 state
    first = weights(interrupted / 'iter_2.pth')
    assert not torch.equal(first['linear.weight'], straight_w['linear.weight'])


def test_resume_from_explicit_path_and_missing_path(tmp_path):
    work = tmp_path / 'explicit'
    work.mkdir()
    train(work, config=KILLED_CONFIG, expect_ok=False)
    log = train(work, '--resume', str(work / 'iter_2.pth'))
    assert osp.isfile(work / 'iter_4.pth')
    assert 'iter_2.pth' in log

    cmd = [sys.executable, osp.join(REPO_ROOT, 'tools', 'train.py'), CONFIG, '--work-dir',
           str(work), '--resume', str(work / 'nope.pth')]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode != 0
    assert 'nope.pth' in out.stderr and 'does not exist' in out.stderr


def test_default_work_dir_is_config_stem(tmp_path):
    sys.path.insert(0, osp.join(REPO_ROOT, 'tools'))
    try:
        import train as train_tool
    finally:
        sys.path.pop(0)
    args = train_tool.parse_args([CONFIG])
    cfg = train_tool.build_cfg(args)
    assert cfg.work_dir == osp.join('./work_dirs', 'toy_train')
    args = train_tool.parse_args([CONFIG, '--amp'])
    assert train_tool.build_cfg(args).optim_wrapper.type == 'FiniteAmpOptimWrapper'
    assert glob.glob(osp.join(REPO_ROOT, 'tools', '*.sh'))
