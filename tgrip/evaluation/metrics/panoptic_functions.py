"""Pure functions behind ``BEVInstanceMetric``: per-window sums for the vehicle IoU and VPQ.

Hand-written from docs/metrics.md (FIERY's temporally consistent ``PanopticMetric``
and the pooled ``IntersectionOverUnion``, identical in FIERY, PowerBEV and TGRIP); no library
ships video panoptic quality with FIERY's id-switch rule. Everything returns small per-frame sums
so that the metric can pool them over the whole set, as the references do.

VPQ rules implemented (vehicle class; background never counts):

- semantics come from the instance maps (id > 0 = vehicle), for prediction and GT;
- per frame, a (GT instance, predicted instance) pair matches iff IoU > 0.5 (strict, float32;
  an IoU of exactly 0.5 is not a match); segments do not overlap, so matches are unique;
- a per-window dictionary GT id -> pred id persists over the frames (also across gaps): a match
  whose GT id was last matched to a *different* pred id is an id switch = 1 FP + 1 FN (no TP, no
  IoU) and remaps the GT id; any other match is 1 TP and adds its IoU;
- unmatched GT instances present in the frame are FN; unmatched predicted instances present in
  the frame are FP (every pixel is valid: there is no void class). A switched pair adds nothing
  else;
- pred ids reused later for a different GT instance are not penalised (one-directional check).

The IoU matrix is built only over the ids present in the frame (not (max id + 2)^2 like the
references), which gives the same numbers with memory independent of the id values.
"""
from typing import Dict, Optional

import numpy as np
import torch
from torch import Tensor

__all__ = [
    'match_instances', 'vpq_window_stats', 'semantic_window_stats', 'panoptic_quality',
    'pooled_iou'
]


def match_instances(pred: Tensor, gt: Tensor, iou_threshold: float = 0.5):
    """Instance matches of one frame.

    Args:
        pred (Tensor): (H, W) int predicted ids, 0 = background.
        gt (Tensor): (H, W) int GT ids, 0 = background.
        iou_threshold (float): a pair matches iff IoU > this (strict).

    Returns:
        tuple: ``(gt_ids, pred_ids, matches)`` where ``gt_ids`` / ``pred_ids`` are lists of the
        instance ids present in the frame and ``matches`` a list of (gt_id, pred_id, iou).
    """
    pred = pred.reshape(-1).long()
    gt = gt.reshape(-1).long()
    if pred.numel() != gt.numel():
        raise ValueError(f'match_instances: pred has {pred.numel()} cells, gt {gt.numel()}')
    if pred.numel() and (int(pred.min()) < 0 or int(gt.min()) < 0):
        raise ValueError('match_instances: negative instance ids are not supported')
    g_vals, g_inv = torch.unique(gt, return_inverse=True)
    p_vals, p_inv = torch.unique(pred, return_inverse=True)
    ng, np_ = g_vals.numel(), p_vals.numel()
    inter = torch.bincount(g_inv * np_ + p_inv, minlength=ng * np_).view(ng, np_)
    g_keep = g_vals > 0
    p_keep = p_vals > 0
    g_area = inter.sum(1)[g_keep]
    p_area = inter.sum(0)[p_keep]
    inter = inter[g_keep][:, p_keep]
    gt_ids = g_vals[g_keep].tolist()
    pred_ids = p_vals[p_keep].tolist()
    if not gt_ids or not pred_ids:
        return gt_ids, pred_ids, []
    union = g_area[:, None] + p_area[None, :] - inter
    iou = inter.to(torch.float32) / union.to(torch.float32)  # float32 like the references
    gi, pi = (iou > iou_threshold).nonzero(as_tuple=True)
    matches = [(gt_ids[g], pred_ids[p], v)
               for g, p, v in zip(gi.tolist(), pi.tolist(), iou[gi, pi].tolist())]
    return gt_ids, pred_ids, matches


