"""Run a scene frame by frame through :class:`tgrip.apis.StreamingPredictor`.

``python tools/stream.py CONFIG CKPT --scene NAME [--out-dir DIR] [--split test]``

Feeds the scene's key frames one at a time (as a live predictor receives them), keeping the
image features of the past frames, and writes to ``DIR`` (default
``work_dirs/<config stem>/stream/<scene>/``):

- ``<frame index>_<token>.png``: the present cameras and the predicted instances (present ego
  as a black box, future positions fainter), the window's warm-up state in the title;
- ``<scene>.gif`` over the frames (``--no-gif`` turns it off);
- ``latency.json``: per frame the stage times (load, image features, BEV + temporal + heads,
  post-processing, total; ms), the window tokens and resets, the median total over the
  frames whose window is full, and the ``--optimize`` rewrites (null: none).

``CKPT`` is a weights-only file (``tools/export.py``) or ``none`` (random initialisation).
``--backend onnxruntime|openvino`` runs the network on the exported streaming graphs of these
weights (image encoder per frame, BEV graph per window; docs/deployment.md). ``--optimize
fold_bn,winograd,fast_gelu`` (or ``all``) applies the CPU inference rewrites to the loaded
PyTorch model (:func:`tgrip.apis.optimize_for_inference`, docs/inference.md).
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import os
import os.path as osp
import statistics

from mmengine.config import DictAction

from tgrip.apis.optimize import OPTIMIZE_HELP, tool_optimize_options
from tgrip.utils.config_loading import load_config
from tgrip.utils.path_safety import safe_filename


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Stream a scene through a TGRIP model',
                                     allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('checkpoint', help='weights-only checkpoint (tools/export.py) or "none"')
    parser.add_argument('--scene', required=True, help='scene name (or token) of the split')
    parser.add_argument('--split', default='test', choices=['train', 'val', 'test'],
                        help='which dataloader\'s info file holds the scene')
    parser.add_argument('--out-dir', default=None)
    parser.add_argument('--warmup', default='repeat', choices=['repeat', 'wait'],
                        help='first frames of a scene: repeat the oldest frame, or wait')
    parser.add_argument('--max-gap', type=float, default=1.0,
                        help='timestamp gap (s) above which the state is reset')
    parser.add_argument('--max-frames', type=int, default=None, help='stop after this many')
    parser.add_argument('--scale', type=int, default=3, help='pixels per BEV cell')
    parser.add_argument('--no-gif', action='store_true')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--backend', default='torch',
                        choices=['torch', 'onnxruntime', 'openvino', 'openvino-bf16'],
                        help='run the network on PyTorch or on its exported streaming graphs')
    parser.add_argument('--graph-dir', help='with --backend: a folder of streaming graphs of '
                        'this checkpoint; default: export to a temporary folder')
    parser.add_argument('--optimize', metavar='NAMES', help=OPTIMIZE_HELP)
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    args = parser.parse_args(argv)
    try:  # the keyword arguments of tgrip.apis.optimize_for_inference, or None
        args.optimize = tool_optimize_options(args.optimize, args.backend)
    except ValueError as err:
        parser.error(str(err))
    return args


def main(argv=None):
    args = parse_args(argv)
    from PIL import Image

    from tgrip.apis import StreamingPredictor, init_model, scene_frame_infos
    from tgrip.visualization.bev_drawing import label
    from tgrip.visualization.bev_visualizer import (hstack, render_camera_strip,
                                                    render_instance_future, write_gif)

    cfg = load_config(args.config, args.cfg_options)
    frames = scene_frame_infos(cfg, args.scene, split=args.split)
    if args.max_frames:
        frames = frames[:args.max_frames]
    ckpt = None if args.checkpoint.lower() == 'none' else args.checkpoint
    model = init_model(cfg, ckpt, args.device, optimize=args.optimize)
    backend = None
    if args.backend != 'torch':  # the image-encoder and BEV graphs of these weights
        from tgrip.apis import load_runtime_backend
        backend = load_runtime_backend(model, args.backend, args.graph_dir, cfg,
                                       split='streaming')
    predictor = StreamingPredictor(model, warmup=args.warmup, max_gap_s=args.max_gap,
                                   backend=backend)
    out_dir = args.out_dir or osp.join(
        cfg.get('work_dir') or osp.join('work_dirs', osp.splitext(osp.basename(args.config))[0]),
        'stream', safe_filename(args.scene, 'scene'))
    os.makedirs(out_dir, exist_ok=True)

    records, pictures = [], []
    for k, info in enumerate(frames):
        result = predictor(info)
        record = dict(frame=k, token=info['token'], timestamp=info.get('timestamp'))
        if result is None:
            record.update(state='waiting', cached=predictor.num_cached)
            records.append(record)
            print(f'[{k + 1}/{len(frames)}] {info["token"]}: waiting for the window to fill')
            continue
        full = result.num_real_frames == predictor.num_frames
        record.update(state='full' if full else 'warm-up', reset=result.reset_reason,
                      window_tokens=result.window_tokens, timings_ms=result.timings_ms)
        records.append(record)
        sample = result.data_sample
        bev = render_instance_future(sample.pred_instance[1:], predictor.bev_grid,
                                     scale=args.scale)  # t = 0 onwards (frame 0 is t = -1)
        cams = render_camera_strip(result.images, predictor.cam_order, height=bev.shape[0] // 2)
        title = (f'frame {k} {"full window" if full else "warm-up"} '
                 f'{result.timings_ms["total"]:.0f} ms')
        picture = hstack([cams, label(bev, title)])
        Image.fromarray(picture).save(osp.join(out_dir, f'{k:03d}_{safe_filename(info["token"])}.png'))
        pictures.append(picture)
        print(f'[{k + 1}/{len(frames)}] {info["token"]}: {record["state"]}, '
              + ', '.join(f'{n} {v:.0f} ms' for n, v in result.timings_ms.items()))
    totals = [r['timings_ms']['total'] for r in records if r.get('state') == 'full']
    summary = dict(config=args.config, checkpoint=args.checkpoint, scene=args.scene,
                   backend=args.backend, optimize=args.optimize,
                   frames=len(frames), num_frames=predictor.num_frames, warmup=args.warmup,
                   median_full_window_ms=statistics.median(totals) if totals else None,
                   records=records)
    with open(osp.join(out_dir, 'latency.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    if pictures and not args.no_gif:
        write_gif(pictures, osp.join(out_dir, f'{safe_filename(args.scene, "scene")}.gif'))
    median = summary['median_full_window_ms']
    print(f'wrote {len(pictures)} pictures and latency.json to {out_dir}; median per-frame '
          f'latency with a full window: {"n/a" if median is None else f"{median:.0f} ms"}')
    return summary


if __name__ == '__main__':
    main()
