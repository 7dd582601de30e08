"""Build the semantic embedding cache of a config's teacher (paper §III-B, Algorithm 1).

``python tools/create_semantic_gt.py CONFIG [--splits train val] [--batch-size 64] [--workers 4]``
``torchrun --nproc_per_node 8 tools/create_semantic_gt.py CONFIG --launcher pytorch``

Reads ``semantic_teacher`` (a TEACHERS config) and ``semantic_cache`` (``root``, ``dtype``; optional
``crop_mode`` 'pad' | 'stretch', ``min_visibility`` (2), ``shard_size`` (64 samples)) from the same
config file the training uses, and the infos files of the splits from its ``train_dataloader`` /
``val_dataloader`` / ``test_dataloader``. For every sample and every kept vehicle annotation
(visibility token >= min_visibility) the 3D box is projected into each camera, the camera with the
largest clipped 2D box is kept, the box is cropped and made square (see
:mod:`tgrip.teachers.crops`), and the teacher encodes the crops in batches that mix cameras and
samples; the L2-normalised embeddings are stored in fp16 under
``<semantic_cache.root>/<teacher slug>/`` (:mod:`tgrip.teachers.semantic_cache`).

Work is split into shards of ``shard_size`` consecutive samples. Images are decoded, cropped and
preprocessed in DataLoader workers (``--workers``), the model sees only full batches, and each
shard is written atomically when done, so a killed run continues where it stopped (rerun the same
command) and ends with the same bytes as an uninterrupted run. Under torchrun each rank takes every
world_size-th unfinished shard (disjoint samples); rank 0 merges the shards and writes the
manifest. Annotations that get no embedding are recorded with the reason (``visibility``,
``no_camera``, ``empty_crop``) in ``excluded.json``.
"""
import argparse
import hashlib
import os
import os.path as osp
import sys
import time
from typing import Dict, List

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if REPO_ROOT not in sys.path:
    sys.path.insert(0, REPO_ROOT)

import torch  # noqa: E402

from tgrip.utils.config_loading import load_config  # noqa: E402

SPLIT_LOADERS = {'train': 'train_dataloader', 'val': 'val_dataloader',
                 'test': 'test_dataloader'}
DEFAULTS = dict(crop_mode='pad', min_visibility=2, shard_size=64)


# ----------------------------------------------------------------------------- arguments
def parse_args(argv=None):
    from mmengine.config import DictAction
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


# ----------------------------------------------------------------------------- distributed
def init_distributed(launcher: str):
    """(rank, world_size, device or None). gloo on CPU machines, nccl on GPUs."""
    if launcher == 'none':
        return 0, 1, None
    import torch.distributed as dist
    cuda = torch.cuda.is_available()
    if launcher == 'pytorch':
        local_rank = int(os.environ.get('LOCAL_RANK', 0))
        if cuda:
            torch.cuda.set_device(local_rank)
        dist.init_process_group(backend='nccl' if cuda else 'gloo')
    else:
        from mmengine.dist import init_dist
        init_dist(launcher, backend='nccl' if cuda else 'gloo')
        local_rank = torch.cuda.current_device() if cuda else 0
    device = f'cuda:{local_rank}' if cuda else None
    return dist.get_rank(), dist.get_world_size(), device


def _broadcast(obj, world: int):
    if world == 1:
        return obj
    import torch.distributed as dist
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def _barrier(world: int):
    if world > 1:
        import torch.distributed as dist
        dist.barrier()


# ----------------------------------------------------------------------------- inputs
def _unwrap_dataset(ds):
    while isinstance(ds, dict) and 'ann_file' not in ds and isinstance(ds.get('dataset'), dict):
        ds = ds['dataset']
    return ds


