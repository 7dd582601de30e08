"""configs/demo/demo_baseline_curve.py and demo_baseline_long.py (docs/benchmarks.md, "What limits
the demo"): the demo's stage 1 with more epochs and a validation after each, and tools/train.py
runs it."""
import os.path as osp

import numpy as np
import pytest

from conftest import REPO_ROOT
from fixtures.tools import load_tool
from tgrip.utils import load_config

CURVE = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline_curve.py')
BASELINE = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
LONG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline_long.py')
HIRES = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline_curve_hires.py')


def test_the_curve_is_the_demo_stage_1_trained_longer():
    curve, demo = load_config(CURVE), load_config(BASELINE)
    assert curve.train_cfg.max_epochs == 6 > demo.train_cfg.max_epochs
    assert curve.train_cfg.val_interval == 1
    assert curve.param_scheduler[0].end == 6 and curve.param_scheduler[0].eta_max == demo.lr
    for key in ('model', 'train_dataloader', 'val_dataloader', 'test_dataloader',
                'optim_wrapper', 'nms_kernel', 'randomness'):
        assert curve.get(key) == demo.get(key), key


def test_the_long_run_is_the_curve_on_longer_scenes_for_more_epochs():
    long, curve = load_config(LONG), load_config(CURVE)
    assert long.train_cfg.max_epochs == 9 and long.train_cfg.val_interval == 1
    assert long.param_scheduler[0].end == 9 and long.param_scheduler[0].eta_max == curve.lr
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        assert long[loader].dataset.data_root == 'data/demo_long/'
        assert curve[loader].dataset.data_root == 'data/demo/'
        assert dict(long[loader].dataset, data_root=None) == \
            dict(curve[loader].dataset, data_root=None), loader
    for key in ('model', 'optim_wrapper', 'nms_kernel', 'randomness'):
        assert long.get(key) == curve.get(key), key


def test_the_hires_curve_changes_only_the_image_size_and_the_epochs():
    hires, curve = load_config(HIRES), load_config(CURVE)
    assert hires.train_cfg.max_epochs == 12 and hires.param_scheduler[0].end == 12
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        ours, theirs = hires[loader].dataset.pipeline, curve[loader].dataset.pipeline
        assert [t['type'] for t in ours] == [t['type'] for t in theirs]
        for a, b in zip(ours, theirs):
            if a['type'] == 'LoadMultiViewImages':
                assert (a['decode_scale'], b['decode_scale']) == (0.5, 0.25)
            elif a['type'] == 'MultiViewImageAug':
                assert tuple(a['final_size']) == (224, 400)
                assert tuple(b['final_size']) == (112, 200)
                assert np.allclose(a['resize_scale'], 2 * np.asarray(b['resize_scale']))
                assert dict(a, final_size=None, resize_scale=None) == \
                    dict(b, final_size=None, resize_scale=None)
            else:
                assert a == b
        assert dict(hires[loader].dataset, pipeline=None) == \
            dict(curve[loader].dataset, pipeline=None), loader
    for key in ('model', 'optim_wrapper', 'nms_kernel', 'randomness'):
        assert hires.get(key) == curve.get(key), key


@pytest.mark.parametrize('config', [CURVE, LONG, HIRES], ids=['curve', 'long', 'hires'])
def test_train_tool_runs_the_curve_config(config, demo_dataroot, tmp_path):
    """One epoch of two windows on the conftest dataroot (its one val scene), validated."""
    root = demo_dataroot.rstrip('/') + '/'
    work = tmp_path / 'curve'
    load_tool('train').main([
        config, '--work-dir', str(work), '--cfg-options', 'train_cfg.max_epochs=1',
        'param_scheduler.0.end=1', f'train_dataloader.dataset.data_root={root}',
        'train_dataloader.dataset.indices=2', f'val_dataloader.dataset.data_root={root}',
        'val_dataloader.dataset.scenes=None'])
    assert (work / 'epoch_1.pth').is_file()
    assert list(work.glob('best_bev_vpq_epoch_1.pth'))
