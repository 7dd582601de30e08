"""Throughput of the semantic teacher (model alone and end to end as the teacher pass runs it)
and the bytes per cached embedding, extrapolated to nuScenes trainval."""
import os.path as osp
import statistics
import time

from tgrip.utils.config_loading import load_config

__all__ = ['bench_teacher', 'store_bytes', 'NUSCENES_TRAINVAL']

# nuScenes v1.0-trainval (devkit table sizes): 34,149 samples, 1,166,187 sample_annotations of all
# 23 classes. The vehicle.* share is an assumption (about 0.66 M annotations, from the devkit's
# per-category counts as we recall them: car 493 k, truck 89 k, trailer 25 k, construction 15 k,
# bus 16 k, motorcycle 13 k, bicycle 12 k, emergency < 1 k); visibility >= 2 removes more.
NUSCENES_TRAINVAL = dict(samples=34149, annotations=1166187, vehicle_annotations=662856)


def store_bytes(n_embeddings: int, n_samples: int, embed_dim: int, itemsize: int = 2,
                token_bytes: int = 32) -> int:
    """Bytes of a store's arrays (excluded.json aside): per row the D-wide matrix row, its token
    twice (row order + sorted) and its int64 row; per sample its token twice and two int64."""
    return (n_embeddings * (embed_dim * itemsize + 2 * token_bytes + 8)
            + n_samples * (2 * token_bytes + 16) + 8)


def bench_teacher(config: str, workers, crops: int, batch_size: int, repeats: int,
                  cfg_options=None, device=None) -> list:
    """crops/s of the teacher (model only and end to end) and bytes per cached embedding."""
    import tempfile

    import numpy as np
    import torch

    from tgrip.registry import TEACHERS
    from tgrip.teachers import SemanticCache, SemanticCacheWriter, describe_teacher
    from tgrip.teachers.cache_builder import (build_params, load_sources, make_shards,
                                              resolve_sources)
    from tgrip.teachers.image_crops import encode_shards, plan_shard

    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    teacher_cfg = cfg.semantic_teacher.to_dict()
    if device:
        teacher_cfg['device'] = device
    desc = describe_teacher(teacher_cfg)
    teacher = TEACHERS.build(teacher_cfg)
    name = osp.basename(config)
    setting = f'{teacher_cfg.get("model_name")} / {teacher_cfg.get("pretrained")}, ' \
              f'{teacher.device.type}, batch {batch_size}'
    from .device import _accelerator
    acc = _accelerator(teacher.device)

    def sync():
        if acc is not None:
            acc.synchronize(teacher.device)

    rows = []
    if teacher.needs_crops:
        from PIL import Image
        probe = teacher.preprocess(Image.new('RGB', (32, 32)))
        pixels = torch.randn((batch_size, ) + tuple(probe.shape))
        cats = ['vehicle.car'] * batch_size
        teacher.encode_annotations(pixels, cats)  # warm-up
        sync()
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            teacher.encode_annotations(pixels, cats)
            sync()
            rates.append(batch_size / (time.perf_counter() - start))
        rows.append(dict(section='teacher', config=name, mode='model', setting=setting,
                         crops_per_s=statistics.median(rates), repeats=repeats,
                         identity=desc['identity']))

    records, samples = load_sources(resolve_sources(cfg, ['train']))
    params = build_params(dict(cfg.semantic_cache))
    plans = []
    for shard in make_shards(samples, 1):  # one sample per shard: stop at --crops
        plans.append(plan_shard(shard, params, teacher.needs_crops))
        if sum(len(p['rows']) for p in plans) >= crops:
            break
    n = sum(len(p['rows']) for p in plans)
    embeddings = None
    for num_workers in (workers if teacher.needs_crops else [0]):
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            out = list(encode_shards(teacher, plans, batch_size, num_workers,
                                     params['crop_mode'], progress=False))
            sync()
            rates.append(n / (time.perf_counter() - start))
            embeddings = out
        rows.append(dict(section='teacher', config=name, mode='end-to-end',
                         setting=f'{setting}, {num_workers} workers, {n} crops of '
                         f'{len(plans)} samples', crops_per_s=statistics.median(rates),
                         repeats=repeats, identity=desc['identity']))

    dtype = dict(cfg.semantic_cache).get('dtype', 'float16')
    with tempfile.TemporaryDirectory() as tmp:
        writer = SemanticCacheWriter(osp.join(tmp, desc['slug']), desc['identity'],
                                     desc['embed_dim'], dtype)
        writer.prepare()
        for plan, emb in embeddings:
            writer.write_shard(plan['id'], plan['samples'], [r['ann_token'] for r in plan['rows']],
                               plan['row_sample'], emb, plan['excluded'])
        writer.finalise([p['id'] for p, _ in embeddings])
        cache = SemanticCache(writer.store_dir)
        measured, total = cache.bytes_per_embedding, cache.total_bytes
    itemsize = int(np.dtype(dtype).itemsize)
    d = desc['embed_dim']
    nus = NUSCENES_TRAINVAL
    vehicles = store_bytes(nus['vehicle_annotations'], nus['samples'], d, itemsize)
    everything = store_bytes(nus['annotations'], nus['samples'], d, itemsize)
    rows.append(dict(
        section='teacher', config=name, mode='storage', setting=f'{d}-d {dtype}',
        bytes_per_embedding=measured, matrix_bytes_per_embedding=d * itemsize,
        store_bytes=total, embeddings=n, nuscenes_vehicle_bytes=vehicles,
        nuscenes_all_annotations_bytes=everything, nuscenes_assumption=dict(nus),
        identity=desc['identity']))
    return rows
