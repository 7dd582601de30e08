"""BEV vehicle IoU and video panoptic quality (VPQ) over the present + future frames.

Hand-written from docs/metrics.md (FIERY / PowerBEV / TGRIP protocol): mmengine ships the
``BaseMetric`` contract but no BEV IoU / VPQ. Both are *pooled* ratios, as in the references:
TP / FP / FN (and the VPQ IoU sum) are summed over every evaluated frame of every window and
the ratio is taken once at the end (not a mean of per-frame or per-window scores).

``process`` reduces each window to a few per-frame integers (CPU numpy), one result per window;
``compute_metrics`` adds them up. Under DDP, mmengine's ``BaseMetric.evaluate(size)`` gathers the
ranks' results in dataset order and cuts them to the dataset's size, which drops the windows the
distributed sampler repeats to pad its last round.
"""
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import torch
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from tgrip.registry import METRICS
from .panoptic_functions import (panoptic_quality, pooled_iou, semantic_window_stats,
                                 vpq_window_stats)

__all__ = ['BEVInstanceMetric']

_SUMS = ('seg_tp', 'seg_fp', 'seg_fn', 'tp', 'fp', 'fn', 'iou_sum')


def _field(sample: Any, key: str, default: Any = None) -> Any:
    """Read a field or meta key from a BEVDataSample or its ``to_dict()`` (flat or nested)."""
    if isinstance(sample, dict):
        if key in sample:
            return sample[key]
        return sample.get('metainfo', {}).get(key, default)
    if key in sample:  # BaseDataElement: data fields and metainfo alike
        return sample.get(key)
    return default


def _frame_map(x: Any, key: str) -> torch.Tensor:
    """(T, H, W) or (T, 1, H, W) tensor / array -> (T, H, W) tensor."""
    if x is None:
        raise KeyError(f'BEVInstanceMetric: data sample has no {key!r}')
    x = torch.as_tensor(x)
    if x.dim() == 4 and x.shape[1] == 1:
        x = x[:, 0]
    if x.dim() != 3:
        raise ValueError(f'BEVInstanceMetric: {key} must be (T, H, W), got {tuple(x.shape)}')
    return x


def _time_name(t: int) -> str:
    return f't{t}' if t >= 0 else f'tm{-t}'


