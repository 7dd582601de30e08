"""A config's network: parameters, inference latency and peak memory per variant (eager,
compiled, rewritten copies), and the time and memory of one training step. Inputs come from
:mod:`.inputs`, the device and its memory counters from :mod:`.device`."""
import contextlib
import copy
import os.path as osp
import statistics
import time

from tgrip.utils.config_loading import load_config

from .device import _accelerator, _cpu_peak_end, _cpu_peak_start, default_device
from .inputs import _model_inputs

__all__ = ['bench_model', 'bench_train_step', 'bench_gather_backward',
           'bench_history_no_grad', 'streaming_step',
           'compile_model', 'default_device']


def compile_model(model):
    """``torch.compile`` the stages of a TGRIP (backbone, neck, BEV encoder, BEV neck, temporal
    module, head) in place, so the full window and the streaming step both use them."""
    for name in ('backbone', 'neck', 'bev_encoder', 'bev_neck', 'temporal', 'head'):
        module = getattr(model, name, None)
        if module is not None:
            module.compile()
    return model


def streaming_step(model, inputs):
    """One steady-state streaming step on a preprocessed window: the image features of the
    present frame only, the cached ones of the T_in - 1 past frames, then the view transform of
    all frames, temporal module and heads (:func:`tgrip.apis.forward_from_img_feats`).

    Returns:
        callable: runs one step and returns the outputs.
    """
    import torch

    from tgrip.apis import forward_from_img_feats
    imgs = inputs['imgs']
    with torch.no_grad():
        cached = model.extract_img_feats(imgs[:, :-1]) if imgs.shape[1] > 1 else None
    img_shape = tuple(imgs.shape[-2:])

    def step():
        new = model.extract_img_feats(imgs[:, -1:])
        levels = new if cached is None else [torch.cat([c, n], 1) for c, n in zip(cached, new)]
        return forward_from_img_feats(model, levels, inputs, img_shape)
    return step


def attention_twin(cfg, model, **attention):
    """A copy of ``model`` (built from ``cfg.model``) whose BEV encoder attentions (the
    layers' ``self_attn_cfg`` and ``cross_attn_cfg``) are built with the arguments
    ``attention`` (e.g. ``impl='grid_sample'``); the same weights, device and mode."""
    from tgrip.registry import MODELS
    model_cfg = copy.deepcopy(dict(cfg.model))
    enc = dict(model_cfg['bev_encoder'])
    layer = dict(enc.get('layer_cfg') or {})
    for key in ('self_attn_cfg', 'cross_attn_cfg'):
        layer[key] = dict(layer.get(key) or {}, **attention)
    enc['layer_cfg'] = layer
    model_cfg['bev_encoder'] = enc
    twin = MODELS.build(model_cfg)
    twin.load_state_dict(model.state_dict())
    return twin.to(next(model.parameters()).device).train(model.training)


