"""The teacher pass: build the semantic embedding cache of a config's teacher (paper §III-B).

Reads ``semantic_teacher`` (a TEACHERS config) and ``semantic_cache`` (``root``, ``dtype``; optional
``crop_mode`` 'pad' | 'stretch', ``min_visibility`` (2), ``shard_size`` (64 samples)) from the same
config the training uses, and the infos files of the splits from its ``train_dataloader`` /
``val_dataloader`` / ``test_dataloader``. For every sample and every kept vehicle annotation
(visibility token >= min_visibility) the 3D box is projected into each camera, the camera with the
largest clipped 2D box is kept, the box is cropped and made square (:mod:`tgrip.teachers.crops`),
and the teacher encodes the crops in batches that mix cameras and samples
(:mod:`tgrip.teachers.image_crops`); the L2-normalised embeddings are stored under
``<semantic_cache.root>/<teacher slug>/`` (:mod:`tgrip.teachers.semantic_cache_writer`).

Work is split into shards of ``shard_size`` consecutive samples; each shard is written atomically
when done, so a killed pass continues where it stopped and ends with the same bytes as an
uninterrupted one. In a distributed run (``mmengine.dist``) rank 0 holds the store's lock
(:class:`~tgrip.teachers.cache_build_lock.CacheBuildLock`) and prepares the store, each rank takes
every world_size-th unfinished shard, and rank 0 merges the shards and writes the manifest.
Annotations that get no embedding are recorded with the reason (``visibility``, ``no_camera``,
``empty_crop``) in ``excluded.json``.
"""
import hashlib
import os.path as osp
import time
from typing import Callable, Dict, List, Optional, Sequence

from mmengine import dist

from tgrip.structures.nuscenes_constants import VEHICLE_CATEGORIES
from tgrip.utils.safe_pickle import load_info_file

from .cache_build_lock import CacheBuildLock
from .crops import CROP_MODES

__all__ = ['SPLIT_LOADERS', 'resolve_sources', 'load_sources', 'build_params', 'make_shards',
           'build_semantic_cache']

SPLIT_LOADERS = {'train': 'train_dataloader', 'val': 'val_dataloader',
                 'test': 'test_dataloader'}
DEFAULTS = dict(crop_mode='pad', min_visibility=2, shard_size=64)


def _unwrap_dataset(ds):
    while isinstance(ds, dict) and 'ann_file' not in ds and isinstance(ds.get('dataset'), dict):
        ds = ds['dataset']
    return ds


def resolve_sources(cfg, splits: Sequence[str]) -> List[dict]:
    """Infos files of the splits: dicts split, path (absolute), img_root; a file once."""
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
    """Read the infos: (records for the manifest, per split (infos, img_root, cam_order)).

    Raises:
        ValueError: a file that is not a TGRIP infos file (empty, truncated, another format) or
            that lists no samples; the message names the file.
    """
    records, samples, seen = {}, {}, set()
    for src in sources:
        with open(src['path'], 'rb') as f:
            raw = f.read()
        infos = load_info_file(src['path'], f'infos file (split {src["split"]!r})')
        kept = []
        for info in infos['data_list']:
            if info['token'] in seen:  # a sample listed by two splits is encoded once
                continue
            seen.add(info['token'])
            kept.append(info)
        records[src['split']] = dict(path=src['path'], sha256=hashlib.sha256(raw).hexdigest(),
                                     samples=len(kept))
        samples[src['split']] = (kept, src['img_root'],
                                 list(infos.get('metainfo', {}).get('cam_order') or []))
    return records, samples


def build_params(cache_cfg: dict, crop_mode=None, min_visibility=None, shard_size=None) -> dict:
    """The build parameters (part of the cache key): arguments > semantic_cache > defaults."""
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
    """Consecutive runs of ``shard_size`` samples per split, ids ``<split>-<00000>``."""
    shards = []
    for split, (infos, img_root, cam_order) in samples.items():
        for i in range(0, len(infos), shard_size):
            shards.append(dict(id=f'{split}-{i // shard_size:05d}', infos=infos[i:i + shard_size],
                               img_root=img_root, cam_order=cam_order or None))
    return shards


def _plain(value) -> dict:
    return value.to_dict() if hasattr(value, 'to_dict') else dict(value)


def _prepare(writer, lock, shards, overwrite: bool, log) -> dict:
    """Rank 0: take the lock, create / check the store; what the other ranks need to know."""
    lock.acquire()
    if lock.stale_holder:
        log(f'create_semantic_gt: {lock.path} was left by '
            f'{CacheBuildLock.describe(lock.stale_holder)}, which has ended; taking it over')
    status = writer.prepare(overwrite=overwrite)
    done = writer.finished_shards([s['id'] for s in shards]) if status == 'building' else []
    return dict(status=status, done=done)


