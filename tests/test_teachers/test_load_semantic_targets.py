"""LoadSemanticTargets: the index map is the present frame's instance cells; policies; checks."""
import json
import os.path as osp
import pickle
import shutil

import numpy as np
import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope

from tests.fixtures.teacher_fixtures import DEMO_TEACHER_CFG, TINY_TEACHER, demo_cache, store_of
from tgrip.datasets.transforms import LoadSemanticTargets
from tgrip.models.losses import SemanticCosineLoss
from tgrip.registry import DATASETS
from tgrip.teachers import SemanticCache, SemanticCacheNotFoundError, TeacherMismatchError
from tgrip.utils import resolve_config_refs


@pytest.fixture(scope='module')
def cache_root(tmp_path_factory, demo_dataroot):
    return demo_cache(tmp_path_factory, demo_dataroot)


def _windows(demo_dataroot, cache_root, **semantic):
    """Targets of every window (both splits) of a short-window dataset, without images."""
    init_default_scope('tgrip')
    grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    out = []
    for split in ('train', 'val'):
        ds = DATASETS.build(dict(
            type='NuScenesBEVDataset', data_root=demo_dataroot,
            ann_file=f'tgrip_infos_{split}.pkl', bev_grid=grid, input_frames=(-1, 0),
            output_frames=(-1, 0, 1), pipeline=[
                dict(type='GenerateBEVTargets', min_visibility=1),
                dict(type='LoadSemanticTargets', cache_root=cache_root, teacher=TINY_TEACHER,
                     **semantic)]))
        out += [ds[i] for i in range(len(ds))]
    return out


def _check_window(res, cache):
    p = list(res['output_frames']).index(0)
    inst = np.asarray(res['gt_instance'][p])
    index, table, ignore = (res['gt_semantic_index'], res['gt_semantic_table'],
                            res['gt_semantic_ignore'])
    assert index.shape == inst.shape and index.dtype == np.int64
    assert ignore.shape == inst.shape and ignore.dtype == bool
    assert table.dtype == np.float32 and table.shape[1] == cache.embed_dim
    ids = [int(i) for i in np.unique(inst) if i > 0]
    tokens = [res['gt_ann_tokens'][p][i - 1] for i in ids]
    emb, found = cache.lookup(tokens)
    rows = set()
    for k, i in enumerate(ids):
        cells = inst == i
        values = np.unique(index[cells])
        if found[k]:
            assert len(values) == 1 and values[0] > 0 and not ignore[cells].any()
            np.testing.assert_array_equal(table[values[0]], emb[k])
            rows.add(int(values[0]))
        else:
            assert (values == 0).all()
    assert len(rows) == int(found.sum()) == table.shape[0] - 1  # one row per found instance
    assert not index[inst == 0].any() and not ignore[inst == 0].any()
    return int(found.sum()), int((~found).sum())


def test_index_map_cells_are_the_present_instance_cells(demo_dataroot, cache_root):
    cache = SemanticCache(store_of(cache_root))
    windows = _windows(demo_dataroot, cache_root)
    n_found = n_missing = 0
    for res in windows:
        f, m = _check_window(res, cache)
        n_found, n_missing = n_found + f, n_missing + m
        p = list(res['output_frames']).index(0)
        inst = res['gt_instance'][p]
        # missing='ignore' (default): semantic cells + ignored cells = vehicle cells, disjoint
        assert np.array_equal((res['gt_semantic_index'] > 0) | res['gt_semantic_ignore'],
                              inst > 0)
        assert not ((res['gt_semantic_index'] > 0) & res['gt_semantic_ignore']).any()
        assert not res['gt_semantic_table'][0].any()  # background='zeros'
    assert n_found >= 20 and n_missing >= 5  # the demo has vehicles of visibility 1


def test_policies(demo_dataroot, cache_root):
    cache = SemanticCache(store_of(cache_root))
    ignore_mode = _windows(demo_dataroot, cache_root)
    background = _windows(demo_dataroot, cache_root, missing='background', background='text')
    for a, b in zip(ignore_mode, background):
        _check_window(b, cache)
        np.testing.assert_array_equal(a['gt_semantic_index'], b['gt_semantic_index'])
        assert not b['gt_semantic_ignore'].any()  # the authors: their cells are background
        np.testing.assert_array_equal(a['gt_semantic_table'][1:], b['gt_semantic_table'][1:])
        bg = b['gt_semantic_table'][0]
        np.testing.assert_array_equal(bg, cache.text_embedding('Empty background with no '
                                                               'objects'))
        assert abs(np.linalg.norm(bg) - 1) < 2e-3
    with pytest.raises(ValueError, match='background'):
        LoadSemanticTargets(cache_root, TINY_TEACHER, background='mean')
    with pytest.raises(ValueError, match='missing'):
        LoadSemanticTargets(cache_root, TINY_TEACHER, missing='drop')


