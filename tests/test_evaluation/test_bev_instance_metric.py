"""BEVInstanceMetric on hand-made windows; every expected value is derived by hand in comments.

Windows have 6 output frames (t = -1..4); only frames 1..5 (t = 0..4) are scored. Unless said
otherwise the predicted segmentation is ``pred_instance > 0``.
"""
import math

import numpy as np
import pytest
import torch
from mmengine.evaluator import Evaluator

from tgrip.evaluation.metrics import (BEVInstanceMetric, match_instances, panoptic_quality,
                                      vpq_window_stats)
from tgrip.registry import METRICS
from tgrip.structures import BEVDataSample

T, H, W = 6, 6, 8
FRAMES = (-1, 0, 1, 2, 3, 4)


def empty():
    return np.zeros((T, H, W), np.int32)


def sample(gt_ins, pred_ins, idx=0, pred_seg=None, gt_seg=None):
    return dict(
        sample_idx=idx, output_frames=FRAMES,
        gt_instance=torch.as_tensor(gt_ins), pred_instance=torch.as_tensor(pred_ins),
        gt_segmentation=torch.as_tensor(gt_ins > 0 if gt_seg is None else gt_seg).to(torch.uint8),
        pred_segmentation=torch.as_tensor(pred_ins > 0 if pred_seg is None else pred_seg).long())


def evaluate(*samples, batch=None):
    metric = BEVInstanceMetric()
    if batch is None:
        for s in samples:
            metric.process(None, [s])
    else:
        metric.process(None, list(samples))
    return metric.compute_metrics(metric.results)


def one_object(value=1, rows=slice(1, 3), cols=slice(1, 4)):
    """One 2x3 (6-cell) object present in all 6 frames."""
    x = empty()
    x[:, rows, cols] = value
    return x


def test_registered_keys_and_prefix_through_evaluator():
    metric = METRICS.build(dict(type='BEVInstanceMetric'))
    assert isinstance(metric, BEVInstanceMetric) and metric.default_prefix == 'bev'
    gt = one_object()
    ds = BEVDataSample(metainfo=dict(sample_idx=0, output_frames=FRAMES))
    ds.gt_instance = torch.as_tensor(gt)[:, None]  # (T, 1, H, W) accepted too
    ds.gt_segmentation = torch.as_tensor(gt > 0).to(torch.uint8)
    ds.pred_instance = torch.as_tensor(gt * 5)
    ds.pred_segmentation = torch.as_tensor(gt > 0).long()
    evaluator = Evaluator(metric)  # converts the BEVDataSample to a dict, as mmengine's loops do
    evaluator.process([ds])
    out = evaluator.evaluate(1)
    expected = {'bev/iou', 'bev/vpq', 'bev/sq', 'bev/rq', 'bev/num_windows'}
    expected |= {f'bev/iou_t{t}' for t in range(5)}
    assert set(out) == expected
    assert out['bev/vpq'] == 1.0 and out['bev/iou'] == 1.0


def test_perfect_prediction_and_frame_minus_one_ignored():
    gt = empty()
    gt[:, 1:3, 1:3] = 1
    gt[:, 3:5, 4:7] = 2
    for i in range(T):  # object 2 moves one column per frame, still inside the grid
        gt[i, 3:5] = 0
        gt[i, 3:5, i:i + 2] = 2
    pred = np.where(gt == 1, 7, np.where(gt == 2, 3, 0))  # other ids, same partition
    pred[0] = 0
    pred[0, 0, 0] = 9  # garbage at t = -1 must not count
    out = evaluate(sample(gt, pred))
    # every frame: 2 TPs with IoU 1 -> VPQ = SQ = RQ = 1, IoU = 1 (t = -1 excluded)
    assert out['vpq'] == 1.0 and out['sq'] == 1.0 and out['rq'] == 1.0
    assert out['iou'] == 1.0 and all(out[f'iou_t{t}'] == 1.0 for t in range(5))
    assert out['num_windows'] == 1


