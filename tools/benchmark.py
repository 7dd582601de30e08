"""Measure the framework's throughput and write a table + JSON.

``python tools/benchmark.py --data CONFIG [--workers 0 2] [--windows 24] [--json out.json]``
``python tools/benchmark.py --teacher CONFIG [--workers 0 2] [--crops 256] [--batch-size 64]``
``python tools/benchmark.py --model CONFIG [--batch-sizes 1 2] [--precisions fp32 bf16]``
``python tools/benchmark.py --metric CONFIG [--windows 24]``

Sections (each optional, several may be given):
    --data CONFIG     windows/s of the full training pipeline (dataset + transforms + collate)
                      through a DataLoader, for each worker count of --workers.
    --teacher CONFIG  the semantic teacher of the config (``semantic_teacher``): crops/s of the
                      model alone (random preprocessed batches of --batch-size) and end to end
                      as tools/create_semantic_gt.py runs it (plan, decode + crop + preprocess in
                      --workers DataLoader workers, batched encode) on the first --crops crops of
                      the train infos; and the bytes per embedding of a cache written from them,
                      extrapolated to nuScenes trainval (assumptions printed with the numbers).
    --model CONFIG    the network of the config: parameters (total, per top-level module, the
                      semantic head), forward latency (median of --repeats timed passes after
                      --warmup passes; ``network`` = the inference forward without the semantic
                      head, ``+semantic`` = with it (training-time head), ``predict`` = network +
                      instance post-processing) and peak memory (CUDA: max_memory_allocated; CPU:
                      growth of the process's peak RSS, ru_maxrss) for each of --batch-sizes and
                      --precisions (fp32, bf16 via autocast), on --device. Inputs: one window of
                      the test split when its infos exist (repeated to the batch), else synthetic
                      images and a 6-camera ring of the config's image size.
    --metric CONFIG   post-processing (predict_instances) and BEVInstanceMetric time per window,
                      on random network outputs and random moving-box GT of the config's grid
                      and frames (--windows windows).
The machine (CPU model, cores, torch) is named in the output, so figures can be quoted.
"""
import argparse
import json
import os
import os.path as osp
import platform
import statistics
import sys
import time

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if REPO_ROOT not in sys.path:
    sys.path.insert(0, REPO_ROOT)

from tgrip.utils.config_loading import load_config  # noqa: E402


def machine() -> dict:
    import torch
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as f:
            cpu = next(ln.split(':', 1)[1].strip() for ln in f if ln.startswith('model name'))
    except (OSError, StopIteration):
        pass
    info = dict(cpu=cpu, cores=os.cpu_count(), python=platform.python_version(),
                torch=torch.__version__, torch_threads=torch.get_num_threads())
    if torch.cuda.is_available():
        info['gpu'] = torch.cuda.get_device_name(0)
    return info


def bench_data(config: str, workers, windows: int, repeats: int, cfg_options=None) -> list:
    """windows/s of the train pipeline; median over ``repeats`` passes of ``windows`` items."""
    from mmengine.dataset import pseudo_collate
    from mmengine.registry import init_default_scope
    from torch.utils.data import DataLoader

    from tgrip.registry import DATASETS

    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    n = min(windows, len(dataset))
    subset = [i % len(dataset) for i in range(n)]
    rows = []
    for num_workers in workers:
        rates = []
        for _ in range(repeats):
            loader = DataLoader(
                _Indexed(dataset, subset), batch_size=1, num_workers=num_workers,
                collate_fn=pseudo_collate, shuffle=False)
            start = time.perf_counter()
            count = sum(1 for _ in loader)
            rates.append(count / (time.perf_counter() - start))
        rows.append(dict(section='data', config=osp.basename(config), workers=num_workers,
                         windows=n, windows_per_s=statistics.median(rates),
                         repeats=repeats))
    return rows


