"""tools/device_check.py: the training step, the test window, streaming and bf16 run on the CPU
here (the device-vs-CPU comparison is skipped there, said so); on a GPU machine the whole check,
the comparison included, runs on the GPU."""
import os.path as osp

import pytest
import torch

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def run_check(demo_dataroot, capsys, device):
    root = f'{demo_dataroot}/'
    code = load_tool('device_check').main([
        DEMO_CFG, '--device', device, '--cfg-options',
        f'train_dataloader.dataset.data_root={root}', f'test_dataloader.dataset.data_root={root}'])
    return code, capsys.readouterr().out


def test_device_check_on_cpu_runs_every_step_and_skips_the_self_comparison(demo_dataroot,
                                                                          capsys):
    code, out = run_check(demo_dataroot, capsys, 'cpu')
    assert code == 0, out
    assert out.count('[ok]') == 6 and 'FAIL' not in out and 'device check passed' in out
    assert '[skip] device forward vs the CPU forward: the device is the CPU' in out


@pytest.mark.skipif(not torch.cuda.is_available(),
                    reason='needs a CUDA GPU: the device-vs-CPU forward comparison has no second '
                    'device on a CPU-only machine (the suite hides GPUs: CUDA_VISIBLE_DEVICES='
                    '"" in conftest; run with a GPU visible to include it)')
def test_device_check_on_gpu_compares_with_the_cpu(demo_dataroot, capsys):
    code, out = run_check(demo_dataroot, capsys, 'cuda')
    assert code == 0, out
    assert out.count('[ok]') == 7 and 'device forward equals the CPU forward' in out
