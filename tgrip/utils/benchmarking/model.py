"""Parameters, forward latency and peak memory of a config's network."""
import os.path as osp
import statistics
import time

from tgrip.utils.config_loading import load_config

__all__ = ['bench_model']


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