# nuScenes v1.0-trainval (devkit table sizes): 34,149 samples, 1,166,187 sample_annotations of all
# 23 classes. The vehicle.* share is an assumption (about 0.66 M annotations, from the devkit's
# per-category counts as we recall them: car 493 k, truck 89 k, trailer 25 k, construction 15 k,
# bus 16 k, motorcycle 13 k, bicycle 12 k, emergency < 1 k); visibility >= 2 removes more.
NUSCENES_TRAINVAL = dict(samples=34149, annotations=1166187, vehicle_annotations=662856)


def _load_tool(name):
    import importlib.util
    spec = importlib.util.spec_from_file_location(f'_tgrip_tool_{name}',
                                                  osp.join(REPO_ROOT, 'tools', f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
    from tgrip.teachers.image_crops import encode_shards, plan_shard

    tool = _load_tool('create_semantic_gt')
    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    teacher_cfg = cfg.semantic_teacher.to_dict()
    if device:
        teacher_cfg['device'] = device
    desc = describe_teacher(teacher_cfg)
    teacher = TEACHERS.build(teacher_cfg)
    name = osp.basename(config)
    setting = f'{teacher_cfg.get("model_name")} / {teacher_cfg.get("pretrained")}, ' \
              f'{teacher.device.type}, batch {batch_size}'
    cuda = teacher.device.type == 'cuda'

    def sync():
        if cuda:
            torch.cuda.synchronize(teacher.device)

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

    records, samples = tool.load_sources(tool.resolve_sources(cfg, ['train']))
    params = tool.build_params(dict(cfg.semantic_cache))
    plans = []
    for shard in tool.make_shards(samples, 1):  # one sample per shard: stop at --crops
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


def _model_inputs(cfg, batch_size: int, device):
    """A preprocessed batch for the config's model: a real test window if possible."""
    import numpy as np
    import torch
    from mmengine.dataset import pseudo_collate

    from tgrip.registry import DATASETS, MODELS
    source = 'synthetic'
    batch = None
    try:
        dataset = DATASETS.build(cfg.test_dataloader.dataset)
        item = dataset[0]
        batch = pseudo_collate([item] * batch_size)
        source = 'test window 0'
    except Exception:  # no infos / images: synthetic inputs of the configured shapes
        pass
    if batch is None:
        from tgrip.structures import BEVDataSample
        t_in = len(cfg.get('input_frames', (-2, -1, 0)))
        h, w = cfg.get('image_size', (448, 800))
        n = 6
        cam2img = np.array([[0.6 * w, 0, w / 2], [0, 0.6 * w, h / 2], [0, 0, 1]], np.float32)
        cam2ego = np.zeros((n, 4, 4), np.float32)
        for k in range(n):  # a ring of cameras looking outwards (x forward, z up)
            yaw = 2 * np.pi * k / n
            fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
            rot = np.stack([-left, np.array([0, 0, -1.0]), fwd], axis=1)  # cam axes in ego
            cam2ego[k, :3, :3], cam2ego[k, :3, 3], cam2ego[k, 3, 3] = rot, (1.0, 0, 1.6), 1
        gen = torch.Generator().manual_seed(0)
        inputs = dict(
            imgs=torch.randint(0, 256, (t_in, n, 3, h, w), generator=gen, dtype=torch.uint8),
            cam2img=torch.from_numpy(np.broadcast_to(cam2img, (t_in, n, 3, 3)).copy()),
            cam2ego=torch.from_numpy(np.broadcast_to(cam2ego, (t_in, n, 4, 4)).copy()),
            ego2present=torch.eye(4).repeat(t_in, 1, 1), ego_prev2cur=torch.eye(4).repeat(
                t_in, 1, 1), bev_aug=torch.eye(4))
        batch = pseudo_collate([dict(inputs=inputs, data_samples=BEVDataSample())] *
                               batch_size)
    model = MODELS.build(cfg.model)
    return model, batch, source


def _proc_status_mib(key: str) -> float:
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith(key + ':'):
                return float(line.split()[1]) / 1024.0  # kB
    raise KeyError(key)


def _cpu_peak_start():
    """Reset the peak RSS (Linux: ``5`` into /proc/self/clear_refs resets VmHWM) and return
    (baseline MiB, kind); falls back to ru_maxrss, which never resets (then only the first
    measurement of a process is meaningful)."""
    try:
        with open('/proc/self/clear_refs', 'w') as f:
            f.write('5')
        return _proc_status_mib('VmRSS'), 'VmHWM'
    except OSError:
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 'ru_maxrss'


def _cpu_peak_end(kind: str) -> float:
    if kind == 'VmHWM':
        return _proc_status_mib('VmHWM')
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_model(config: str, batch_sizes, precisions, warmup: int, repeats: int,
                cfg_options=None, device=None) -> list:
    """Parameters, latency and peak memory of the config's model."""
    import torch
    from mmengine.registry import init_default_scope

    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    dev = torch.device(device or ('cuda' if torch.cuda.is_available() else 'cpu'))
    name = osp.basename(config)
    rows = []
    torch.manual_seed(0)
    model, batch, source = _model_inputs(cfg, 1, dev)
    counts = {k: sum(p.numel() for p in m.parameters()) for k, m in model.named_children()}
    counts = {k: v for k, v in counts.items() if v}
    total = sum(p.numel() for p in model.parameters())
    semantic = counts.get('semantic_head', 0)
    rows.append(dict(section='model', config=name, mode='params', total=total,
                     inference=total - semantic - counts.get('loss_weighting', 0) -
                     counts.get('losses', 0), semantic_head=semantic, per_module=counts))
    model = model.to(dev).eval()
    cuda = dev.type == 'cuda'

    def sync():
        if cuda:
            torch.cuda.synchronize(dev)

    img_shape = None
    for bs in batch_sizes:
        _, batch, source = _model_inputs(cfg, bs, dev) if bs != 1 else (None, batch, source)
        data = model.data_preprocessor(batch, False)
        inputs = {k: v.to(dev) if hasattr(v, 'to') else v for k, v in data['inputs'].items()}
        img_shape = tuple(inputs['imgs'].shape)
        for precision in precisions:
            if precision == 'bf16':
                ctx = lambda: torch.autocast(dev.type, dtype=torch.bfloat16)  # noqa: E731
            else:
                import contextlib
                ctx = contextlib.nullcontext
            modes = [('network', lambda: model._forward(inputs, with_semantic=False))]
            if model.semantic_head is not None:
                modes.append(('+semantic', lambda: model._forward(inputs, with_semantic=True)))
            modes.append(('predict', lambda: model.predict(inputs, None)))
            for mode, fn in modes:
                if cuda:
                    torch.cuda.empty_cache()
                    torch.cuda.reset_peak_memory_stats(dev)
                    base = torch.cuda.memory_allocated(dev)
                if not cuda:
                    rss0, rss_kind = _cpu_peak_start()
                times = []
                with torch.no_grad(), ctx():
                    for i in range(warmup + repeats):
                        sync()
                        start = time.perf_counter()
                        fn()
                        sync()
                        if i >= warmup:
                            times.append(1000.0 * (time.perf_counter() - start))
                if cuda:
                    peak = (torch.cuda.max_memory_allocated(dev) - base) / 2**20
                    mem_kind = 'cuda max_memory_allocated'
                else:
                    peak = _cpu_peak_end(rss_kind) - rss0
                    mem_kind = f'peak RSS over the start ({rss_kind})'
                rows.append(dict(section='model', config=name, mode=mode, batch_size=bs,
                                 precision=precision, device=dev.type, inputs=source,
                                 img_shape=img_shape, latency_ms=statistics.median(times),
                                 latency_min_ms=min(times), repeats=repeats, warmup=warmup,
                                 peak_mib=peak, memory=mem_kind))
    return rows


def _random_window(gen, t_out, h, w, num_boxes=8):
    """Moving-box GT ids (T, H, W) and a segmentation (T, H, W) for the metric benchmark."""
    import torch
    ids = torch.zeros((t_out, h, w), dtype=torch.int64)
    for k in range(1, num_boxes + 1):
        r, c = int(torch.randint(0, h - 6, (1, ), generator=gen)), \
            int(torch.randint(0, w - 6, (1, ), generator=gen))
        dr, dc = torch.randint(-1, 2, (2, ), generator=gen).tolist()
        for t in range(t_out):
            rr, cc = min(max(r + dr * t, 0), h - 4), min(max(c + dc * t, 0), w - 3)
            ids[t, rr:rr + 4, cc:cc + 3] = k
    return ids, (ids > 0).long()


def bench_metric(config: str, windows: int, repeats: int, cfg_options=None) -> list:
    """ms per window of post-processing and of the metric on random outputs."""
    import torch

    from tgrip.evaluation.metrics import BEVInstanceMetric
    from tgrip.evaluation.postprocess import predict_instances
    from tgrip.geometry.bev_grid import bev_grid_size
    from tgrip.structures import BEVDataSample

    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    grid = cfg.model.get('bev_grid') or cfg.get('bev_grid')
    h, w = bev_grid_size(dict(grid))
    t_out = len(cfg.get('output_frames', (-1, 0, 1, 2, 3, 4)))
    post = dict(cfg.model.get('postprocess') or {})
    evaluator = cfg.get('test_evaluator') or dict(type='BEVInstanceMetric')
    if isinstance(evaluator, (list, tuple)):  # several metrics: time the instance metric
        evaluator = next((e for e in evaluator if e.get('type') in ('BEVInstanceMetric',
                                                                    'tgrip.BEVInstanceMetric')),
                         dict(type='BEVInstanceMetric'))
    evaluator = dict(evaluator)
    evaluator.pop('type', None)
    gen = torch.Generator().manual_seed(0)
    outs, gts = [], []
    for _ in range(windows):
        seg = torch.randn((1, t_out, 2, h, w), generator=gen)
        flow = torch.randn((1, t_out, 2, h, w), generator=gen)
        centre = torch.rand((1, t_out, 1, h, w), generator=gen)
        outs.append((seg, flow, centre))
        gts.append(_random_window(gen, t_out, h, w))
    post_ms, metric_ms, final_ms = [], [], []
    for _ in range(repeats):
        metric = BEVInstanceMetric(**evaluator)
        t_post = t_metric = 0.0
        for (seg, flow, centre), (gt_ids, gt_seg) in zip(outs, gts):
            start = time.perf_counter()
            ids = predict_instances(seg, flow, centre, **post)[0].long()
            pred_seg = seg[0].argmax(1)
            t_post += time.perf_counter() - start
            sample = BEVDataSample(metainfo=dict(output_frames=list(
                cfg.get('output_frames', range(t_out)))))
            sample.pred_instance, sample.pred_segmentation = ids, pred_seg
            sample.gt_instance, sample.gt_segmentation = gt_ids, gt_seg
            start = time.perf_counter()
            metric.process({}, [sample])
            t_metric += time.perf_counter() - start
        start = time.perf_counter()
        metric.compute_metrics(metric.results)
        final_ms.append(1000.0 * (time.perf_counter() - start))
        post_ms.append(1000.0 * t_post / windows)
        metric_ms.append(1000.0 * t_metric / windows)
    return [dict(section='metric', config=osp.basename(config), grid=(h, w), frames=t_out,
                 windows=windows, repeats=repeats, postprocess=post,
                 postprocess_ms_per_window=statistics.median(post_ms),
                 metric_ms_per_window=statistics.median(metric_ms),
                 compute_metrics_ms=statistics.median(final_ms))]


class _Indexed:
    """A view of ``dataset`` restricted to ``indices`` (keeps worker start-up in the timing)."""

    def __init__(self, dataset, indices):
        self.dataset, self.indices = dataset, indices

    def __len__(self):
        return len(self.indices)

    def __getitem__(self, i):
        return self.dataset[self.indices[i]]


def format_table(rows) -> str:
    lines = ['| section | config | setting | result |', '|---|---|---|---|']
    for r in rows:
        if r['section'] == 'data':
            lines.append(f'| data | {r["config"]} | {r["workers"]} workers, {r["windows"]} '
                         f'windows, median of {r["repeats"]} | {r["windows_per_s"]:.2f} '
                         'windows/s |')
        elif r['section'] == 'teacher' and r['mode'] == 'storage':
            gb = 1e9
            lines.append(
                f'| teacher | {r["config"]} | storage, {r["setting"]} | '
                f'{r["bytes_per_embedding"]:.0f} B/embedding measured on {r["embeddings"]} '
                f'({r["matrix_bytes_per_embedding"]} B matrix row + index); nuScenes trainval: '
                f'{r["nuscenes_vehicle_bytes"] / gb:.2f} GB for '
                f'{r["nuscenes_assumption"]["vehicle_annotations"]:,} vehicle annotations '
                f'(assumed), {r["nuscenes_all_annotations_bytes"] / gb:.2f} GB if all '
                f'{r["nuscenes_assumption"]["annotations"]:,} annotations |')
        elif r['section'] == 'model' and r['mode'] == 'params':
            per = ', '.join(f'{k} {v / 1e6:.3f} M' for k, v in r['per_module'].items())
            lines.append(f'| model | {r["config"]} | parameters | {r["total"] / 1e6:.3f} M total'
                         f', {r["inference"] / 1e6:.3f} M at inference, semantic head '
                         f'{r["semantic_head"] / 1e6:.3f} M ({per}) |')
        elif r['section'] == 'model':
            shape = 'x'.join(map(str, r['img_shape']))
            lines.append(f'| model | {r["config"]} | {r["mode"]}, batch {r["batch_size"]}, '
                         f'{r["precision"]}, {r["device"]}, imgs {shape}, median of '
                         f'{r["repeats"]} after {r["warmup"]} warm-up | '
                         f'{r["latency_ms"]:.1f} ms, peak {r["peak_mib"]:.0f} MiB '
                         f'({r["memory"]}) |')
        elif r['section'] == 'metric':
            lines.append(f'| metric | {r["config"]} | {r["grid"][0]}x{r["grid"][1]} grid, '
                         f'{r["frames"]} frames, {r["windows"]} random windows, median of '
                         f'{r["repeats"]} | post-processing {r["postprocess_ms_per_window"]:.1f} '
                         f'ms/window, metric {r["metric_ms_per_window"]:.1f} ms/window, '
                         f'compute_metrics {r["compute_metrics_ms"]:.1f} ms |')
        elif r['section'] == 'teacher':
            lines.append(f'| teacher | {r["config"]} | {r["mode"]}: {r["setting"]}, median of '
                         f'{r["repeats"]} | {r["crops_per_s"]:.1f} crops/s |')
    return '\n'.join(lines)


def parse_args(argv=None):
    from mmengine.config import DictAction
    parser = argparse.ArgumentParser(description='TGRIP benchmarks')
    parser.add_argument('--data', metavar='CONFIG', help='benchmark the training pipeline')
    parser.add_argument('--teacher', metavar='CONFIG',
                        help='benchmark the semantic teacher of this config')
    parser.add_argument('--model', metavar='CONFIG',
                        help='parameters, latency and peak memory of the network')
    parser.add_argument('--metric', metavar='CONFIG',
                        help='post-processing + metric time per window (random outputs)')
    parser.add_argument('--batch-sizes', type=int, nargs='+', default=[1],
                        help='--model: batch sizes')
    parser.add_argument('--precisions', nargs='+', choices=['fp32', 'bf16'], default=['fp32'],
                        help='--model: fp32 and / or bf16 autocast')
    parser.add_argument('--warmup', type=int, default=2, help='--model: untimed passes')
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
    if not (args.data or args.teacher or args.model or args.metric):
        parser.error('give at least one section (--data CONFIG, --teacher CONFIG, '
                     '--model CONFIG, --metric CONFIG)')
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
    if args.model:
        rows += bench_model(args.model, args.batch_sizes, args.precisions, args.warmup,
                            args.repeats, args.cfg_options, args.device)
    if args.metric:
        rows += bench_metric(args.metric, args.windows, args.repeats, args.cfg_options)
    info = machine()
    print(f'machine: {info}')
    print(format_table(rows))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(dict(machine=info, rows=rows), f, indent=2)
    return rows


if __name__ == '__main__':
    main()
