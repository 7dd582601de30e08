"""Build an inference model from a config and a checkpoint."""
import os.path as osp
from typing import Dict, List, Optional, Union

import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope

from tgrip.utils.safe_pickle import load_info_file

from .optimize import optimize_for_inference, optimize_options

__all__ = ['init_model', 'load_model_weights', 'scene_frame_infos']


def load_model_weights(model: torch.nn.Module, checkpoint: str, strict: bool = True,
                       require: Optional[str] = None) -> dict:
    """Load ``checkpoint`` (a training, exported or converted checkpoint, or a plain state dict)
    into ``model`` weights-only (:func:`tgrip.utils.safe_torch_load`: nothing in the file can
    run code).

    Keys of training-only parts (``TRAINING_ONLY_PREFIXES``: semantic head, loss weights) may be
    missing or extra; ``strict`` applies to everything else (else the mismatch is printed).

    Args:
        require (str, optional): a state-dict prefix the checkpoint must have (e.g.
            ``'semantic_head.'`` for a tool that reads the semantic head); else a clear error.

    Returns:
        dict: the checkpoint's ``meta`` (empty for a plain state dict).
    """
    import sys

    from tgrip.models.tgrip import TRAINING_ONLY_PREFIXES
    from tgrip.utils import safe_torch_load
    ckpt = safe_torch_load(checkpoint, map_location='cpu')
    state = ckpt.get('state_dict', ckpt) if isinstance(ckpt, dict) else None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f'"{checkpoint}" holds no state dict of tensors')
    state = {k[len('module.'):] if k.startswith('module.') else k: v for k, v in state.items()}
    if require and not any(k.startswith(require) for k in state):
        raise KeyError(f'checkpoint {checkpoint} has no {require}* weights (a stage-1 or '
                       'exported checkpoint?); use a stage-2 training checkpoint')
    own = model.state_dict()
    missing = [k for k in own if k not in state and not k.startswith(TRAINING_ONLY_PREFIXES)]
    unexpected = [k for k in state if k not in own and not k.startswith(TRAINING_ONLY_PREFIXES)]
    if missing or unexpected:
        message = (f'"{checkpoint}" does not match the model: missing {missing[:5]} '
                   f'({len(missing)}), unexpected {unexpected[:5]} ({len(unexpected)})')
        if strict:
            raise KeyError(message)
        print(message, file=sys.stderr)
    model.load_state_dict({k: v for k, v in state.items() if k in own}, strict=False)
    return dict(ckpt.get('meta', {})) if 'state_dict' in ckpt else {}


def init_model(config: Union[str, Config], checkpoint: Optional[str] = None,
               device: Union[str, torch.device] = 'cpu', cfg_options: Optional[dict] = None,
               strict: bool = True, require: Optional[str] = None,
               optimize: Union[None, bool, str, List[str], Dict[str, bool]] = None
               ) -> torch.nn.Module:
    """Build the config's model in eval mode on ``device``, with the weights of ``checkpoint``,
    optionally optimised for inference once loaded.

    Args:
        config (str | Config): config file or loaded config (``--cfg-options`` already merged).
        checkpoint (str, optional): weights (:func:`load_model_weights`); None = the model's own
            initialisation (tests, benchmarks).
        device (str | torch.device): where the model runs.
        cfg_options (dict, optional): merged into a config given as a file.
        strict (bool): refuse checkpoints whose keys do not match (training-only parts excepted).
        require (str, optional): see :func:`load_model_weights`.
        optimize (optional): the inference-optimisation step after loading
            (:func:`tgrip.apis.optimize_for_inference`), as
            :func:`~tgrip.apis.optimize_options` reads it: None (default) = none, True = its
            defaults, ``'fold_bn,winograd'`` / a list = those, a dict = its keyword arguments.

    Returns:
        nn.Module: the model, with the config as ``model.cfg``.
    """
    from tgrip.registry import MODELS
    from tgrip.utils import load_config, register_all_modules, resolve_config_refs
    register_all_modules(init_default_scope=False)
    if isinstance(config, str):
        cfg = load_config(config, cfg_options)
    elif isinstance(config, Config):
        cfg = resolve_config_refs(config)
    else:
        raise TypeError(f'init_model: config must be a path or a Config, got {type(config)}')
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    model = MODELS.build(cfg.model)
    if checkpoint is not None and str(checkpoint).lower() != 'none':
        load_model_weights(model, checkpoint, strict=strict, require=require)
    model.cfg = cfg
    model = model.to(torch.device(device)).eval()
    options = optimize_options(optimize)
    if options is not None:
        optimize_for_inference(model, **options)
    return model


def scene_frame_infos(cfg: Config, scene: Optional[str] = None, split: str = 'test') -> list:
    """The per-frame infos of one scene (or all scenes) of a split, in time order, with the image
    paths resolved as the dataset resolves them: the frames to feed a
    :class:`~tgrip.apis.StreamingPredictor`.

    Args:
        cfg (Config): a config with ``{split}_dataloader.dataset`` (``ann_file``, ``data_root``,
            ``data_prefix``).
        scene (str, optional): scene name (or token); None = every scene of the split.
        split (str): ``'test'``, ``'val'`` or ``'train'``.
    """
    dataset = cfg.get(f'{split}_dataloader', {}).get('dataset')
    if dataset is None:
        raise KeyError(f'config has no {split}_dataloader.dataset')
    data_root = dataset.get('data_root') or ''
    ann_file = dataset['ann_file']
    if not osp.isabs(ann_file):
        ann_file = osp.join(data_root, ann_file)
    samples = load_info_file(ann_file, f'info file ({split}_dataloader.dataset.ann_file)'
                             )['data_list']
    img_root = (dataset.get('data_prefix') or {}).get('img', '') or data_root
    frames = []
    for info in samples:
        if scene is not None and scene not in (info.get('scene_name'), info.get('scene_token')):
            continue
        for cam in info['cams'].values():
            cam['img_path'] = osp.join(img_root, cam['img_path'])
        frames.append(info)
    if not frames:
        names = sorted({s.get('scene_name') for s in samples})
        raise KeyError(f'scene {scene!r} is not in "{ann_file}"; scenes: {names}')
    if scene is not None:
        frames.sort(key=lambda i: i['timestamp'])  # the file is already in time order per scene
    return frames