def bench_model(config: str, batch_sizes, precisions, warmup: int, repeats: int,
                cfg_options=None, device=None, streaming: bool = True,
                compiled: bool = False, modes=None, reference: bool = False,
                winograd: bool = False, fast_cpu: bool = False) -> list:
    """Parameters, latency and peak memory of the config's model.

    Timed modes: ``network`` (full-window forward, no semantic head), ``streaming`` (one
    steady-state frame, see :func:`streaming_step`), ``+semantic`` and ``predict``. The timed
    passes of all modes are interleaved (one pass of each mode per round), so a change of the
    machine's load affects all modes alike; peak memory comes from each mode's first warm-up
    pass, run alone. ``compiled`` adds the same rows with :func:`compile_model` applied;
    ``modes`` (e.g. ``('network', 'streaming')``) keeps only those timed modes; ``reference``
    adds the rows of a copy whose deformable attentions sample with ``grid_sample``
    (:func:`attention_twin`, ``impl='grid_sample'``: the exported graphs' formulation);
    ``winograd`` adds the rows of a copy with its 3x3 convolutions on NNPACK's Winograd kernels
    (:func:`tgrip.apis.optimize_for_inference` with ``winograd`` alone); ``fast_cpu`` those of
    a copy with all three CPU inference rewrites (``fold_bn``, ``winograd``, ``fast_gelu``:
    ``--optimize all``).
    Every ratio is to the eager ``network`` row of the same precision.
    """

    import torch
    from mmengine.registry import init_default_scope

    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    dev = torch.device(device) if device else default_device()
    acc = _accelerator(dev)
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

    def sync():
        if acc is not None:
            acc.synchronize(dev)

    selected = set(modes or ())
    # (name, network, context of its calls); all variants' passes are interleaved
    variants = [('eager', model, contextlib.nullcontext)]
    if reference:
        variants.append(('grid_sample attention', attention_twin(cfg, model, impl='grid_sample'),
                         contextlib.nullcontext))
    if winograd or fast_cpu:
        from tgrip.apis import optimize_for_inference
    if winograd:
        fast = optimize_for_inference(copy.deepcopy(model), fold_bn=False, winograd=True)
        variants.append(('winograd', fast, contextlib.nullcontext))
    if fast_cpu:
        fast = optimize_for_inference(copy.deepcopy(model), fold_bn=True, winograd=True,
                                      fast_gelu=True)
        variants.append(('fast cpu', fast, contextlib.nullcontext))
    if compiled:
        variants.append(('compiled', compile_model(copy.deepcopy(model)),
                         contextlib.nullcontext))
    for bs in batch_sizes:
        _, batch, source = _model_inputs(cfg, bs, dev) if bs != 1 else (None, batch, source)
        data = model.data_preprocessor(batch, False)
        inputs = {k: v.to(dev) if hasattr(v, 'to') else v for k, v in data['inputs'].items()}
        img_shape = tuple(inputs['imgs'].shape)
        for precision in precisions:
            if precision == 'bf16':
                ctx = lambda: torch.autocast(dev.type, dtype=torch.bfloat16)  # noqa: E731
            else:
                ctx = contextlib.nullcontext
            runs = []  # (variant, mode, fn, variant context)
            for variant, net, vctx in variants:
                modes_v = [('network', lambda net=net: net._forward(inputs, with_semantic=False))]
                if streaming:
                    with ctx(), vctx():
                        modes_v.append(('streaming', streaming_step(net, inputs)))
                if net.semantic_head is not None:
                    modes_v.append(('+semantic',
                                    lambda net=net: net._forward(inputs, with_semantic=True)))
                modes_v.append(('predict', lambda net=net: net.predict(inputs, None)))
                if selected:
                    modes_v = [(m, fn) for m, fn in modes_v if m in selected or m == 'network']
                runs += [(variant, m, fn, vctx) for m, fn in modes_v]
            peaks, times = {}, {(v, m): [] for v, m, _, _ in runs}
            outputs = {}  # variant -> its network outputs
            with torch.no_grad(), ctx():
                for variant, mode, fn, vctx in runs:  # warm-up, alone: peak memory of each
                    if acc is not None:
                        acc.empty_cache()
                        acc.reset_peak_memory_stats(dev)
                        base = acc.memory_allocated(dev)
                    else:
                        rss0, rss_kind = _cpu_peak_start()
                    with vctx():
                        for _ in range(max(warmup, 1)):
                            out = fn()
                            sync()
                    if mode == 'network':  # kept to compare the variants with eager
                        outputs[variant] = {k: v.detach().float().cpu() for k, v in out.items()}
                    if acc is not None:
                        peaks[variant, mode] = (
                            (acc.max_memory_allocated(dev) - base) / 2**20,
                            f'{dev.type} max_memory_allocated')
                    else:
                        peaks[variant, mode] = (_cpu_peak_end(rss_kind) - rss0,
                                                f'peak RSS over the start ({rss_kind})')
                for _ in range(repeats):  # timed rounds, every variant and mode interleaved
                    for variant, mode, fn, vctx in runs:
                        with vctx():
                            sync()
                            start = time.perf_counter()
                            fn()
                            sync()
                        times[variant, mode].append(1000.0 * (time.perf_counter() - start))
            full = statistics.median(times['eager', 'network'])
            for variant, mode, _, _ in runs:
                median = statistics.median(times[variant, mode])
                extra = {}
                if mode == 'network' and variant != 'eager':
                    # the variant's error: max |output - eager output| / std(eager output)
                    extra['max_diff_over_std'] = {
                        k: float((v - outputs['eager'][k]).abs().max() /
                                 outputs['eager'][k].std().clamp_min(1e-12))
                        for k, v in outputs[variant].items()}
                rows.append(dict(section='model', config=name, mode=mode, batch_size=bs,
                                 precision=precision, variant=variant, device=dev.type,
                                 inputs=source, img_shape=img_shape, latency_ms=median,
                                 latency_min_ms=min(times[variant, mode]), repeats=repeats,
                                 warmup=warmup, peak_mib=peaks[variant, mode][0],
                                 memory=peaks[variant, mode][1],
                                 ratio_to_network=median / full,
                                 times_ms=times[variant, mode], **extra))
    return rows


