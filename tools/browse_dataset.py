"""Look at what the data pipeline produces.

``python tools/browse_dataset.py CONFIG --out DIR [--split train|val] [--indices 0 5 9]``
writes one PNG per window: the 6 present-frame cameras (after image augmentation) with the
present boxes projected through the augmented intrinsics, and the BEV targets of every output
frame (segmentation, instances coloured, flow arrows, centerness).
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os
import os.path as osp

import cv2
import numpy as np
from mmengine.config import DictAction
from mmengine.registry import init_default_scope

from tgrip.utils.config_loading import load_config


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Write pictures of dataset windows',
                                     allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('--out', required=True, help='output directory for the PNGs')
    parser.add_argument('--split', choices=['train', 'val'], default='train',
                        help='train: with augmentation; val: the test pipeline')
    parser.add_argument('--indices', type=int, nargs='+', default=None,
                        help='window indices (default: the first --num)')
    parser.add_argument('--num', type=int, default=3)
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    return parser.parse_args(argv)


def run_until_pack(dataset, idx):
    """The pipeline of ``dataset`` on window ``idx``, stopping before PackBEVInputs."""
    results = dataset.get_data_info(idx)
    for t in dataset.pipeline.transforms:
        if type(t).__name__ == 'PackBEVInputs':
            break
        results = t(results)
    return results


def render_cameras(results, cam_height=160):
    """Present-frame camera strip (2 rows × 3) with the present boxes projected."""
    from tgrip.visualization.bev_drawing import (box_corners_global, draw_box_on_image,
                                                 label)
    present = results['input_frames'].index(0)
    info = results['input_infos'][present]
    tiles = []
    for n, cam in enumerate(results['cam_order']):
        img = np.ascontiguousarray(results['imgs'][present, n]).copy()
        global2cam = np.linalg.inv(results['cam_ego2global'][present, n]
                                   @ results['cam2ego'][present, n])
        for ann in info['anns']:
            corners = box_corners_global(ann['translation'], ann['size'], ann['rotation'])
            cam_pts = corners @ global2cam[:3, :3].T + global2cam[:3, 3]
            colour = (255, 0, 0) if ann['category'].startswith('vehicle') else (0, 0, 255)
            draw_box_on_image(img, cam_pts, results['cam2img'][present, n], colour)
        scale = cam_height / img.shape[0]
        img = cv2.resize(img, (int(img.shape[1] * scale), cam_height))
        tiles.append(label(img, cam))
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in (0, 3)]
    return np.concatenate(rows, axis=0)


def render_bev(results, scale=2):
    """One column per output frame: segmentation, instances + flow, centerness."""
    from tgrip.visualization.bev_drawing import (draw_flow_arrows, heatmap, instance_colours,
                                                 label)
    columns = []
    for i, t in enumerate(results['output_frames']):
        seg = results['gt_segmentation'][i]
        seg_img = np.where(seg[..., None] > 0, 0, 255).astype(np.uint8).repeat(3, axis=2)
        inst = instance_colours(results['gt_instance'][i])
        up = lambda im: cv2.resize(im, None, fx=scale, fy=scale,  # noqa: E731
                                   interpolation=cv2.INTER_NEAREST)
        inst = draw_flow_arrows(up(inst), results['gt_flow'][i], step=4, scale=scale)
        centre = heatmap(results['gt_centerness'][i])
        panels = [label(up(seg_img), f't={t} seg'), label(inst, 'ids+flow'),
                  label(up(centre), 'centerness')]
        column = np.concatenate(panels, axis=0)
        cv2.rectangle(column, (0, 0), (column.shape[1] - 1, column.shape[0] - 1), (0, 0, 0), 1)
        columns.append(column)
    return np.concatenate(columns, axis=1)


def stack(top, bottom):
    width = max(top.shape[1], bottom.shape[1])
    pad = lambda im: np.pad(im, ((0, 0), (0, width - im.shape[1]), (0, 0)),  # noqa: E731
                            constant_values=255)
    return np.concatenate([pad(top), pad(bottom)], axis=0)


def main(argv=None):
    args = parse_args(argv)
    from tgrip.registry import DATASETS
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    loader = cfg.train_dataloader if args.split == 'train' else cfg.val_dataloader
    dataset = DATASETS.build(loader.dataset)
    indices = args.indices if args.indices is not None else range(min(args.num, len(dataset)))
    os.makedirs(args.out, exist_ok=True)
    written = []
    for idx in indices:
        if not 0 <= idx < len(dataset):
            raise IndexError(f'window index {idx} out of range (dataset has {len(dataset)})')
        results = run_until_pack(dataset, idx)
        picture = stack(render_cameras(results), render_bev(results))
        path = osp.join(args.out, f'{args.split}_{idx:05d}_{results["token"][:8]}.png')
        cv2.imwrite(path, picture[..., ::-1])
        written.append(path)
        print(path)
    return written


if __name__ == '__main__':
    main()