def vpq_window_stats(pred_instance: Tensor,
                     gt_instance: Tensor,
                     iou_threshold: float = 0.5) -> Dict[str, np.ndarray]:
    """Temporally consistent panoptic sums of one window (one id dictionary for all frames).

    Args:
        pred_instance (Tensor): (T, H, W) predicted ids over the evaluated frames.
        gt_instance (Tensor): (T, H, W) GT ids over the same frames.

    Returns:
        dict[str, ndarray]: per-frame (T,) ``tp``, ``fp``, ``fn`` (int64) and ``iou_sum``
        (float64).
    """
    if pred_instance.shape != gt_instance.shape or pred_instance.dim() != 3:
        raise ValueError(f'vpq_window_stats: pred {tuple(pred_instance.shape)} and gt '
                         f'{tuple(gt_instance.shape)} must both be (T, H, W)')
    t = pred_instance.shape[0]
    tp = np.zeros(t, np.int64)
    fp = np.zeros(t, np.int64)
    fn = np.zeros(t, np.int64)
    iou_sum = np.zeros(t, np.float64)
    mapping: Dict[int, int] = {}
    for i in range(t):
        gt_ids, pred_ids, matches = match_instances(pred_instance[i], gt_instance[i],
                                                    iou_threshold)
        for g, p, v in matches:
            if g in mapping and mapping[g] != p:  # id switch
                fp[i] += 1
                fn[i] += 1
            else:
                tp[i] += 1
                iou_sum[i] += v
            mapping[g] = p
        fn[i] += len(gt_ids) - len(matches)
        fp[i] += len(pred_ids) - len(matches)
    return dict(tp=tp, fp=fp, fn=fn, iou_sum=iou_sum)


def semantic_window_stats(pred_segmentation: Tensor,
                          gt_segmentation: Tensor,
                          class_id: int = 1) -> Dict[str, np.ndarray]:
    """Per-frame TP / FP / FN of one class.

    GT cells labelled neither 0 (background) nor ``class_id`` (e.g. 255) are left out of all
    counts (the references never see such labels; they disagree on them, docs/metrics.md).

    Args:
        pred_segmentation (Tensor): (T, H, W) predicted class map (argmax).
        gt_segmentation (Tensor): (T, H, W) GT class map (0/1).

    Returns:
        dict[str, ndarray]: (T,) int64 ``tp``, ``fp``, ``fn``.
    """
    if pred_segmentation.shape != gt_segmentation.shape or pred_segmentation.dim() != 3:
        raise ValueError(f'semantic_window_stats: pred {tuple(pred_segmentation.shape)} and gt '
                         f'{tuple(gt_segmentation.shape)} must both be (T, H, W)')
    pred_pos = pred_segmentation.long() == class_id
    gt = gt_segmentation.long()
    gt_pos = gt == class_id
    tp = (pred_pos & gt_pos).flatten(1).sum(1)
    fp = (pred_pos & (gt == 0)).flatten(1).sum(1)
    fn = (~pred_pos & gt_pos).flatten(1).sum(1)
    return dict(tp=tp.cpu().numpy().astype(np.int64), fp=fp.cpu().numpy().astype(np.int64),
                fn=fn.cpu().numpy().astype(np.int64))


def panoptic_quality(tp: float, fp: float, fn: float, iou_sum: float) -> Dict[str, float]:
    """Pooled VPQ / SQ / RQ: VPQ = iou_sum / D, SQ = iou_sum / max(TP, 1), RQ = TP / D with
    D = max(TP + FP/2 + FN/2, 1) (the references' clamp: an empty set gives 0, not NaN)."""
    denom = max(tp + 0.5 * fp + 0.5 * fn, 1.0)
    return dict(vpq=float(iou_sum / denom), sq=float(iou_sum / max(tp, 1.0)),
                rq=float(tp / denom))


def pooled_iou(tp: float, fp: float, fn: float, absent_score: Optional[float] = 0.0) -> float:
    """TP / (TP + FP + FN); ``absent_score`` (0, the references') when the class never occurs."""
    denom = tp + fp + fn
    return float(tp / denom) if denom > 0 else absent_score
