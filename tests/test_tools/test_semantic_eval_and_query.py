"""The demo's stage-2 config with its sentence-encoder teacher: tools/test.py reports the semantic
metrics, a perfect prediction scores perfectly through the real pipeline, tools/query_bev.py
draws a prompt's similarity map."""
import os.path as osp

import numpy as np
import pytest
import torch
from mmengine.dataset import pseudo_collate
from mmengine.registry import init_default_scope
from PIL import Image

from conftest import REPO_ROOT
from tests.fixtures.teacher_fixtures import tool_args
from tests.fixtures.tools import load_tool
from tgrip.registry import DATASETS, METRICS, MODELS
from tgrip.utils import load_config

DEMO_TGRIP = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_tgrip.py')
BASELINE = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def _options(root, cache):
    root = root.rstrip('/') + '/'
    return [f'{loader}.dataset.data_root={root}' for loader in
            ('train_dataloader', 'val_dataloader', 'test_dataloader')] + \
        [f'semantic_cache.root={cache}']


def _cfg(root, cache):
    return load_config(DEMO_TGRIP, dict(o.split('=', 1) for o in _options(root, cache)))


@pytest.fixture(scope='module')
def minilm_cache(tmp_path_factory, demo_dataroot):
    """The sentence teacher's cache of the conftest dataroot (text only: seconds)."""
    root = str(tmp_path_factory.mktemp('minilm_cache'))
    load_tool('create_semantic_gt').main(tool_args(demo_dataroot, root, config=DEMO_TGRIP))
    return root


@pytest.fixture(scope='module')
def random_ckpt(tmp_path_factory):
    init_default_scope('tgrip')
    cfg = load_config(DEMO_TGRIP)
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    path = tmp_path_factory.mktemp('ckpt') / 'random.pth'
    torch.save(dict(meta=dict(epoch=0), state_dict=model.state_dict()), str(path))
    return str(path)


def test_tools_test_prints_the_semantic_metrics(demo_dataroot, minilm_cache, random_ckpt,
                                                tmp_path):
    table = tmp_path / 'results.txt'
    metrics = load_tool('test').main([
        DEMO_TGRIP, random_ckpt, '--work-dir', str(tmp_path / 'work'), '--table-out',
        str(table), '--cfg-options', *_options(demo_dataroot, minilm_cache),
        'test_dataloader.dataset.indices=2'])
    for key in ('bev/iou', 'bev/vpq', 'sem/cos', 'sem/top1', 'sem/top1_mean', 'sem/top1_car',
                'sem/iou_car', 'sem/chance'):
        assert key in metrics, sorted(metrics)
    assert -1.0 <= metrics['sem/cos'] <= 1.0 and 0.0 <= metrics['sem/top1'] <= 1.0
    assert metrics['sem/num_cells'] > 0 and metrics['sem/iou_threshold'] == 0.7
    text = table.read_text()
    assert 'sem/top1_car' in text and 'cos > 0.7' in text


def test_a_perfect_prediction_scores_perfectly_through_the_pipeline(demo_dataroot,
                                                                    minilm_cache):
    """Text-class targets through the real test pipeline: predicting the target itself finds
    every vehicle cell's class prompt and has cosine 1 (fp16 cache rounding aside)."""
    init_default_scope('tgrip')
    cfg = _cfg(demo_dataroot, minilm_cache)
    dataset = DATASETS.build(cfg.test_dataloader.dataset)
    metric = METRICS.build(cfg.test_evaluator[1])
    # cells='target': only the cells that have a target (visibility >= 2 vehicles)
    metric_t = METRICS.build(dict(cfg.test_evaluator[1], cells='target'))
    cells = 0
    for i in range(len(dataset)):
        sample = pseudo_collate([dataset[i]])['data_samples'][0]
        table = torch.as_tensor(sample.gt_semantic_table)
        sample.pred_semantic = table[torch.as_tensor(sample.gt_semantic_index)].permute(2, 0, 1)
        cells += int((torch.as_tensor(sample.gt_semantic_index) > 0).sum())
        for m in (metric, metric_t):
            m.process({}, [sample.to_dict()])
    res, res_t = metric.evaluate(len(dataset)), metric_t.evaluate(len(dataset))
    assert cells > 0
    assert res['sem/cos'] == pytest.approx(1.0, abs=1e-3)
    assert res_t['sem/top1'] == 1.0 and res_t['sem/num_cells'] == cells
    # on all vehicle cells: those without a target got a zero prediction, which has no nearest
    # prompt, so exactly the target cells are right
    assert res['sem/num_cells'] > cells
    assert res['sem/top1'] == pytest.approx(cells / res['sem/num_cells'])