def resolve_sources(cfg, splits) -> List[dict]:
    """Infos files of the splits: dicts split, path (absolute), img_root."""
    out, seen = [], set()
    for split in splits:
        loader = cfg.get(SPLIT_LOADERS[split])
        ds = _unwrap_dataset(loader.get('dataset') if loader else None)
        if not ds or not ds.get('ann_file'):
            raise KeyError(f'the config has no {SPLIT_LOADERS[split]}.dataset.ann_file for split '
                           f'{split!r}')
        root = ds.get('data_root') or ''
        path = ds['ann_file'] if osp.isabs(ds['ann_file']) else osp.join(root, ds['ann_file'])
        path = osp.abspath(path)
        if path in seen:
            continue
        seen.add(path)
        if not osp.isfile(path):
            raise FileNotFoundError(f'infos file {path} of split {split!r} does not exist; create '
                                    'it with tools/create_data.py')
        prefix = (ds.get('data_prefix') or {}).get('img', '') or ''
        img_root = osp.abspath(osp.join(root, prefix) if prefix and not osp.isabs(prefix)
                               else (prefix or root or '.'))
        out.append(dict(split=split, path=path, img_root=img_root))
    return out


def load_sources(sources: List[dict]):
    """Read the infos: (records for the manifest, per split list of sample infos)."""
    import mmengine
    records, samples, seen = {}, {}, set()
    for src in sources:
        with open(src['path'], 'rb') as f:
            digest = hashlib.sha256(f.read()).hexdigest()
        infos = mmengine.load(src['path'])
        if not isinstance(infos, dict) or 'data_list' not in infos:
            raise ValueError(f'{src["path"]} is not a TGRIP infos file (no data_list)')
        kept = []
        for info in infos['data_list']:
            if info['token'] in seen:  # a sample listed by two splits is encoded once
                continue
            seen.add(info['token'])
            kept.append(info)
        records[src['split']] = dict(path=src['path'], sha256=digest, samples=len(kept))
        samples[src['split']] = (kept, src['img_root'],
                                 list(infos.get('metainfo', {}).get('cam_order') or []))
    return records, samples


def build_params(cache_cfg: dict, crop_mode=None, min_visibility=None, shard_size=None) -> dict:
    """The build parameters (part of the cache key): command line > semantic_cache > defaults."""
    from tgrip.teachers import CROP_MODES, VEHICLE_CATEGORIES
    params = dict(
        crop_mode=crop_mode or cache_cfg.get('crop_mode', DEFAULTS['crop_mode']),
        min_visibility=int(min_visibility if min_visibility is not None else
                           cache_cfg.get('min_visibility', DEFAULTS['min_visibility'])),
        shard_size=int(shard_size or cache_cfg.get('shard_size', DEFAULTS['shard_size'])),
        categories=list(cache_cfg.get('categories', VEHICLE_CATEGORIES)),
        min_depth=0.1, min_corner_depth=1.0, camera_choice='largest_clipped_2d_box_area')
    if params['crop_mode'] not in CROP_MODES or params['shard_size'] < 1 or \
            not 1 <= params['min_visibility'] <= 4:
        raise ValueError(f'invalid semantic cache parameters {params}')
    return params


def make_shards(samples: Dict[str, tuple], shard_size: int) -> List[dict]:
    shards = []
    for split, (infos, img_root, cam_order) in samples.items():
        for i in range(0, len(infos), shard_size):
            shards.append(dict(id=f'{split}-{i // shard_size:05d}', infos=infos[i:i + shard_size],
                               img_root=img_root, cam_order=cam_order or None))
    return shards