def test_empty_gt_and_empty_prediction_gives_zero_not_nan():
    out = evaluate(sample(empty(), empty()))
    # IoU: TP + FP + FN = 0 -> absent score 0; VPQ: D = max(0, 1) = 1 -> 0 / 1 = 0 (references)
    assert out == dict(iou=0.0, vpq=0.0, sq=0.0, rq=0.0, iou_t0=0.0, iou_t1=0.0, iou_t2=0.0,
                       iou_t3=0.0, iou_t4=0.0, num_windows=1)
    assert not any(math.isnan(v) for v in out.values())
    # no window at all: still no crash
    metric = BEVInstanceMetric()
    assert metric.compute_metrics([])['vpq'] == 0.0


def test_id_switch_mid_sequence():
    gt = one_object(1)
    pred = one_object(1)
    pred[3:] = np.where(pred[3:] > 0, 2, 0)  # pred id 1 at t = 0, 1; id 2 at t = 2, 3, 4
    out = evaluate(sample(gt, pred))
    # t0: TP (IoU 1), t1: TP, t2: gt 1 was matched to 1, now 2 -> FP + FN (no IoU), remap,
    # t3: TP, t4: TP. TP = 4, FP = 1, FN = 1, IoU sum = 4
    # VPQ = 4 / (4 + 0.5 + 0.5) = 0.8; SQ = 4 / 4 = 1; RQ = 4 / 5 = 0.8; IoU unaffected = 1
    assert out['vpq'] == pytest.approx(0.8)
    assert out['sq'] == pytest.approx(1.0)
    assert out['rq'] == pytest.approx(0.8)
    assert out['iou'] == 1.0
    stats = vpq_window_stats(torch.as_tensor(pred[1:]), torch.as_tensor(gt[1:]))
    assert stats['tp'].tolist() == [1, 1, 0, 1, 1]
    assert stats['fp'].tolist() == [0, 0, 1, 0, 0] and stats['fn'].tolist() == [0, 0, 1, 0, 0]


def test_switching_back_is_penalised_again():
    gt = one_object(1)
    pred = one_object(1)
    pred[3] = np.where(pred[3] > 0, 2, 0)  # 1, 1, 2, 1, 1 over t = 0..4
    out = evaluate(sample(gt, pred))
    # t2 (1 -> 2) and t3 (2 -> 1) are both switches: TP = 3, FP = FN = 2
    # VPQ = 3 / (3 + 1 + 1) = 0.6
    assert out['vpq'] == pytest.approx(0.6)


def test_swap_of_two_ids():
    gt = empty()
    gt[:, 0:2, 0:3] = 1
    gt[:, 3:5, 4:7] = 2
    pred = gt.copy()
    pred[3:] = np.where(gt[3:] == 1, 2, np.where(gt[3:] == 2, 1, 0))  # swapped from t = 2 on
    out = evaluate(sample(gt, pred))
    # t0, t1: 2 TP each; t2: both GT ids switch -> FP 2, FN 2; t3, t4: 2 TP each
    # TP = 8, FP = 2, FN = 2, IoU sum = 8 -> VPQ = 8 / (8 + 1 + 1) = 0.8, SQ = 1
    assert out['vpq'] == pytest.approx(0.8)
    assert out['sq'] == pytest.approx(1.0)


