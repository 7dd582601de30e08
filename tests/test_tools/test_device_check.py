"""tools/device_check.py runs its whole check (train one iteration, test one window, stream,
bf16) on the CPU, the device this suite has; on a GPU machine a maintainer runs it there."""
import os.path as osp

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def test_device_check_passes_on_cpu(demo_dataroot, capsys):
    root = f'{demo_dataroot}/'
    code = load_tool('device_check').main([
        DEMO_CFG, '--device', 'cpu', '--cfg-options', f'train_dataloader.dataset.data_root={root}',
        f'test_dataloader.dataset.data_root={root}'])
    out = capsys.readouterr().out
    assert code == 0, out
    assert out.count('[ok]') == 7 and 'FAIL' not in out and 'device check passed' in out