def _training_model(cfg, dev, state=None):
    """The config's model in training mode on ``dev`` (weights ``state`` if given) and its
    preprocessed synthetic / demo inputs of batch 1: ``(model, inputs, source)``."""
    import torch
    torch.manual_seed(0)
    model, batch, source = _model_inputs(cfg, 1, dev)
    if state is not None:
        model.load_state_dict(state)
    model = model.to(dev).train()
    inputs = model.data_preprocessor(batch, True)['inputs']
    inputs = {k: v.to(dev) if hasattr(v, 'to') else v for k, v in inputs.items()}
    return model, inputs, source


def _proxy_training_step(model, inputs) -> None:
    """Forward + backward of a proxy loss (the mean square of every output: synthetic inputs
    carry no targets)."""
    outputs = model._forward(inputs, with_semantic=model.semantic_head is not None)
    sum(v.float().square().mean() for v in outputs.values()).backward()


def bench_train_step(config: str, cfg_options=None, device=None, with_cp=(False, True)) -> list:
    """Time and peak memory of one training step (forward + backward; the loss is a proxy, the
    mean square of every output, since synthetic inputs carry no targets) with activation
    checkpointing off and on (``with_cp`` of backbone, BEV encoder, temporal module and the
    heads' pyramids).

    Both steps start from the same weights and inputs; CPU: growth of the peak RSS during the
    step; accelerators: ``max_memory_allocated`` above the memory held before it. On the CPU,
    memory freed by the first step stays in the process (the allocator keeps it), which hides
    part of the second step's growth: compare CPU figures from one process per setting
    (``with_cp=(False,)`` and ``with_cp=(True,)``).
    """
    import torch
    from mmengine.registry import init_default_scope

    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    dev = torch.device(device) if device else default_device()
    acc = _accelerator(dev)
    rows = []
    state = None
    for cp in with_cp:
        options = dict(cfg_options or {})
        for part in ('backbone', 'bev_encoder', 'temporal', 'head'):
            options[f'model.{part}.with_cp'] = bool(cp)
        cfg = load_config(config, options)
        init_default_scope(cfg.get('default_scope', 'tgrip'))
        model, inputs, source = _training_model(cfg, dev, state)
        if state is None:
            state = copy.deepcopy(model.state_dict())
        if acc is not None:
            acc.synchronize(dev)
            acc.empty_cache()
            acc.reset_peak_memory_stats(dev)
            base = acc.memory_allocated(dev)
        else:
            rss0, kind = _cpu_peak_start()
        start = time.perf_counter()
        _proxy_training_step(model, inputs)
        if acc is not None:
            acc.synchronize(dev)
            peak, memory = (acc.max_memory_allocated(dev) - base) / 2**20, \
                f'{dev.type} max_memory_allocated'
        else:
            peak, memory = _cpu_peak_end(kind) - rss0, f'peak RSS over the start ({kind})'
        elapsed = 1000.0 * (time.perf_counter() - start)
        rows.append(dict(section='model', config=osp.basename(config), mode='train_step',
                         batch_size=1, device=dev.type, with_cp=bool(cp), inputs=source,
                         img_hw=tuple(inputs['imgs'].shape[-2:]),
                         bev_size=tuple(model.bev_size), latency_ms=elapsed, peak_mib=peak,
                         memory=memory))
        del model
    return rows