@METRICS.register_module()
class BEVInstanceMetric(BaseMetric):
    """Pooled vehicle IoU and temporally consistent VPQ (FIERY's ``PanopticMetric``).

    Reads from each data sample (a ``BEVDataSample`` or its dict): ``pred_instance`` and
    ``pred_segmentation`` (T_out, H, W), ``gt_instance`` and ``gt_segmentation`` (T_out, H, W),
    and the meta key ``output_frames`` (e.g. (-1, 0, 1, 2, 3, 4)).

    Reported keys (with ``default_prefix='bev'``):
        ``bev/iou`` (vehicle IoU pooled over the evaluated frames and windows), ``bev/vpq``,
        ``bev/sq``, ``bev/rq``, ``bev/iou_t0`` ... ``bev/iou_t4`` (per evaluated frame, named
        by output time) and ``bev/num_windows``.

    Conventions: the IoU uses ``pred_segmentation`` (argmax class map); VPQ uses only the id maps
    (a vehicle cell without an id is background for VPQ, as in the references). Empty sets give
    0 (IoU: class absent -> 0; VPQ: denominator clamped to 1), never NaN.

    Args:
        eval_frames (Sequence[int], optional): output-frame indices evaluated. None: the frames
            with output time t >= 0 when the samples carry ``output_frames``, else all but the
            first (t = -1 is never scored by the references).
        iou_threshold (float): VPQ match threshold (strict >). Default 0.5.
        vehicle_class (int): class id of vehicles in the segmentation maps. Default 1.
        protocol (dict, optional): recorded in the log with the results (e.g. centre mode, NMS
            kernel, visibility filter). Merged over ``dataset_meta['protocol']`` and the first
            sample's ``postprocess`` meta when those exist.
        collect_device (str): 'cpu' or 'gpu'. prefix (str, optional): default 'bev'.
    """

    default_prefix: Optional[str] = 'bev'

    def __init__(self,
                 eval_frames: Optional[Sequence[int]] = None,
                 iou_threshold: float = 0.5,
                 vehicle_class: int = 1,
                 protocol: Optional[dict] = None,
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None,
                 collect_dir: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix, collect_dir=collect_dir)
        self.eval_frames = None if eval_frames is None else [int(i) for i in eval_frames]
        self.iou_threshold = iou_threshold
        self.vehicle_class = vehicle_class
        self.protocol = dict(protocol or {})
        self._sample_protocol: Optional[dict] = None
        self._frame_names: Optional[List[str]] = None

    def _select_frames(self, sample: Any, num_frames: int) -> List[int]:
        out_times = _field(sample, 'output_frames')
        if self.eval_frames is not None:
            frames = self.eval_frames
        elif out_times is not None:
            frames = [i for i, t in enumerate(out_times) if int(t) >= 0]
        else:
            frames = list(range(1, num_frames))
        if not frames or max(frames) >= num_frames or min(frames) < -num_frames:
            raise ValueError(f'BEVInstanceMetric: evaluated frames {frames} do not fit '
                             f'{num_frames} output frames')
        if self._frame_names is None:
            if out_times is not None and len(out_times) == num_frames:
                self._frame_names = [_time_name(int(out_times[i])) for i in frames]
            else:  # no timing meta: the first evaluated frame is taken as the present
                self._frame_names = [_time_name(k) for k in range(len(frames))]
        return frames

    def process(self, data_batch: Any, data_samples: Sequence[Any]) -> None:
        """Append one small dict of per-frame CPU sums per window to ``self.results``."""
        for sample in data_samples:
            pred_ins = _frame_map(_field(sample, 'pred_instance'), 'pred_instance')
            pred_seg = _frame_map(_field(sample, 'pred_segmentation'), 'pred_segmentation')
            gt_ins = _frame_map(_field(sample, 'gt_instance'), 'gt_instance')
            gt_seg = _frame_map(_field(sample, 'gt_segmentation'), 'gt_segmentation')
            frames = self._select_frames(sample, gt_ins.shape[0])
            device = pred_ins.device
            idx = torch.as_tensor(frames, device=device)
            seg = semantic_window_stats(pred_seg.to(device)[idx], gt_seg.to(device)[idx],
                                        self.vehicle_class)
            vpq = vpq_window_stats(pred_ins[idx], gt_ins.to(device)[idx], self.iou_threshold)
            if self._sample_protocol is None:
                self._sample_protocol = dict(_field(sample, 'postprocess') or {})
            self.results.append(dict(
                seg_tp=seg['tp'], seg_fp=seg['fp'], seg_fn=seg['fn'],
                tp=vpq['tp'], fp=vpq['fp'], fn=vpq['fn'], iou_sum=vpq['iou_sum']))

    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        """Pool the per-window sums and form the ratios."""
        if results:
            lengths = {len(r['tp']) for r in results}
            if len(lengths) != 1:
                raise ValueError(f'BEVInstanceMetric: windows with different numbers of '
                                 f'evaluated frames {sorted(lengths)}')
            sums = {k: np.sum([r[k] for r in results], axis=0) for k in _SUMS}
        else:
            n = len(self._frame_names or [])
            sums = {k: np.zeros(n) for k in _SUMS}
        names = self._frame_names or [_time_name(k) for k in range(len(sums['tp']))]
        metrics = dict(iou=pooled_iou(sums['seg_tp'].sum(), sums['seg_fp'].sum(),
                                      sums['seg_fn'].sum()))
        metrics.update(panoptic_quality(float(sums['tp'].sum()), float(sums['fp'].sum()),
                                        float(sums['fn'].sum()), float(sums['iou_sum'].sum())))
        for k, name in enumerate(names):
            metrics[f'iou_{name}'] = pooled_iou(sums['seg_tp'][k], sums['seg_fp'][k],
                                                sums['seg_fn'][k])
        # a float: mmengine's logger writes numpy ints (its scalar buffers) as null in the JSON
        metrics['num_windows'] = float(len(results))
        protocol = dict((self.dataset_meta or {}).get('protocol') or {})
        protocol.update(self._sample_protocol or {})
        protocol.update(self.protocol)
        print_log(f'BEVInstanceMetric: {len(results)} windows, frames {names}, VPQ TP/FP/FN = '
                  f'{int(sums["tp"].sum())}/{int(sums["fp"].sum())}/{int(sums["fn"].sum())}, '
                  f'protocol {protocol or "unknown"}', logger='current')
        self._sample_protocol = None
        return metrics
