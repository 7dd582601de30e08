"""Export a TGRIP inference network (no semantic head) to ONNX.

    python tools/deployment/export_onnx.py CONFIG CHECKPOINT --out DIR [--img H W]
        [--split full|streaming] [--camera-plan packed|dense] [--opset N]
        [--cfg-options k=v ...]

``CHECKPOINT`` is a training, exported (``tools/export.py``) or converted checkpoint, or
``none`` for the model's own initialisation (tests, benchmarks). ``--split full`` writes
``DIR/full.onnx`` (the window's images + calibration + ego-motion -> head outputs);
``--split streaming`` writes ``DIR/image_encoder.onnx`` (one frame's N images -> neck levels)
and ``DIR/bev.onnx`` (levels of the T_in frames + poses -> head outputs). ``DIR/graphs.json``
lists the inputs and outputs. Default opset 18 (>= 17); only default-domain ONNX ops.
The export-friendly forms the graphs use (packed or dense camera plan, closed-form rigid
inverses, grid_sample sampling) and their cost are described in docs/deployment.md.

Exit status 1 with a one-line error for a missing config or checkpoint, a config without an
exportable form, or a failed export; nothing is left under a final file name then.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os.path as osp
import sys
import time

from mmengine.config import DictAction


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Export a TGRIP model to ONNX',
                                     allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('checkpoint', help='weights, or "none" (random initialisation)')
    parser.add_argument('--out', required=True, help='output folder')
    parser.add_argument('--img', nargs=2, type=int, metavar=('H', 'W'), default=None,
                        help="network image size (default: the test pipeline's)")
    parser.add_argument('--split', choices=['full', 'streaming'], default='full')
    parser.add_argument('--camera-plan', choices=['packed', 'dense'], default='packed',
                        help="the spatial cross-attention's static plan (docs/deployment.md)")
    parser.add_argument('--opset', type=int, default=18)
    parser.add_argument('--threads', type=int, default=None, help='torch intra-op threads')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction,
                        help='override settings of the config, key=value pairs')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    import torch

    from tgrip.apis import ExportError, export_from_config
    from tgrip.utils import load_config
    if args.threads:
        torch.set_num_threads(args.threads)
    ckpt = None if args.checkpoint.lower() == 'none' else args.checkpoint
    try:
        for what, path in (('config', args.config), ('checkpoint', ckpt)):
            if path is not None and not osp.isfile(path):
                raise FileNotFoundError(f'{what} file "{path}" does not exist')
        cfg = load_config(args.config, args.cfg_options)
        start = time.perf_counter()
        manifest = export_from_config(cfg, ckpt, args.out, split=args.split,
                                      img_shape=args.img, opset=args.opset,
                                      camera_plan=args.camera_plan)
    except (FileNotFoundError, ExportError, KeyError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for part, info in manifest['graphs'].items():
        size = osp.getsize(osp.join(args.out, info['file'])) / 2 ** 20
        print(f'{osp.join(args.out, info["file"])}: {size:.1f} MiB, inputs '
              + ', '.join(f'{n} {tuple(s)}' for n, s in info['inputs'].items())
              + f' -> {", ".join(info["outputs"])}')
    print(f'exported {args.split} ({len(manifest["graphs"])} graph(s), opset {args.opset}) in '
          f'{time.perf_counter() - start:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
