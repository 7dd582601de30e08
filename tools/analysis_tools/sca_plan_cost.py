"""What the static camera plans of exported graphs cost against the sparse (data-dependent) one.

    python tools/analysis_tools/sca_plan_cost.py [--ranges long short] [--img 448 800]
        [--repeats 3] [--out FILE.json]

Geometry: the real nuScenes rig (tgrip.datasets.synthetic.rig: log n015, 6 cameras) with the
images resized by 0.5 and cut to --img from the top (the paper's 1600x900 -> 448x800), the ego
at rest (the present frame). Per range: the queries each camera sees, the sparse plan's padded
size K_max, the visible (camera, query) pairs and the packed plan's slots (1.5 Q), the query
rows of each plan (sparse N K_max, packed 1.5 Q, dense N Q), and the time of one spatial
cross-attention (paper sizes: C = 128, 4 heads, 8 anchors, one level of stride 8) with
``plan_mode='sparse'`` (gather sampling, the eager default), ``'packed'`` and ``'dense'`` (each
with gather and with grid_sample sampling, the exported form), median of --repeats after one
warm-up, 1 thread, and each form's max |diff| / std against the first. Also the range of the
pairs / Q over past-frame poses (the present grid seen from an ego displaced by -20 .. +10 m and
turned by 0 or 0.5 rad): what the packed plan's bound (``packed_pairs``) must cover.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import math
import statistics
import sys
import time


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('--ranges', nargs='+', default=['long', 'short'])
    parser.add_argument('--img', nargs=2, type=int, default=[448, 800])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--out', default=None)
    return parser.parse_args(argv)


def rig_inputs(img_h, img_w):
    import numpy as np
    import torch
    from pyquaternion import Quaternion

    from tgrip.datasets.synthetic.rig import CAMERA_CHANNELS, RIG, camera_intrinsic
    cam2img, cam2ego = [], []
    for ch in CAMERA_CHANNELS:
        k = camera_intrinsic(ch, 0.5)  # 800 x 450
        k = k.copy()
        k[1, 2] -= 450 - img_h  # cut from the top
        mat = np.eye(4)
        mat[:3, :3] = Quaternion(RIG[ch].rotation).rotation_matrix
        mat[:3, 3] = RIG[ch].translation
        cam2img.append(k)
        cam2ego.append(mat)
    t = lambda a: torch.as_tensor(np.stack(a), dtype=torch.float32)[None, None]  # noqa: E731
    return t(cam2img), t(cam2ego)


def main(argv=None):
    args = parse_args(argv)
    import torch

    from tgrip.models.bev_encoders import BEVFormerEncoder, SpatialCrossAttention
    torch.set_num_threads(1)
    img_h, img_w = args.img
    cam2img, cam2ego = rig_inputs(img_h, img_w)
    grids = dict(long=dict(xbound=(-50.0, 50.0, 0.5), ybound=(-50.0, 50.0, 0.5)),
                 short=dict(xbound=(-15.0, 15.0, 0.15), ybound=(-15.0, 15.0, 0.15)))
    rows = []
    for name in args.ranges:
        enc = BEVFormerEncoder(grids[name], num_layers=1)
        ref, mask = enc.project_pillars(cam2img, cam2ego, torch.eye(4)[None, None], None,
                                        (img_h, img_w))
        ref, mask = ref[:, 0], mask[:, 0]  # (1, N, Q, Z, ...)
        visible = mask.any(-1)[0].sum(-1)  # queries per camera
        num_query = mask.shape[2]
        k_max = int(visible.max())
        pairs = int(visible.sum())
        slots = SpatialCrossAttention(plan_mode='packed').max_pairs(6, num_query)
        ratios = []
        for dx in (-20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0):
            for yaw in (0.0, 0.5):
                pose = torch.eye(4)
                pose[:2, :2] = torch.tensor([[math.cos(yaw), -math.sin(yaw)],
                                             [math.sin(yaw), math.cos(yaw)]])
                pose[0, 3] = dx
                _, moved = enc.project_pillars(cam2img, cam2ego, pose[None, None], None,
                                               (img_h, img_w))
                ratios.append(int(SpatialCrossAttention.pair_counts(moved[:, 0])) / num_query)
        row = dict(range=name, queries=num_query, visible_per_camera=visible.tolist(),
                   pairs_over_queries_moved=[min(ratios), max(ratios)],
                   k_max=k_max, pairs=pairs, packed_slots=slots,
                   rows=dict(sparse=6 * k_max, packed=slots, dense=6 * num_query),
                   dense_over_sparse_rows=num_query / k_max)
        gen = torch.Generator().manual_seed(0)
        feat_h, feat_w = img_h // 8, img_w // 8
        value = torch.randn(1, 6, feat_h * feat_w, 128, generator=gen)
        query = torch.randn(1, num_query, 128, generator=gen)
        for label, plan, impl in (('sparse_gather', 'sparse', 'gather'),
                                  ('packed_gather', 'packed', 'gather'),
                                  ('packed_grid_sample', 'packed', 'grid_sample'),
                                  ('dense_gather', 'dense', 'gather'),
                                  ('dense_grid_sample', 'dense', 'grid_sample')):
            torch.manual_seed(1)
            sca = SpatialCrossAttention(embed_dims=128, num_heads=4, num_z_anchors=8,
                                        plan_mode=plan, impl=impl).eval()
            times = []
            with torch.no_grad():
                for k in range(args.repeats + 1):
                    start = time.perf_counter()
                    out = sca(query, value, [(feat_h, feat_w)], ref, mask)
                    if k:
                        times.append(time.perf_counter() - start)
            row[f'{label}_s'] = statistics.median(times)
            row[f'{label}_times_s'] = times
            if label == 'sparse_gather':
                first = out
            else:
                row[f'{label}_max_diff_over_std'] = float((out - first).abs().max()
                                                          / first.std())
        rows.append(row)
        print(json.dumps(row), flush=True)
    summary = dict(command=' '.join(sys.argv), img=[img_h, img_w], threads=1,
                   date=time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), rows=rows)
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(summary, f, indent=1)
    return summary


if __name__ == '__main__':
    main()
