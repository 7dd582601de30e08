"""A converted authors' checkpoint runs through tools/test.py (official config, demo data)."""
import json
import os.path as osp
import subprocess
import sys

import torch

from conftest import REPO_ROOT
from tgrip.official import rule_state_dict

CONVERTER = osp.join(REPO_ROOT, 'tools', 'model_converters', 'tgrip_official_to_mmengine.py')
TEST = osp.join(REPO_ROOT, 'tools', 'test.py')
CONFIG = osp.join(REPO_ROOT, 'configs', 'official', 'tgrip_official_clipb16_long.py')


def test_converted_checkpoint_scores_on_demo_data(tmp_path, demo_dataroot):
    src, dst = tmp_path / 'TGRIP_rule.ckpt', tmp_path / 'tgrip_rule.pth'
    torch.save(dict(state_dict=rule_state_dict(salt=1), epoch=0), src)
    res = subprocess.run([sys.executable, CONVERTER, str(src), str(dst)], capture_output=True,
                         text=True, cwd=REPO_ROOT)
    assert res.returncode == 0, res.stderr
    # the demo files are 400x225 (a quarter of nuScenes'): resize 1.0 and a 224x400 input keep
    # the authors' crop-and-stretch; one window keeps the paper-size model affordable on a CPU
    options = [f'test_dataloader.dataset.data_root={demo_dataroot}/',
               'test_dataloader.num_workers=0', 'test_dataloader.persistent_workers=False',
               'test_dataloader.dataset.indices=1',
               'test_dataloader.dataset.pipeline.1.final_size=(224,400)',
               'test_dataloader.dataset.pipeline.1.resize_scale=(0.99,1.01)']
    work = tmp_path / 'work'
    res = subprocess.run([sys.executable, TEST, CONFIG, str(dst), '--work-dir', str(work),
                          '--cfg-options', *options], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=1500)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert 'bev/vpq' in res.stdout and 'bev/iou' in res.stdout
    results = list(work.rglob('*.json'))
    metrics = [json.load(open(p)) for p in results]
    assert any(m.get('bev/num_windows') == 1.0 for m in metrics), metrics
