"""OpenVINO's f32 against its bf16 inference precision on one folder of streaming graphs.

    python tools/analysis_tools/openvino_precision.py GRAPH_DIR [--rounds 3] [--threads 1]
        [--out FILE.json]

GRAPH_DIR holds a ``--split streaming`` export (tools/deployment/export_onnx.py). On
:func:`tgrip.apis.onnx_export.example_inputs` of the export's image size: per round, for each
precision (``--backend openvino`` and ``openvino-bf16``, alternated), the time of one frame
through the image-encoder graph and of one window through the BEV graph; medians over the
rounds after the first; and ``max`` / ``mean`` of ``|bf16 - f32| / std(f32)`` per output.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import os.path as osp
import statistics
import time


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('graph_dir')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--out', default=None)
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    from tgrip.apis import build_backend
    from tgrip.apis.onnx_export import example_inputs
    runtimes = {b: build_backend(b, args.graph_dir, args.threads)
                for b in ('openvino', 'openvino-bf16')}
    first = runtimes['openvino']
    inputs = example_inputs(None, first.img_shape, first.num_frames)
    levels = first.extract_img_feats(inputs['imgs'])
    times = {b: dict(image_encoder=[], bev=[]) for b in runtimes}
    outs = {}
    for _ in range(args.rounds):
        for name, runtime in runtimes.items():
            start = time.perf_counter()
            runtime.extract_img_feats(inputs['imgs'][:, -1:])
            times[name]['image_encoder'].append(time.perf_counter() - start)
            start = time.perf_counter()
            outs[name] = runtime.forward_from_img_feats(levels, inputs)
            times[name]['bev'].append(time.perf_counter() - start)
    ref = outs['openvino']
    diff = {k: (outs['openvino-bf16'][k] - ref[k]).abs() / ref[k].std() for k in ref}
    result = dict(
        graphs=osp.basename(osp.normpath(args.graph_dir)), img=list(first.img_shape),
        threads=args.threads, rounds=args.rounds, times_s=times,
        median_s={b: {k: statistics.median(v[1:] or v) for k, v in t.items()}
                  for b, t in times.items()},
        bf16_vs_f32={k: dict(max=float(d.max()), mean=float(d.mean())) for k, d in diff.items()},
        date=time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()))
    print(json.dumps(result))
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == '__main__':
    main()
