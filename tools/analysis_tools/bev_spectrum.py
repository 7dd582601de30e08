"""How much of each BEV map's energy sits at the temporal module's patch period, per axis.

    python tools/analysis_tools/bev_spectrum.py CONFIG [CHECKPOINT] [--index 0] [--out F.json]

Runs the model (with its semantic head, if it has one) on one window of the test split and
takes the present frame's map after each stage: the BEV encoder, the BEV neck, the temporal
module, each part of the semantic head, (C, H, W), and the first 3 principal components of the
semantic map that the pictures' 'semantic PCA' panel draws. Per map and axis: how far the
spectrum peaks at the harmonics of the temporal module's patch period (``temporal.patch_size``
cells), as the power there over the power of the neighbouring frequencies (:func:`patch_peak`;
1 = no pattern with that period). The temporal module
embeds patch x patch cells into one token and writes each token back with a transposed
convolution of kernel = stride = patch, so whatever it adds repeats with the patch period.
Without a checkpoint the model's own initialisation is used.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import os.path as osp

from mmengine.config import DictAction


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('checkpoint', nargs='?', default=None)
    parser.add_argument('--index', type=int, default=0, help='window of the test split')
    parser.add_argument('--out', default=None, help='write the rows as JSON')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    args = parser.parse_args(argv)
    for what, path in (('config', args.config), ('checkpoint', args.checkpoint)):
        if path is not None and not osp.isfile(path):
            parser.error(f'{what} file "{path}" does not exist')
    return args


def patch_peak(x, period: int, dim: int) -> float:
    """How far the spectrum of ``x`` (C, H, W; mean removed per channel; power averaged over the
    channels and the other axis) along ``dim`` (1: H, 2: W) peaks at the harmonics of
    ``period`` (frequencies k·n/period, k >= 1): their mean power over the mean power of the
    bins one and two away. 1: no pattern with that period; >> 1: one."""
    import torch
    x = x.float() - x.float().mean(dim=(1, 2), keepdim=True)
    power = torch.fft.rfft(x, dim=dim).abs().pow(2).mean(dim=(0, 3 - dim))  # (n // 2 + 1, )
    n = x.shape[dim]
    step = n // period
    harmonics = list(range(step, n // 2 + 1, step)) if step else []
    near = sorted({f + d for f in harmonics for d in (-2, -1, 1, 2)
                   if 1 <= f + d <= n // 2} - set(harmonics))
    if not harmonics or not near:
        raise ValueError(f'a side of {n} cells has no harmonics of the {period}-cell period to '
                         'compare')
    return float(power[harmonics].mean() / power[near].mean().clamp_min(1e-30))


def stage_maps(model, inputs) -> dict:
    """name -> (C, H, W) present-frame map after each BEV stage."""
    import torch
    maps, hooks = {}, []

    def keep(name):
        def hook(module, args, out):
            out = out if torch.is_tensor(out) else out[0]
            maps[name] = (out[0, -1] if out.dim() == 5 else out[0]).detach()
        return hook

    parts = [(n, getattr(model, n)) for n in ('bev_encoder', 'bev_neck', 'temporal')
             if getattr(model, n, None) is not None]
    if model.semantic_head is not None:
        parts += [(f'semantic_head.{n}', m) for n, m in model.semantic_head.named_children()
                  if n != 'loss_semantic']
        parts.append(('semantic_head', model.semantic_head))
    hooks = [m.register_forward_hook(keep(n)) for n, m in parts]
    try:
        with torch.no_grad():
            model._forward(inputs, with_semantic=model.semantic_head is not None)
    finally:
        for h in hooks:
            h.remove()
    out = {n: maps[n] for n, _ in parts if n in maps}
    if 'semantic_head' in out:  # what the pictures' 'semantic PCA' panel draws
        out['semantic PCA (the picture)'] = pca_components(out['semantic_head'])
    return out


def pca_components(semantic):
    """(D, H, W) -> (3, H, W): every cell normalised, projected on the map's first 3 principal
    components (:func:`tgrip.visualization.pca_basis`, as the picture's full-map PCA)."""
    import torch
    from tgrip.visualization import pca_basis
    basis = pca_basis(semantic, None, unit=True)
    d, h, w = semantic.shape
    feats = semantic.double() / semantic.double().norm(dim=0, keepdim=True).clamp_min(1e-12)
    proj = (feats.reshape(d, -1).T - basis['mean']) @ basis['components'].T
    return proj.T.reshape(3, h, w).to(torch.float32)


def main(argv=None):
    args = parse_args(argv)
    from mmengine.dataset import pseudo_collate
    from mmengine.registry import init_default_scope

    from tgrip.apis import init_model
    from tgrip.registry import DATASETS
    from tgrip.utils import load_config, register_all_modules
    register_all_modules(init_default_scope=False)
    cfg = load_config(args.config, args.cfg_options)
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    model = init_model(cfg, args.checkpoint, 'cpu')
    dataset = DATASETS.build(cfg.test_dataloader.dataset)
    if not 0 <= args.index < len(dataset):
        raise IndexError(f'--index {args.index} out of range (the test split has '
                         f'{len(dataset)} windows)')
    batch = model.data_preprocessor(pseudo_collate([dataset[args.index]]), False)
    period = int(model.temporal.patch_size)
    rows = [dict(stage=name, shape=list(x.shape), patch=period,
                 peak_h=patch_peak(x, period, 1), peak_w=patch_peak(x, period, 2))
            for name, x in stage_maps(model, batch['inputs']).items()]
    print(f'| stage | (C, H, W) | peak at the {period}-cell patch period, along H | along W |')
    print('|---|---|---|---|')
    for r in rows:
        print(f"| {r['stage']} | {tuple(r['shape'])} | {r['peak_h']:.1f} | {r['peak_w']:.1f} |")
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(dict(config=args.config, checkpoint=args.checkpoint, index=args.index,
                           rows=rows), f, indent=1)
    return rows


if __name__ == '__main__':
    main()
