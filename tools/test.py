"""Evaluate a checkpoint: ``python tools/test.py CONFIG CHECKPOINT [--show-dir D]``.

Same argument set as mmdet3d's ``tools/test.py``. ``--show-dir`` asks the visualisation hook
(``default_hooks.visualization``) to write pictures of the predictions under the work dir.
``--backend onnxruntime|openvino`` runs the network on the exported ONNX graph of the checkpoint
(docs/deployment.md); the pipeline, post-processing and metrics stay the same. ``--optimize
fold_bn,winograd,fast_gelu`` (or ``all``) applies the CPU inference rewrites to the loaded
PyTorch model (:func:`tgrip.apis.optimize_for_inference`, docs/inference.md).
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os
import os.path as osp

import torch.distributed as dist
from mmengine.config import Config, DictAction
from mmengine.registry import RUNNERS
from mmengine.runner import Runner

from tgrip.apis.optimize import OPTIMIZE_HELP, tool_optimize_options
from tgrip.engine import add_checkpoint_guard
from tgrip.utils import (load_config, register_checkpoint_io,
                         register_all_modules, setup_cpu_distributed, teardown_distributed)


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Test (and evaluate) a TGRIP model',
                                     allow_abbrev=False)
    parser.add_argument('config', help='test config file path')
    parser.add_argument('checkpoint', help='checkpoint file')
    parser.add_argument('--work-dir', help='the dir to save the evaluation results '
                        '(default: work_dirs/<config stem>)')
    parser.add_argument('--show-dir', help='directory (under the work dir) where pictures of '
                        'the predictions are written')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction,
                        help='override settings of the config, key=value pairs')
    parser.add_argument('--table-out', help='also write the printed metrics table to this file')
    parser.add_argument('--launcher', choices=['none', 'pytorch', 'slurm', 'mpi'],
                        default='none', help='job launcher')
    parser.add_argument('--backend', default='torch',
                        choices=['torch', 'onnxruntime', 'openvino', 'openvino-bf16'],
                        help='run the network on PyTorch or on its exported ONNX graph')
    parser.add_argument('--graph-dir', help='with --backend: a folder of exported graphs of '
                        'this checkpoint (tools/deployment/export_onnx.py); default: export to '
                        'a temporary folder')
    parser.add_argument('--optimize', metavar='NAMES', help=OPTIMIZE_HELP)
    parser.add_argument('--local_rank', '--local-rank', type=int, default=0)
    args = parser.parse_args(argv)
    try:  # the keyword arguments of tgrip.apis.optimize_for_inference, or None
        args.optimize = tool_optimize_options(args.optimize, args.backend)
    except ValueError as err:
        parser.error(str(err))
    if 'LOCAL_RANK' not in os.environ:
        os.environ['LOCAL_RANK'] = str(args.local_rank)
    return args


def build_cfg(args) -> Config:
    for what, path in (('config', args.config), ('checkpoint', args.checkpoint)):
        if not osp.isfile(path):
            raise FileNotFoundError(f'{what} file "{path}" does not exist')
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    cfg.launcher = args.launcher
    if args.work_dir is not None:
        cfg.work_dir = args.work_dir
    elif cfg.get('work_dir', None) is None:
        cfg.work_dir = osp.join('./work_dirs', osp.splitext(osp.basename(args.config))[0])
    cfg.load_from = args.checkpoint
    add_checkpoint_guard(cfg)  # refuses weights that do not fit the model, grid or teacher
    if args.show_dir:
        vis_hook = cfg.get('default_hooks', {}).get('visualization', None)
        if not vis_hook:  # absent, or switched off with None
            raise KeyError('--show-dir needs `default_hooks.visualization` in the config')
        vis_hook['draw'] = True
        vis_hook['test_out_dir'] = args.show_dir
        if vis_hook.get('semantic'):  # the teacher targets beside the semantic maps
            from tgrip.visualization.semantic_query import add_semantic_targets
            add_semantic_targets(cfg)
    return cfg


def main(argv=None):
    args = parse_args(argv)
    register_all_modules(init_default_scope=False)
    register_checkpoint_io()
    cfg = build_cfg(args)
    setup_cpu_distributed(cfg, args.launcher)  # gloo when there is no GPU
    try:
        runner = Runner.from_cfg(cfg) if 'runner_type' not in cfg else RUNNERS.build(cfg)
        if args.backend != 'torch':
            use_runtime_backend(runner, cfg, args)
        elif args.optimize is not None:
            use_optimized_model(runner, args.optimize)
        metrics = runner.test()
    except BaseException:
        teardown_distributed(wait=False)
        raise
    from mmengine.dist import is_main_process
    if is_main_process():
        table = format_results(metrics, f'{osp.basename(args.config)} @ {args.checkpoint}')
        print(table)
        if args.table_out:
            os.makedirs(osp.dirname(osp.abspath(args.table_out)), exist_ok=True)
            with open(args.table_out, 'w') as f:
                f.write(table + '\n')
    if dist.is_initialized():
        del runner  # its DDP wrapper holds the process group, which must go before exit
    teardown_distributed()  # every rank done before any exits (no-op without a group)
    return metrics


def use_runtime_backend(runner, cfg: Config, args) -> None:
    """Load the checkpoint, then let the model's test forward run on the exported graph
    (exported from these weights unless ``--graph-dir`` holds an export)."""
    from tgrip.apis import attach_runtime_backend
    runner.load_or_resume()  # runner.test() does not load again
    attach_runtime_backend(runner.model, args.backend, args.graph_dir, cfg=cfg)


def use_optimized_model(runner, options: dict) -> None:
    """Load the checkpoint, then apply the inference rewrites to the loaded model."""
    from tgrip.apis import optimize_for_inference
    runner.load_or_resume()  # runner.test() does not load again
    optimize_for_inference(runner.model, **options)


def format_results(metrics: dict, title: str = '') -> str:
    """The metrics as a plain-text table (values of ``bev/*`` and ``sem/*`` in %, as the
    paper's tables; counts and the semantic IoU's cosine threshold as they are)."""
    rows = []
    for key, value in metrics.items():
        if key.endswith(('num_windows', 'num_cells')):
            rows.append((key, f'{value:.0f}'))
        elif key.endswith('iou_threshold'):
            rows.append((key, f'cos > {value:g}'))
        elif isinstance(value, float) and key.startswith(('bev/', 'sem/')):
            rows.append((key, f'{100.0 * value:6.2f}'))
        else:
            rows.append((key, str(value)))
    width = max([len(k) for k, _ in rows] + [6])
    lines = [title, f'{"metric":<{width}}  value', '-' * (width + 8)]
    lines += [f'{k:<{width}}  {v}' for k, v in rows]
    return '\n'.join(lines)


if __name__ == '__main__':
    main()
