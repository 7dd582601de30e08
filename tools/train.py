"""Train a model from a config: ``python tools/train.py CONFIG [--work-dir D] [--resume [auto|PATH]]``.

Same argument set as mmdet3d's ``tools/train.py``; works from any directory (``tgrip`` is an
installed package; ``custom_imports=['projects.X']`` is looked up above the config file by
:func:`tgrip.utils.load_config`) and on torch >= 2.6.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os
import os.path as osp

import torch.distributed as dist
from mmengine.config import Config, DictAction
from mmengine.registry import RUNNERS
from mmengine.runner import Runner

from tgrip.engine import add_checkpoint_guard
from tgrip.utils import (load_config, register_checkpoint_io,
                         register_all_modules, setup_cpu_distributed, teardown_distributed)
from tgrip.utils.checkpoint import find_resumable_checkpoint


# mmengine's wrappers -> the same with the non-finite check; fp32 -> AMP wrapper for --amp
GUARDED_WRAPPERS = dict(OptimWrapper='FiniteOptimWrapper', AmpOptimWrapper='FiniteAmpOptimWrapper')
AMP_WRAPPERS = dict(FiniteOptimWrapper='FiniteAmpOptimWrapper', OptimWrapper='AmpOptimWrapper')


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Train a TGRIP model', allow_abbrev=False)
    parser.add_argument('config', help='train config file path')
    parser.add_argument('--work-dir', help='the dir to save logs and models '
                        '(default: work_dirs/<config stem>)')
    parser.add_argument('--amp', action='store_true', default=False,
                        help='enable automatic mixed precision training')
    parser.add_argument(
        '--resume', nargs='?', type=str, const='auto',
        help='resume from a checkpoint file; without a value, resume from the latest '
        'checkpoint in the work directory')
    parser.add_argument(
        '--cfg-options', nargs='+', action=DictAction,
        help='override settings of the config, key=value pairs, e.g. '
        'train_dataloader.batch_size=2 "model.backbone.pretrained=None"')
    parser.add_argument('--launcher', choices=['none', 'pytorch', 'slurm', 'mpi'],
                        default='none', help='job launcher')
    # torch.distributed.launch passes --local-rank (newer) or --local_rank (older)
    parser.add_argument('--local_rank', '--local-rank', type=int, default=0)
    args = parser.parse_args(argv)
    if 'LOCAL_RANK' not in os.environ:
        os.environ['LOCAL_RANK'] = str(args.local_rank)
    return args


def build_cfg(args) -> Config:
    """Config from the command line, with work_dir, amp and resume settled."""
    if not osp.isfile(args.config):
        raise FileNotFoundError(f'config file "{args.config}" does not exist')
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    cfg.launcher = args.launcher

    if args.work_dir is not None:
        cfg.work_dir = args.work_dir
    elif cfg.get('work_dir', None) is None:
        cfg.work_dir = osp.join('./work_dirs', osp.splitext(osp.basename(args.config))[0])

    # every run is guarded against NaN / inf steps (FiniteOptimWrapper)
    wrapper = cfg.optim_wrapper.get('type', 'OptimWrapper')
    cfg.optim_wrapper.type = GUARDED_WRAPPERS.get(wrapper, wrapper)
    if args.amp:
        wrapper = cfg.optim_wrapper.type
        if wrapper in AMP_WRAPPERS.values():
            print('AMP training is already enabled in the config.')
        else:
            assert wrapper in AMP_WRAPPERS, (
                f'`--amp` is only supported with optim_wrapper.type in {sorted(AMP_WRAPPERS)}, '
                f'not "{wrapper}"')
            cfg.optim_wrapper.type = AMP_WRAPPERS[wrapper]
            cfg.optim_wrapper.loss_scale = 'dynamic'

    if args.resume == 'auto':
        # the newest readable checkpoint; an error when there are only broken ones
        latest = find_resumable_checkpoint(cfg.work_dir)
        if latest is not None:
            cfg.resume = True
            cfg.load_from = latest
        else:
            # nothing to resume yet: start as without --resume (a stage-2 config keeps its
            # `load_from` initialisation instead of silently training from scratch)
            print(f'--resume: no checkpoint in {cfg.work_dir} yet; starting a new run'
                  + (f' from load_from={cfg.load_from}' if cfg.get('load_from') else ''))
            cfg.resume = False
    elif args.resume is not None:
        if not osp.isfile(args.resume):
            raise FileNotFoundError(f'--resume checkpoint "{args.resume}" does not exist')
        cfg.resume = True
        cfg.load_from = args.resume
    check_load_from(cfg)
    add_checkpoint_guard(cfg)  # grid / teacher recorded; coverage checked on load
    return cfg


def check_load_from(cfg: Config) -> None:
    """A local ``load_from`` must exist before anything is built (stage 2 names stage 1's file)."""
    path = cfg.get('load_from')
    if not path or cfg.get('resume') or '://' in str(path) or osp.isfile(path):
        return
    stage1 = cfg.get('stage1_config')
    hint = (f' This config fine-tunes the stage-1 model: train it first with\n'
            f'    python tools/train.py {stage1}\n'
            f'(its StageCheckpointHook writes {path} when training ends)' if stage1 else '')
    raise FileNotFoundError(f'load_from checkpoint "{path}" does not exist.{hint}\nOr pass '
                            'another checkpoint: --cfg-options load_from=PATH')


def main(argv=None):
    args = parse_args(argv)
    register_all_modules(init_default_scope=False)
    register_checkpoint_io()
    cfg = build_cfg(args)
    setup_cpu_distributed(cfg, args.launcher)  # gloo when there is no GPU
    try:
        runner = Runner.from_cfg(cfg) if 'runner_type' not in cfg else RUNNERS.build(cfg)
        runner.train()
    except BaseException:
        teardown_distributed(wait=False)
        raise
    if dist.is_initialized():
        runner = None  # its DDP wrapper holds the process group, which must go before exit
    teardown_distributed()  # every rank done before any exits (no-op without a group)
    return runner


if __name__ == '__main__':
    main()