def test_query_bev_draws_the_prompt_map(demo_dataroot, minilm_cache, random_ckpt, tmp_path):
    tool = load_tool('query_bev')
    out = tmp_path / 'q' / 'truck.png'
    opts = ['--cfg-options', *_options(demo_dataroot, minilm_cache)]
    assert tool.main([DEMO_TGRIP, random_ckpt, '--prompt', 'truck', '--index', '1', '--out',
                      str(out), *opts]) == str(out)
    img = np.asarray(Image.open(out).convert('RGB'))
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    assert [p.name for p in out.parent.iterdir()] == ['truck.png']  # no temporary left
    # --scene: the first window of that scene, same picture as its index
    scene_out = tmp_path / 'scene.png'
    init_default_scope('tgrip')
    ds = DATASETS.build(_cfg(demo_dataroot, minilm_cache).test_dataloader.dataset)
    scene = ds.get_data_info(0)['scene_name']
    tool.main([DEMO_TGRIP, random_ckpt, '--prompt', 'a bus', '--scene', scene,
                        '--out', str(scene_out), *opts])
    index_out = tmp_path / 'index.png'
    tool.main([DEMO_TGRIP, random_ckpt, '--prompt', 'a bus', '--index', '0', '--out',
               str(index_out), *opts])
    assert np.array_equal(np.asarray(Image.open(scene_out)), np.asarray(Image.open(index_out)))
    with pytest.raises(KeyError, match='scenes'):
        tool.main([DEMO_TGRIP, random_ckpt, '--prompt', 'a bus', '--scene', 'nowhere',
                   '--out', str(tmp_path / 'x.png'), *opts])
    with pytest.raises(KeyError, match='semantic_head is None'):
        # (the baseline config has no semantic_cache to re-point)
        tool.main([BASELINE, random_ckpt, '--prompt', 'a bus', '--out', str(tmp_path / 'x.png'),
                   *[o for o in opts if not o.startswith('semantic_cache.')]])
    with pytest.raises(ValueError, match='.png'):
        tool.main([DEMO_TGRIP, random_ckpt, '--prompt', 'a bus', '--out', 'x.jpg'])


def test_query_picture_layout_fills_the_canvas():
    from mmengine.structures import BaseDataElement

    from tgrip.visualization import BEVInstanceVisualizer
    grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    inst = np.zeros((6, 80, 80), np.int64)
    inst[:, 10:14, 20:30] = 1
    sample = BaseDataElement(metainfo=dict(scene_name='s', token='abc', output_frames=(-1, 0, 1,
                                                                                        2, 3, 4)),
                             gt_instance=torch.as_tensor(inst), pred_instance=torch.as_tensor(inst))
    vis = BEVInstanceVisualizer(name='test_query_layout', bev_grid=grid, scale=3)
    emb = torch.zeros(8)
    emb[0] = 1
    semantic = torch.zeros(8, 80, 80)
    semantic[0, 10:14, 20:30] = 1.0  # the "prompt" exactly where the instance is
    semantic[1] = 1.0
    pic = vis.compose_query(sample, 'thing', semantic, emb,
                            cameras=np.full((6, 112, 200, 3), 90, np.uint8))
    names = [n for n, _ in vis.layout]
    assert names == ['cameras', '"thing"', 'GT', 'prediction']
    boxes = dict(vis.layout)
    for name in names:  # every row spans the canvas (up to rounding)
        if name in ('cameras', 'prediction'):
            assert boxes[name][2] >= pic.shape[1] - 3
    x0, y0, x1, y1 = boxes['"thing"']
    heat = pic[y0:y1, x0:x1]
    cell = (x1 - x0) / 80
    hot = heat[int(12 * cell), int(25 * cell)]
    cold = heat[int(60 * cell), int(60 * cell)]
    assert int(hot.sum()) > int(cold.sum()) + 100  # viridis: high similarity is bright
