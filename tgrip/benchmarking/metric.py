"""Post-processing and BEVInstanceMetric time per window on random outputs of a config's grid."""
import os.path as osp
import statistics
import time

from tgrip.utils.config_loading import load_config

__all__ = ['bench_metric']


def _random_window(gen, t_out, h, w, num_boxes=8):
    """Moving-box GT ids (T, H, W) and a segmentation (T, H, W) for the metric benchmark."""
    import torch
    ids = torch.zeros((t_out, h, w), dtype=torch.int64)
    for k in range(1, num_boxes + 1):
        r, c = int(torch.randint(0, h - 6, (1, ), generator=gen)), \
            int(torch.randint(0, w - 6, (1, ), generator=gen))
        dr, dc = torch.randint(-1, 2, (2, ), generator=gen).tolist()
        for t in range(t_out):
            rr, cc = min(max(r + dr * t, 0), h - 4), min(max(c + dc * t, 0), w - 3)
            ids[t, rr:rr + 4, cc:cc + 3] = k
    return ids, (ids > 0).long()


def bench_metric(config: str, windows: int, repeats: int, cfg_options=None) -> list:
    """ms per window of post-processing and of the metric on random outputs."""
    import torch

    from tgrip.evaluation.metrics import BEVInstanceMetric
    from tgrip.models.utils import predict_instances
    from tgrip.geometry.bev_grid import bev_grid_size
    from tgrip.structures import BEVDataSample

    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    grid = cfg.model.get('bev_grid') or cfg.get('bev_grid')
    h, w = bev_grid_size(dict(grid))
    t_out = len(cfg.get('output_frames', (-1, 0, 1, 2, 3, 4)))
    post = dict(cfg.model.get('postprocess') or {})
    evaluator = cfg.get('test_evaluator') or dict(type='BEVInstanceMetric')
    if isinstance(evaluator, (list, tuple)):  # several metrics: time the instance metric
        evaluator = next((e for e in evaluator if e.get('type') in ('BEVInstanceMetric',
                                                                    'tgrip.BEVInstanceMetric')),
                         dict(type='BEVInstanceMetric'))
    evaluator = dict(evaluator)
    evaluator.pop('type', None)
    gen = torch.Generator().manual_seed(0)
    outs, gts = [], []
    for _ in range(windows):
        seg = torch.randn((1, t_out, 2, h, w), generator=gen)
        flow = torch.randn((1, t_out, 2, h, w), generator=gen)
        centre = torch.rand((1, t_out, 1, h, w), generator=gen)
        outs.append((seg, flow, centre))
        gts.append(_random_window(gen, t_out, h, w))
    post_ms, metric_ms, final_ms = [], [], []
    for _ in range(repeats):
        metric = BEVInstanceMetric(**evaluator)
        t_post = t_metric = 0.0
        for (seg, flow, centre), (gt_ids, gt_seg) in zip(outs, gts):
            start = time.perf_counter()
            ids = predict_instances(seg, flow, centre, **post)[0].long()
            pred_seg = seg[0].argmax(1)
            t_post += time.perf_counter() - start
            sample = BEVDataSample(metainfo=dict(output_frames=list(
                cfg.get('output_frames', range(t_out)))))
            sample.pred_instance, sample.pred_segmentation = ids, pred_seg
            sample.gt_instance, sample.gt_segmentation = gt_ids, gt_seg
            start = time.perf_counter()
            metric.process({}, [sample])
            t_metric += time.perf_counter() - start
        start = time.perf_counter()
        metric.compute_metrics(metric.results)
        final_ms.append(1000.0 * (time.perf_counter() - start))
        post_ms.append(1000.0 * t_post / windows)
        metric_ms.append(1000.0 * t_metric / windows)
    return [dict(section='metric', config=osp.basename(config), grid=(h, w), frames=t_out,
                 windows=windows, repeats=repeats, postprocess=post,
                 postprocess_ms_per_window=statistics.median(post_ms),
                 metric_ms_per_window=statistics.median(metric_ms),
                 compute_metrics_ms=statistics.median(final_ms))]
