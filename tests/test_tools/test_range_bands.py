"""tools/analysis_tools/range_bands.py: IoU / VPQ per distance band and the metres of ground one
image row spans (docs/benchmarks.md, "Where the demo loses its vehicles")."""
import json

import numpy as np
import pytest
import torch

from fixtures.tools import load_tool
from tgrip.structures import BEVDataSample

GRID = dict(xbound=(-8.0, 8.0, 1.0), ybound=(-8.0, 8.0, 1.0))  # 16 x 16 cells


def _sample(pred, gt, frames=(-1, 0, 1)):
    """A data sample with the same (H, W) id maps in every frame; segmentation = id > 0."""
    t = len(frames)
    s = BEVDataSample(metainfo=dict(output_frames=list(frames)))
    s.pred_instance = torch.as_tensor(pred).expand(t, -1, -1).clone()
    s.gt_instance = torch.as_tensor(gt).expand(t, -1, -1).clone()
    s.pred_segmentation = (s.pred_instance > 0).long()
    s.gt_segmentation = (s.gt_instance > 0).long()
    return s


def test_the_bands_split_the_grid_by_distance_from_the_ego_vehicle():
    tool = load_tool('analysis_tools/range_bands')
    d = tool.cell_distance(GRID)
    assert d.shape == (16, 16)
    assert d.min() == 0.5 and d.max() == 7.5  # the cells' centres
    masks = tool.band_masks(d, [2.0, 5.0, 8.0])
    assert {name: kind for name, (kind, _) in masks.items()} == {
        '<= 2 m': 'square', '0-2 m': 'ring', '<= 5 m': 'square', '2-5 m': 'ring',
        '<= 8 m': 'square', '5-8 m': 'ring'}
    assert int(masks['<= 2 m'][1].sum()) == 16 and int(masks['<= 8 m'][1].sum()) == 256
    rings = [masks[k][1] for k in ('0-2 m', '2-5 m', '5-8 m')]
    assert (sum(r.astype(int) for r in rings) == 1).all()  # a partition of the grid
    assert (masks['<= 5 m'][1] == (rings[0] | rings[1])).all()
    with pytest.raises(ValueError, match='no cell'):
        tool.band_masks(d, [0.1])


def test_a_far_miss_lowers_only_the_far_bands():
    tool = load_tool('analysis_tools/range_bands')
    masks = tool.band_masks(tool.cell_distance(GRID), [2.0, 8.0])
    gt = torch.zeros(16, 16, dtype=torch.long)
    gt[7:9, 7:9] = 1  # 4 cells around the ego vehicle
    gt[0:2, 0:4] = 2  # 8 cells in a corner
    pred = torch.zeros_like(gt)
    pred[7:9, 7:9] = 5  # the near one found
    pred[0:2, 12:16] = 6  # the far one predicted in the wrong corner
    rows = {r['band']: r for r in tool.pool([tool.window_sums(_sample(pred, gt), masks)] * 2)}
    assert rows['<= 2 m']['iou'] == 1.0 and rows['<= 2 m']['vpq'] == 1.0
    assert rows['2-8 m']['iou'] == 0.0 and 'vpq' not in rows['2-8 m']
    assert rows['<= 8 m']['iou'] == pytest.approx(4 / 20)
    assert rows['<= 8 m']['vpq'] == pytest.approx(1 / (1 + 0.5 + 0.5))  # 1 TP, 1 FP, 1 FN
    assert rows['<= 2 m']['gt_share'] == pytest.approx(4 / 12)
    assert rows['2-8 m']['gt_share'] == pytest.approx(8 / 12)


def test_one_image_row_spans_d_squared_over_f_h():
    """A camera 1.5 m above the ground looking along +x (ego frame x forward, z up)."""
    tool = load_tool('analysis_tools/range_bands')
    f, h = 160.0, 1.5
    k = torch.tensor([[[f, 0.0, 100.0], [0.0, f, 56.0], [0.0, 0.0, 1.0]]])
    pose = torch.eye(4)
    pose[:3, :3] = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    pose[:3, 3] = torch.tensor([1.0, 0.0, h])
    spans = tool.row_span(k, pose[None], [10.0, 40.0])[0]
    assert spans == pytest.approx([100 / (f * h), 1600 / (f * h)], rel=2e-3)


def test_the_whole_grid_band_is_the_metric(demo_dataroot, tmp_path):
    """End to end on generated data: the largest square scores what BEVInstanceMetric scores
    on the same predictions, and the rows are stored."""
    from mmengine.dataset import pseudo_collate

    from tgrip.apis import init_model
    from tgrip.engine.hooks.checkpoint_guard_hook import checkpoint_identity
    from tgrip.evaluation.metrics import BEVInstanceMetric
    from tgrip.registry import DATASETS
    from tgrip.utils import load_config
    config = 'configs/demo/demo_baseline.py'
    options = [f'{loader}_dataloader.dataset.data_root={demo_dataroot}/'
               for loader in ('train', 'val', 'test')]
    cfg = load_config(config, dict(o.split('=', 1) for o in options))
    torch.manual_seed(0)
    model = init_model(cfg, None, 'cpu')
    with torch.no_grad():  # random weights predict little: lean half the cells to vehicle
        model.head.task_heads.segmentation.out_conv.bias.copy_(torch.tensor([0.0, 0.02]))
    ckpt = str(tmp_path / 'model.pth')
    torch.save(dict(meta=dict(tgrip=checkpoint_identity(model, cfg)),
                    state_dict=model.state_dict()), ckpt)
    out = tmp_path / 'bands.json'
    rows = load_tool('analysis_tools/range_bands').main(
        [config, ckpt, '--split', 'train', '--half-widths', '15', '40', '--out', str(out),
         '--cfg-options', *options])

    dataset_cfg = cfg.train_dataloader.dataset.copy()
    dataset_cfg.pipeline = cfg.test_dataloader.dataset.pipeline
    dataset = DATASETS.build(dataset_cfg)
    metric = BEVInstanceMetric()
    with torch.no_grad():
        for i in range(len(dataset)):
            batch = model.data_preprocessor(pseudo_collate([dataset[i]]), False)
            metric.process(None, model.predict(batch['inputs'], batch['data_samples']))
    expected = metric.compute_metrics(metric.results)
    by_band = {r['band']: r for r in rows}
    assert 0.05 < expected['iou'] < 0.95  # the check compares something
    assert by_band['<= 40 m']['iou'] == pytest.approx(expected['iou'], abs=1e-12)
    assert by_band['<= 40 m']['vpq'] == pytest.approx(expected['vpq'], abs=1e-12)
    assert by_band['<= 15 m']['iou'] != by_band['15-40 m']['iou']
    spans = by_band['15-40 m']['metres_per_row']
    assert 0 < by_band['0-15 m']['metres_per_row']['max'] < spans['min'] <= spans['max']
    stored = json.loads(out.read_text())
    assert stored['windows'] == len(dataset) and [r['band'] for r in stored['rows']] == list(by_band)
    assert np.isclose(sum(r['gt_share'] for r in rows if r['kind'] == 'ring'), 1.0)


def test_bad_arguments_are_refused(tmp_path):
    tool = load_tool('analysis_tools/range_bands')
    config = tmp_path / 'c.py'
    config.write_text('x = 1\n')
    with pytest.raises(SystemExit):
        tool.parse_args([str(config), str(tmp_path / 'missing.pth')])
    with pytest.raises(SystemExit):
        tool.parse_args([str(config), str(config), '--half-widths', '20', '10'])
