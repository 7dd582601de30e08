"""Overfit: the tiny TGRIP memorises one demo window through the whole training stack.

The Runner trains the tiny model (tests/fixtures/tgrip_tiny_train.py: 40 x 40 cells, here with
56 x 100 network images) on one fixed window of the conftest demo dataroot, without
augmentation, with the paper's optimiser (AdamW, clip 5, a OneCycle-shaped lr) and losses (top-k
CE, smooth-L1 flow, MSE centerness, uncertainty weighting), then validates on the same window
through the real post-processing (``TGRIP.predict``) and ``BEVInstanceMetric``. VPQ >= 0.8
means model, losses, post-processing and metric are wired right (a wrong sign, transposed flow,
shifted grid or broken id propagation keeps VPQ far below that).

Measured on this 2-core CPU (~40 s): VPQ 0.883 (seed 0) / 0.863 (seed 1), IoU 1.00, identical
with 1 and 2 threads, against a ceiling of 0.907 that the post-processing reaches when fed the
ground truth itself (one vehicle of this window is born after t = 0 and gets no id, as in the
references). Window 1 was rejected: two touching cars there are split or merged by the 5-cell NMS
depending on float rounding, so its VPQ flips between ~0.83 and ~0.90 with the thread count.
"""
import os.path as osp

import pytest
from mmengine.config import Config

from conftest import REPO_ROOT
from tgrip.utils import resolve_config_refs

CONFIG = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
ITERS = 120
WINDOW = 0


@pytest.fixture()
def overfit_cfg(demo_dataroot, tmp_path):
    cfg = resolve_config_refs(Config.fromfile(CONFIG))
    # one window of the train split, no augmentation, for training and for validation
    # 56 x 100 images (1/4 of the 400 x 225 files): half the time per iteration, same result
    pipeline = cfg.val_dataloader.dataset.pipeline
    pipeline[0].decode_scale = 0.25
    pipeline[1].update(final_size=(56, 100), resize_scale=0.25)
    dataset = dict(cfg.val_dataloader.dataset, data_root=demo_dataroot,
                   ann_file='tgrip_infos_train.pkl', indices=[WINDOW])
    cfg.train_dataloader.dataset = dict(dataset, test_mode=False)
    # an endless sampler: mmengine's iteration loop otherwise restarts the one-window loader
    # every iteration, with a 2 s pause each time
    cfg.train_dataloader.sampler = dict(type='InfiniteSampler', shuffle=False)
    cfg.val_dataloader.dataset = dict(dataset, test_mode=True)
    cfg.test_dataloader = cfg.val_dataloader
    cfg.train_cfg = dict(type='IterBasedTrainLoop', max_iters=ITERS, val_interval=ITERS)
    # the OneCycle shape (from lr/3, short warm-up, linear decay to lr/20) from relative
    # schedulers, which keep the per-group lr multiplier below (OneCycleLR sets absolute lrs)
    cfg.param_scheduler = [
        dict(type='LinearLR', start_factor=1 / 3, end_factor=1.0, begin=0, end=4, by_epoch=False),
        dict(type='LinearLR', start_factor=1.0, end_factor=0.05, begin=4, end=ITERS,
             by_epoch=False)]
    # The learned uncertainty weights start equal (s_k = 0) and, at the base lr, move only ~0.2
    # in a short run, so the small centerness / flow losses stay under-weighted and the centres
    # (peaks of probability + centerness) stay blurred: VPQ plateaus near 0.78 on this window
    # after 80 iterations. Ten times the lr on the s_k lets them settle within the run.
    cfg.optim_wrapper.paramwise_cfg = dict(custom_keys={'loss_weighting': dict(lr_mult=10.0)})
    cfg.default_hooks.checkpoint = dict(type='CheckpointHook', by_epoch=False, interval=ITERS,
                                        save_best=None, save_last=False)
    cfg.default_hooks.logger = dict(type='LoggerHook', interval=20)
    cfg.log_processor = dict(type='LogProcessor', by_epoch=False, window_size=20)
    cfg.custom_hooks = []
    cfg.visualizer.name = f'overfit_{tmp_path.name}'  # not the global instance of other tests
    cfg.work_dir = str(tmp_path)
    return cfg


def test_tiny_model_overfits_one_window(overfit_cfg):
    from mmengine.runner import Runner

    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    runner = Runner.from_cfg(overfit_cfg)
    assert len(runner.train_dataloader.dataset) == 1
    runner.train()
    hub = runner.message_hub
    vpq, iou = hub.get_scalar('val/bev/vpq').current(), hub.get_scalar('val/bev/iou').current()
    sample = runner.val_dataloader.dataset[0]['data_samples']
    assert int(sample.gt_instance[1:].max()) >= 3, 'the window should hold several vehicles'
    assert iou >= 0.9, f'IoU {iou:.3f} after {ITERS} iterations'
    assert vpq >= 0.8, f'VPQ {vpq:.3f} after {ITERS} iterations (IoU {iou:.3f})'