def build_semantic_cache(cfg,
                         splits: Sequence[str] = ('train', 'val'),
                         batch_size: int = 64,
                         workers: int = 4,
                         shard_size: Optional[int] = None,
                         crop_mode: Optional[str] = None,
                         min_visibility: Optional[int] = None,
                         device: Optional[str] = None,
                         overwrite: bool = False,
                         progress: bool = True,
                         log: Callable[[str], None] = print) -> dict:
    """Build (or finish) the cache of ``cfg``'s teacher; every rank of a distributed run calls it.

    Args:
        cfg (Config): the config, ``--cfg-options`` merged and the teacher fields resolved
            (:func:`tgrip.utils.load_config`).
        splits: which dataloaders' infos to encode.
        batch_size / workers: crops per teacher call; DataLoader workers that decode and crop.
        shard_size / crop_mode / min_visibility: override ``semantic_cache``'s values.
        device: the teacher's device (default: the teacher config's).
        overwrite: delete this teacher's store first and build it afresh.
        progress: a progress bar on rank 0.
        log: where rank 0's lines go.

    Returns:
        dict: on rank 0 the summary (store, status 'built' | 'complete', counts, timings); ``{}``
        on the other ranks.

    Raises:
        CacheLockedError: another pass is writing the store (its holder is named).
        TeacherMismatchError: the store holds another teacher or other build settings.
    """
    import torch

    from tgrip.registry import TEACHERS

    from .base_teacher import describe_teacher
    from .image_crops import encode_shards, plan_shard, text_table
    from .semantic_cache import SemanticCache
    from .semantic_cache_writer import SemanticCacheWriter

    t0 = time.time()
    for key in ('semantic_teacher', 'semantic_cache'):
        if key not in cfg:
            raise KeyError(f'the config {cfg.filename} has no `{key}`; inherit a teacher config, '
                           'e.g. configs/_base_/teachers/clip_b16.py')
    teacher_cfg = _plain(cfg.semantic_teacher)
    cache_cfg = dict(cfg.semantic_cache)
    if not cache_cfg.get('root'):
        raise KeyError('semantic_cache.root is not set')
    params = build_params(cache_cfg, crop_mode, min_visibility, shard_size)
    rank, world = dist.get_dist_info()

    desc = describe_teacher(teacher_cfg)
    store = osp.abspath(osp.join(cache_cfg['root'], desc['slug']))
    records, samples = load_sources(resolve_sources(cfg, splits))
    shards = make_shards(samples, params['shard_size'])
    writer = SemanticCacheWriter(store, desc['identity'], desc['embed_dim'],
                                 cache_cfg.get('dtype', 'float16'), build=params,
                                 sources=records, teacher_cfg=teacher_cfg)
    lock = CacheBuildLock(store)
    try:
        state = [None]
        if rank == 0:
            try:
                state = [_prepare(writer, lock, shards, overwrite, log)]
            except Exception as exc:
                if world == 1:
                    raise
                state = [dict(error=f'{type(exc).__name__}: {exc}')]
        dist.broadcast_object_list(state, src=0)
        state = state[0]
        if 'error' in state:
            raise RuntimeError(f'rank 0 could not prepare the cache: {state["error"]}')
        if state['status'] == 'complete':
            if rank != 0:
                return {}
            cache = SemanticCache(store)
            log(f'create_semantic_gt: the cache at {store} is already complete '
                f'({cache.num_embeddings} embeddings); nothing to do')
            return dict(store=store, status='complete', new_crops=0,
                        embeddings=cache.num_embeddings)
        done = set(state['done'])
        mine = [s for s in shards if s['id'] not in done][rank::world]
        if device is None and world > 1 and torch.cuda.is_available():
            device = f'cuda:{torch.cuda.current_device()}'  # init_dist set this rank's GPU
        if device:
            teacher_cfg = dict(teacher_cfg, device=device)
        teacher = TEACHERS.build(teacher_cfg) if (mine or rank == 0) else None
        plans = [plan_shard(s, params, teacher.needs_crops) for s in mine]
        n_new = sum(len(p['rows']) for p in plans)
        if rank == 0:
            log(f'create_semantic_gt: {desc["identity"]} -> {store}\n  {len(shards)} shards '
                f'({len(done)} already finished), {len(mine)} on this rank of {world}, '
                f'{n_new} crops here')
        t_enc = time.time()
        for plan, emb in encode_shards(teacher, plans, batch_size, workers, params['crop_mode'],
                                       progress=rank == 0 and progress) if plans else ():
            writer.write_shard(plan['id'], plan['samples'], [r['ann_token'] for r in plan['rows']],
                               plan['row_sample'], emb, plan['excluded'])
        t_enc = time.time() - t_enc
        dist.barrier()  # every shard written before rank 0 merges
        if rank != 0:
            return {}
        prompts, text_emb, cat_prompts = text_table(teacher, params['categories'])
        manifest = writer.finalise(
            [s['id'] for s in shards], prompts, text_emb, cat_prompts,
            build_info=dict(world_size=world, batch_size=batch_size, workers=workers,
                            device=str(teacher.device),
                            precision=getattr(teacher, 'precision', None), rank0_crops=n_new,
                            rank0_encode_seconds=round(t_enc, 3),
                            seconds=round(time.time() - t0, 3), torch=torch.__version__))
    finally:
        lock.release()
    counts = manifest['counts']
    excl = counts['excluded']
    seconds = time.time() - t0
    rate = n_new / t_enc if t_enc > 0 else 0.0
    run_total = sum(s['rows'] for s in manifest['shards'] if s['id'] not in done)
    log(f'create_semantic_gt: {counts["samples"]} samples, {counts["embeddings"]} embeddings '
        f'({run_total} crops encoded this run; rank 0: {n_new} at {rate:.1f} crops/s), excluded '
        f'{sum(excl.values())} ({", ".join(f"{k}: {v}" for k, v in excl.items()) or "none"}), '
        f'{manifest["bytes"]["total"]} bytes written '
        f'({manifest["bytes"]["per_embedding"]:.0f} B/embedding), {seconds:.1f} s -> {store}')
    return dict(store=store, status='built', new_crops=run_total, rank0_crops=n_new,
                crops_per_s=rate, seconds=seconds, embeddings=counts['embeddings'],
                excluded=excl, bytes=manifest['bytes'])