def bench_gather_backward(config: str, repeats: int = 3, cfg_options=None, device=None) -> list:
    """One training step (as :func:`bench_train_step`, no activation checkpointing) with each
    backward of the deformable attention's gather
    (:func:`tgrip.models.layers.weighted_row_sum.weighted_row_sum`'s ``backward``, the
    attentions' ``gather_backward``: ``'auto'``, on the CPU the sorted / sampled one;
    ``'builtin'``, ``F.embedding_bag``'s own; ``'chunked'``, the ``index_add_`` formulation of
    other devices), interleaved: ``repeats`` rounds after one untimed step of each, one
    process, one model per backward with the same weights and inputs; rows give the median
    and every round, ratios to the embedding_bag backward."""
    import torch
    from mmengine.registry import init_default_scope

    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    dev = torch.device(device) if device else default_device()
    acc = _accelerator(dev)
    cfg = load_config(config, cfg_options)
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    model, inputs, source = _training_model(cfg, dev)
    if not any(p.requires_grad for name, p in model.named_parameters()
               if 'bev_encoder' in name.split('.')):
        raise ValueError(f'{config}: the BEV encoder is frozen (model.frozen_modules), so no '
                         'deformable attention runs a backward to time; use a config that '
                         'trains it (e.g. configs/demo/demo_baseline.py)')

    variants = (('row-sum backward (default)', model),
                ('embedding_bag backward', attention_twin(cfg, model, gather_backward='builtin')),
                ('row-sum backward, chunked index_add_ (other devices)',
                 attention_twin(cfg, model, gather_backward='chunked')))
    times = _interleaved_steps(variants, inputs, repeats, dev, acc)
    return _step_rows(config, 'gather', variants, times, variants[1][0], model, inputs, source,
                      dev)


def _interleaved_steps(variants, inputs, repeats: int, dev, acc) -> dict:
    """Milliseconds of one proxy training step per ``(name, model)`` variant, the variants
    alternated: ``repeats`` timed rounds after one warm-up round, the same seed per round for
    all (the same dropout masks)."""
    import torch

    def step(net):
        net.zero_grad(set_to_none=True)
        start = time.perf_counter()
        _proxy_training_step(net, inputs)
        if acc is not None:
            acc.synchronize(dev)
        return 1000.0 * (time.perf_counter() - start)

    times = {name: [] for name, _ in variants}
    for round_ in range(repeats + 1):
        for name, net in variants:
            torch.manual_seed(round_)
            elapsed = step(net)
            if round_:  # the first round warms up
                times[name].append(elapsed)
    return times


def _step_rows(config, key, variants, times, base_name, model, inputs, source, dev) -> list:
    """One row per variant (``key`` = its name): median, rounds, ratio to ``base_name``."""
    base = statistics.median(times[base_name])
    rows = []
    for name, _ in variants:
        median = statistics.median(times[name])
        rows.append({'section': 'model', 'config': osp.basename(config), 'mode': 'train_step',
                     key: name, 'batch_size': 1, 'device': dev.type, 'inputs': source,
                     'img_hw': tuple(inputs['imgs'].shape[-2:]),
                     'bev_size': tuple(model.bev_size), 'latency_ms': median,
                     'rounds_ms': [round(t) for t in times[name]], 'ratio': median / base})
    return rows


def bench_history_no_grad(config: str, repeats: int = 3, cfg_options=None, device=None) -> list:
    """One training step (as :func:`bench_train_step`, no activation checkpointing) of the
    config's model built with ``history_no_grad=False`` (every frame with a graph) and with
    ``True`` (the past frames through backbone, neck and BEV encoder without one; ``TGRIP``),
    whatever the config sets, interleaved: ``repeats`` rounds after one untimed step of each,
    one process, the same weights and inputs; rows give the median, every round and the ratio
    to ``False``."""
    import torch
    from mmengine.registry import init_default_scope

    from tgrip.registry import MODELS
    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    dev = torch.device(device) if device else default_device()
    acc = _accelerator(dev)
    cfg = load_config(config, dict(cfg_options or {}, **{'model.history_no_grad': False}))
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    model, inputs, source = _training_model(cfg, dev)
    twin = MODELS.build(dict(copy.deepcopy(dict(cfg.model)), history_no_grad=True))
    twin.load_state_dict(model.state_dict())
    twin = twin.to(dev).train()
    variants = (('history_no_grad=False (every frame with a graph)', model),
                ('history_no_grad=True', twin))
    times = _interleaved_steps(variants, inputs, repeats, dev, acc)
    return _step_rows(config, 'history', variants, times, variants[0][0], model, inputs, source,
                      dev)
