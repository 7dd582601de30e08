"""IoU and VPQ by distance from the ego vehicle, and the metres of ground an image row spans.

    python tools/analysis_tools/range_bands.py CONFIG CHECKPOINT [--split test|val|train]
        [--half-widths 10 20 30 40] [--out F.json] [--cfg-options ...]

Runs the model on every window of a split (``train`` scores the training windows through the
test pipeline) and scores the present and future frames as ``BEVInstanceMetric`` does, once per
centred square of half-width r metres (a cell counts where its centre has max(|x|, |y|) <= r:
the paper's short range is such a square of 15 m) and once per ring between two half-widths
(IoU only: an instance cut by a ring has no meaning for VPQ). A vehicle that the square's edge
cuts is scored on its inside part, in the prediction and the GT alike. The rows also give the
share of the GT's vehicle cells in each ring, and the image geometry that limits how well a
vehicle's distance can be read from the images: per camera, the ground distance that one image
row spans along the camera's axis at the ring's outer distance, d^2 / (f_y h) for a camera
at height h with focal length f_y in the network's input pixels, measured on the first window's
projection matrices rather than by that formula.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import os.path as osp

from mmengine.config import DictAction


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('checkpoint')
    parser.add_argument('--split', choices=('test', 'val', 'train'), default='test')
    parser.add_argument('--half-widths', type=float, nargs='+', default=[10.0, 20.0, 30.0, 40.0],
                        help='metres, increasing')
    parser.add_argument('--out', default=None, help='write the rows as JSON')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    args = parser.parse_args(argv)
    for what, path in (('config', args.config), ('checkpoint', args.checkpoint)):
        if not osp.isfile(path):
            parser.error(f'{what} file "{path}" does not exist')
    widths = args.half_widths
    if any(w <= 0 for w in widths) or any(b <= a for a, b in zip(widths, widths[1:])):
        parser.error(f'--half-widths {widths}: positive and increasing')
    return args


def cell_distance(bev_grid):
    """(H, W) float64: max(|x|, |y|) in metres of every cell's centre (see
    :mod:`tgrip.geometry.bev_grid` for the layout)."""
    import numpy as np
    from tgrip.geometry.bev_grid import cell_to_metric, parse_bev_grid
    g = parse_bev_grid(bev_grid)
    rows, cols = np.meshgrid(np.arange(g.height), np.arange(g.width), indexing='ij')
    xy = cell_to_metric(np.stack([rows - 0.5, cols - 0.5], -1), g)  # the cells' centres
    return np.abs(xy).max(-1)


def row_span(cam2img, cam2ego, distances):
    """Metres of ground along each camera's axis that one image row spans at each distance.

    Args:
        cam2img (Tensor): (N, 3, 3) intrinsics in the network's input pixels.
        cam2ego (Tensor): (N, 4, 4) camera-to-ego poses (the ego frame's z = 0 is the ground).
        distances (Sequence[float]): ground distances from each camera, metres.

    Returns:
        list[list[float]]: (N, len(distances)); the finite difference of the ground contact's
        image row over 1 cm.
    """
    import torch
    out = []
    for k, pose in zip(cam2img.double(), cam2ego.double()):
        centre, axis = pose[:3, 3], pose[:3, 2]  # the optical axis in the ego frame
        heading = torch.stack([axis[0], axis[1]]) / axis[:2].norm()
        ego2cam = torch.linalg.inv(pose)
        spans = []
        for d in distances:
            rows = []
            for dd in (d, d + 0.01):
                p = torch.tensor([centre[0] + dd * heading[0], centre[1] + dd * heading[1], 0.0,
                                  1.0], dtype=torch.float64)
                uvw = k @ (ego2cam @ p)[:3]
                rows.append(float(uvw[1] / uvw[2]))
            spans.append(0.01 / max(abs(rows[0] - rows[1]), 1e-12))
        out.append(spans)
    return out


def band_masks(distance, half_widths):
    """{name: (kind, (H, W) bool)}: the centred squares ('<= r m', kind 'square') and the
    rings between them ('a-b m', kind 'ring')."""
    import numpy as np
    masks, inner = {}, 0.0
    for r in half_widths:
        masks[f'<= {r:g} m'] = ('square', np.asarray(distance <= r))
        masks[f'{inner:g}-{r:g} m'] = ('ring', np.asarray((distance > inner) & (distance <= r)))
        inner = r
    if not any(m.any() for _, m in masks.values()):
        raise ValueError(f'no cell of the BEV grid lies within {half_widths[-1]:g} m')
    return masks


def window_sums(sample, masks, iou_threshold=0.5):
    """The metric's per-frame sums of one predicted data sample, per band (rings: IoU only)."""
    import numpy as np
    import torch
    from tgrip.evaluation.metrics.panoptic_functions import (semantic_window_stats,
                                                             vpq_window_stats)
    times = [int(t) for t in sample.metainfo['output_frames']]
    idx = torch.tensor([i for i, t in enumerate(times) if t >= 0])
    maps = {k: getattr(sample, k)[idx].cpu() for k in
            ('pred_segmentation', 'gt_segmentation', 'pred_instance', 'gt_instance')}
    maps = {k: v[:, 0] if v.dim() == 4 else v for k, v in maps.items()}
    sums = {}
    for name, (kind, mask) in masks.items():
        m = torch.from_numpy(mask)
        keep = lambda x: x * m  # noqa: E731  (cells outside: background in both)
        gt_seg = keep(maps['gt_segmentation'])
        seg = semantic_window_stats(keep(maps['pred_segmentation']), gt_seg)
        row = dict(kind=kind, seg_tp=int(seg['tp'].sum()), seg_fp=int(seg['fp'].sum()),
                   seg_fn=int(seg['fn'].sum()), gt_cells=int((gt_seg == 1).sum()))
        if kind == 'square':
            vpq = vpq_window_stats(keep(maps['pred_instance']), keep(maps['gt_instance']),
                                   iou_threshold)
            row.update({k: float(np.sum(v)) for k, v in vpq.items()})
        sums[name] = row
    return sums


def pool(per_window):
    """Sum the windows' band sums and form IoU, VPQ and the GT share per band."""
    from tgrip.evaluation.metrics.panoptic_functions import panoptic_quality, pooled_iou
    names = list(per_window[0])
    total = {n: {k: sum(w[n][k] for w in per_window) for k in per_window[0][n] if k != 'kind'}
             for n in names}
    all_gt = max(max(t['gt_cells'] for t in total.values()), 1)
    rows = []
    for n in names:
        t = total[n]
        row = dict(band=n, kind=per_window[0][n]['kind'], iou=pooled_iou(t['seg_tp'], t['seg_fp'], t['seg_fn']),
                   gt_cells=t['gt_cells'], gt_share=t['gt_cells'] / all_gt)
        if 'tp' in t:
            row['vpq'] = panoptic_quality(t['tp'], t['fp'], t['fn'], t['iou_sum'])['vpq']
        rows.append(row)
    return rows


def main(argv=None):
    args = parse_args(argv)
    from mmengine.dataset import pseudo_collate
    from tqdm import tqdm

    from tgrip.apis import init_model
    from tgrip.registry import DATASETS
    model = init_model(args.config, args.checkpoint, 'cpu', cfg_options=args.cfg_options)
    cfg = model.cfg  # registers the modules and sets the default scope
    dataset_cfg = cfg[f'{args.split}_dataloader'].dataset.copy()
    dataset_cfg.pipeline = cfg.test_dataloader.dataset.pipeline  # no augmentation
    dataset = DATASETS.build(dataset_cfg)
    masks = band_masks(cell_distance(cfg.bev_grid), args.half_widths)
    per_window, spans = [], None
    for i in tqdm(range(len(dataset)), desc=f'{args.split} windows', unit='window'):
        item = dataset[i]
        if spans is None:  # the test pipeline does not augment: one window's cameras suffice
            spans = row_span(item['inputs']['cam2img'][-1], item['inputs']['cam2ego'][-1],
                             args.half_widths)
        batch = model.data_preprocessor(pseudo_collate([item]), False)
        sample = model.predict(batch['inputs'], batch['data_samples'])[0]  # no_grad inside
        per_window.append(window_sums(sample, masks))
    rows = pool(per_window)
    ring_rows = [r for r in rows if r['kind'] == 'ring']
    for r, column in zip(ring_rows, zip(*spans)):
        r['metres_per_row'] = dict(min=min(column), max=max(column))
    print(f'{args.split} split, {len(dataset)} windows, present and future frames')
    print('| band | IoU | VPQ | GT vehicle cells | one image row spans (m) at its outer edge |')
    print('|---|---|---|---|---|')
    for r in rows:
        vpq = f"{100 * r['vpq']:.2f}" if 'vpq' in r else ''
        span = (f"{r['metres_per_row']['min']:.2f}-{r['metres_per_row']['max']:.2f}"
                if 'metres_per_row' in r else '')
        print(f"| {r['band']} | {100 * r['iou']:.2f} | {vpq} | {r['gt_cells']} "
              f"({100 * r['gt_share']:.1f} %) | {span} |")
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(dict(config=args.config, checkpoint=args.checkpoint, split=args.split,
                           windows=len(dataset), rows=rows), f, indent=1)
    return rows


if __name__ == '__main__':
    main()
