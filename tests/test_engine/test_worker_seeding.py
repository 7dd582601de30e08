"""DataLoader workers: augmentation differs per epoch, is reproducible from the seed, and a
resumed run (fresh loader, restored main-process RNG) replays the same epoch.

The demo dataset config with its full train pipeline (random BEV rigid augmentation: the packed
``bev_aug`` matrix is the draw), 2 workers, built by mmengine's Runner.build_dataloader as
training does. The control, mmengine's default worker seeding, replays epoch 0 every epoch.
"""
import copy
import os.path as osp

import numpy as np
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from mmengine.runner import Runner

from conftest import REPO_ROOT
from tgrip.utils import resolve_config_refs

DEMO_DATA = osp.join(REPO_ROOT, 'configs', '_base_', 'datasets', 'nus_bev_demo.py')


def loader_cfg(root, worker_init_fn):
    cfg = copy.deepcopy(resolve_config_refs(Config.fromfile(DEMO_DATA)).train_dataloader)
    cfg.dataset.type = 'NuScenesBEVDataset'
    cfg.dataset.data_root = root
    assert any(t['type'] == 'BEVRigidAug' for t in cfg.dataset.pipeline)
    cfg.update(num_workers=2, persistent_workers=False,
               sampler=dict(type='DefaultSampler', shuffle=False))
    cfg.pop('worker_init_fn', None)  # the dataset base sets ours
    if worker_init_fn is not None:
        cfg['worker_init_fn'] = worker_init_fn
    return cfg.to_dict()


def draws(loader, epoch):
    """{sample_idx: bev_aug} of one epoch."""
    loader.sampler.set_epoch(epoch)
    out = {}
    for batch in loader:
        for inputs, sample in zip([batch['inputs']], batch['data_samples']):
            out[sample.metainfo['sample_idx']] = inputs['bev_aug'][0].numpy().copy()
    return out


def same(a, b):
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_worker_streams_differ_per_epoch_and_replay_after_resume(demo_dataroot):
    init_default_scope('tgrip')
    ours = dict(type='tgrip.seed_worker_from_torch')
    assert resolve_config_refs(Config.fromfile(DEMO_DATA)).train_dataloader.worker_init_fn == ours  # the default

    torch.manual_seed(0)  # what the Runner's randomness.seed does in the main process
    loader = Runner.build_dataloader(loader_cfg(demo_dataroot, ours), seed=0)
    e0 = draws(loader, 0)
    state = torch.get_rng_state()  # what RandomStateHook checkpoints at the epoch end
    e1 = draws(loader, 1)
    assert len(e0) >= 2 and not same(e0, e1)  # a new augmentation stream every epoch

    # same seed, new process state: the same two epochs
    torch.manual_seed(0)
    again = Runner.build_dataloader(loader_cfg(demo_dataroot, ours), seed=0)
    assert same(draws(again, 0), e0) and same(draws(again, 1), e1)

    # --resume: a fresh loader after the RNG state of the checkpoint is restored
    torch.manual_seed(123)
    resumed = Runner.build_dataloader(loader_cfg(demo_dataroot, ours), seed=0)
    torch.set_rng_state(state)
    assert same(draws(resumed, 1), e1)

    # control: mmengine's default worker seeding replays epoch 0's draws in epoch 1
    torch.manual_seed(0)
    default = Runner.build_dataloader(loader_cfg(demo_dataroot, None), seed=0)
    assert same(draws(default, 0), draws(default, 1))