def test_split_even_and_uneven():
    gt = empty()
    gt[:, 1:3, 1:3] = 1  # 4 cells
    even = empty()
    even[:, 1, 1:3] = 1
    even[:, 2, 1:3] = 2  # 2 + 2 cells
    # even split: each piece IoU = 2 / 4 = 0.5, not > 0.5 -> per frame FN 1, FP 2
    # over 5 frames TP 0 -> VPQ 0
    out = evaluate(sample(gt, even))
    assert out['vpq'] == 0.0 and out['iou'] == 1.0
    uneven = empty()
    uneven[:, 1:3, 1:3] = 1
    uneven[:, 2, 2] = 2  # 3 + 1 cells
    # big piece IoU 3 / 4 = 0.75 -> TP; small piece -> FP. Per frame TP 1, FP 1, IoU 0.75
    # 5 frames: TP 5, FP 5, FN 0, IoU sum 3.75; D = 5 + 2.5 = 7.5
    # VPQ = 3.75 / 7.5 = 0.5, SQ = 0.75, RQ = 5 / 7.5 = 2/3
    out = evaluate(sample(gt, uneven))
    assert out['vpq'] == pytest.approx(0.5)
    assert out['sq'] == pytest.approx(0.75)
    assert out['rq'] == pytest.approx(2 / 3)


def test_merge_of_two_gt_instances():
    gt = empty()
    gt[:, 1, 1:4] = 1  # 3 cells
    gt[:, 1, 4] = 2  # 1 cell, adjacent
    pred = empty()
    pred[:, 1, 1:5] = 4  # one predicted instance over both
    # pred vs gt 1: 3 / 4 = 0.75 -> TP; vs gt 2: 1 / 4 -> gt 2 is FN. Per frame TP 1, FN 1
    # 5 frames: TP 5, FN 5, IoU sum 3.75 -> VPQ = 3.75 / 7.5 = 0.5, RQ = 2/3
    out = evaluate(sample(gt, pred))
    assert out['vpq'] == pytest.approx(0.5)
    assert out['rq'] == pytest.approx(2 / 3)
    assert out['iou'] == 1.0


def test_one_pixel_shift_just_above_and_at_half():
    gt = empty()
    pred = empty()
    gt[1, 1, 0:4] = 1  # 4 cells at t = 0
    pred[1, 1, 1:5] = 1  # shifted by one: inter 3, union 5 -> IoU 0.6 > 0.5 -> TP
    gt[1, 4, 0:3] = 2  # 3 cells
    pred[1, 4, 1:4] = 2  # shifted by one: inter 2, union 4 -> IoU 0.5, NOT > 0.5 -> FP + FN
    out = evaluate(sample(gt, pred))
    # TP 1 (IoU 0.6), FP 1, FN 1: VPQ = 0.6 / (1 + 0.5 + 0.5) = 0.3, SQ 0.6, RQ 0.5
    assert out['vpq'] == pytest.approx(0.3)
    assert out['sq'] == pytest.approx(0.6)
    assert out['rq'] == pytest.approx(0.5)
    # semantic: |pred| = |gt| = 7, intersection 3 + 2 = 5 -> IoU = 5 / (5 + 2 + 2) = 5/9,
    # all of it at t = 0; frames without any vehicle report 0 (absent) and do not dilute
    assert out['iou'] == pytest.approx(5 / 9)
    assert out['iou_t0'] == pytest.approx(5 / 9)
    assert out['iou_t1'] == 0.0
    _, _, matches = match_instances(torch.as_tensor(pred[1]), torch.as_tensor(gt[1]))
    assert [(g, p) for g, p, _ in matches] == [(1, 1)]


def test_small_instances():
    gt = empty()
    pred = empty()
    gt[1, 0, 0] = 1
    pred[1, 0, 0] = 1  # one-cell hit: IoU 1 -> TP
    gt[1, 4, 4] = 2
    pred[1, 4, 5] = 2  # one-cell miss by one cell: IoU 0 -> FP + FN
    out = evaluate(sample(gt, pred))
    # TP 1, FP 1, FN 1 -> VPQ = 1 / 2 = 0.5; IoU = 1 / (1 + 1 + 1) = 1/3
    assert out['vpq'] == pytest.approx(0.5)
    assert out['iou'] == pytest.approx(1 / 3)


