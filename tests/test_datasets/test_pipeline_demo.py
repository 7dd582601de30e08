"""The full data pipeline of the demo config on the generated dataroot, and its tools."""
import os.path as osp
import subprocess
import sys

import numpy as np
import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope

from conftest import REPO_ROOT
from tgrip.registry import DATASETS
from tgrip.utils import resolve_config_refs

DEMO_CFG = osp.join(REPO_ROOT, 'configs', '_base_', 'datasets', 'nus_bev_demo.py')


def build(demo_dataroot, split):
    cfg = resolve_config_refs(Config.fromfile(DEMO_CFG))
    init_default_scope('tgrip')
    # the val infos' loader of the test scene: the generated dataroot's one val scene
    loader = cfg.train_dataloader if split == 'train' else cfg.test_dataloader
    loader.dataset.data_root = demo_dataroot
    return DATASETS.build(loader.dataset)


@pytest.mark.parametrize('split', ['train', 'val'])
def test_packed_window(demo_dataroot, split):
    np.random.seed(0)
    ds = build(demo_dataroot, split)
    assert len(ds) == 2  # one scene of 8 samples per split: 8 - 6 windows
    out = ds[0]
    inputs, sample = out['inputs'], out['data_samples']
    assert inputs['imgs'].shape == (3, 6, 3, 112, 200) and inputs['imgs'].dtype == torch.uint8
    assert inputs['cam2img'].shape == (3, 6, 3, 3)
    assert inputs['cam2ego'].shape == (3, 6, 4, 4)
    assert inputs['ego2present'].shape == (3, 4, 4)
    torch.testing.assert_close(inputs['ego2present'][2], torch.eye(4))
    # ego-motion of consecutive frames composes to ego(t-2) -> ego(present)
    composed = inputs['ego_prev2cur'][2] @ inputs['ego_prev2cur'][1]
    torch.testing.assert_close(composed, inputs['ego2present'][0], atol=1e-4, rtol=0)
    assert inputs['ego2present'][0][:3, 3].norm() > 1.0  # the demo ego drives
    aug = inputs['bev_aug']
    assert torch.equal(aug, torch.eye(4)) == (split == 'val')
    assert sample.gt_segmentation.shape == (6, 80, 80)
    assert sample.gt_flow.shape == (6, 2, 80, 80) and sample.gt_offset.shape == (6, 2, 80, 80)
    assert sample.gt_instance.dtype == torch.int32
    assert sample.gt_segmentation.sum() > 0, 'the demo windows contain vehicles'
    assert sample.token == ds.get_data_info(0)['token']
    assert sample.bev_grid['xbound'] == (-40.0, 40.0, 1.0)
    # images are real renderings, not blank
    assert inputs['imgs'].float().std() > 10


def test_browse_dataset_writes_pictures(demo_dataroot, tmp_path):
    out = subprocess.run(
        [sys.executable, osp.join(REPO_ROOT, 'tools', 'browse_dataset.py'), DEMO_CFG,
         '--out', str(tmp_path), '--num', '1', '--cfg-options',
         f'train_dataloader.dataset.data_root={demo_dataroot}'],
        capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    pngs = list(tmp_path.glob('*.png'))
    assert len(pngs) == 1
    import cv2
    img = cv2.imread(str(pngs[0]))
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50


def test_benchmark_data_section(demo_dataroot, tmp_path):
    out = subprocess.run(
        [sys.executable, osp.join(REPO_ROOT, 'tools', 'benchmark.py'), '--data', DEMO_CFG,
         '--workers', '0', '--windows', '2', '--repeats', '1', '--json',
         str(tmp_path / 'b.json'), '--cfg-options',
         f'train_dataloader.dataset.data_root={demo_dataroot}'],
        capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    import json
    rows = json.loads((tmp_path / 'b.json').read_text())['rows']
    assert rows[0]['windows'] == 2 and rows[0]['windows_per_s'] > 0
    assert 'windows/s' in out.stdout and 'machine' in out.stdout
