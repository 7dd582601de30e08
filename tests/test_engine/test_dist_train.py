"""DDP on CPU: 2 gloo processes train, and their validation equals a single-process test.

``tools/dist_train.sh CONFIG 2`` (torch.distributed.run of this interpreter) on the
conftest dataroot (tests/fixtures/tgrip_tiny_train.py: 2 epochs; the 2 train windows are split
over the 2 ranks, so every iteration all-reduces gradients; the 2 val windows are split too, so
the metric must gather the per-window sums from both ranks). Without a GPU, tools/train.py
initialises gloo itself, wraps the model without device ids and averages the batch-norm
statistics over the ranks at every epoch end (tgrip.utils.setup_cpu_distributed). The metric of
the distributed validation after epoch 2 must equal exactly the one ``tools/test.py`` computes in
one process from the epoch-2 checkpoint on the same windows.
"""
import glob
import json
import os
import os.path as osp
import socket
import subprocess
import sys

from conftest import REPO_ROOT
from tgrip.utils import safe_torch_load

CONFIG = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
KEYS = ('bev/iou', 'bev/vpq', 'bev/sq', 'bev/rq', 'bev/iou_t0', 'bev/iou_t1', 'bev/iou_t2',
        'bev/iou_t3', 'bev/iou_t4')


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def data_options(root):
    return ['--cfg-options'] + [f'{loader}.dataset.data_root={root}'
                                for loader in ('train_dataloader', 'val_dataloader',
                                               'test_dataloader')]


def run(cmd, **extra_env):
    env = dict(os.environ, OMP_NUM_THREADS='1', PYTHONPATH=REPO_ROOT, **extra_env)
    out = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=600,
                         env=env)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-6000:]
    return log


def last_val_metrics(work_dir):
    (scalars, ) = glob.glob(osp.join(work_dir, '*', 'vis_data', 'scalars.json'))
    rows = [json.loads(line) for line in open(scalars)]
    vals = [r for r in rows if 'bev/vpq' in r]
    assert len(vals) == 2  # one validation per epoch
    return vals[-1]


def test_two_process_gloo_training_metric_equals_single_process(demo_dataroot, tmp_path):
    work = tmp_path / 'ddp'
    # the shipped launcher: tools/dist_train.sh CONFIG GPUS [train.py args]
    log = run(['bash', osp.join(REPO_ROOT, 'tools', 'dist_train.sh'), CONFIG, '2',
               '--work-dir', str(work), *data_options(demo_dataroot)],
              PYTHON=sys.executable, PORT=str(free_port()))
    assert 'Distributed training: True' in log
    assert "backend='gloo'" in log  # the config the Runner printed
    ddp = last_val_metrics(str(work))
    assert ddp['bev/num_windows'] == 2  # both ranks' windows, each once
    ckpt = safe_torch_load(work / 'epoch_2.pth', map_location='cpu')
    assert ckpt['meta']['iter'] == 2  # 2 windows / 2 ranks = 1 iteration per epoch
    assert len(ckpt['rng_states']) == 2  # one per rank

    single = tmp_path / 'single'
    run([sys.executable, osp.join(REPO_ROOT, 'tools', 'test.py'), CONFIG,
         str(work / 'epoch_2.pth'), '--work-dir', str(single), *data_options(demo_dataroot)])
    (result, ) = [p for p in glob.glob(osp.join(single, '*', '*.json'))]
    one = json.load(open(result))
    assert one['bev/num_windows'] == 2  # written by mmengine's logger (an int became null)
    for key in KEYS:
        assert one[key] == ddp[key], (key, one[key], ddp[key])
    assert ddp['bev/iou'] > 0  # not two empty evaluations

    # tools/dist_test.sh: 2 ranks evaluate the same checkpoint, the gathered metric is the same
    dist = tmp_path / 'dist_test'
    run(['bash', osp.join(REPO_ROOT, 'tools', 'dist_test.sh'), CONFIG, str(work / 'epoch_2.pth'),
         '2', '--work-dir', str(dist), *data_options(demo_dataroot)],
        PYTHON=sys.executable, PORT=str(free_port()))
    (result, ) = [p for p in glob.glob(osp.join(dist, '*', '*.json'))]
    two = json.load(open(result))
    assert two['bev/num_windows'] == 2, sorted(two)
    for key in KEYS:
        assert two[key] == one[key], (key, two[key], one[key])