def test_two_samples_pooled_not_averaged():
    gt = one_object(1)
    perfect = sample(gt, gt * 3, idx=0)
    missed = sample(gt, empty(), idx=1)  # nothing predicted in the second window
    out = evaluate(perfect, missed, batch=True)
    # window 0: TP 5, IoU sum 5 -> VPQ_0 = 1; window 1: FN 5 -> VPQ_1 = 0; mean = 0.5
    # pooled: 5 / (5 + 0 + 2.5) = 2/3 != 0.5
    assert out['vpq'] == pytest.approx(2 / 3)
    per_window = [evaluate(perfect)['vpq'], evaluate(missed)['vpq']]
    assert per_window == [1.0, 0.0] and np.mean(per_window) != pytest.approx(out['vpq'])
    # IoU pooled: TP 30, FN 30 -> 0.5
    assert out['iou'] == pytest.approx(0.5)


def test_id_dictionary_is_reset_per_window():
    gt = one_object(1)
    out = evaluate(sample(gt, gt * 1, idx=0), sample(gt, gt * 2, idx=1))
    # same GT id, different pred ids in different windows: no switch -> VPQ 1
    assert out['vpq'] == 1.0


def test_dictionary_survives_gaps():
    gt = one_object(1)
    pred = one_object(1)
    pred[2:4] = 0  # missed at t = 1, 2
    pred[4:] = np.where(pred[4:] > 0, 2, 0)  # re-found with another id at t = 3, 4
    out = evaluate(sample(gt, pred))
    # t0 TP; t1, t2 FN; t3 switch (FP + FN); t4 TP -> TP 2, FP 1, FN 3
    # VPQ = 2 / (2 + 0.5 + 1.5) = 0.5
    assert out['vpq'] == pytest.approx(0.5)


def test_ddp_padding_is_dropped_by_evaluate_size():
    """DDP samplers pad the last round by repeating the first windows; mmengine's
    ``BaseMetric.evaluate(size)`` cuts the gathered results to the dataset's size."""
    gt = one_object(1)
    a = sample(gt, gt, idx=0)
    b = sample(gt, empty(), idx=1)
    metric = BEVInstanceMetric()
    metric.process(None, [a, b])
    metric.process(None, [dict(a)])  # DDP sampler padding repeats window 0
    out = metric.evaluate(size=2)
    assert out['bev/num_windows'] == 2
    assert out['bev/vpq'] == pytest.approx(2 / 3)  # as in test_two_samples_pooled_not_averaged
    # had the repeated window counted it would give 10 / (10 + 2.5) = 0.8
    assert out['bev/vpq'] != pytest.approx(0.8)


def test_concatenated_val_sets_keep_windows_with_equal_indices():
    """Two datasets concatenated: their windows share indices (and could share tokens); both
    count, nothing is keyed or de-duplicated."""
    gt = one_object(1)
    a = sample(gt, gt, idx=0)
    b = sample(gt, empty(), idx=0)
    metric = BEVInstanceMetric()
    metric.process(None, [a, b])
    out = metric.evaluate(size=2)
    assert out['bev/num_windows'] == 2 and out['bev/vpq'] == pytest.approx(2 / 3)


def test_iou_uses_segmentation_and_ignores_unlabelled_gt():
    gt = one_object(1)
    pred_seg = (gt > 0).astype(np.int64)
    pred_seg[1, 0, 0] = 1  # one FP cell at t = 0
    gt_seg = (gt > 0).astype(np.uint8)
    gt_seg[1, 5, 7] = 255  # unlabelled cell: a vehicle prediction there is not counted
    pred_seg[1, 5, 7] = 1
    out = evaluate(sample(gt, gt, pred_seg=pred_seg, gt_seg=gt_seg))
    # 5 frames x 6 cells TP = 30, FP = 1 -> IoU = 30 / 31; t0: 6 / 7
    assert out['iou'] == pytest.approx(30 / 31)
    assert out['iou_t0'] == pytest.approx(6 / 7)
    assert out['vpq'] == 1.0


def test_panoptic_quality_formula():
    assert panoptic_quality(4, 1, 1, 3.2) == pytest.approx(dict(vpq=0.64, sq=0.8, rq=0.8))
