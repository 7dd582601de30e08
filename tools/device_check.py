"""One-shot check that training and testing work on an accelerator (or any device).

``python tools/device_check.py [CONFIG] [--device DEV] [--cfg-options ...]``

Meant to be run once by a maintainer on a GPU machine (it takes a minute): with the config's
data (default ``configs/demo/demo_baseline.py`` on ``data/demo``, made by ``make demo``) it

1. trains one iteration on DEV (``model.train_step`` through an ``OptimWrapper``, fp32) and
   checks the loss is finite and the weights moved and stayed finite on DEV;
2. tests one window on DEV (``model.test_step``) and checks the predictions are on DEV with the
   expected shapes, and equal the CPU model's within ``--tol`` (logits);
3. streams the first frames of that window's scene on DEV (:class:`tgrip.apis.StreamingPredictor`)
   and checks the last one equals the full-window forward;
4. repeats the test forward under bf16 autocast and reports the largest logit difference;
5. prints the peak device memory of each step.

DEV defaults to the current accelerator (``torch.accelerator``); exits non-zero on a failure.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os.path as osp
import sys
import time

from mmengine.config import DictAction

DEFAULT_CFG = osp.join(osp.dirname(osp.dirname(osp.abspath(__file__))), 'configs', 'demo',
                       'demo_baseline.py')


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Train one iteration and test one window on '
                                     'a device', allow_abbrev=False)
    parser.add_argument('config', nargs='?', default=DEFAULT_CFG)
    parser.add_argument('--device', default=None, help='default: the current accelerator')
    parser.add_argument('--tol', type=float, default=1e-3,
                        help='largest |logit| difference device vs CPU (fp32; TF32 convs)')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    return parser.parse_args(argv)


def _check(ok: bool, what: str, failures: list) -> None:
    print(f'[{"ok" if ok else "FAIL"}] {what}')
    if not ok:
        failures.append(what)


def main(argv=None):
    args = parse_args(argv)
    import copy

    import torch
    from mmengine.dataset import pseudo_collate
    from mmengine.optim import OptimWrapper

    from tgrip.apis import StreamingPredictor, init_model, scene_frame_infos
    from tgrip.registry import DATASETS
    from tgrip.benchmarking.device import _accelerator, default_device
    from tgrip.utils.config_loading import load_config

    dev = torch.device(args.device) if args.device else default_device()
    acc = _accelerator(dev)
    print(f'device: {dev}' + (f' ({acc.get_device_name(dev)})' if acc is not None and
                              hasattr(acc, 'get_device_name') else ''))
    if acc is None:
        print('note: no accelerator; the check runs on the CPU')
    failures = []

    def peak(label):
        if acc is not None:
            print(f'    peak memory of {label}: {acc.max_memory_allocated(dev) / 2**20:.0f} MiB')
            acc.reset_peak_memory_stats(dev)

    cfg = load_config(args.config, args.cfg_options)
    # the eval forward computes image features frame by frame, as the streaming predictor does
    # (step 3 compares the two)
    cfg.model.img_feats_per_frame = True
    torch.manual_seed(0)
    model = init_model(cfg, None, dev)
    cpu_model = copy.deepcopy(model).to('cpu')

    # 1. one training iteration
    train_set = DATASETS.build(cfg.train_dataloader.dataset)
    batch = pseudo_collate([train_set[0]])
    model.train()
    optim = OptimWrapper(torch.optim.AdamW(model.parameters(), lr=1e-4))
    start = time.perf_counter()
    log_vars = model.train_step(batch, optim)
    loss = float(log_vars['loss'].detach())
    print(f'    train step: {1000 * (time.perf_counter() - start):.0f} ms, loss {loss:.4f}')
    _check(loss == loss and abs(loss) < float('inf'), 'one training iteration: finite loss',
           failures)
    params = [p for p in model.parameters() if p.requires_grad]
    _check(all(p.device.type == dev.type for p in params), 'parameters stay on the device',
           failures)
    before = dict(cpu_model.named_parameters())
    moved = sum(not torch.equal(p.detach().cpu(), before[n]) for n, p in model.named_parameters()
                if p.requires_grad)
    _check(moved > 0 and all(torch.isfinite(p).all() for p in params),
           f'the step updated {moved}/{len(params)} parameter tensors, all finite', failures)
    peak('the training step')

    # 2. one test window, against the CPU model
    model.eval()
    test_set = DATASETS.build(cfg.test_dataloader.dataset)
    item = test_set[0]
    with torch.no_grad():
        preds = model.test_step(pseudo_collate([item]))
        ref_model = cpu_model.eval()
        cpu_inputs = ref_model.data_preprocessor(pseudo_collate([item]), False)['inputs']
        ref = ref_model._forward(cpu_inputs, with_semantic=False)
        dev_inputs = model.data_preprocessor(pseudo_collate([item]), False)['inputs']
        # the model trained one step: compare the CPU copy of its pre-step weights on the device
        probe = copy.deepcopy(cpu_model).to(dev).eval()
        out = probe._forward(dev_inputs, with_semantic=False)
    seg = preds[0].pred_instance
    _check(seg.device.type == dev.type and seg.dim() == 3, 'test_step: predictions on the device',
           failures)
    diff = max((out[k].float().cpu() - ref[k]).abs().max().item() for k in ref)
    if dev.type == 'cpu':  # the comparison would be of the CPU with itself
        print('[skip] device forward vs the CPU forward: the device is the CPU')
    else:
        print(f'    max |logit difference| device vs CPU: {diff:.2e}')
        _check(diff <= args.tol, f'device forward equals the CPU forward within {args.tol}',
               failures)
    peak('the test window')

    # 3. streaming on the device
    frames = [f for f in scene_frame_infos(cfg, item['data_samples'].scene_name)][:3]
    predictor = StreamingPredictor(probe)
    for info in frames:
        result = predictor(info)
    with torch.no_grad():
        full = probe._forward(predictor.window_inputs(frames), with_semantic=False)
    sdiff = max((full[k] - result.outputs[k]).abs().max().item() for k in full)
    print(f'    streaming vs full window on the device: {sdiff:.2e}; per-frame '
          f'{result.timings_ms["total"]:.0f} ms')
    _check(sdiff <= 1e-4, 'streaming equals the full window on the device', failures)
    peak('streaming')

    # 4. bf16 autocast
    with torch.no_grad(), torch.autocast(dev.type, dtype=torch.bfloat16):
        low = probe._forward(dev_inputs, with_semantic=False)
    bdiff = max((low[k].float() - out[k].float()).abs().max().item() for k in out)
    print(f'    bf16 autocast vs fp32: max |difference| {bdiff:.3f}')
    _check(all(torch.isfinite(v).all() for v in low.values()), 'bf16 autocast outputs finite',
           failures)

    print('device check ' + ('passed' if not failures else f'FAILED: {failures}'))
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
