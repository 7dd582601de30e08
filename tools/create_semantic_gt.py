"""Build the semantic embedding cache of a config's teacher (paper §III-B, Algorithm 1).

``python tools/create_semantic_gt.py CONFIG [--splits train val] [--batch-size 64] [--workers 4]``
``torchrun --nproc_per_node 8 tools/create_semantic_gt.py CONFIG --launcher pytorch``

The work (sources, shards, the store's lock, the distributed steps) is
:func:`tgrip.teachers.build_semantic_cache`; see its module for what is stored. A killed run
continues where it stopped when the same command is rerun; a second pass on the same store while
one runs is refused, naming the holder.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os

from mmengine.config import DictAction

from tgrip.teachers import build_semantic_cache
from tgrip.teachers.cache_builder import SPLIT_LOADERS
from tgrip.utils import init_distributed, load_config, teardown_distributed


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Build the semantic teacher embedding cache',
                                     allow_abbrev=False)
    parser.add_argument('config', help='the training config (semantic_teacher, semantic_cache)')
    parser.add_argument('--splits', nargs='+', default=['train', 'val'],
                        choices=sorted(SPLIT_LOADERS), help='splits whose infos are encoded')
    parser.add_argument('--batch-size', type=int, default=64, help='crops per teacher call')
    parser.add_argument('--workers', type=int, default=4,
                        help='DataLoader workers decoding / cropping / preprocessing images')
    parser.add_argument('--shard-size', type=int, default=None,
                        help='samples per shard (default semantic_cache.shard_size or 64)')
    parser.add_argument('--crop-mode', choices=['pad', 'stretch'], default=None,
                        help="square crops: 'pad' (default) or 'stretch' (the authors)")
    parser.add_argument('--min-visibility', type=int, default=None,
                        help='visibility token threshold (default semantic_cache.min_visibility '
                        'or 2)')
    parser.add_argument('--device', default=None, help='teacher device (default: cuda if '
                        'available; the local rank under torchrun)')
    parser.add_argument('--overwrite', action='store_true',
                        help='delete this teacher\'s store first (also a complete one or one '
                        'built with other settings) and build it afresh')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction,
                        help='override config settings, key=value pairs')
    parser.add_argument('--launcher', choices=['none', 'pytorch', 'slurm', 'mpi'],
                        default='none', help='job launcher')
    parser.add_argument('--local_rank', '--local-rank', type=int, default=0)
    args = parser.parse_args(argv)
    if args.batch_size < 1 or args.workers < 0:
        parser.error('--batch-size must be >= 1 and --workers >= 0')
    if 'LOCAL_RANK' not in os.environ:
        os.environ['LOCAL_RANK'] = str(args.local_rank)
    return args


def main(argv=None):
    """Returns the summary on rank 0 ({} on the other ranks)."""
    args = parse_args(argv)
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    init_distributed(args.launcher)
    try:
        summary = build_semantic_cache(
            cfg, splits=args.splits, batch_size=args.batch_size, workers=args.workers,
            shard_size=args.shard_size, crop_mode=args.crop_mode,
            min_visibility=args.min_visibility, device=args.device, overwrite=args.overwrite,
            progress=not args.no_progress)
    except BaseException:
        teardown_distributed(wait=False)
        raise
    teardown_distributed()
    return summary


if __name__ == '__main__':
    main()
