"""Latency and peak memory of a config's network per runtime backend, one process per row."""
import multiprocessing
import os.path as osp
import resource
import statistics
import tempfile
import time

__all__ = ['bench_backends', 'BENCH_BACKENDS']

BENCH_BACKENDS = ('torch', 'torch-rewrites', 'onnxruntime', 'openvino', 'openvino-bf16')
# 'torch-rewrites': eager PyTorch optimised with every CPU inference rewrite
# (tgrip.apis.optimize_for_inference, --optimize all)
EAGER_REWRITES = dict(fold_bn=True, winograd=True, fast_gelu=True)
MODES = ('network', 'streaming')


def _peak_rss_mib() -> float:
    """This process's peak RSS: VmHWM of its own address space (ru_maxrss is not used: Linux
    carries it over from the parent across fork and exec, so a child would report the parent's
    peak whenever that was higher)."""
    from .device import _proc_status_mib
    try:
        return _proc_status_mib('VmHWM')
    except (OSError, KeyError):  # no /proc: the rusage figure
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _preprocessed(cfg, model):
    """B = 1 preprocessed inputs of the test window (or synthetic ones) and their source."""
    from .inputs import _model_inputs
    _, batch, source = _model_inputs(cfg, 1, 'cpu')
    return model.data_preprocessor(batch, False)['inputs'], source


def _scene_frames(cfg, passes: int):
    """The test split's first scene (its frames in time order) when its infos exist and it has
    enough frames for a full window plus ``passes`` steps; else None."""
    from tgrip.apis import scene_frame_infos
    try:
        frames = scene_frame_infos(cfg, None, split='test')
    except (KeyError, FileNotFoundError):
        return None
    scene = [f for f in frames if f.get('scene_name') == frames[0].get('scene_name')]
    num_frames = len(tuple(cfg.test_dataloader.dataset.get('input_frames', (-2, -1, 0))))
    return scene if len(scene) >= num_frames - 1 + passes else None


def _row(config, cfg_options, backend, mode, ckpt, graph_dirs, warmup, repeats, threads):
    """One row, run in a fresh process: build, load, time ``warmup`` + ``repeats`` passes."""
    import torch

    from tgrip.apis import build_backend, forward_from_img_feats, init_model
    from tgrip.utils.config_loading import load_config
    torch.set_num_threads(threads)
    cfg = load_config(config, cfg_options)
    model = init_model(cfg, ckpt, 'cpu',
                       optimize=EAGER_REWRITES if backend == 'torch-rewrites' else None)
    inputs, source = _preprocessed(cfg, model)
    imgs = inputs['imgs']
    img_shape = tuple(imgs.shape[-2:])
    if backend.startswith('torch'):
        features = model.extract_img_feats

        def rest(levels):
            return forward_from_img_feats(model, levels, inputs, img_shape)

        def network():
            return model._forward(inputs, with_semantic=False)
    else:
        runtime = build_backend(backend, graph_dirs['streaming' if mode == 'streaming'
                                                   else 'full'], threads)
        features = runtime.extract_img_feats

        def rest(levels):
            return runtime.forward_from_img_feats(levels, inputs)

        def network():
            return runtime(inputs)
    frames = _scene_frames(cfg, warmup + repeats) if mode == 'streaming' else None
    with torch.no_grad():
        if mode == 'network':
            step = network
        elif frames is not None:  # StreamingPredictor on the test scene's real frames
            from tgrip.apis import StreamingPredictor
            predictor = StreamingPredictor(model, backend=None if backend.startswith('torch')
                                           else runtime)
            source = f'StreamingPredictor on {len(frames)} frames of the test split'
            for info in frames[:predictor.num_frames - 1]:  # fill the window (untimed)
                predictor(info)
            stream = iter(frames[predictor.num_frames - 1:])

            def step():
                return predictor(next(stream))
        else:  # steady state: the past frames' features cached, the present frame encoded
            cached = features(imgs[:, :-1])

            def step():
                new = features(imgs[:, -1:])
                return rest([torch.cat([c, n], 1) for c, n in zip(cached, new)])
        for _ in range(warmup):
            step()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            step()
            times.append(time.perf_counter() - start)
    peak = _peak_rss_mib()
    return dict(section='backends', config=config, backend=backend, mode=mode, inputs=source,
                img=list(img_shape), threads=threads, warmup=warmup, repeats=repeats,
                median_s=statistics.median(times), times_s=times, peak_rss_mib=peak)


def _child(queue, args):
    try:
        queue.put(('ok', _row(*args)))
    except BaseException as err:  # reported in the parent's table
        queue.put(('error', f'{type(err).__name__}: {err}'))


def bench_backends(config: str, backends=BENCH_BACKENDS, warmup: int = 1, repeats: int = 3,
                   cfg_options=None, threads: int = 1, modes=MODES):
    """Full-window (``network``) and steady-state ``streaming`` latency per backend.

    The weights are the config's seeded initialisation, saved once and loaded by every row; the
    runtimes run the graphs exported from them (full split for ``network``, streaming split for
    ``streaming``). Each (backend, mode) row runs in its own spawned process, so its
    ``peak_rss_mib`` (VmHWM of that process: imports, model, graphs and the passes) is its
    own. ``warmup`` untimed passes (0 allowed), then the median of ``repeats`` timed ones.
    Inputs: the test split's first window through the real pipeline when its infos exist, else
    synthetic images of the config's size.

    Returns:
        list[dict]: one row per (backend, mode), with ``ratio`` = median / the torch row's of
        the same mode (when measured).
    """
    import torch

    from tgrip.apis import export_from_config, init_model
    from tgrip.utils.config_loading import load_config
    unknown = [b for b in backends if b not in BENCH_BACKENDS]
    if unknown:
        raise ValueError(f'unknown backends {unknown}; choose from {BENCH_BACKENDS}')
    cfg = load_config(config, cfg_options)
    rows = []
    with tempfile.TemporaryDirectory(prefix='tgrip_bench_') as tmp:
        torch.manual_seed(0)
        model = init_model(cfg, None, 'cpu')
        ckpt = osp.join(tmp, 'weights.pth')
        torch.save(dict(state_dict=model.state_dict()), ckpt)
        graph_dirs = {}
        if any(not b.startswith('torch') for b in backends):
            for split, mode in (('full', 'network'), ('streaming', 'streaming')):
                if mode in modes:
                    graph_dirs[split] = osp.join(tmp, split)
                    start = time.perf_counter()
                    export_from_config(cfg, model, graph_dirs[split], split=split)
                    print(f'exported {split} in {time.perf_counter() - start:.0f} s',
                          flush=True)
        del model
        ctx = multiprocessing.get_context('spawn')
        for mode in modes:
            for backend in backends:
                queue = ctx.Queue()
                proc = ctx.Process(target=_child, args=(queue, (
                    config, cfg_options, backend, mode, ckpt, graph_dirs, warmup, repeats,
                    threads)))
                proc.start()
                status, value = queue.get()
                proc.join()
                if status == 'error':
                    value = dict(section='backends', config=config, backend=backend, mode=mode,
                                 error=value)
                rows.append(value)
                print(f'{backend:12s} {mode:9s} ' + (
                    f'{value["median_s"]:.3f} s, peak {value["peak_rss_mib"]:.0f} MiB'
                    if 'median_s' in value else value['error']), flush=True)
    for row in rows:
        ref = [r for r in rows if r.get('backend') == 'torch' and r['mode'] == row['mode']
               and 'median_s' in r]
        if ref and 'median_s' in row:
            row['ratio'] = row['median_s'] / ref[0]['median_s']
    return rows
