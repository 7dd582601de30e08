"""A semantic cache built for other infos than the dataset's is refused when the dataset loads."""
import os.path as osp

import pytest

from tests.fixtures.teacher_fixtures import TINY_TEACHER, demo_cache, load_tool, tool_args
from tgrip.registry import DATASETS
from tgrip.utils import register_all_modules

GRID = dict(xbound=(-20.0, 20.0, 1.0), ybound=(-20.0, 20.0, 1.0), zbound=(-10.0, 10.0, 20.0))


def train_dataset(root, cache_root, **semantic):
    register_all_modules(init_default_scope=True)
    step = dict(type='LoadSemanticTargets', cache_root=cache_root, teacher=dict(TINY_TEACHER),
                **semantic)
    return DATASETS.build(dict(type='NuScenesBEVDataset', data_root=root,
                               ann_file='tgrip_infos_train.pkl', bev_grid=GRID, pipeline=[step]))


def test_cache_of_another_split_is_refused(tmp_path, tmp_path_factory, demo_dataroot):
    val_only = str(tmp_path / 'val_cache')
    load_tool('create_semantic_gt').main(tool_args(demo_dataroot, val_only, '--splits', 'val'))
    with pytest.raises(ValueError) as err:
        train_dataset(demo_dataroot, val_only)
    msg = str(err.value)
    assert val_only in msg and 'tgrip_infos_train.pkl' in msg and '100.0 %' in msg
    assert 'tgrip_infos_val.pkl' in msg  # what the cache was built from
    assert '--splits train val' in msg
    # the limit is a stated, configurable fraction
    dataset = train_dataset(demo_dataroot, val_only, max_unknown_fraction=1.0)
    assert len(dataset) > 0

    full = demo_cache(tmp_path_factory, demo_dataroot)  # train + val
    dataset = train_dataset(demo_dataroot, full)
    step = dataset.pipeline.transforms[0]
    tokens = [dataset.get_data_info(i)['token'] for i in range(len(dataset))]
    assert step.check_coverage(tokens, 'x') == 0.0
    assert osp.isdir(full)
