"""Exported graphs against PyTorch eager, per config, split and runtime (random weights).

    python tools/analysis_tools/deployment_parity.py CONFIG [CONFIG ...] --img H W
        [--splits full streaming] [--backends onnxruntime openvino] [--out FILE.json]

For each config: builds the model (seeded initialisation), runs its default eager forward on
:func:`tgrip.apis.onnx_export.example_inputs`, exports each split, runs each backend, and
reports per output ``max |runtime - eager| / std(eager)`` (the 1e-4 criterion of
docs/deployment.md), the export and run seconds, and whether the streaming graphs equal the
full graph. One JSON object per config and a summary go to ``--out``.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import platform
import sys
import tempfile
import time


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('configs', nargs='+')
    parser.add_argument('--img', nargs=2, type=int, required=True, metavar=('H', 'W'))
    parser.add_argument('--splits', nargs='+', default=['full', 'streaming'])
    parser.add_argument('--backends', nargs='+', default=['onnxruntime', 'openvino'])
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', default=None)
    return parser.parse_args(argv)


def relative_errors(ours, ref):
    return {k: float((ours[k] - ref[k]).abs().max() / ref[k].std()) for k in ref}


def main(argv=None):
    args = parse_args(argv)
    import torch

    from tgrip.apis import build_backend, export_from_config, init_model
    from tgrip.apis.onnx_export import example_inputs
    from tgrip.utils import load_config
    torch.set_num_threads(args.threads)
    img = tuple(args.img)
    rows = []
    for config in args.configs:
        cfg = load_config(config)
        torch.manual_seed(args.seed)
        eager = init_model(cfg)
        inputs = example_inputs(None, img)
        start = time.perf_counter()
        with torch.no_grad():
            ref = eager._forward(inputs)
        row = dict(config=config, img=list(img), eager_s=time.perf_counter() - start,
                   splits={})
        outs = {}
        for split in args.splits:
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                export_from_config(cfg, eager, tmp, split=split, img_shape=img)
                entry = dict(export_s=time.perf_counter() - start, backends={})
                for name in args.backends:
                    backend = build_backend(name, tmp, args.threads)
                    start = time.perf_counter()
                    out = backend(inputs)
                    entry['backends'][name] = dict(run_s=time.perf_counter() - start,
                                                   rel_err=relative_errors(out, ref))
                    outs[(split, name)] = out
                    del backend
            row['splits'][split] = entry
            print(json.dumps(dict(config=config, split=split, **entry)), flush=True)
        for name in args.backends:
            if ('full', name) in outs and ('streaming', name) in outs:
                row.setdefault('streaming_vs_full', {})[name] = relative_errors(
                    outs[('streaming', name)], outs[('full', name)])
        row['max_rel_err'] = max(v for s in row['splits'].values()
                                 for b in s['backends'].values() for v in b['rel_err'].values())
        rows.append(row)
    import onnxruntime
    import openvino
    summary = dict(command=' '.join(sys.argv), threads=args.threads, seed=args.seed,
                   torch=torch.__version__, onnxruntime=onnxruntime.__version__,
                   openvino=openvino.__version__,
                   machine=platform.processor() or platform.machine(),
                   date=time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), rows=rows)
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(summary, f, indent=1)
    print(json.dumps({r['config']: r['max_rel_err'] for r in rows}))
    return summary


if __name__ == '__main__':
    main()
