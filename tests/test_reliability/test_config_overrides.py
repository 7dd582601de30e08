"""Overrides of late-bound keys stop with a message naming the top-level variable to set; the
top-level variable works; a misspelt model.test_cfg key is refused with the nearest key."""
import os.path as osp

import pytest

from conftest import REPO_ROOT
from tgrip.utils.config_loading import LateBoundKeyError, load_config

LONG = osp.join(REPO_ROOT, 'configs', 'baseline_long.py')
DEMO2 = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_tgrip.py')


@pytest.mark.parametrize('config, key, top', [
    (LONG, 'model.bev_grid.xbound', 'bev_grid.xbound'),
    (LONG, 'train_dataloader.dataset.bev_grid.ybound', 'bev_grid.ybound'),
    (LONG, 'model.postprocess.nms_kernel', 'nms_kernel'),
    (DEMO2, 'model.semantic_head.out_channels', 'semantic_teacher.model_name'),
    (DEMO2, 'train_dataloader.dataset.pipeline.3.teacher', 'semantic_teacher.model_name'),
    (DEMO2, 'train_dataloader.dataset.pipeline.3.cache_root', 'semantic_cache.root'),
    (DEMO2, 'test_evaluator.1.threshold', 'semantic_iou_threshold'),
])
def test_late_bound_key_names_the_top_level_variable(config, key, top):
    with pytest.raises(LateBoundKeyError, match=f'--cfg-options {top}=') as err:
        load_config(config, {key: 1})
    assert key in str(err.value)


def test_the_top_level_range_reaches_every_user():
    cfg = load_config(LONG, {'bev_grid.xbound': (-10.0, 10.0, 0.5)})
    assert cfg.model.bev_grid['xbound'] == (-10.0, 10.0, 0.5)
    for split in ('train', 'val', 'test'):
        assert cfg[f'{split}_dataloader'].dataset.bev_grid['xbound'] == (-10.0, 10.0, 0.5)


def test_unknown_test_cfg_key_is_refused_with_the_nearest_key():
    from tgrip.registry import MODELS
    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    cfg = load_config(DEMO2, {'model.backbone.pretrained': None})
    cfg.model.test_cfg = dict(semantik=True)
    with pytest.raises(ValueError, match="unknown test_cfg key 'semantik'; did you mean "
                       "'semantic'"):
        MODELS.build(cfg.model)


def test_post_processing_has_one_home():
    from tgrip.registry import MODELS
    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    cfg = load_config(DEMO2, {'model.backbone.pretrained': None})
    cfg.model.test_cfg = dict(postprocess=dict(conf_threshold=0.3))
    with pytest.raises(ValueError, match='set model.postprocess'):
        MODELS.build(cfg.model)
    cfg = load_config(DEMO2, {'model.backbone.pretrained': None,
                              'model.postprocess.conf_threshold': 0.3})
    assert MODELS.build(cfg.model).postprocess_cfg['conf_threshold'] == 0.3
