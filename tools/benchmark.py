"""Measure the framework's throughput and write a table + JSON.

``python tools/benchmark.py --data CONFIG [--workers 0 2] [--windows 24] [--json out.json]``
``python tools/benchmark.py --teacher CONFIG [--workers 0 2] [--crops 256] [--batch-size 64]``
``python tools/benchmark.py --model CONFIG [--batch-sizes 1 2] [--precisions fp32 bf16]``
``python tools/benchmark.py --metric CONFIG [--windows 24]``
``python tools/benchmark.py --model CONFIG --backends torch onnxruntime openvino [--warmup 0]``

Sections (each optional, several may be given):
    --data CONFIG     windows/s of the full training pipeline (dataset + transforms + collate)
                      through a DataLoader, for each worker count of --workers.
    --teacher CONFIG  the semantic teacher of the config (``semantic_teacher``): crops/s of the
                      model alone (random preprocessed batches of --batch-size) and end to end
                      as the teacher pass (tools/create_semantic_gt.py) runs it (plan, decode +
                      crop + preprocess in --workers DataLoader workers, batched encode) on the
                      first --crops crops of the train infos; and the bytes per embedding of a
                      cache written from them, extrapolated to nuScenes trainval (assumptions
                      printed with the numbers).
    --model CONFIG    the network of the config: parameters (total, per top-level module, the
                      semantic head), forward latency (median of --repeats timed passes after
                      --warmup passes, the modes interleaved round by round; ``network`` = the
                      full-window inference forward without the semantic head, ``streaming`` =
                      one frame of tgrip.apis.StreamingPredictor once its window is full (image
                      features of the present frame only, the past frames' cached), with its
                      ratio to ``network``; ``+semantic`` = with the semantic head
                      (training-time head), ``predict`` = network + instance post-processing;
                      ``--compile`` adds the torch.compile rows, ``--winograd`` the rows of
                      a copy with NNPACK Winograd 3x3 convolutions, ``--fast-cpu`` those of a
                      copy with all CPU inference rewrites (Winograd, folded batch norms, the
                      sigmoid-form GELU), each with its output error against the plain model)
                      and peak memory (CUDA: max_memory_allocated; CPU:
                      growth of the process's peak RSS, ru_maxrss) for each of --batch-sizes and
                      --precisions (fp32, bf16 via autocast), on --device. Inputs: one window of
                      the test split when its infos exist (repeated to the batch), else synthetic
                      images and a 6-camera ring of the config's image size.
    --model CONFIG --backends B ...
                      full-window and streaming rows per backend side by side
                      (tgrip.benchmarking.bench_backends): each row in its own process,
                      so its peak RSS is its own; exactly --warmup untimed passes (0 allowed).
    --metric CONFIG   post-processing (predict_instances) and BEVInstanceMetric time per window,
                      on random network outputs and random moving-box GT of the config's grid
                      and frames (--windows windows).
The machine (CPU model, cores, torch) is named in the output, so figures can be quoted.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json

from mmengine.config import DictAction

from tgrip.benchmarking import (THREAD_SETTINGS, bench_backends, bench_contention, bench_data,
                                bench_gather_backward, bench_history_no_grad, bench_metric,
                                bench_model, bench_step_breakdown, bench_teacher,
                                bench_train_step, format_table, machine)


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='TGRIP benchmarks', allow_abbrev=False)
    parser.add_argument('--data', metavar='CONFIG', help='benchmark the training pipeline')
    parser.add_argument('--teacher', metavar='CONFIG',
                        help='benchmark the semantic teacher of this config')
    parser.add_argument('--model', metavar='CONFIG',
                        help='parameters, latency and peak memory of the network')
    parser.add_argument('--metric', metavar='CONFIG',
                        help='post-processing + metric time per window (random outputs)')
    parser.add_argument('--contention', metavar='CONFIG',
                        help='training-step time on an idle machine and beside one busy '
                        'process, per OpenMP thread setting (one process per measurement)')
    parser.add_argument('--contention-settings', nargs='+', default=None,
                        choices=sorted(THREAD_SETTINGS),
                        help='--contention: only these settings (default: all)')
    parser.add_argument('--batch-sizes', type=int, nargs='+', default=[1],
                        help='--model, --step-breakdown: batch sizes')
    parser.add_argument('--precisions', nargs='+', choices=['fp32', 'bf16'], default=['fp32'],
                        help='--model: fp32 and / or bf16 autocast')
    parser.add_argument('--warmup', type=int, default=2, help='--model: untimed passes')
    parser.add_argument('--modes', nargs='+', default=None,
                        choices=['network', 'streaming', '+semantic', 'predict'],
                        help='--model: only these timed modes (network is always kept: the '
                        'ratios refer to it)')
    parser.add_argument('--no-streaming', action='store_true',
                        help='--model: leave out the streaming row')
    parser.add_argument('--compile', action='store_true',
                        help='--model: also time the torch.compile path (compile time is '
                        'spent in the warm-up passes)')
    parser.add_argument('--grid-sample-attention', action='store_true',
                        help='--model: also time a copy whose deformable attentions sample with '
                        'grid_sample (the exported graphs\' form) instead of the gather, '
                        'interleaved')
    parser.add_argument('--winograd', action='store_true',
                        help='--model: also time a copy whose 3x3 convolutions run NNPACK\'s '
                        'Winograd kernels (the inference optimisation winograd alone, '
                        'tgrip.apis.optimize_for_inference), interleaved')
    parser.add_argument('--fast-cpu', action='store_true',
                        help='--model: also time a copy with all CPU inference rewrites '
                        '(--optimize all of tools/test.py: fold_bn, winograd, fast_gelu), '
                        'interleaved')
    parser.add_argument('--backends', nargs='+', default=None,
                        choices=['torch', 'torch-rewrites', 'onnxruntime', 'openvino',
                                 'openvino-bf16'],
                        help='--model: full-window and streaming latency and peak RSS per '
                        'backend (exported ONNX graphs on ONNX Runtime / OpenVINO; '
                        'torch-rewrites: eager optimised with every CPU inference rewrite, '
                        '--optimize all), one process per row, --warmup and --repeats as given; '
                        'replaces the eager rows')
    parser.add_argument('--train-step', action='store_true',
                        help='--model: peak memory and time of one training step, with and '
                        'without activation checkpointing (with_cp)')
    parser.add_argument('--gather-backward', action='store_true',
                        help='--model: one training step with each gather backward of the '
                        'deformable attention (gather_backward auto, builtin = '
                        'F.embedding_bag\'s own, chunked), interleaved over --repeats rounds')
    parser.add_argument('--history-no-grad', action='store_true',
                        help='--model: one training step of the config\'s model built with '
                        'model.history_no_grad False and True (past frames without a graph), '
                        'interleaved over --repeats rounds')
    parser.add_argument('--step-breakdown', action='store_true',
                        help='--model: one training step per --batch-sizes entry, interleaved '
                        'over --repeats rounds: the forward of each top-level part (backbone, '
                        'neck, BEV encoder, temporal module, head), the backward, and the time '
                        'per window against the first batch size')
    parser.add_argument('--threads', type=int, default=None,
                        help='torch intra-op threads (default: torch\'s); 1 gives stable CPU '
                        'figures on a shared machine')
    parser.add_argument('--crops', type=int, default=256,
                        help='--teacher: crops of the end-to-end measurement')
    parser.add_argument('--batch-size', type=int, default=64, help='--teacher: crops per call')
    parser.add_argument('--device', default=None, help='--teacher / --model: device')
    parser.add_argument('--workers', type=int, nargs='+', default=[0, 2])
    parser.add_argument('--windows', type=int, default=24)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--json', default=None, help='write the rows and machine here')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    args = parser.parse_args(argv)
    if not (args.data or args.teacher or args.model or args.metric or args.contention):
        parser.error('give at least one section (--data CONFIG, --teacher CONFIG, '
                     '--model CONFIG, --metric CONFIG, --contention CONFIG)')
    return args


def main(argv=None):
    args = parse_args(argv)
    if args.threads:
        import torch
        torch.set_num_threads(args.threads)
    rows = []
    if args.data:
        rows += bench_data(args.data, args.workers, args.windows, args.repeats,
                           args.cfg_options)
    if args.teacher:
        rows += bench_teacher(args.teacher, args.workers, args.crops, args.batch_size,
                              args.repeats, args.cfg_options, args.device)
    if args.model and args.backends:
        rows += bench_backends(args.model, args.backends, args.warmup, args.repeats,
                               args.cfg_options, threads=args.threads or 1)
    elif args.model:
        rows += bench_model(args.model, args.batch_sizes, args.precisions, args.warmup,
                            args.repeats, args.cfg_options, args.device,
                            streaming=not args.no_streaming, compiled=args.compile,
                            modes=args.modes, reference=args.grid_sample_attention,
                            winograd=args.winograd, fast_cpu=args.fast_cpu)
        if args.train_step:
            rows += bench_train_step(args.model, args.cfg_options, args.device)
        if args.gather_backward:
            rows += bench_gather_backward(args.model, args.repeats, args.cfg_options,
                                          args.device)
        if args.history_no_grad:
            rows += bench_history_no_grad(args.model, args.repeats, args.cfg_options,
                                          args.device)
        if args.step_breakdown:
            rows += bench_step_breakdown(args.model, args.batch_sizes, args.repeats,
                                         args.cfg_options, args.device)
    if args.metric:
        rows += bench_metric(args.metric, args.windows, args.repeats, args.cfg_options)
    if args.contention:  # --repeats = rounds; 3 steps each (a demo-size step takes seconds)
        rows += bench_contention(args.contention, steps=3, rounds=args.repeats,
                                 settings=args.contention_settings,
                                 cfg_options=args.cfg_options)
    info = machine()
    print(f'machine: {info}')
    print(format_table(rows))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(dict(machine=info, rows=rows), f, indent=2)
    return rows


if __name__ == '__main__':
    main()