# ----------------------------------------------------------------------------- main
def build_cache(args) -> dict:
    """The tool's work; returns the summary (rank 0) or {} (other ranks)."""

    from tgrip.registry import TEACHERS
    from tgrip.teachers import SemanticCacheWriter, describe_teacher
    from tgrip.teachers.image_crops import encode_shards, plan_shard, text_table

    t0 = time.time()
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    for key in ('semantic_teacher', 'semantic_cache'):
        if key not in cfg:
            raise KeyError(f'the config {args.config} has no `{key}`; inherit a teacher config, '
                           'e.g. configs/_base_/teachers/clip_b16.py')
    teacher_cfg = cfg.semantic_teacher.to_dict() if hasattr(cfg.semantic_teacher, 'to_dict') \
        else dict(cfg.semantic_teacher)
    cache_cfg = dict(cfg.semantic_cache)
    if not cache_cfg.get('root'):
        raise KeyError('semantic_cache.root is not set')
    params = build_params(cache_cfg, args.crop_mode, args.min_visibility, args.shard_size)

    rank, world, dist_device = init_distributed(args.launcher)
    try:
        desc = describe_teacher(teacher_cfg)
        store = osp.abspath(osp.join(cache_cfg['root'], desc['slug']))
        records, samples = load_sources(resolve_sources(cfg, args.splits))
        shards = make_shards(samples, params['shard_size'])
        writer = SemanticCacheWriter(store, desc['identity'], desc['embed_dim'],
                                     cache_cfg.get('dtype', 'float16'), build=params,
                                     sources=records, teacher_cfg=teacher_cfg)
        state = None
        if rank == 0:
            try:
                status = writer.prepare(overwrite=args.overwrite)
                done = writer.finished_shards([s['id'] for s in shards]) \
                    if status == 'building' else []
                state = dict(status=status, done=done)
            except Exception as exc:
                state = dict(error=f'{type(exc).__name__}: {exc}')
                if world == 1:
                    raise
        state = _broadcast(state, world)
        if 'error' in state:
            raise RuntimeError(f'rank 0 could not prepare the cache: {state["error"]}')
        if state['status'] == 'complete':
            if rank == 0:
                from tgrip.teachers import SemanticCache
                cache = SemanticCache(store)
                print(f'create_semantic_gt: the cache at {store} is already complete '
                      f'({cache.num_embeddings} embeddings); nothing to do')
                return dict(store=store, status='complete', new_crops=0,
                            embeddings=cache.num_embeddings)
            return {}
        done = set(state['done'])
        pending = [s for s in shards if s['id'] not in done]
        mine = pending[rank::world]
        if dist_device is not None and not args.device:
            teacher_cfg = dict(teacher_cfg, device=dist_device)
        elif args.device:
            teacher_cfg = dict(teacher_cfg, device=args.device)
        teacher = TEACHERS.build(teacher_cfg) if (mine or rank == 0) else None
        plans = [plan_shard(s, params, teacher.needs_crops) for s in mine]
        n_new = sum(len(p['rows']) for p in plans)
        if rank == 0:
            print(f'create_semantic_gt: {desc["identity"]} -> {store}\n  {len(shards)} shards '
                  f'({len(done)} already finished), {len(mine)} on this rank of {world}, '
                  f'{n_new} crops here')
        t_enc = time.time()
        for plan, emb in encode_shards(teacher, plans, args.batch_size, args.workers,
                                       params['crop_mode'],
                                       progress=rank == 0 and not args.no_progress) \
                if plans else ():
            writer.write_shard(plan['id'], plan['samples'], [r['ann_token'] for r in plan['rows']],
                               plan['row_sample'], emb, plan['excluded'])
        t_enc = time.time() - t_enc
        _barrier(world)
        if rank != 0:
            return {}
        prompts, text_emb, cat_prompts = text_table(teacher, params['categories'])
        manifest = writer.finalise(
            [s['id'] for s in shards], prompts, text_emb, cat_prompts,
            build_info=dict(world_size=world, batch_size=args.batch_size, workers=args.workers,
                            device=str(teacher.device), precision=getattr(teacher, 'precision',
                                                                          None),
                            rank0_crops=n_new, rank0_encode_seconds=round(t_enc, 3),
                            seconds=round(time.time() - t0, 3), torch=torch.__version__))
        counts = manifest['counts']
        excl = counts['excluded']
        seconds = time.time() - t0
        rate = n_new / t_enc if t_enc > 0 else 0.0
        run_total = sum(s['rows'] for s in manifest['shards'] if s['id'] not in done)
        print(f'create_semantic_gt: {counts["samples"]} samples, {counts["embeddings"]} '
              f'embeddings ({run_total} crops encoded this run; rank 0: {n_new} at '
              f'{rate:.1f} crops/s), '
              f'excluded {sum(excl.values())} '
              f'({", ".join(f"{k}: {v}" for k, v in excl.items()) or "none"}), '
              f'{manifest["bytes"]["total"]} bytes written '
              f'({manifest["bytes"]["per_embedding"]:.0f} B/embedding), {seconds:.1f} s -> {store}')
        return dict(store=store, status='built', new_crops=run_total, rank0_crops=n_new,
                    crops_per_s=rate,
                    seconds=seconds, embeddings=counts['embeddings'], excluded=excl,
                    bytes=manifest['bytes'])
    finally:
        if world > 1:
            import torch.distributed as dist
            dist.destroy_process_group()


def main(argv=None):
    return build_cache(parse_args(argv))


if __name__ == '__main__':
    main()
