"""Where a training step's time goes: the forward of each top-level part of the network, the
backward, and how a step scales with the batch (``tools/benchmark.py --model CONFIG
--step-breakdown``)."""
import copy
import os.path as osp
import statistics
import time

from tgrip.utils.config_loading import load_config

from .device import _accelerator, default_device
from .inputs import _model_inputs


def _timed_children(model, sync):
    """Forward hooks on every top-level child of ``model`` adding each call's seconds to the
    returned dict (a child called twice a step, e.g. the backbone under ``history_no_grad``,
    adds both calls); returns ``(seconds, handles)``."""
    seconds, started, handles = {}, {}, []
    for name, child in model.named_children():
        if name == 'data_preprocessor':
            continue

        def pre(module, args, name=name):
            sync()
            started[name] = time.perf_counter()

        def post(module, args, output, name=name):
            sync()
            seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - started[name]

        handles += [child.register_forward_pre_hook(pre), child.register_forward_hook(post)]
    return seconds, handles


def bench_step_breakdown(config: str, batch_sizes=(1, 2), repeats: int = 3, cfg_options=None,
                         device=None) -> list:
    """One training step (forward + backward of the proxy loss of
    :func:`tgrip.benchmarking.model.bench_train_step`) of the config's model per batch size,
    the batch sizes alternated over ``repeats`` rounds after one untimed round; one process,
    the same weights, the batch ``batch_sizes[k]`` copies of one window.

    Returns:
        list[dict]: one row per batch size: medians of the step (``latency_ms``), of the
        forward and of the backward, the forward of every top-level part (``parts_ms``,
        e.g. backbone, neck, bev_encoder, temporal, head), the step per window and its ratio
        to the first batch size's (``per_window_ratio``, ``base_batch_size``: below 1, a
        window is cheaper in a bigger batch), and every round's step.
    """
    import torch
    from mmengine.registry import init_default_scope

    from tgrip.utils import register_all_modules
    register_all_modules(init_default_scope=False)
    if not batch_sizes or any(int(b) < 1 for b in batch_sizes):
        raise ValueError(f'--batch-sizes must be positive integers, got {batch_sizes}')
    dev = torch.device(device) if device else default_device()
    acc = _accelerator(dev)
    sync = (lambda: acc.synchronize(dev)) if acc is not None else (lambda: None)
    cfg = load_config(config, cfg_options)
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    torch.manual_seed(0)
    state, variants = None, []
    for bs in batch_sizes:
        model, batch, source = _model_inputs(cfg, int(bs), dev)
        if state is None:
            state = copy.deepcopy(model.state_dict())
        else:  # the same weights for every batch size
            model.load_state_dict(state)
        model = model.to(dev).train()
        inputs = model.data_preprocessor(batch, True)['inputs']
        inputs = {k: v.to(dev) if hasattr(v, 'to') else v for k, v in inputs.items()}
        variants.append((int(bs), model, inputs, source))

    times = {bs: dict(step=[], forward=[], backward=[], parts={}) for bs, *_ in variants}
    for round_ in range(repeats + 1):
        for bs, model, inputs, _ in variants:
            torch.manual_seed(round_)
            model.zero_grad(set_to_none=True)
            parts, handles = _timed_children(model, sync)
            try:
                sync()
                start = time.perf_counter()
                outputs = model._forward(inputs, with_semantic=model.semantic_head is not None)
                sync()
                mid = time.perf_counter()
                sum(v.float().square().mean() for v in outputs.values()).backward()
                sync()
                end = time.perf_counter()
            finally:
                for handle in handles:
                    handle.remove()
            if round_:  # the first round warms up
                t = times[bs]
                t['step'].append(1000.0 * (end - start))
                t['forward'].append(1000.0 * (mid - start))
                t['backward'].append(1000.0 * (end - mid))
                for name, sec in parts.items():
                    t['parts'].setdefault(name, []).append(1000.0 * sec)

    rows, base = [], None
    for bs, model, inputs, source in variants:
        t = times[bs]
        step = statistics.median(t['step'])
        per_window = step / bs
        base = per_window if base is None else base
        rows.append({'section': 'model', 'config': osp.basename(config), 'mode': 'train_step',
                     'breakdown': f'batch {bs}', 'batch_size': bs, 'device': dev.type,
                     'inputs': source, 'img_hw': tuple(inputs['imgs'].shape[-2:]),
                     'img_shape': tuple(inputs['imgs'].shape),
                     'bev_size': tuple(model.bev_size), 'latency_ms': step,
                     'forward_ms': statistics.median(t['forward']),
                     'backward_ms': statistics.median(t['backward']),
                     'parts_ms': {k: round(statistics.median(v), 1)
                                  for k, v in t['parts'].items()},
                     'per_window_ms': per_window, 'per_window_ratio': per_window / base,
                     'base_batch_size': variants[0][0],
                     'rounds_ms': [round(x) for x in t['step']]})
    return rows
