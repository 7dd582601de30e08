"""BEVSemanticMetric on hand-made windows: cosine to the target, nearest-prompt top-1, IoU."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mmengine.config import Config

from tests.fixtures.teacher_fixtures import DEMO_TEACHER_CFG, TINY_TEACHER, demo_cache
from tgrip.registry import METRICS
from tgrip.teachers import CATEGORY_PROMPTS, SemanticCache
from tgrip.teachers.prompts import class_names_of_prompts
from tgrip.utils import resolve_config_refs


@pytest.fixture(scope='module')
def cache_root(tmp_path_factory, demo_dataroot):
    return demo_cache(tmp_path_factory, demo_dataroot)


def _prompt(cache, category):
    return torch.as_tensor(cache.text_embedding(CATEGORY_PROMPTS[category]))


def _window(cache, token='w0'):
    """6 x 6 cells: a car (A, 4 cells), a truck (B, 6 cells), a bus without a target (C, 3
    cells, ignored by the loss). The prediction: car prompt on A and B, bus prompt on C."""
    inst = np.zeros((2, 6, 6), np.int64)  # frames t = -1, 0
    inst[1, 0:2, 0:2] = 1
    inst[1, 3:5, 0:3] = 2
    inst[1, 5, 3:6] = 3
    car, truck, bus = (_prompt(cache, c) for c in
                       ('vehicle.car', 'vehicle.truck', 'vehicle.bus.rigid'))
    index = np.zeros((6, 6), np.int64)
    index[inst[1] == 1], index[inst[1] == 2] = 1, 2
    ignore = inst[1] == 3
    pred = torch.zeros(car.shape[0], 6, 6)
    pred[:, torch.as_tensor((inst[1] == 1) | (inst[1] == 2))] = 3.0 * car[:, None]
    pred[:, torch.as_tensor(ignore)] = bus[:, None]
    return dict(token=token, output_frames=(-1, 0), gt_instance=torch.as_tensor(inst),
                gt_instance_categories=['vehicle.car', 'vehicle.truck', 'vehicle.bus.rigid'],
                gt_semantic_index=torch.as_tensor(index),
                gt_semantic_table=torch.stack([torch.zeros_like(car), car, truck]),
                gt_semantic_ignore=torch.as_tensor(ignore), pred_semantic=pred)


def _metric(cache_root, **kwargs):
    m = METRICS.build(dict(type='BEVSemanticMetric', cache_root=cache_root,
                           teacher=dict(TINY_TEACHER), **kwargs))
    m.dataset_meta = {}
    return m


def test_counts_of_a_hand_made_window(cache_root):
    cache = SemanticCache.from_config(cache_root, dict(TINY_TEACHER))
    car, truck = _prompt(cache, 'vehicle.car'), _prompt(cache, 'vehicle.truck')
    metric = _metric(cache_root, threshold=0.99)
    window = _window(cache)
    metric.process({}, [window, dict(window)])  # a DDP-repeated window counts once
    res = metric.evaluate(2)
    # 9 classes: the 10 vehicle categories, both buses one prompt
    assert 'bus' in metric.class_names and len(metric.prompts) == 9
    assert res['sem/chance'] == pytest.approx(1 / 9)
    cos_ct = float(F.cosine_similarity(car, truck, dim=0))
    assert res['sem/cos'] == pytest.approx((4 * 1.0 + 6 * cos_ct) / 10, abs=1e-3)
    assert res['sem/top1_car'] == 1.0 and res['sem/top1_truck'] == 0.0
    assert res['sem/top1_bus'] == 1.0  # ignored by the loss, still a vehicle cell
    assert res['sem/top1'] == pytest.approx(7 / 13)
    assert res['sem/top1_mean'] == pytest.approx(2 / 3)
    # cos > 0.99 with "car": A and B -> IoU 4 / 10; bus: exactly C; truck: nothing
    assert res['sem/iou_car'] == pytest.approx(0.4)
    assert res['sem/iou_bus'] == 1.0 and res['sem/iou_truck'] == 0.0
    assert res['sem/iou_mean'] == pytest.approx(1.4 / 3)
    assert res['sem/num_cells'] == 13 and res['sem/iou_threshold'] == 0.99
    assert 'sem/top1_trailer' not in res  # absent classes are not scored


def test_target_cells_only_and_threshold(cache_root):
    cache = SemanticCache.from_config(cache_root, dict(TINY_TEACHER))
    metric = _metric(cache_root, threshold=-1.0, cells='target')
    metric.process({}, [_window(cache)])
    res = metric.evaluate(1)
    assert res['sem/top1'] == pytest.approx(4 / 10) and 'sem/top1_bus' not in res
    # every cell (background: a zero prediction has cosine 0 > -1) shows every prompt
    assert res['sem/iou_car'] == pytest.approx(4 / 36)
    with pytest.raises(ValueError, match='cells'):
        _metric(cache_root, cells='all')
    with pytest.raises(ValueError, match='threshold'):
        _metric(cache_root, threshold=2.0)


def test_clear_errors(cache_root, tmp_path):
    cache = SemanticCache.from_config(cache_root, dict(TINY_TEACHER))
    metric = _metric(cache_root)
    window = _window(cache)
    window.pop('pred_semantic')
    with pytest.raises(KeyError, match='test_cfg=dict\\(semantic=True\\)'):
        metric.process({}, [window])
    window = _window(cache)
    window.pop('gt_semantic_index')
    with pytest.raises(KeyError, match='LoadSemanticTargets'):
        metric.process({}, [window])
    with pytest.raises(ValueError, match='not set'):
        METRICS.build(dict(type='BEVSemanticMetric'))
    from tgrip.teachers import SemanticCacheNotFoundError
    with pytest.raises(SemanticCacheNotFoundError):
        _metric(str(tmp_path / 'none'))


def test_class_names_of_prompts():
    names = class_names_of_prompts(CATEGORY_PROMPTS)
    assert names['a photo of a bus'] == 'bus' and names['a photo of a police car'] == 'police'
    assert names['a photo of a construction vehicle'] == 'construction'
    assert len(set(names.values())) == len(names) == 9


def test_the_tools_fill_teacher_and_cache_of_the_metric(cache_root):
    cfg = Config.fromfile(DEMO_TEACHER_CFG)
    cfg.test_evaluator = [dict(type='BEVInstanceMetric'), dict(type='BEVSemanticMetric')]
    cfg.semantic_cache.root = cache_root
    resolve_config_refs(cfg)
    sem = cfg.test_evaluator[1]
    assert sem['cache_root'] == cache_root and sem['teacher']['model_name'] == 'tgrip-tiny-random'
    assert sem['embed_dim'] == 32 and 'teacher' not in cfg.test_evaluator[0]
