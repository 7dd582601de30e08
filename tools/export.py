"""Export a trained TGRIP checkpoint for deployment: ``python tools/export.py CKPT --out OUT``.

The exported checkpoint holds only what inference needs:

- the weights without the semantic head and the learned loss weights
  (:data:`tgrip.models.tgrip.TRAINING_ONLY_PREFIXES`);
- no optimizer, parameter-scheduler or message-hub state;
- ``meta.cfg``: the deploy config (``model.semantic_head=None``, no losses / loss weighting,
  ``backbone.pretrained=None`` because the weights are in the file, no training loop, loader,
  optimizer or schedule), also written next to OUT as ``<OUT without extension>.py`` for
  ``tools/test.py DEPLOY_CFG OUT``.

The deploy model is built from that config and loaded *strictly* before anything is written, so
an exported file always loads into the model its config builds. Its predictions equal the full
model's: the semantic head never runs at inference.

The config comes from ``--config`` or, by default, from the checkpoint's ``meta.cfg`` (written by
the mmengine Runner).
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import copy
import os
import os.path as osp

import torch
from mmengine.config import Config, DictAction

from tgrip.utils import (load_local_checkpoint, register_all_modules,
                         resolve_config_refs)
from tgrip.utils.config_loading import config_from_text

# meta entries worth keeping (provenance); everything else in meta is training state
KEEP_META = ('dataset_meta', 'experiment_name', 'epoch', 'iter', 'seed', 'time',
             'mmengine_version')


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Export a deployable TGRIP checkpoint',
                                     allow_abbrev=False)
    parser.add_argument('checkpoint', help='trained checkpoint (.pth written by the Runner)')
    parser.add_argument('--config', help='config of the trained model (default: the '
                        "checkpoint's meta.cfg)")
    parser.add_argument('--out', required=True, help='output checkpoint path')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction,
                        help='override settings of the config, key=value pairs')
    return parser.parse_args(argv)


def load_config(args, ckpt: dict) -> Config:
    """The training config: ``--config`` if given, else the checkpoint's ``meta.cfg``."""
    if args.config is not None:
        if not osp.isfile(args.config):
            raise FileNotFoundError(f'config file "{args.config}" does not exist')
        cfg = Config.fromfile(args.config)
    else:
        text = (ckpt.get('meta') or {}).get('cfg')
        if not text:
            raise ValueError(f'{args.checkpoint} has no meta.cfg; pass the training config '
                             'with --config')
        cfg = config_from_text(text, f'{args.checkpoint} meta.cfg')  # parsed, not run
    if args.cfg_options is not None:
        cfg.merge_from_dict(args.cfg_options)
    resolve_config_refs(cfg)  # late-bound range and teacher fields
    return cfg


def deploy_config(cfg: Config) -> Config:
    """``cfg`` with the model reduced to its inference parts."""
    cfg = copy.deepcopy(cfg)
    model = cfg.model
    model.semantic_head = None
    if isinstance(model.get('head'), dict):
        model.head.losses = None
    model.loss_weighting = None
    model.pop('init_cfg', None)  # the weights come from this file, not from an initialiser
    if isinstance(model.get('backbone'), dict) and 'pretrained' in model.backbone:
        model.backbone.pretrained = None
    # the Runner wants train_dataloader / train_cfg / optim_wrapper all set or all absent
    for key in ('train_dataloader', 'train_cfg', 'optim_wrapper', 'param_scheduler',
                'auto_scale_lr', 'load_from', 'resume'):
        cfg.pop(key, None)
    return cfg


def model_state_dict(ckpt: dict) -> dict:
    """The model weights of a checkpoint (mmengine ``state_dict``; DDP ``module.`` stripped)."""
    state = ckpt.get('state_dict', ckpt)
    if not isinstance(state, dict) or not state:
        raise ValueError('the checkpoint holds no state_dict')
    if all(k.startswith('module.') for k in state):
        state = {k[len('module.'):]: v for k, v in state.items()}
    return state


def export(args) -> str:
    from mmengine.registry import init_default_scope

    from tgrip.models.tgrip import TRAINING_ONLY_PREFIXES
    from tgrip.registry import MODELS

    ckpt = load_local_checkpoint(args.checkpoint, map_location='cpu')
    cfg = deploy_config(load_config(args, ckpt))
    register_all_modules(init_default_scope=False)
    init_default_scope(cfg.get('default_scope', 'tgrip'))

    state = model_state_dict(ckpt)
    kept = {k: v for k, v in state.items() if not k.startswith(TRAINING_ONLY_PREFIXES)}
    dropped = sorted({k.split('.', 1)[0] for k in state if k not in kept})
    model = MODELS.build(cfg.model)
    # strict: every deploy weight must come from the checkpoint, nothing may be left over
    own = model.state_dict()
    missing = [k for k in own if k not in kept]
    unexpected = [k for k in kept if k not in own]
    mismatched = [k for k in kept if k in own and own[k].shape != kept[k].shape]
    if missing or unexpected or mismatched:
        raise RuntimeError(
            f'the checkpoint does not match the deploy model built from the config: missing '
            f'{missing[:5]} ({len(missing)}), unexpected {unexpected[:5]} ({len(unexpected)}), '
            f'shape-mismatched {mismatched[:5]} ({len(mismatched)}). Is the config the one the '
            'checkpoint was trained with?')
    model.load_state_dict(kept, strict=True)

    meta = {k: v for k, v in (ckpt.get('meta') or {}).items() if k in KEEP_META}
    meta.update(cfg=cfg.pretty_text, exported_from=osp.abspath(args.checkpoint),
                dropped_modules=dropped)
    out_dir = osp.dirname(osp.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    state_out = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    tmp = args.out + '.tmp'
    torch.save(dict(meta=meta, state_dict=state_out), tmp)
    os.replace(tmp, args.out)  # never leave a half-written checkpoint at OUT
    cfg_path = osp.splitext(args.out)[0] + '.py'
    cfg.dump(cfg_path)
    n_params = sum(v.numel() for v in state_out.values() if v.is_floating_point())
    print(f'exported {args.out} ({len(state_out)} tensors, {n_params:,} values; dropped '
          f'{dropped or "nothing"}; without optimizer / scheduler / message hub) and its '
          f'deploy config {cfg_path}')
    return args.out


def main(argv=None):
    export(parse_args(argv))


if __name__ == '__main__':
    main()
