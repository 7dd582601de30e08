"""Late binding of the range (tgrip/utils/grid_refs.py): the range files are the only place a
grid or a centre-NMS window is written, and a change of the top-level variables reaches the
datasets, the model and the post-processing."""
import os.path as osp

import pytest
from mmengine.config import Config

from conftest import REPO_ROOT
from tgrip.utils import load_config, resolve_grid_refs

CONFIGS = osp.join(REPO_ROOT, 'configs')


def consumers(cfg):
    return [cfg.model.bev_grid] + [cfg[k].dataset.bev_grid
                                   for k in ('train_dataloader', 'val_dataloader',
                                             'test_dataloader')]


def test_cfg_options_change_the_range_everywhere():
    cfg = load_config(osp.join(CONFIGS, 'tgrip_clipb16_short.py'), {
        'bev_grid.xbound': (-20.0, 20.0, 0.2), 'nms_kernel': 7})
    for grid in consumers(cfg):
        assert tuple(grid['xbound']) == (-20.0, 20.0, 0.2)
        assert tuple(grid['ybound']) == (-15.0, 15.0, 0.15)  # the short range's, untouched
    assert cfg.model.postprocess.nms_kernel == 7
    # copies, not one shared object: a later edit of one consumer leaves the others alone
    cfg.model.bev_grid.xbound = (0.0, 1.0, 1.0)
    assert tuple(cfg.train_dataloader.dataset.bev_grid.xbound) == (-20.0, 20.0, 0.2)


def test_the_files_leave_the_consumers_unset():
    raw = Config.fromfile(osp.join(CONFIGS, 'baseline_long.py'))
    assert raw.model.bev_grid is None and raw.model.postprocess.nms_kernel is None
    assert raw.train_dataloader.dataset.bev_grid is None
    resolved = resolve_grid_refs(raw)
    assert all(g == resolved.bev_grid for g in consumers(resolved))
    assert resolved.model.postprocess.nms_kernel == 5


def test_explicit_values_are_kept_and_a_missing_range_is_named():
    cfg = Config(dict(bev_grid=dict(xbound=(-1, 1, 1), ybound=(-1, 1, 1)), nms_kernel=3,
                      model=dict(bev_grid=dict(xbound=(-2, 2, 1), ybound=(-2, 2, 1)),
                                 postprocess=dict(nms_kernel=None))))
    resolve_grid_refs(cfg)
    assert tuple(cfg.model.bev_grid.xbound) == (-2, 2, 1) and cfg.model.postprocess.nms_kernel == 3
    # no range in the config: the error names the key and where ranges live
    with pytest.raises(KeyError, match=r'train_dataloader\.dataset\.bev_grid.*ranges/long\.py'):
        resolve_grid_refs(Config(dict(train_dataloader=dict(dataset=dict(bev_grid=None)))))
    # no nms_kernel anywhere: the marker stays None (post-processing derives it from the extent)
    cfg = resolve_grid_refs(Config(dict(bev_grid=dict(xbound=(-1, 1, 1), ybound=(-1, 1, 1)),
                                        model=dict(postprocess=dict(nms_kernel=None)))))
    assert cfg.model.postprocess.nms_kernel is None