def test_demo_train_pipeline_packs_targets_the_loss_understands(demo_dataroot, cache_root):
    """configs/demo/demo_tgrip.py end to end (images, augmentation, packing), and the
    loss contract: a prediction equal to the gathered target has zero foreground loss."""
    cfg = Config.fromfile(DEMO_TEACHER_CFG)
    cfg.semantic_cache.root = cache_root  # reaches the transform through the late binding
    resolve_config_refs(cfg)
    init_default_scope('tgrip')
    ds_cfg = cfg.train_dataloader.dataset
    ds_cfg.data_root = demo_dataroot
    step = next(s for s in ds_cfg.pipeline if s['type'] == 'LoadSemanticTargets')
    assert step['cache_root'] == cache_root and step['embed_dim'] == 32
    np.random.seed(1)
    ds = DATASETS.build(ds_cfg)
    sample = ds[0]['data_samples']
    p = list(sample.output_frames).index(0)
    index, table, ignore = (sample.gt_semantic_index, sample.gt_semantic_table,
                            sample.gt_semantic_ignore)
    assert isinstance(index, torch.Tensor) and index.dtype == torch.int64
    assert table.shape[1] == 32 and ignore.dtype == torch.bool
    assert torch.equal((index > 0) | ignore, sample.gt_instance[p] > 0)
    assert (index > 0).any()
    dense = table[index].permute(2, 0, 1)[None]  # what the loss gathers, (1, D, H, W)
    loss = SemanticCosineLoss(cell_selection='foreground')
    value = loss(dense * 3.0, index[None], table[None], ignore[None])
    assert float(value) == pytest.approx(0.0, abs=1e-5)
    assert float(loss(-dense, index[None], table[None], ignore[None])) == pytest.approx(2.0,
                                                                                        abs=1e-4)


def test_teacher_mismatch_is_a_clear_error_before_training(tmp_path, demo_dataroot, cache_root):
    seed0 = SemanticCache(store_of(cache_root)).identity
    other = dict(TINY_TEACHER, init_seed=1)
    with pytest.raises(TeacherMismatchError) as err:
        LoadSemanticTargets(cache_root, other)
    assert 'random-init-seed1' in str(err.value) and seed0 in str(err.value)
    with pytest.raises(TeacherMismatchError) as err:
        LoadSemanticTargets(cache_root, TINY_TEACHER, embed_dim=64)
    assert '32' in str(err.value) and '64' in str(err.value)
    with pytest.raises(ValueError, match='embeds to 32'):
        LoadSemanticTargets(cache_root, dict(TINY_TEACHER, embed_dim=64))
    # same folder, other identity (e.g. built by another teacher version): both are named
    root = tmp_path / 'edited'
    shutil.copytree(cache_root, root)
    path = osp.join(store_of(root), 'manifest.json')
    with open(path) as f:
        manifest = json.load(f)
    manifest['identity'] = 'OpenCLIPImageTeacher(model=ViT-B-16, weights=openai, ...)'
    with open(path, 'w') as f:
        json.dump(manifest, f)
    with pytest.raises(TeacherMismatchError) as err:
        LoadSemanticTargets(str(root), TINY_TEACHER)
    assert 'ViT-B-16' in str(err.value) and seed0 in str(err.value)
    with pytest.raises(SemanticCacheNotFoundError, match='create_semantic_gt'):
        LoadSemanticTargets(str(tmp_path / 'empty'), TINY_TEACHER)
    # building the dataset (what the Runner does before the first iteration) fails
    init_default_scope('tgrip')
    cfg = Config.fromfile(DEMO_TEACHER_CFG)
    cfg.merge_from_dict({'semantic_cache.root': cache_root, 'semantic_teacher.init_seed': 1})
    resolve_config_refs(cfg)  # as the tools do after --cfg-options
    cfg = cfg.train_dataloader.dataset
    cfg.data_root = demo_dataroot
    with pytest.raises(TeacherMismatchError):
        DATASETS.build(cfg)


def test_transform_pickles_for_spawned_workers(demo_dataroot, cache_root):
    t = LoadSemanticTargets(cache_root, TINY_TEACHER)
    res = _windows(demo_dataroot, cache_root)[0]
    first = t(dict(res))
    clone = pickle.loads(pickle.dumps(t))
    assert clone.cache._arrays is None  # memory maps are re-opened in the new process
    again = clone(dict(res))
    np.testing.assert_array_equal(first['gt_semantic_table'], again['gt_semantic_table'])
